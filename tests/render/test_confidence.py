"""Per-pixel confidence (render.confidence, evaluate.confidence_scores): PAV against brute force, the stored PNG,
the traced stage map against stage-by-stage renders, point evidence by hand, the fit and the scores against
direct counts."""

import dataclasses
import itertools

import numpy as np
import pandas as pd
import pytest

from segfly.base.camera import Camera, Pose
from segfly.base.io import read_image, write_label
from segfly.evaluate.confidence_scores import coverage, expected_calibration_error, reliability
from segfly.render.confidence.evidence import STAGES, pixel_evidence, point_evidence
from segfly.render.confidence.model import (
    ConfidenceModel,
    ConfidenceModelError,
    confidence_map,
    decode,
    encode,
    fit_model,
    load_models,
    modality_model,
    pav,
    predict,
)
from segfly.render.semantic import RenderSettings, render_labels


def brute_force_isotonic(y, w):
    """The best non-decreasing fit by trying every split into consecutive blocks (block means, kept monotone)."""
    best, best_cost = None, np.inf
    n = len(y)
    for cuts in itertools.product([False, True], repeat=n - 1):
        bounds = [0] + [k + 1 for k, c in enumerate(cuts) if c] + [n]
        means = [np.average(y[a:b], weights=w[a:b]) for a, b in zip(bounds, bounds[1:])]
        if any(m2 < m1 - 1e-12 for m1, m2 in zip(means, means[1:])):
            continue
        fit = np.repeat(means, np.diff(bounds))
        cost = np.sum(w * (y - fit) ** 2)
        if cost < best_cost:
            best, best_cost = fit, cost
    return best


@pytest.mark.parametrize("seed", range(4))
def test_pav_is_the_brute_force_isotonic_fit(seed):
    rng = np.random.default_rng(seed)
    y, w = rng.random(9), rng.uniform(0.2, 3.0, 9)
    assert np.allclose(pav(y, w), brute_force_isotonic(y, w))
    assert np.allclose(pav(np.sort(y)), np.sort(y))  # already monotone: unchanged


def test_a_confidence_map_survives_its_png_round_trip(tmp_path):
    confidence = np.linspace(0, 1, 12 * 7).reshape(12, 7)
    write_label(tmp_path / "c.png", encode(confidence))
    back = decode(read_image(tmp_path / "c.png", grayscale=True))
    assert back.dtype == np.float32 and np.abs(back - confidence).max() <= 0.5 / 255 + 1e-7
    assert decode(np.array([[0, 255]], np.uint8)).tolist() == [[0.0, 1.0]]
    with pytest.raises(ValueError, match="within 0..1"):
        encode(np.array([1.2]))
    with pytest.raises(ValueError, match="8-bit"):
        decode(np.zeros(3, np.uint16))


def test_the_traced_stage_map_names_the_stage_that_labelled_each_pixel():
    """Against the label maps after each stage, rendered with the later stages switched off (a final kNN of
    k = 1 keeps every label): projected, else splatted, else filled, unless the final kNN changed it."""
    rng = np.random.default_rng(5)
    camera = Camera(80, 60, 60.0, 60.0, 39.5, 29.5, (-0.05, 0.01, 0, 0, 0))
    pose = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 20.0])
    xy = rng.uniform([-14, -10], [8, 10], (800, 2))  # the frame looks past the right edge: unlabeled there
    roof = (np.abs(xy[:, 0] - 3) < 4) & (np.abs(xy[:, 1]) < 4)
    points = np.c_[xy, np.where(roof, 5.0, 0.0)]
    labels = np.where(roof, 17, np.where(xy[:, 0] < -4, 1, 6)).astype(np.uint8)
    labels[rng.random(len(labels)) < 0.05] = 3  # noise for the final kNN to change
    settings = RenderSettings(occlusion_window=3, splat_radius=1, fill_k=3, final_k=9, max_fill_px=6)

    def after(**off):
        return render_labels(points, labels, pose, camera, dataclasses.replace(settings, **off))[0]

    projected, splatted, filled = after(splat=False, fill=False), after(fill=False), after(final_k=1)
    trace = {}
    final, _ = render_labels(points, labels, pose, camera, settings, trace=trace)
    expected = np.select([final == 0, final != filled, projected != 0, splatted != 0], [0, 4, 1, 2], default=3).astype(
        np.uint8
    )
    assert np.array_equal(trace["stage"], expected)
    assert set(np.unique(expected)) == {0, 1, 2, 3, 4}  # every stage labels some pixel here
    assert np.array_equal(trace["index"] >= 0, projected != 0)  # the points of the pixels the filter kept
    assert [STAGES[s] for s in (1, 2, 3, 4)] == ["projected", "splatted", "depth-guided fill", "final kNN"]


def tiny_view():
    """A 9x9 nadir camera 10 m above points on the ground at three pixels: class 3 at rows 2 and 4 of column 2,
    class 7 at row 4, column 6."""
    camera = Camera(9, 9, 10.0, 10.0, 4.0, 4.0)
    pose = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 10.0])
    pixels = np.array([[2, 2], [4, 2], [4, 6]], float)  # (row, col)
    points = np.c_[(pixels[:, 1] - 4) * 1.0, -(pixels[:, 0] - 4) * 1.0, np.zeros(3)]
    return points, np.array([3, 3, 7], np.uint8), pose, camera


def test_a_traced_render_of_a_tiny_scene_gives_its_stages_distances_and_points():
    points, labels, pose, camera = tiny_view()
    settings = RenderSettings(occlusion=False, splat_radius=1, fill_k=1, final_k=1, max_fill_px=3)
    plain, _ = render_labels(points, labels, pose, camera, settings)
    trace = {}
    rendered, zmap = render_labels(points, labels, pose, camera, settings, trace=trace)
    assert np.array_equal(rendered, plain)  # the trace changes nothing
    e = pixel_evidence(trace, rendered, zmap)
    projected = [(2, 2), (4, 2), (4, 6)]
    assert sorted(zip(*np.nonzero(e.stage == 1))) == projected
    assert [e.point[p] for p in projected] == [0, 1, 2]  # each projected pixel's own point
    assert e.stage[2, 3] == 2 and e.stage[3, 6] == 2  # a splat disk of radius 1 around each
    assert e.stage[4, 4] == 3 and e.source_px[4, 4] == pytest.approx(2.0, abs=0.05)  # filled, 2 px from a point
    assert e.stage[8, 8] == 0 and rendered[8, 8] == 0  # beyond max_fill_px of every label: unlabeled
    assert e.point[3, 6] == 2 and e.point[2, 1] == 0  # a splatted pixel takes its nearest projected pixel's point
    assert e.edge_px[4, 4] <= 1.0 and e.edge_px[0, 0] > e.edge_px[4, 4]  # the 3 | 7 boundary runs near column 4
    assert (e.depth_step_m[rendered != 0] == 0).all()  # flat ground


def test_point_evidence_by_hand():
    points = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [10, 0, 0]], float)
    votes = np.array([[3, 1], [2, 2], [0, 0], [0, 5]], np.uint16)
    labels = np.array([1, 1, 1, 2], np.uint8)
    e = point_evidence(points, votes, labels, denoise_k=3)
    assert e["votes"].tolist() == [4, 4, 0, 5]
    assert e["vote_margin"] == pytest.approx([0.5, 0.0, 0.0, 1.0])
    assert e["knn_m"] == pytest.approx([0, 0, 1.0, 0])  # the unvoted point is 1 m from its nearest voted one
    assert e["agreement"] == pytest.approx([1, 1, 1, 1 / 3])  # the far point's 3 nearest: itself and two 1s


def test_point_evidence_from_liftings_own_knn_queries_equals_its_own_queries():
    from segfly.labels.lift import LiftSettings, labels_from_votes

    rng = np.random.default_rng(5)
    points = rng.uniform(0, 20, (3000, 3))
    votes = rng.integers(0, 4, (3000, 3)).astype(np.uint16) * (rng.random((3000, 1)) < 0.7)  # 30 % unvoted
    class_ids = np.array([3, 6, 9])
    neighbours = {}
    labels, _ = labels_from_votes(points, votes, class_ids, [6, 3, 9], LiftSettings(), neighbours=neighbours)
    assert set(neighbours) == {"fill_m", "denoise_nn"}
    reused, own = point_evidence(points, votes, labels, 8, neighbours), point_evidence(points, votes, labels, 8)
    for name in own:
        np.testing.assert_array_equal(reused[name], own[name])
    assert (own["knn_m"] > 0).sum() > 500 and own["agreement"].min() < 1  # the features are not trivial


def samples_with_known_accuracy(n=60_000, seed=0):
    """Pixels whose correctness is drawn with a probability set by stage and edge distance (the truth to recover)."""
    rng = np.random.default_rng(seed)
    stage = rng.integers(1, 5, n)
    edge = rng.uniform(0, 30, n)
    logit = np.array([0, 5.0, 3.5, 1.7, 0.4])[stage] - np.where(edge < 2.5, 1.5, 0.0)  # additive, on bin edges
    p = 1 / (1 + np.exp(-logit))
    table = pd.DataFrame({"stage": stage, "edge_px": edge, "correct": rng.random(n) < p})
    return table, p


def test_the_fitted_confidence_is_calibrated_and_ranks_by_the_truth():
    table, p = samples_with_known_accuracy()
    model = fit_model(table, ("stage", "edge_px"))
    confidence = predict(model, table)
    for stage in (1, 2, 3, 4):  # per true-probability group, the mean confidence is the true probability
        for near in (True, False):
            group = (table.stage == stage) & ((table.edge_px < 2.5) == near)
            assert confidence[group].mean() == pytest.approx(p[group].mean(), abs=0.02)
    assert np.all(np.diff(model.calibration["confidence"]) >= 0)  # monotone
    assert ConfidenceModel.from_dict(model.to_dict()).features.keys() == {"stage", "edge_px"}


def test_the_map_kernel_gives_what_the_sample_model_predicts():
    table, _ = samples_with_known_accuracy(5000)
    model = fit_model(table, ("stage", "edge_px"))
    points, labels, pose, camera = tiny_view()
    trace = {}
    rendered, zmap = render_labels(
        points, labels, pose, camera, RenderSettings(occlusion=False, max_fill_px=3), trace=trace
    )
    e = pixel_evidence(trace, rendered, zmap)
    stored = confidence_map(model, e, None)
    labelled = rendered != 0
    expected = predict(model, pd.DataFrame({"stage": e.stage[labelled], "edge_px": e.edge_px[labelled]}))
    assert np.abs(decode(stored)[labelled] - expected).max() <= 1.5 / 255
    assert (stored[~labelled] == 0).all()


def test_reliability_ece_and_coverage_match_direct_counts():
    rng = np.random.default_rng(3)
    stored = rng.integers(0, 256, 20_000).astype(np.uint8)
    correct = rng.random(20_000) < stored / 255 * 0.9
    pixels = np.bincount(stored, minlength=256).astype(float)
    right = np.bincount(stored, weights=correct, minlength=256)
    c = stored / 255
    table = reliability(pixels, right, 10)
    which = np.minimum((c * 10).astype(int), 9)
    for b in range(10):
        assert table.share[b] == pytest.approx(np.mean(which == b))
        assert table.accuracy[b] == pytest.approx(correct[which == b].mean())
    ece = sum(np.mean(which == b) * abs(correct[which == b].mean() - c[which == b].mean()) for b in range(10))
    assert expected_calibration_error(pixels, right, 10) == pytest.approx(ece)
    kept = coverage(pixels, right, [0.5, 0.9])
    for t, row in zip((0.5, 0.9), kept.itertuples()):
        assert row.kept_share == pytest.approx(np.mean(c >= t - 1e-9))
        assert row.accuracy == pytest.approx(correct[c >= t - 1e-9].mean())


def test_the_shipped_table_loads_and_bad_tables_are_named(tmp_path):
    models = load_models("config/confidence.yaml")
    assert set(models) == {"rgb", "thermal"}
    bad = tmp_path / "c.yaml"
    bad.write_text(
        "rgb: {intercept: 0, features: {colour: {edges: [1], weights: [0, 1]}}, "
        "calibration: {score: [0, 1], confidence: [0, 1]}}\n"
    )
    with pytest.raises(ConfidenceModelError, match=r"c\.yaml \(rgb\): unknown feature 'colour'"):
        load_models(bad)
    bad.write_text(
        "rgb: {intercept: 0, features: {edge_px: {edges: [1, 2], weights: [0, 1]}}, "
        "calibration: {score: [0, 1], confidence: [0, 1]}}\n"
    )
    with pytest.raises(ConfidenceModelError, match=r"feature edge_px has 2 weights for 3 bins"):
        load_models(bad)
    bad.write_text("rgb: {intercept: 0, features: {}, calibration: {score: [0, 1], confidence: [0.9, 0.2]}}\n")
    with pytest.raises(ConfidenceModelError, match=r"non-decreasing score and confidence knots"):
        load_models(bad)
    bad.write_text("rgb: {features: {}}\n")
    with pytest.raises(ConfidenceModelError, match=r"needs features .* intercept and calibration"):
        load_models(bad)
    bad.write_text("rgb: [\n")
    with pytest.raises(ConfidenceModelError, match=r"c\.yaml: not valid YAML"):
        load_models(bad)
    with pytest.raises(ConfidenceModelError, match=r"missing\.yaml: cannot read the confidence table"):
        load_models(tmp_path / "missing.yaml")
    bad.write_text("rgb: {intercept: 0, features: {}, calibration: {score: [0, 1], confidence: [0, 1]}}\n")
    with pytest.raises(
        ConfidenceModelError,
        match=r"c\.yaml: no confidence model for thermal \(it has rgb\); "
        r"refit it with `snakemake confidence_fit`",
    ):
        modality_model(bad, "thermal")
