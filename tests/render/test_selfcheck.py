"""Leave-one-source-out self-check: exact leave-one-out lifting, the per-frame and scene tables, the interval."""

import re

import numpy as np
import pandas as pd
import pytest
from support.views import CAM, down_at

from segfly.base.metrics import confusion, scores
from segfly.geometry.tiles import PointTiles
from segfly.labels.lift import LiftSettings, lift, point_tree
from segfly.render.confidence import selfcheck
from segfly.render.confidence.selfcheck import (
    METHOD,
    AllButOne,
    SelfcheckSettings,
    bootstrap_interval,
    held_out_scores,
    labelled_share,
    leave_one_out,
    selfcheck_summary,
    spread,
    with_truth,
)
from segfly.render.semantic import RenderSettings, render_labels

SETTINGS = LiftSettings(fill_k=4, denoise_k=5)


def scene(rng, classes, n_sources=5, noise=0.15, jitter=0.0):
    """Ground with a few raised blocks (occlusion), seen by sources along a line whose label maps follow the
    world (class by x) with blocky noise, so the sources disagree, tie and leave points unseen. The points lie
    on a 0.2 m grid, so many are equally distant; ``jitter`` (m) moves each at random, as MVS points lie."""
    g = np.arange(-8.0, 8.0 + 1e-9, 0.2)
    X, Y = np.meshgrid(g, g)
    Z = np.where((np.abs(X - 2) < 1) & (np.abs(Y) < 1), 1.5, 0.0)
    points = np.c_[X.ravel(), Y.ravel(), Z.ravel()] + rng.uniform(-jitter, jitter, (X.size, 3))
    sources = []
    for cx in np.linspace(-4, 4, n_sources):
        u = np.arange(CAM.width)
        world_x = cx + (u - CAM.cx) * 10.0 / CAM.fx
        labels = np.tile(np.where(world_x < 0, classes[0], classes[1]).astype(np.uint8), (CAM.height, 1))
        blocks = rng.random((CAM.height // 6, CAM.width // 8)) < noise
        mask = np.kron(blocks, np.ones((6, 8), bool))
        labels[mask] = rng.choice(classes, mask.sum())
        sources.append((down_at(cx, 0.0), CAM, labels))
    return points, sources


@pytest.mark.parametrize(
    "seed, correspondences, jitter",
    [(0, False, 0.0), (1, False, 0.0), (0, True, 0.0), (0, False, 0.05), (2, True, 0.05)],
)
def test_leave_one_out_equals_lifting_without_that_source(seed, correspondences, jitter, monkeypatch):
    rng = np.random.default_rng(seed)
    ids, prior = np.array([1, 6, 16]), [6, 1, 16]
    points, sources = scene(rng, ids, jitter=jitter)
    # correspondences: each source votes for a random half of the points (as a visibility.npz would name them)
    seen = [np.flatnonzero(rng.random(len(points)) < 0.5) for _ in sources] if correspondences else None
    # On the grid the fill's neighbours tie, and a held-out source's fill is redone on a tree of its own; jittered
    # they do not, and its fill's k nearest come from lifting's tree (AllButOne._nearest_kept): both are tested.
    lifted, trees = AllButOne(points, sources, ids, prior, SETTINGS, seen), []
    monkeypatch.setattr(selfcheck, "point_tree", lambda p: trees.append(len(p)) or point_tree(p))
    assert any(lifted.without(k)[1].any() for k in range(len(sources)))  # some leave points unvoted
    assert lifted.fill_unique.all() == (jitter > 0) and (len(trees) == 0) == (jitter > 0)
    full, _ = lift(points, sources, ids, prior, SETTINGS, seen)
    differs = 0
    for k, labels in leave_one_out(points, sources, ids, prior, SETTINGS, range(len(sources)), seen):
        rest = None if seen is None else seen[:k] + seen[k + 1 :]
        brute, stats = lift(points, sources[:k] + sources[k + 1 :], ids, prior, SETTINGS, rest)
        np.testing.assert_array_equal(labels, brute)
        differs += int((labels != full).sum() > 0)
    assert differs >= 3  # holding a source out changes the lifting (the comparison is not vacuous)


def test_leave_one_out_needs_two_sources():
    points, sources = scene(np.random.default_rng(0), np.array([1, 6]), n_sources=1)
    with pytest.raises(ValueError, match="at least 2 source frames, the annotation list has 1"):
        next(leave_one_out(points, sources, [1, 6], [1, 6], SETTINGS, [0]))


def test_spread_picks_evenly_and_all_when_few():
    assert list(spread(10, 3)) == [0, 4, 9]
    assert list(spread(4, None)) == [0, 1, 2, 3] and list(spread(4, 30)) == [0, 1, 2, 3]


def test_held_out_scores_table_and_summary(taxonomy):
    classes = np.array([taxonomy.id_of("road"), taxonomy.id_of("grass")])
    points, sources = scene(np.random.default_rng(2), classes, n_sources=6, noise=0.0)
    ids = [f"f{k}" for k in range(len(sources))]
    render = {"rgb": RenderSettings.for_modality("rgb", CAM.width)}
    per_frame, matrices, tallies, in_sample, in_sample_tallies = held_out_scores(
        points,
        sources,
        ids,
        dict.fromkeys(ids, "rgb"),
        render,
        taxonomy,
        [int(c) for c in classes],
        SETTINGS,
        max_sources=4,
    )
    prior = [int(c) for c in classes]
    on_two = held_out_scores(
        points, sources, ids, dict.fromkeys(ids, "rgb"), render, taxonomy, prior, SETTINGS, 4, None, 2
    )
    pd.testing.assert_frame_equal(on_two[0], per_frame)  # two workers: the same frames in the same order
    assert all((a == b).all() for a, b in zip(on_two[1] + on_two[2] + on_two[3], matrices + tallies + in_sample))
    assert list(per_frame.columns) == ["frame_id", "accuracy", "fwmiou", "pixels", "uncovered", "accuracy_in_sample"]
    # In sample: each source rendered from lifting with every source (its own votes too), as the lift rule lifts.
    full, _ = lift(points, sources, taxonomy.ids[1:], [int(c) for c in classes], SETTINGS)
    pose, camera, manual = sources[2]  # f2, the second held out
    rendered, _ = render_labels(points, full, pose, camera, render["rgb"], PointTiles(points))
    covered, segfly_ids = rendered != 0, [c.id for c in taxonomy.segfly_classes]
    expected = confusion(taxonomy.to_segfly(manual)[covered], taxonomy.to_segfly(rendered)[covered], segfly_ids)
    np.testing.assert_array_equal(in_sample[1], expected)
    assert len(in_sample_tallies) == 4 and (per_frame.accuracy_in_sample >= per_frame.accuracy - 0.01).all()
    assert list(per_frame.frame_id) == ["f0", "f2", "f3", "f5"]
    # Noise-free, world-consistent labels: the others' lifting renders back almost exactly.
    # Scored where a label is rendered: every labelled pixel is either scored or counted as uncovered.
    assert (per_frame.accuracy > 0.97).all() and (per_frame.uncovered < 0.1).all()
    assert (per_frame.pixels == ((1 - per_frame.uncovered) * CAM.width * CAM.height).round()).all()
    # Per stratum, each frame's correct and scored pixels add up to its confusion's.
    for m, (right, scored) in zip(matrices, tallies):
        assert (right.sum(), scored.sum()) == (np.diag(m[:-1]).sum(), m.sum()) and (right <= scored).all()
    segfly_ids = [c.id for c in taxonomy.segfly_classes]
    summary = selfcheck_summary(
        "s", per_frame, matrices, len(sources), segfly_ids, SelfcheckSettings(resamples=300), coverage=0.9
    )
    assert list(summary.columns) == [
        "scene",
        "altitude",
        "sources",
        "held_out",
        "estimate",
        "estimate_low",
        "estimate_high",
        "interval_width",
        "estimate_method",
        "accuracy",
        "accuracy_low",
        "accuracy_high",
        "accuracy_reweighted",
        "accuracy_reweighted_low",
        "accuracy_reweighted_high",
        "fwmiou",
        "fwmiou_low",
        "fwmiou_high",
        "accuracy_in_sample",
        "accuracy_in_sample_low",
        "accuracy_in_sample_high",
        "accuracy_in_sample_reweighted",
        "accuracy_in_sample_reweighted_low",
        "accuracy_in_sample_reweighted_high",
        "coverage",
        "accuracy_all",
        "accuracy_all_low",
        "accuracy_all_high",
        "confidence",
        "interval",
        "pixels",
    ]
    row = summary.iloc[0]
    assert (row.sources, row.held_out, row.interval) == (6, 4, METHOD) and np.isnan(row.accuracy_reweighted)
    assert row.accuracy == pytest.approx(sum(np.diag(m[:-1]).sum() for m in matrices) / per_frame.pixels.sum())
    assert row.accuracy_low <= row.accuracy <= row.accuracy_high
    # Every pixel of the frames it stands for, the unlabelled tenth counted wrong:
    assert (row.accuracy_all, row.accuracy_all_low) == pytest.approx((0.9 * row.accuracy, 0.9 * row.accuracy_low))
    # Reweighted to a population all in the first stratum that holds pixels: that stratum's accuracy.
    right, scored = np.sum(tallies, axis=0)
    first = np.flatnonzero(scored)[0]
    weights = np.zeros_like(scored)
    weights[first] = 1
    again = selfcheck_summary(
        "s", per_frame, matrices, 6, segfly_ids, SelfcheckSettings(resamples=300), 0.9, "40m", tallies, weights
    ).iloc[0]
    assert again.accuracy_reweighted == pytest.approx(right[first] / scored[first])
    assert again.accuracy_reweighted_low <= again.accuracy_reweighted <= again.accuracy_reweighted_high
    assert (again.accuracy, again.fwmiou) == (row.accuracy, row.fwmiou)  # the pooled estimate unchanged


def test_labelled_share_counts_the_pixels_holding_a_label():
    # a: 2x2 with two pixels labelled, b: 2x3 all labelled, c: not among the frames asked for
    coverage = pd.DataFrame({"frame_id": ["a", "b", "c"], "labelled_fraction": [0.5, 1.0, 0.0]})
    frames = pd.DataFrame({"frame_id": ["a", "b"], "width": [2, 3], "height": [2, 2]})
    assert labelled_share(coverage, frames) == pytest.approx(8 / 10)
    assert np.isnan(labelled_share(coverage, frames.iloc[:0]))


def test_pixels_past_the_cloud_are_left_out_and_counted(taxonomy):
    """A held-out frame that looks past the cloud (no label rendered there) is scored on the rest only: an
    unlabelled pixel says the cloud ends, not that the others' labels are wrong."""
    classes = np.array([taxonomy.id_of("road"), taxonomy.id_of("grass")])
    points, sources = scene(np.random.default_rng(2), classes, n_sources=6, noise=0.0)
    points = points[points[:, 0] < 1.0]  # the last frames (centred at x 2.4 and 4) look past the cloud's end
    ids = [f"f{k}" for k in range(len(sources))]
    render = {"rgb": RenderSettings.for_modality("rgb", CAM.width)}
    per_frame, *_ = held_out_scores(
        points, sources, ids, dict.fromkeys(ids, "rgb"), render, taxonomy, [int(c) for c in classes], SETTINGS
    )
    last = per_frame.iloc[-1]
    assert last.uncovered > 0.2 and last.pixels == round((1 - last.uncovered) * CAM.width * CAM.height)
    assert last.accuracy > 0.97 and per_frame.uncovered.iloc[0] < 0.1


def _matrix(correct, wrong):
    """Confusion of two classes: ``correct`` pixels right, ``wrong`` of class 0 predicted as class 1."""
    return np.array([[correct, 0], [wrong, correct], [0, 0]], float)


def test_bootstrap_interval_collapses_for_identical_frames_and_pools_pixels():
    est = bootstrap_interval([_matrix(90, 10)] * 5, [1, 2], resamples=200)
    assert est["accuracy"] == pytest.approx(180 / 190)
    assert est["accuracy_low"] == est["accuracy_high"] == pytest.approx(est["accuracy"])
    est = bootstrap_interval([_matrix(90, 10), _matrix(10, 90)], [1, 2], resamples=200)
    assert est["accuracy"] == pytest.approx(200 / 300)  # pixels pooled, not a mean of frame accuracies


def test_bootstrap_interval_covers_the_population_accuracy():
    rng = np.random.default_rng(3)
    frame_acc = rng.uniform(0.8, 1.0, 40)  # population mean 0.9, equal frame sizes
    matrices = [_matrix(500 * a, 1000 * (1 - a)) for a in frame_acc]
    est = bootstrap_interval(matrices, [1, 2], resamples=2000, confidence=0.95, seed=1)
    truth = scores(sum(matrices), [1, 2]).accuracy
    assert est["accuracy_low"] < truth < est["accuracy_high"]
    assert est["accuracy_low"] < 0.9 + 0.03 and est["accuracy_high"] > 0.9 - 0.03
    assert 0.005 < est["accuracy_high"] - est["accuracy_low"] < 0.06
    narrow = bootstrap_interval(matrices, [1, 2], resamples=2000, confidence=0.5, seed=1)
    assert narrow["accuracy_high"] - narrow["accuracy_low"] < est["accuracy_high"] - est["accuracy_low"]


def test_the_estimate_is_pooled_in_sample_and_its_interval_widened_by_the_left_out_gap():
    from segfly.render.confidence.selfcheck import estimate_interval

    figures = dict(
        accuracy=0.96,
        accuracy_reweighted=0.97,
        accuracy_in_sample=0.965,
        accuracy_in_sample_low=0.96,
        accuracy_in_sample_high=0.97,
        accuracy_in_sample_reweighted=0.975,
        accuracy_in_sample_reweighted_low=0.972,
        accuracy_in_sample_reweighted_high=0.978,
    )
    got = estimate_interval(figures)  # pooled: 0.965, gap 0.005 each side of [0.96, 0.97]; the reweighted unused
    assert got == pytest.approx(
        {"estimate": 0.965, "estimate_low": 0.955, "estimate_high": 0.975, "interval_width": 0.02}
    )
    capped = estimate_interval({**figures, "accuracy_in_sample_high": 0.999})
    assert capped["estimate_high"] == 1.0 and capped["interval_width"] == pytest.approx(0.045)


def test_with_truth_puts_the_measured_accuracy_beside_the_estimate():
    summary = pd.DataFrame(
        {
            "scene": ["a", "b"],
            "altitude": ["40m", "combined"],
            "accuracy": [0.90, 0.80],  # of the labelled pixels
            "accuracy_reweighted": [0.89, np.nan],  # to the frames' strata
            "accuracy_low": [0.88, 0.7],
            "accuracy_high": [0.92, 0.85],
            "estimate": [0.935, 0.8],
            "estimate_low": [0.925, 0.7],  # a: holds the truth, 0.93, where the left-out interval misses it
            "estimate_high": [0.95, 0.85],
        }
    )
    truth = pd.DataFrame(
        {
            "scene": ["a", "a"],
            "modality": ["rgb", "rgb"],
            "altitude": ["40m", "combined"],
            "accuracy": [0.5, 0.93 * 0.99],  # a hundredth of the pixels unlabelled, counted wrong
            "fwmiou": [0.5, 0.88],
            "labelled_share": [1.0, 0.99],
            "truth": "synthetic truth",
        }
    )
    out = with_truth(summary, truth)
    a, b = out.iloc[0], out.iloc[1]
    assert a.true_accuracy == pytest.approx(0.9207) and a.true_accuracy_labelled == pytest.approx(0.93)
    assert a.accuracy_error == pytest.approx(-0.03) and a.estimate_error == pytest.approx(0.005) and a.truth_in_interval
    assert a.reweighted_error == pytest.approx(-0.04)  # the scene's truth, not the 40 m row's
    assert a.truth == "synthetic truth" and np.isnan(b.true_accuracy) and pd.isna(b.truth_in_interval)


def test_the_workflow_plans_a_selfcheck_per_scene_and_a_summary(tmp_path):
    from support.projects import make_project, snakemake

    plan = snakemake(make_project(tmp_path / "on"), "-n", "all")
    assert plan.returncode == 0, plan.stderr[-3000:]
    assert re.search(r"\bselfcheck\s+2\n", plan.stdout) and re.search(r"selfcheck_summary\s+1\n", plan.stdout)
    off = snakemake(make_project(tmp_path / "off", selfcheck={"enabled": False}), "-n", "all")
    assert off.returncode == 0 and not re.search(r"rule selfcheck|\bselfcheck(_summary)?\s+\d+\n", off.stdout)
    bad = snakemake(make_project(tmp_path / "bad", selfcheck={"max_sources": 1}), "-n", "all")
    assert bad.returncode != 0 and "selfcheck.max_sources" in bad.stdout + bad.stderr


def test_a_scene_with_one_source_gets_an_empty_estimate():
    empty = pd.DataFrame(columns=["frame_id", "accuracy", "fwmiou", "pixels", "uncovered"])
    row = selfcheck_summary("s", empty, [], 1, [1, 2], SelfcheckSettings()).iloc[0]
    assert (row.sources, row.held_out, row.pixels) == (1, 0, 0) and np.isnan(row.accuracy) and np.isnan(row.fwmiou_high)
