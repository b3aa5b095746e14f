"""The four rendering stages on hand-built cases, and the frustum tile index."""

import numpy as np
import pytest
from conftest import REPO

from segfly.base.camera import Camera, Pose
from segfly.geometry.tiles import PointTiles
from segfly.render import semantic
from segfly.render.semantic import RenderSettings, render_depth, render_labels

CAM = Camera(80, 60, 60.0, 60.0, 39.5, 29.5, (-0.05, 0.01, 0.0, 0.0, 0.0))
DOWN = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 10.0])  # at z = 10, looking down


def grid(half, step, z):
    g = np.arange(-half, half + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    return np.c_[X.ravel(), Y.ravel(), np.full(X.size, z)]


def test_projection_keeps_the_nearest_point():
    ground, roof = grid(8, 0.05, 0.0), grid(1, 0.05, 4.0)
    points = np.concatenate([ground, roof])
    labels = np.r_[np.full(len(ground), 6), np.full(len(roof), 17)].astype(np.uint8)
    out, depth = render_labels(points, labels, DOWN, CAM, RenderSettings(occlusion=False, splat=False, fill=False))
    assert out[29, 39] == 17 and np.isclose(depth[29, 39], 6.0, atol=0.01)
    assert out[5, 5] == 6 and set(np.unique(out)) <= {0, 6, 17}


def test_occlusion_filter_drops_pixels_hidden_by_a_nearer_class():
    labels = np.array([[6, 16, 6, 6, 6]], np.uint8)
    depth = np.array([[10.0, 5.0, 10.0, 9.9, 10.0]], np.float32)
    index = np.arange(5, dtype=np.int32).reshape(1, 5)
    out = semantic._occlusion_filter(labels, depth, 3, 0.2, index)
    # pixel 0 and 2 see a nearer roof (16) beside them; pixel 3 is nearer but the same class
    np.testing.assert_array_equal(out, [[0, 16, 0, 6, 6]])
    np.testing.assert_array_equal(depth, np.float32([[np.inf, 5.0, np.inf, 9.9, 10.0]]))  # dropped: depth cleared
    np.testing.assert_array_equal(index, [[-1, 1, -1, 3, 4]])  # and their points
    out = semantic._occlusion_filter(labels, np.array([[10.0, 9.9, 10.0, 10.0, 10.0]], np.float32), 3, 0.2)
    np.testing.assert_array_equal(out, labels)  # nearer by less than tau: kept


def test_splats_are_drawn_back_to_front():
    labels = np.zeros((5, 5), np.uint8)
    depth = np.full((5, 5), np.inf, np.float32)
    labels[2, 1], depth[2, 1] = 6, 10.0  # far
    labels[2, 3], depth[2, 3] = 16, 5.0  # near
    out, out_depth = semantic._splat(labels, depth, 1)
    assert out[2, 2] == 16 and out_depth[2, 2] == 5.0  # the shared pixel goes to the nearer label
    assert out[2, 0] == 6 and out[2, 4] == 16 and out[0, 0] == 0


def _brute_splat(labels, depth, radius):
    """Disks drawn back to front, one labelled pixel at a time: farthest first, and among equal depths the last
    in raster order first, so the nearest (and then the first) is drawn last and stays."""
    h, w = labels.shape
    out_l, out_d = np.zeros_like(labels), np.full(depth.shape, np.inf, np.float32)
    ii, jj = np.nonzero(labels)
    for i, j in sorted(zip(ii, jj), key=lambda p: (-depth[p], -(p[0] * w + p[1]))):
        for y in range(max(0, i - radius), min(h, i + radius + 1)):
            for x in range(max(0, j - radius), min(w, j + radius + 1)):
                if (y - i) ** 2 + (x - j) ** 2 <= radius**2:
                    out_l[y, x], out_d[y, x] = labels[i, j], depth[i, j]
    return out_l, out_d


def test_splats_equal_disks_drawn_back_to_front_one_by_one():
    for seed, density in ((0, 0.02), (1, 0.2)):
        labels, depth = _random_sparse_map(seed, density, hole=True)
        for radius in (1, 2, 3):
            out_l, out_d = semantic._splat(labels, depth, radius)
            ref_l, ref_d = _brute_splat(labels, depth, radius)
            np.testing.assert_array_equal(out_l, ref_l, err_msg=f"seed {seed}, radius {radius}")
            np.testing.assert_array_equal(out_d, ref_d)


def test_fill_prefers_the_foreground_and_majority_cleans_up():
    labels = np.zeros((1, 7), np.uint8)
    depth = np.full((1, 7), np.inf, np.float32)
    labels[0, 1], depth[0, 1] = 6, 10.0
    labels[0, 5], depth[0, 5] = 16, 5.0
    out, _ = semantic._depth_guided_fill(labels, depth, 2, 5)
    assert out[0, 3] == 16  # equidistant neighbours: the nearer-to-camera wins
    noisy = np.full((5, 5), 6, np.uint8)
    noisy[2, 2] = 1
    np.testing.assert_array_equal(semantic._knn_majority(noisy, 9), np.full((5, 5), 6))


def _brute_nearest(labels, at):
    """For each pixel of ``at`` (a mask), every labelled pixel by distance, ties in raster order: their rows,
    columns and squared distances, one row per pixel."""
    li, lj = np.nonzero(labels)
    ai, aj = np.nonzero(at)
    d2 = (li[None] - ai[:, None]) ** 2 + (lj[None] - aj[:, None]) ** 2
    order = np.argsort(d2 * labels.size + li * labels.shape[1] + lj, axis=1)
    return li[order], lj[order], np.take_along_axis(d2, order, 1)


def _brute_fill(labels, depth, k, max_gap):
    holes = labels == 0
    li, lj, d2 = _brute_nearest(labels, holes)
    z = depth[li[:, :k], lj[:, :k]]
    b = np.argmin(z, axis=1)  # the first of the nearest to the camera
    rows = np.arange(len(b))
    inside = d2[:, 0] <= max_gap**2
    out_l, out_d = labels.copy(), depth.copy()
    out_l[holes] = np.where(inside, labels[li[rows, b], lj[rows, b]], 0)
    out_d[holes] = np.where(inside, z[rows, b], np.inf)
    return out_l, out_d


def _brute_majority(labels, k, radius):
    li, lj, d2 = _brute_nearest(labels, labels != 0)
    out = labels.copy()
    chosen = []
    for cls, dist in zip(labels[li, lj], d2):
        near = cls[dist <= radius**2][:k]
        classes, first, counts = np.unique(near, return_index=True, return_counts=True)
        top = counts == counts.max()
        chosen.append(classes[top][np.argmin(first[top])])  # ties: the class met first, nearest first
    out[labels != 0] = chosen
    return out


def _random_sparse_map(seed, density, hole):
    rng = np.random.default_rng(seed)
    labelled = rng.random((48, 64)) < density
    if hole:
        labelled[10:40, 8:50] = False  # a hole wider than the disk walks of the old fill
    labels = np.where(labelled, rng.integers(1, 4, labelled.shape), 0).astype(np.uint8)
    depth = np.where(labelled, rng.choice([5.0, 6.0, 7.0], labelled.shape), np.inf).astype(np.float32)  # depth ties
    return labels, depth


def test_fill_equals_a_brute_force_nearest_k_search():
    for seed, density, hole in ((0, 0.02, False), (2, 0.3, True), (3, 0.05, True), (4, 0.85, True)):
        labels, depth = _random_sparse_map(seed, density, hole)  # 0.85: speckle, found by the walk around a hole
        for k in (1, 5):
            for max_gap in (2, 9, 100):
                out_l, out_d = semantic._depth_guided_fill(labels, depth, k, max_gap)
                ref_l, ref_d = _brute_fill(labels, depth, k, max_gap)
                np.testing.assert_array_equal(out_l, ref_l, err_msg=f"seed {seed}, k {k}, max_gap {max_gap}")
                np.testing.assert_array_equal(out_d, ref_d)
    assert (semantic._depth_guided_fill(labels, depth, 5, 2)[0] == 0).any()  # the cap leaves far holes empty


@pytest.mark.parametrize("density", [0.05, 0.85])  # 0.85: speckle, whose walks read the pixels filled before them
def test_fill_in_place_fills_the_maps_given_as_a_copy_would(density):
    labels, depth = _random_sparse_map(3, density, True)
    expected = semantic._depth_guided_fill(labels, depth, 5, 9)
    own_labels, own_depth = labels.copy(), depth.copy()
    filled, filled_depth = semantic._depth_guided_fill(own_labels, own_depth, 5, 9, in_place=True)
    assert filled is own_labels and filled_depth is own_depth
    np.testing.assert_array_equal(filled, expected[0])
    np.testing.assert_array_equal(filled_depth, expected[1])
    assert (labels == 0).any() and not np.array_equal(labels, filled)  # the copy path left its input as it was


def test_fill_of_a_frame_border_equals_a_brute_force_search():
    """A densely labelled ellipse (a splatted view) with its frame's corners empty: deep holes whose search
    starts from the k nearest of the hole beside or above, along a curved edge and across class borders."""
    rng = np.random.default_rng(7)
    i, j = np.mgrid[:60, :80]
    inside = ((i - 29.5) / 34) ** 2 + ((j - 41) / 40) ** 2 < 1
    labels = np.where(inside, 1 + (i // 9 + j // 13) % 3, 0).astype(np.uint8)
    labels[inside & (rng.random(inside.shape) < 0.03)] = 0  # pinholes inside
    depth = np.where(labels != 0, rng.choice([5.0, 6.0], labels.shape), np.inf).astype(np.float32)
    for k in (1, 5, 9):
        out_l, out_d = semantic._depth_guided_fill(labels, depth, k, 100)
        ref_l, ref_d = _brute_fill(labels, depth, k, 100)
        np.testing.assert_array_equal(out_l, ref_l, err_msg=f"k {k}")
        np.testing.assert_array_equal(out_d, ref_d)


def test_fill_names_a_frame_too_large():
    labels = np.zeros((2, semantic._MAX_SIDE + 1), np.uint8)
    with pytest.raises(ValueError, match=r"32767x2 frame: the fill takes frames up to 32766 px"):
        semantic._depth_guided_fill(labels, np.full(labels.shape, np.inf, np.float32), 5, 10)


def test_final_knn_majority_equals_a_brute_force_search():
    labels, depth = _random_sparse_map(5, 0.2, True)
    filled, _ = semantic._depth_guided_fill(labels, depth, 5, 6)  # leaves some pixels empty
    for k in (9, 25):
        np.testing.assert_array_equal(
            semantic._knn_majority(filled, k),
            _brute_majority(filled, k, semantic._MAJORITY_RADIUS_PX),
            err_msg=f"k {k}",
        )


def test_full_pipeline_fills_a_sparse_cloud_and_leaves_the_outside_empty():
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-3, 3, (3000, 2)), np.zeros(3000)]  # 6 m square, sparse
    labels = np.where(points[:, 0] < 0, 6, 1).astype(np.uint8)
    out, _ = render_labels(points, labels, DOWN, CAM, RenderSettings(max_fill_px=4))
    centre_left, centre_right = out[29, 30], out[29, 50]
    assert centre_left == 6 and centre_right == 1
    assert out[0, 0] == 0  # beyond the cloud (the image sees +-6.6 m): outside the scene stays 0
    inner = out[20:40, 25:55]
    assert (inner != 0).all()


def test_a_view_with_nothing_in_it_is_empty():
    points = grid(2, 0.1, 20.0)  # above a camera that looks down
    out, depth = render_labels(points, np.ones(len(points), np.uint8), DOWN, CAM)
    assert not out.any() and np.isinf(depth).all()


@pytest.mark.parametrize(
    "settings", [RenderSettings(max_fill_px=6), RenderSettings(splat=False), RenderSettings(fill=False, tau_m=0.01)]
)
def test_a_depth_render_equals_the_label_renders_depth_of_one_class(settings):
    rng = np.random.default_rng(4)
    ground, roof = grid(5, 0.12, 0.0), grid(1.5, 0.12, 4.0) + [2.0, 1.0, 0.0]  # sparse: holes, splats, occlusion
    points = np.concatenate([ground, roof])[rng.random(len(ground) + len(roof)) < 0.7]
    expected = render_labels(points, np.ones(len(points), np.uint8), DOWN, CAM, settings)[1]
    assert (expected == 6.0).any() and (expected == 10.0).any()  # the roof and the ground in view
    for tiles in (None, PointTiles(points, tile_m=2.0)):
        np.testing.assert_array_equal(render_depth(points, DOWN, CAM, settings, tiles), expected)


def test_tiles_give_the_same_labels_with_fewer_points():
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-100, 100, (200_000, 2)), rng.uniform(-1, 3, 200_000)]
    labels = rng.choice([1, 6, 16], len(points)).astype(np.uint8)
    tiles = PointTiles(points, tile_m=5.0)
    assert len(tiles.candidates(DOWN, CAM)) < len(points) / 20
    a, _ = render_labels(points, labels, DOWN, CAM)
    b, _ = render_labels(points, labels, DOWN, CAM, tiles=tiles)
    np.testing.assert_array_equal(a, b)
    assert tiles.sorted_points.dtype == np.float64  # these coordinates are not all exact in float32
    np.testing.assert_array_equal(tiles.sorted_points, points[np.concatenate([tiles.order])])


def test_tiles_hold_a_ply_cloud_in_float32_and_render_it_as_given():
    rng = np.random.default_rng(2)
    points = np.c_[rng.uniform(-30, 30, (50_000, 2)), rng.uniform(-1, 3, 50_000)].astype(np.float32)
    labels = rng.choice([0, 1, 6, 16], len(points)).astype(np.uint8)
    tiles = PointTiles(points.astype(np.float64), tile_m=5.0)  # as read_ply gives a float32 cloud
    assert tiles.sorted_points.dtype == np.float32
    assert tiles.sorted_coords.shape == (3, len(points)) and tiles.sorted_coords.flags.c_contiguous  # x, y, z rows
    ranges = tiles.candidate_ranges(DOWN, CAM)
    np.testing.assert_array_equal(np.concatenate([tiles.order[a:b] for a, b in ranges]), tiles.candidates(DOWN, CAM))
    a, za = render_labels(points.astype(np.float64), labels, DOWN, CAM)
    b, zb = render_labels(points.astype(np.float64), labels, DOWN, CAM, tiles=tiles)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(za, zb)
    assert tiles.in_tile_order(labels) is tiles.in_tile_order(labels)  # ordered once per label array


def test_paper_defaults_scale_with_the_image_width():
    assert RenderSettings.for_modality("rgb", 5472).splat_radius == 3
    assert RenderSettings.for_modality("rgb", 5472).occlusion_window == 9
    small = RenderSettings.for_modality("rgb", 1000)
    assert (small.occlusion_window, small.splat_radius) == (3, 1)
    thermal = RenderSettings.for_modality("thermal", 640)
    assert (thermal.occlusion_window, thermal.splat_radius, thermal.final_k) == (5, 1, 15)
    assert RenderSettings.for_modality("rgb", 1000, splat_radius=4).splat_radius == 4
    assert RenderSettings.for_modality("rgb", 4000).final_k == 25
    # the fill's reach is a share of the width; the classified cloud's reference renders get a tight one
    assert RenderSettings.for_modality("rgb", 4000).max_fill_px == round(semantic.FILL_SHARE * 4000)
    assert RenderSettings.for_modality("thermal", 640).max_fill_px == round(semantic.FILL_SHARE * 640)
    reference = RenderSettings.for_reference(4000, max_fill_px=999, tau_m=0.3)
    assert (reference.max_fill_px, reference.tau_m) == (round(semantic.REFERENCE_FILL_SHARE * 4000), 0.3)


def test_rescaled_settings_follow_the_paper_and_keep_what_was_set():
    small = RenderSettings.for_modality("rgb", 1000)
    assert small.rescaled("rgb", 1000, 1) == small
    assert small.rescaled("rgb", 1000, 4) == RenderSettings.for_modality("rgb", 4000)
    big = small.rescaled("rgb", 1000, 4)
    assert (big.occlusion_window, big.splat_radius) == (7, 2)  # 9 x 4000 / 5472 = 6.6; 3 x 0.73 = 2.2
    assert big.max_fill_px == 4 * small.max_fill_px
    custom = RenderSettings.for_modality("rgb", 1000, tau_m=0.5, final_k=15)
    assert custom.rescaled("rgb", 1000, 4) == RenderSettings.for_modality("rgb", 4000, tau_m=0.5, final_k=15)


def _frames_over_a_field(n):
    import pandas as pd

    rng = np.random.default_rng(5)
    points = np.c_[rng.uniform(-20, 20, (40_000, 2)), rng.uniform(0, 1, 40_000)]
    labels = rng.choice([0, 1, 6, 16], len(points)).astype(np.uint8)
    frames = pd.DataFrame({"frame_id": [f"f{k}" for k in range(n)], "camera_id": "cam"})
    poses = {f"f{k}": Pose.from_center(DOWN.R, [k - n / 2, 0.5 * k, 10.0]) for k in range(n)}
    return points, labels, frames, poses


def test_frames_rendered_on_two_threads_are_those_of_one(tmp_path, taxonomy):
    import pandas as pd

    from segfly.base.io import read_image
    from segfly.render.frames import render_frames

    points, labels, frames, poses = _frames_over_a_field(5)
    settings = RenderSettings.for_modality("rgb", CAM.width)
    for threads in (1, 2):
        render_frames(points, labels, frames, poses, {"cam": CAM}, settings, taxonomy, tmp_path / str(threads), threads)
    one, two = (pd.read_parquet(tmp_path / t / "coverage.parquet") for t in ("1", "2"))
    pd.testing.assert_frame_equal(one, two)
    assert list(two.frame_id) == list(frames.frame_id) and (two.labelled_fraction > 0.5).all()
    for frame_id in frames.frame_id:
        np.testing.assert_array_equal(
            read_image(tmp_path / "1" / f"{frame_id}.png", grayscale=True),
            read_image(tmp_path / "2" / f"{frame_id}.png", grayscale=True),
        )


def test_a_frame_failing_in_a_worker_is_named(tmp_path, taxonomy):
    import pytest

    from segfly.base.logs import FrameError
    from segfly.render.frames import render_frames

    points, labels, frames, poses = _frames_over_a_field(3)
    poses.pop("f1")
    with pytest.raises(FrameError, match=r"frame f1: rendering failed: KeyError"):
        render_frames(points, labels, frames, poses, {"cam": CAM}, RenderSettings(), taxonomy, tmp_path, threads=2)


def test_tiles_follow_a_turned_oblique_footprint_not_its_box():
    from segfly.base.camera import axis_angle_to_matrix

    rng = np.random.default_rng(6)
    points = np.c_[rng.uniform(-60, 60, (300_000, 2)), rng.uniform(-1, 2, 300_000)]
    labels = rng.choice([1, 6, 16], len(points)).astype(np.uint8)
    turned = Pose.from_center(
        DOWN.R @ axis_angle_to_matrix([0.0, 0.0, np.pi / 4]).T @ axis_angle_to_matrix([0.5, 0.0, 0.0]), [0.0, 0.0, 25.0]
    )  # yawed 45 degrees and tilted about 30: a diamond on the ground
    wide = Camera(160, 60, 60.0, 60.0, 79.5, 29.5, (-0.05, 0.01, 0.0, 0.0, 0.0))
    tiles = PointTiles(points, tile_m=2.0)
    corners = tiles._footprint(turned, wide)
    in_box = np.all((points[:, :2] >= corners.min(axis=0)) & (points[:, :2] <= corners.max(axis=0)), axis=1).sum()
    assert len(tiles.candidates(turned, wide)) < 0.8 * in_box
    a, za = render_labels(points, labels, turned, wide)
    b, zb = render_labels(points, labels, turned, wide, tiles=tiles)
    assert (a != 0).mean() > 0.5
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(za, zb)


def test_frames_rendered_with_confidence_count_their_labelled_pixels_per_stratum(tmp_path, taxonomy):
    import pandas as pd

    from segfly.base.io import read_image
    from segfly.render.confidence.model import modality_model
    from segfly.render.confidence.strata import STRATA
    from segfly.render.frames import render_frames

    points, labels, frames, poses = _frames_over_a_field(3)
    model = modality_model(REPO / "config" / "confidence.yaml", "rgb")
    settings = RenderSettings.for_modality("rgb", CAM.width)
    render_frames(points, labels, frames, poses, {"cam": CAM}, settings, taxonomy, tmp_path, 2, model)
    strata = pd.read_parquet(tmp_path / "strata.parquet")
    assert strata.stratum.between(0, STRATA - 1).all() and (strata.pixels > 0).all()
    per_frame = strata.groupby("frame_id").pixels.sum()
    for frame_id in frames.frame_id:  # every labelled pixel in one stratum
        assert per_frame[frame_id] == (read_image(tmp_path / f"{frame_id}.png", grayscale=True) != 0).sum()
    assert (tmp_path / "confidence" / "f0.png").is_file()
