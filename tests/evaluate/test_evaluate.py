"""Evaluation pictures: the manual-vs-pseudo disagreement map on a hand-made case."""

import numpy as np
import pytest

from segfly.evaluate.transfer_scores import disagreement


def test_disagreement_marks_agreement_green_conflict_red_and_unlabeled_black():
    manual = np.array([[1, 2, 0], [3, 3, 4]], np.uint8)
    pseudo = np.array([[1, 5, 2], [0, 3, 9]], np.uint8)
    out = disagreement(manual, pseudo)
    green, red, black = (40, 170, 60), (220, 30, 30), (0, 0, 0)
    expected = [[green, red, black], [black, green, red]]
    assert out.shape == (2, 3, 3) and out.dtype == np.uint8
    assert (out == np.array(expected, np.uint8)).all()


@pytest.fixture(scope="module")
def tiny_scene(tiny_survey, taxonomy):
    """The tiny survey as evaluation sees a scene: oracle cloud, true poses, every fourth RGB frame a source
    labelled with its truth, the cloud lifted from them."""
    from segfly.evaluate.oracle import oracle_cloud
    from segfly.evaluate.transfer_scores import SceneData
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras
    from segfly.labels.lift import LabelledView, LiftSettings, lift
    from segfly.render.semantic import RenderSettings
    from segfly.synth import truth

    frames = scene_manifest("tiny", tiny_survey, taxonomy, "test")
    rgb = frames[frames.modality == "rgb"]
    points = oracle_cloud(tiny_survey, rgb, voxel_m=0.1, stride=2)[0]
    poses, cameras = truth.true_poses(tiny_survey), load_cameras(tiny_survey / "cameras.yaml")
    source_ids = list(rgb.frame_id[::4])
    sources = [LabelledView(poses[f], cameras["rgb"], truth.read_label(tiny_survey, f)) for f in source_ids]
    prior = list(taxonomy.ids[1:])
    labels = lift(points, sources, taxonomy.ids[1:], prior, LiftSettings())[0]
    render = {m: RenderSettings.for_modality(m, cameras[m].width) for m in ("rgb", "thermal")}
    return SceneData(
        tiny_survey,
        frames,
        sources,
        source_ids,
        points,
        labels,
        poses,
        cameras,
        tiny_survey,
        taxonomy,
        render,
        LiftSettings(),
        prior,
    )


def test_the_tradeoff_has_rgb_and_thermal_rows_per_share_of_sources(tiny_scene):
    from segfly.evaluate.transfer_scores import tradeoff

    table = tradeoff(tiny_scene, fractions=(0.5, 1.0), n_frames=3)
    n, n_rgb = len(tiny_scene.sources), (tiny_scene.frames.modality == "rgb").sum()
    half = round(n / 2)
    assert list(zip(table.sources, table.modality)) == [(half, "rgb"), (half, "thermal"), (n, "rgb"), (n, "thermal")]
    assert table.manual_share.tolist() == [half / n_rgb, 0.0, n / n_rgb, 0.0]  # thermal: no manual labels, as the paper
    thermal = tiny_scene.cameras["thermal"]
    assert table[table.modality == "thermal"].pixels.max() <= 3 * thermal.width * thermal.height
    assert (table.accuracy > 0.8).all() and (table.frames == 3).all()


def test_the_resolution_study_lifts_and_renders_at_half_width_and_height(tiny_scene):
    from segfly.evaluate.transfer_scores import resolution, scaled_view
    from segfly.labels.lift import LabelledView

    view = LabelledView(
        None,
        tiny_scene.cameras["rgb"],
        np.kron(np.arange(12, dtype=np.uint8).reshape(3, 4), np.ones((80, 80), np.uint8)),
    )
    half = scaled_view(view, 0.5)
    assert half.camera.size == (160, 120) and (half.labels == np.kron(view.labels[::80, ::80], np.ones((40, 40)))).all()
    table = resolution(tiny_scene, n_frames=3).set_index("resolution")
    rgb = tiny_scene.cameras["rgb"]
    assert (table.loc["full", ["width", "height"]].tolist(), table.loc["quarter", ["width", "height"]].tolist()) == (
        [rgb.width, rgb.height],
        [rgb.width // 2, rgb.height // 2],
    )
    assert 3.5 < table.loc["full", "pixels"] / table.loc["quarter", "pixels"] < 4.5  # a quarter of the pixels scored
    assert table.accuracy.min() > 0.8 and abs(table.accuracy.diff().iloc[-1]) < 0.05


def test_transfer_scores_classes_and_edges_against_the_truth(tiny_scene, tmp_path):
    """Pseudo labels equal to the truth score 1 everywhere (accuracy, every present class's IoU, the boundary
    F-score, accuracy at every edge distance); the same labels moved 2 px lose edges first: the F-score within
    1 px drops below the one within 3 px, and the pixels on an edge below those far from one."""
    import dataclasses

    from segfly.base.io import write_label
    from segfly.evaluate.transfer_scores import transfer
    from segfly.synth import truth

    targets = tiny_scene.frames[~tiny_scene.frames.frame_id.isin(tiny_scene.source_ids)]

    def rendered(folder, shift):
        for row in targets.itertuples(index=False):
            label = truth.read_label(tiny_scene.survey, row.frame_id)
            write_label(folder / row.modality / f"{row.altitude_m}m" / f"{row.frame_id}.png", np.roll(label, shift, 1))
        return dataclasses.replace(tiny_scene, rendered_dir=folder)

    exact = transfer(rendered(tmp_path / "exact", 0))
    combined = exact["transfer"].set_index(["modality", "altitude"]).loc[("rgb", "combined")]
    assert combined.accuracy == 1.0 and combined.boundary_f1px == 1.0 and combined.boundary_f3px == 1.0
    iou = exact["class_iou"]
    present = iou[(iou.truth_share > 0) & (iou.altitude == "combined")]
    assert len(present) >= 3 and (present.iou == 1.0).all()
    assert (exact["edge_distance"].dropna().accuracy == 1.0).all()
    assert set(exact["edge_distance"].distance) == {"<= 1 px", "<= 3 px", "<= 5 px", "<= 10 px", "> 10 px"}
    sources = exact["source_class_recall"]
    assert len(sources) and (sources.recall == 1.0).all() and "person" not in set(sources.source_class)

    moved = transfer(rendered(tmp_path / "moved", 2))
    row = moved["transfer"].set_index(["modality", "altitude"]).loc[("rgb", "combined")]
    assert row.boundary_f1px < row.boundary_f3px < 1.0 and row.accuracy < 1.0
    by_distance = moved["edge_distance"].set_index(["modality", "altitude", "distance"]).accuracy
    assert by_distance["rgb", "combined", "<= 1 px"] < by_distance["rgb", "combined", "> 10 px"]


def test_a_merged_class_is_scored_by_each_of_its_sources(taxonomy):
    """Rock, ground obstacle and cable tower are one SegFly class: each source's share given it is counted apart (the
    towers' 1 of 3 would hide in the class's IoU); a person (unlabeled in SegFly) is not scored."""
    from segfly.evaluate.transfer_scores import _source_counts, _source_recall_rows

    raw = np.array([[5, 9, 22, 11], [22, 22, 6, 6]], np.uint8)
    pseudo = np.array([[9, 9, 6, 0], [9, 6, 6, 6]], np.uint8)
    merged_to = taxonomy.to_segfly(np.arange(256, dtype=np.uint8))
    rows = _source_recall_rows(_source_counts(raw, pseudo, merged_to), merged_to, taxonomy, {"altitude": "30m"})
    recall = {r["source_class"]: (r["segfly_class"], r["pixels"], r["recall"]) for r in rows}
    assert recall == {
        "rock": ("ground_obstacle", 1, 1.0),
        "grass": ("grass", 2, 1.0),
        "ground_obstacle": ("ground_obstacle", 1, 1.0),
        "cable_tower": ("ground_obstacle", 3, pytest.approx(1 / 3)),
    }
