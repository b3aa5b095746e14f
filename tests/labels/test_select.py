"""Source selection and coverage; oracle geometry on the tiny synthetic survey."""

import numpy as np
import pandas as pd
import pytest

from segfly.evaluate.oracle import oracle_cloud
from segfly.inputs.manifest import scene_manifest
from segfly.inputs.survey import load_cameras
from segfly.labels.select import coverage, select_sources, source_altitude
from segfly.synth import truth


def grid_frames(step=10.0, n=11, altitude=50):
    xs = np.arange(n) * step
    X, Y = np.meshgrid(xs, xs)
    return pd.DataFrame(
        {
            "frame_id": [f"f{k}" for k in range(X.size)],
            "modality": "rgb",
            "altitude_m": altitude,
            "camera_id": "rgb",
            "image_path": "",
            "cx_w": X.ravel(),
            "cy_w": Y.ravel(),
            "qw": 1.0,
            "qx": 0.0,
            "qy": 0.0,
            "qz": 0.0,
            "tx": 0.0,
            "ty": 0.0,
            "tz": 0.0,
        }
    )


def test_one_frame_per_cell_nearest_the_centre():
    chosen = select_sources(grid_frames(), cell_m=25.0)
    assert len(chosen) == 16  # 100 m extent in 25 m cells
    # cell centres at 12.5, 37.5, ...; the nearest grid camera is at 10/20, 40, ... within 3.6 m
    assert (chosen.distance_m <= np.hypot(2.5, 2.5) + 1e-9).all()
    assert chosen.frame_id.is_unique


def ground_grid(lo, hi, step=2.0):
    xs = np.arange(lo, hi + 1e-9, step)
    X, Y = np.meshgrid(xs, xs)
    return np.c_[X.ravel(), Y.ravel()]


def test_cells_over_the_cloud_choose_the_outer_lines():
    frames = grid_frames()  # cameras 0..100 m; the cloud reaches 30 m beyond them
    flown = select_sources(frames, cell_m=25.0)
    over_cloud = select_sources(frames, cell_m=25.0, ground_xy=ground_grid(-30, 130))
    # 160 m in 25 m cells: 7 per axis, centres from -17.4 to 132.6 m; nearest cameras 0, 10, 30, 60, 80, 100, 100
    assert len(over_cloud) == 36
    assert set(over_cloud.cx_w) == set(over_cloud.cy_w) == {0.0, 10.0, 30.0, 60.0, 80.0, 100.0}
    assert flown.cx_w.min() == 10.0 and flown.cx_w.max() == 90.0  # inset: the outer lines' rim unseen


def test_cells_without_cloud_points_choose_nothing():
    ground = ground_grid(-30, 130)
    west = ground[ground[:, 0] < 45.0]  # the cloud only over the western part
    chosen = select_sources(grid_frames(), cell_m=25.0, ground_xy=west)
    assert chosen.cx_w.max() <= 60.0 and len(chosen) < 36
    with pytest.raises(ValueError, match="no points"):
        select_sources(grid_frames(), ground_xy=np.zeros((0, 2)))


def test_no_source_altitude_is_an_error():
    with pytest.raises(ValueError, match="no RGB frames at 50 m"):
        select_sources(grid_frames(altitude=30))


@pytest.fixture(scope="module")
def tiny_oracle(tiny_survey, taxonomy):
    frames = scene_manifest("tiny", tiny_survey, taxonomy, split="train")
    rgb = frames[frames.modality == "rgb"]
    xyz, visibility, labels = oracle_cloud(tiny_survey, rgb, voxel_m=0.2, stride=2)
    return frames, xyz, visibility, labels


def test_oracle_points_lie_on_the_true_surface(tiny_survey, tiny_oracle):
    frames, xyz, visibility, _ = tiny_oracle
    cameras, poses = load_cameras(tiny_survey / "cameras.yaml"), truth.true_poses(tiny_survey)
    row = frames[frames.modality == "rgb"].iloc[5]
    seen = visibility.seen_by(list(visibility.frame_ids).index(row.frame_id))
    from segfly.base.camera import project

    uv, depth = project(xyz[seen], poses[row.frame_id], cameras[row.camera_id])
    true_depth = truth.read_depth(tiny_survey, row.frame_id)
    col, r = np.round(uv).astype(int).T
    inside = (col >= 0) & (col < true_depth.shape[1]) & (r >= 0) & (r < true_depth.shape[0])
    residual = np.abs(depth[inside] - true_depth[r[inside], col[inside]])
    assert np.median(residual) < 0.1  # within a voxel


def test_coverage_grows_with_the_sources(tiny_survey, tiny_oracle):
    frames, xyz, _, _ = tiny_oracle
    cameras = load_cameras(tiny_survey / "cameras.yaml")
    rgb = frames[frames.modality == "rgb"]
    one = coverage(xyz, rgb.iloc[[len(rgb) // 2]], cameras)
    everything = coverage(xyz, rgb, cameras)
    assert 0 < one < everything and everything > 0.95
    # in view counts what the image holds, occluded or not: never less than what the z-buffer passes
    in_view = coverage(xyz, rgb.iloc[[len(rgb) // 2]], cameras, occlusion=False)
    assert one <= in_view < 1.0


def test_min_views_drops_weakly_seen_points(tiny_survey, tiny_oracle):
    frames, xyz, visibility, labels = tiny_oracle
    rgb = frames[frames.modality == "rgb"]
    xyz5, vis5, labels5 = oracle_cloud(tiny_survey, rgb, voxel_m=0.2, stride=2, min_views=5)
    views = np.diff(visibility.indptr)
    assert len(xyz5) == int((views >= 5).sum()) < len(xyz)
    assert (np.diff(vis5.indptr) >= 5).all()
    kept = views >= 5
    np.testing.assert_allclose(xyz5, xyz[kept])
    np.testing.assert_array_equal(labels5, labels[kept])


def test_a_source_altitude_not_flown_falls_back_to_the_highest_level_and_says_so(caplog):
    frames = pd.concat([grid_frames(altitude=35), grid_frames(altitude=80)], ignore_index=True)
    with caplog.at_level("WARNING", logger="segfly.labels.select"):
        assert source_altitude(frames, 50) == 80
    assert "sources.altitude_m is 50 m but RGB frames were flown at [35, 80] m" in caplog.text
    caplog.clear()
    assert source_altitude(frames, 35) == 35 and not caplog.text
    with pytest.raises(ValueError, match="no RGB frames"):
        source_altitude(frames.assign(modality="thermal"), 50)
