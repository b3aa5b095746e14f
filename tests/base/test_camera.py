"""The camera model against OpenCV and against hand-computed cases."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from segfly.base.camera import (
    Camera,
    Pose,
    axis_angle_to_matrix,
    distort,
    matrix_to_quaternion,
    project,
    quaternion_to_matrix,
    undistort,
    unproject,
)

RNG = np.random.default_rng(1234)


def random_camera(rng, strong=False) -> Camera:
    """A random landscape camera whose lens stays invertible over the whole image.

    Lenses that fold back inside the image (d r_d / d r <= 0 before the corner) are redrawn:
    no real calibration has them, and neither OpenCV nor we can invert them.
    """
    while True:
        w = int(rng.integers(320, 2000))
        h = int(w * rng.uniform(0.56, 0.8))
        f = rng.uniform(0.8, 1.2) * w  # up to about 64 degrees horizontal field of view
        k1 = rng.uniform(-0.45, -0.2) if strong else rng.uniform(-0.25, 0.1)
        dist = (
            k1,
            rng.uniform(-0.05, 0.15),
            rng.uniform(-2e-3, 2e-3),
            rng.uniform(-2e-3, 2e-3),
            rng.uniform(-0.05, 0.02),
        )
        corner = np.hypot(w / 2 + 20, h / 2 + 20) / f  # distorted radius of the farthest pixel
        r = np.linspace(0, 3, 3001)
        r_d = r * (1 + dist[0] * r**2 + dist[1] * r**4 + dist[4] * r**6)
        fold = np.argmax(np.diff(r_d) <= 0) if np.any(np.diff(r_d) <= 0) else len(r) - 1
        if r_d[fold] > 1.05 * corner:
            return Camera(
                w, h, f, f * rng.uniform(0.98, 1.02), w / 2 + rng.uniform(-20, 20), h / 2 + rng.uniform(-20, 20), dist
            )


def random_pose(rng) -> Pose:
    return Pose(axis_angle_to_matrix(rng.normal(0, 1.0, 3)), rng.normal(0, 5.0, 3))


def points_in_view(camera, pose, n, rng):
    """World points whose pixels lie inside the image, at depths 2..80 m."""
    uv = rng.uniform([0, 0], [camera.width - 1, camera.height - 1], (n, 2))
    return unproject(uv, rng.uniform(2, 80, n), pose, camera), uv


@pytest.mark.parametrize("trial", range(20))
def test_project_matches_opencv(trial):
    rng = np.random.default_rng(trial)
    cam, pose = random_camera(rng), random_pose(rng)
    points, _ = points_in_view(cam, pose, 500, rng)
    uv, depth = project(points, pose, cam)
    rvec, _ = cv2.Rodrigues(pose.R)
    reference, _ = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, pose.t, cam.K, np.array(cam.dist))
    assert np.abs(uv - reference.reshape(-1, 2)).max() < 1e-3
    np.testing.assert_allclose(depth, pose.transform(points)[:, 2])


@pytest.mark.parametrize("trial", range(20))
def test_undistort_matches_opencv(trial):
    rng = np.random.default_rng(100 + trial)
    cam = random_camera(rng)
    uv = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], (500, 2))
    ours = cam.pixels_to_normalized(uv)
    assert np.isfinite(ours).all()
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, np.array(cam.dist), None, None, None, criteria)
    ref = ref.reshape(-1, 2)
    # compare in pixels of the undistorted image
    assert (np.abs(ours - ref) * [cam.fx, cam.fy]).max() < 1e-3


def test_undistort_inverts_distort_for_strong_lenses():
    rng = np.random.default_rng(7)
    for _ in range(10):
        cam = random_camera(rng, strong=True)
        uv = cam.pixel_grid()[::17, ::13].reshape(-1, 2)
        xy = cam.pixels_to_normalized(uv)
        assert np.isfinite(xy).all()
        assert np.abs(cam.normalized_to_pixels(xy) - uv).max() < 1e-6


def test_distort_hand_computed():
    # x = 0.1, y = -0.2: r2 = 0.05, radial = 1 + 0.1*0.05 + 0.01*0.0025 = 1.005025
    xd = distort(np.array([0.1, -0.2]), (0.1, 0.01, 0.001, 0.002, 0.0))
    x_expected = 0.1 * 1.005025 + 2 * 0.001 * 0.1 * -0.2 + 0.002 * (0.05 + 2 * 0.01)
    y_expected = -0.2 * 1.005025 + 0.001 * (0.05 + 2 * 0.04) + 2 * 0.002 * 0.1 * -0.2
    np.testing.assert_allclose(xd, [x_expected, y_expected], rtol=0, atol=1e-15)
    np.testing.assert_allclose(undistort(xd, (0.1, 0.01, 0.001, 0.002, 0.0)), [0.1, -0.2], atol=1e-12)


def test_pixel_centre_convention():
    # An ideal camera with cx = (W-1)/2 sees its optical axis at the centre of the middle pixel.
    cam = Camera(5, 3, 100.0, 100.0, 2.0, 1.0)
    uv, z = project(np.array([[0.0, 0.0, 10.0], [0.1, 0.0, 10.0]]), Pose(np.eye(3), np.zeros(3)), cam)
    np.testing.assert_allclose(uv, [[2.0, 1.0], [3.0, 1.0]])  # column 2 and 3 of row 1
    assert cam.contains(np.array([[-0.5, -0.5], [4.49, 2.49]])).all()
    assert not cam.contains(np.array([[4.5, 1.0], [-0.51, 1.0]])).any()


def test_unproject_inverts_project():
    cam, pose = random_camera(RNG), random_pose(RNG)
    points, uv = points_in_view(cam, pose, 200, RNG)
    uv2, depth = project(points, pose, cam)
    np.testing.assert_allclose(uv2, uv, atol=1e-8)
    np.testing.assert_allclose(unproject(uv2, depth, pose, cam), points, atol=1e-8)


def test_points_behind_the_camera_have_no_pixel():
    cam = Camera(100, 100, 50.0, 50.0, 49.5, 49.5)
    uv, z = project(np.array([[0.0, 0.0, -5.0], [0.0, 0.0, 5.0]]), Pose(np.eye(3), np.zeros(3)), cam)
    assert np.isnan(uv[0]).all() and np.isfinite(uv[1]).all() and z[0] == -5.0


def test_projection_is_bit_identical_to_a_plain_python_loop_edge_cases_included():
    """project() runs project_chunk (branch-free, in SIMD lanes, NaN set after the fact). A plain Python loop
    over the formula of the module's docstring, returning early as the model says, must give the same bits:
    at zero and negative depth, below min_depth, beyond the lens's fold, for float32 and float64 points, over
    a chunk boundary."""
    from segfly.base.camera import valid_radius2

    cam = Camera(640, 512, 300.0, 300.0, 322.4, 254.1, (-0.24, 0.14, 0.001, 0.0012, -0.04))
    k1, k2, p1, p2, k3 = cam.dist
    R = axis_angle_to_matrix(np.array([0.1, -0.2, 0.05]))
    pose = Pose(R, np.array([0.3, -0.1, 2.0]))
    t, r2_max = pose.t, valid_radius2(cam.dist)

    def one_point(X, Y, Z):
        X, Y, Z = float(X), float(Y), float(Z)
        xc = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z + t[0]
        yc = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z + t[1]
        zc = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z + t[2]
        if zc <= 1e-6 or (xc / zc) ** 2 + (yc / zc) ** 2 > r2_max:
            return np.nan, np.nan, zc
        x, y = xc / zc, yc / zc
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return cam.fx * xd + cam.cx, cam.fy * yd + cam.cy, zc

    points = RNG.normal(size=(600, 3)) * [4.0, 4.0, 3.0]
    points[:10] = [0.1, 0.2, 0.0] @ R - t @ R  # depth 0 exactly: C + (0.1, 0.2, 0) in the camera frame
    points[10:20] -= np.outer(points[10:20] @ R[2] + t[2] - 1e-7, R[2])  # below min_depth
    for dtype in (np.float64, np.float32):
        p = points.astype(dtype)
        uv, depth = project(p, pose, cam)
        ref = np.array([one_point(*q) for q in p])
        np.testing.assert_array_equal(uv, ref[:, :2])  # NaN where the other is NaN, else the same bits
        np.testing.assert_array_equal(depth, ref[:, 2])
        assert np.isnan(uv[:20]).all() and np.isnan(uv[20:, 0]).any() and (~np.isnan(uv[20:, 0])).sum() > 100


def test_quaternions_match_scipy():
    for _ in range(50):
        R = Rotation.random(random_state=int(RNG.integers(1e9)))
        x, y, z, w = R.as_quat()
        np.testing.assert_allclose(quaternion_to_matrix([w, x, y, z]), R.as_matrix(), atol=1e-12)
        q = matrix_to_quaternion(R.as_matrix())
        assert q[0] >= 0
        np.testing.assert_allclose(abs(q @ [w, x, y, z]), 1.0, atol=1e-12)


def test_pose_center_compose_inverse():
    a, b = random_pose(RNG), random_pose(RNG)
    np.testing.assert_allclose(a.transform(a.center[None]), [[0, 0, 0]], atol=1e-12)
    identity = a.compose(a.inverse())
    np.testing.assert_allclose(identity.R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(identity.t, 0, atol=1e-12)
    p = RNG.normal(size=(4, 3))
    np.testing.assert_allclose(a.compose(b).transform(p), a.transform(b.transform(p)), atol=1e-12)


def test_undistort_maps_match_opencv():
    cam = random_camera(np.random.default_rng(3))
    K_new = cam.K * [[0.9], [0.9], [1]]
    K_new[2, 2] = 1
    size = (cam.width // 2, cam.height // 2)
    ours_x, ours_y = cam.undistort_maps(K_new, size)
    ref_x, ref_y = cv2.initUndistortRectifyMap(cam.K, np.array(cam.dist), None, K_new, size, cv2.CV_32FC1)
    # OpenCV builds these maps in float32 arithmetic; 1e-3 px is far below what resampling resolves.
    assert max(np.abs(ours_x - ref_x).max(), np.abs(ours_y - ref_y).max()) < 1e-3


def test_distort_maps_invert_undistort_maps():
    cam = random_camera(np.random.default_rng(4))
    K_pinhole = cam.K
    map_x, map_y = cam.distort_maps(K_pinhole)
    # each distorted pixel -> pinhole pixel -> back through the lens lands on itself
    xy = np.stack([(map_x - K_pinhole[0, 2]) / K_pinhole[0, 0], (map_y - K_pinhole[1, 2]) / K_pinhole[1, 1]], -1)
    back = cam.normalized_to_pixels(xy.astype(np.float64))
    assert np.abs(back - cam.pixel_grid()).max() < 1e-3


def test_ray_directions_hit_their_pixels():
    cam = random_camera(np.random.default_rng(5))
    rays = cam.ray_directions()
    np.testing.assert_allclose(rays[..., 2], 1.0)
    uv, _ = cam.project_camera_points(rays.reshape(-1, 3))
    assert np.abs(uv - cam.pixel_grid().reshape(-1, 2)).max() < 1e-6


def test_scaled_camera_keeps_pixel_edges():
    cam = Camera(1000, 750, 760.0, 760.0, 501.3, 376.2, (-0.09, 0.05, 8e-4, -5e-4, -0.01))
    half = cam.scaled(0.5)
    assert half.size == (500, 375)
    points, _ = points_in_view(cam, Pose(np.eye(3), np.zeros(3)), 50, RNG)
    uv_full, _ = project(points, Pose(np.eye(3), np.zeros(3)), cam)
    uv_half, _ = project(points, Pose(np.eye(3), np.zeros(3)), half)
    np.testing.assert_allclose(uv_half, (uv_full + 0.5) * 0.5 - 0.5, atol=1e-9)


def test_colmap_parameters_round_trip():
    cam = Camera(4000, 3000, 2900.0, 2901.0, 1999.2, 1498.7, (-0.1, 0.02, 1e-4, -2e-4, 0.003), id="rgb")
    model, params = cam.to_colmap_params()
    assert model == "FULL_OPENCV" and params[2] == pytest.approx(1999.7)
    assert Camera.from_colmap_params(model, 4000, 3000, params) == cam
    no_k3 = Camera(640, 512, 700.0, 700.0, 319.5, 255.5, (-0.2, 0.1, 0.0, 0.0, 0.0))
    assert no_k3.to_colmap_params()[0] == "OPENCV"
    assert Camera.from_colmap_params("OPENCV", 640, 512, no_k3.to_colmap_params()[1]) == no_k3


def test_camera_rejects_wrong_distortion_length():
    with pytest.raises(ValueError, match="5 coefficients"):
        Camera(10, 10, 1.0, 1.0, 4.5, 4.5, (0.1, 0.2))


def test_points_beyond_the_lens_fold_do_not_wrap_into_the_image():
    # This lens turns back near r = 1.8; a point at r = 2.4 would land inside the image (OpenCV
    # projects it there), but it lies far outside the field of view.
    cam = Camera(1000, 750, 760.0, 760.0, 501.3, 376.2, (-0.09, 0.05, 8e-4, -5e-4, -0.01))
    point = np.array([[2.4, 0.0, 1.0]])
    rvec = np.zeros(3)
    wrapped, _ = cv2.projectPoints(point, rvec, np.zeros(3), cam.K, np.array(cam.dist))
    assert cam.contains(wrapped.reshape(1, 2))[0]  # the model's fold, as OpenCV evaluates it
    uv, _ = project(point, Pose(np.eye(3), np.zeros(3)), cam)
    assert np.isnan(uv).all()
    uv, _ = cam.project_camera_points(point)
    assert np.isnan(uv).all()


def test_similarity_fit_recovers_a_known_similarity_and_moves_poses():
    from segfly.base.camera import Pose, Similarity, pose_error

    rng = np.random.default_rng(3)
    truth = Similarity(8.7, Rotation.from_euler("zyx", [40, 3, -2], degrees=True).as_matrix(), np.array([5.0, -2, 30]))
    source = rng.uniform(-10, 10, (12, 3))
    fit = Similarity.fit(source, truth.apply(source))
    assert fit.scale == pytest.approx(8.7) and np.allclose(fit.R, truth.R) and np.allclose(fit.t, truth.t)
    # A camera carried along keeps seeing the carried points at the same pixels (depth scales).
    pose = Pose.from_center(np.diag([1.0, -1.0, -1.0]), [1.0, 2.0, 15.0])
    point = np.array([[0.5, 1.0, 0.0]])
    before, moved = pose.transform(point), fit.move(pose).transform(fit.apply(point))
    assert np.allclose(moved[:, :2] / moved[:, 2:], before[:, :2] / before[:, 2:])
    assert pose_error(fit.move(pose), pose)[0] == pytest.approx(
        np.linalg.norm(fit.apply(pose.center[None])[0] - pose.center)
    )
