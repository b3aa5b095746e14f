"""Z-buffer and visibility against brute force and hand-built scenes."""

import numpy as np

from segfly.camera import Camera, Pose, project
from segfly.render.zbuffer import visible_points, zbuffer

CAM = Camera(64, 48, 50.0, 50.0, 31.5, 23.5, (-0.05, 0.01, 0.0, 0.0, 0.0))
LOOK_DOWN = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 10.0])  # camera at z = 10 looking down


def test_zbuffer_matches_brute_force():
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-8, 8, (5000, 2)), rng.uniform(-2, 2, 5000)]
    uv, depth = project(points, LOOK_DOWN, CAM)
    zmap, imap = zbuffer(uv, depth, CAM)
    expected = np.full((CAM.height, CAM.width), np.inf)
    for k, ((u, v), z) in enumerate(zip(uv, depth)):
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
    assert not seen[:len(ground)][under_roof].any()
    assert seen[len(ground):].mean() > 0.95
    # the roof's edge at 7 m depth hides ground out to 10/7 m, plus one pixel (0.2 m) of the window
    clear = np.maximum(np.abs(ground[:, 0]), np.abs(ground[:, 1])) > 1.7
    assert seen[:len(ground)][clear].all()


def test_nothing_is_visible_behind_the_camera():
    points = np.array([[0.0, 0.0, 20.0], [0.0, 0.0, 15.0]])  # above a camera that looks down
    assert len(visible_points(points, LOOK_DOWN, CAM)) == 0
