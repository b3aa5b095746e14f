"""Z-buffer and visibility against brute force and hand-built scenes."""

import numpy as np

from segfly.base.camera import Camera, Pose, project
from segfly.geometry.zbuffer import visible_points, zbuffer

CAM = Camera(64, 48, 50.0, 50.0, 31.5, 23.5, (-0.05, 0.01, 0.0, 0.0, 0.0))
LOOK_DOWN = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 10.0])  # camera at z = 10 looking down


def test_zbuffer_matches_brute_force():
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-8, 8, (5000, 2)), rng.uniform(-2, 2, 5000)]
    uv, depth = project(points, LOOK_DOWN, CAM)
    zmap, imap = zbuffer(uv, depth, CAM)
    expected = np.full((CAM.height, CAM.width), np.inf)
    for (u, v), z in zip(uv, depth):
        j, i = int(np.floor(u + 0.5)), int(np.floor(v + 0.5))
        if 0 <= i < CAM.height and 0 <= j < CAM.width and z > 0:
            expected[i, j] = min(expected[i, j], z)
    np.testing.assert_allclose(zmap, expected.astype(np.float32))
    hit = imap >= 0
    np.testing.assert_allclose(depth[imap[hit]], zmap[hit], rtol=1e-6)


def test_occluded_points_are_not_visible():
    g = np.linspace(-3, 3, 121)
    X, Y = np.meshgrid(g, g)
    ground = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    roof = ground[(np.abs(ground[:, 0]) < 1) & (np.abs(ground[:, 1]) < 1)] + [0, 0, 3.0]
    points = np.concatenate([ground, roof])
    seen = np.zeros(len(points), bool)
    seen[visible_points(points, LOOK_DOWN, CAM, tolerance_m=0.2)] = True
    under_roof = (np.abs(ground[:, 0]) < 0.9) & (np.abs(ground[:, 1]) < 0.9)
    assert not seen[: len(ground)][under_roof].any()
    assert seen[len(ground) :].mean() > 0.95
    # the roof's edge at 7 m depth hides ground out to 10/7 m, plus one pixel (0.2 m) of the window
    clear = np.maximum(np.abs(ground[:, 0]), np.abs(ground[:, 1])) > 1.7
    assert seen[: len(ground)][clear].all()


def test_nothing_is_visible_behind_the_camera():
    points = np.array([[0.0, 0.0, 20.0], [0.0, 0.0, 15.0]])  # above a camera that looks down
    assert len(visible_points(points, LOOK_DOWN, CAM)) == 0


def _brute_force_nearest(uv, depth, labels, camera):
    """Per pixel the depth and label of the nearest labelled point, by sorting (first point wins ties)."""
    zmap = np.full((camera.height, camera.width), np.inf, np.float32)
    lmap = np.zeros((camera.height, camera.width), np.uint8)
    j, i = np.floor(uv[:, 0] + 0.5), np.floor(uv[:, 1] + 0.5)
    ok = (depth > 0) & (labels != 0) & (i >= 0) & (i < camera.height) & (j >= 0) & (j < camera.width)
    for k in np.flatnonzero(ok)[np.lexsort((np.flatnonzero(ok), depth[ok]))][::-1]:  # far to near
        zmap[int(i[k]), int(j[k])], lmap[int(i[k]), int(j[k])] = depth[k], labels[k]
    return zmap, lmap


def test_fused_label_zbuffer_matches_opencv_projection_and_brute_force():
    """Projection inside the fused kernel is OpenCV's five-term model (cv2.projectPoints is the reference)."""
    import cv2

    from segfly.base.camera import axis_angle_to_matrix
    from segfly.geometry.zbuffer import label_zbuffer

    rng = np.random.default_rng(3)
    cam = Camera(80, 60, 60.0, 61.0, 39.7, 29.2, (-0.12, 0.06, 1e-3, -8e-4, -0.02))
    rvec = np.array([np.pi * 0.97, 0.05, -0.03])
    pose = Pose(axis_angle_to_matrix(rvec), [0.3, -0.2, 10.0])
    points = np.c_[rng.uniform(-9, 9, (20000, 2)), rng.uniform(-2, 2, 20000)].astype(np.float32)
    labels = rng.integers(0, 4, len(points)).astype(np.uint8)
    reference, _ = cv2.projectPoints(
        points.astype(np.float64).reshape(-1, 1, 3), rvec, pose.t, cam.K, np.array(cam.dist)
    )
    depth = points.astype(np.float64) @ pose.R[2] + pose.t[2]
    expected_z, expected_l = _brute_force_nearest(reference.reshape(-1, 2), depth, labels, cam)
    lmap, zmap = label_zbuffer(points, labels, pose, cam)
    assert lmap.any() and (lmap == 0).any()
    np.testing.assert_allclose(zmap, expected_z, rtol=1e-6)
    agree = (lmap == expected_l).mean()  # a pixel may differ only where OpenCV's rounding moves a point
    assert agree > 0.999, agree


def test_fused_zbuffers_read_only_the_ranges_given_and_agree_with_the_two_pass_one():
    from segfly.geometry.zbuffer import label_index_zbuffer, label_zbuffer

    rng = np.random.default_rng(4)
    points = np.c_[rng.uniform(-8, 8, (6000, 2)), rng.uniform(-2, 2, 6000)].astype(np.float32).astype(np.float64)
    uv, depth = project(points, LOOK_DOWN, CAM)
    zmap, imap = zbuffer(uv, depth, CAM)
    labels = np.ones(len(points), np.uint8)
    _, fused_z, fused_i = label_index_zbuffer(points.astype(np.float32), labels, LOOK_DOWN, CAM)
    np.testing.assert_array_equal(fused_z, zmap)
    np.testing.assert_array_equal(fused_i, imap)
    ranges = np.array([[0, 1000], [3000, 4000]])
    part = np.r_[0:1000, 3000:4000]
    _, part_z, part_i = label_index_zbuffer(points, labels, LOOK_DOWN, CAM, ranges)
    sub_z, sub_i = zbuffer(uv[part], depth[part], CAM)
    np.testing.assert_array_equal(part_z, sub_z)
    np.testing.assert_array_equal(part_i[part_i >= 0], part[sub_i[sub_i >= 0]])
    lmap, lz = label_zbuffer(points, labels, LOOK_DOWN, CAM, ranges)
    np.testing.assert_array_equal(lz, sub_z)
    np.testing.assert_array_equal(lmap != 0, np.isfinite(sub_z))


def test_the_render_benchs_map_writes_alone_give_the_fused_zbuffers_maps():
    """bench render's floor of stage 1 (the map writes, pixels projected beforehand) does the same work: same maps."""
    from segfly.bench.run import _maps_alone
    from segfly.geometry.zbuffer import label_zbuffer

    rng = np.random.default_rng(5)
    points = np.c_[rng.uniform(-9, 9, (8000, 2)), rng.uniform(-2, 12, 8000)].astype(np.float32)  # some behind
    labels = rng.choice(np.array([0, 3, 4], np.uint8), len(points))  # 0: unlabelled, never written
    # exact ties in depth, 1 m from the camera: the first point read keeps the pixel
    points[:50] = points[50:100] = np.c_[rng.uniform(-0.6, 0.6, (50, 2)), np.full(50, 9.0)]
    labels[:50], labels[50:100] = 1, 2
    ranges = np.array([[0, 3000], [4500, 8000]])
    expected_labels, expected_z = label_zbuffer(points, labels, LOOK_DOWN, CAM, ranges)
    got_labels, got_z = _maps_alone(points, labels, ranges, LOOK_DOWN, CAM)()
    np.testing.assert_array_equal(got_z, expected_z)
    np.testing.assert_array_equal(got_labels, expected_labels)
    assert 0.15 < (expected_labels != 0).mean() < 0.9  # labelled pixels and empty ones
    assert (got_labels == 1).sum() > 30 and not (got_labels == 2).any()


def test_visibility_through_a_tile_index_finds_the_same_points_as_over_the_whole_cloud():
    """A wide scene with roofs and duplicate points (depth ties), tilted and nadir views: the tile index's
    candidates under the frustum give exactly the whole cloud's visible points."""
    from segfly.geometry.tiles import PointTiles
    from segfly.synth.flight import nadir_rotation

    rng = np.random.default_rng(4)
    xy = rng.uniform(-60, 60, (60_000, 2))
    roofs = (np.floor(xy[:, 0] / 7) + np.floor(xy[:, 1] / 7)) % 4 == 0
    points = np.c_[xy, np.where(roofs, 5.0, 0.0) + rng.normal(0, 0.02, len(xy))]
    points = np.concatenate([points, points[:5000]])  # exact duplicates: ties go to the first read
    tiles = PointTiles(points)
    for centre, tilt in (([0.0, 0.0, 12.0], 0.0), ([30.0, -20.0, 15.0], 25.0), ([-55.0, 50.0, 9.0], 10.0)):
        pose = Pose.from_center(nadir_rotation(0.3, tilt), centre)
        whole = visible_points(points, pose, CAM, 0.2, 3)
        assert len(whole) > 200
        np.testing.assert_array_equal(visible_points(points, pose, CAM, 0.2, 3, tiles), whole)
