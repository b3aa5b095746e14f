"""A small camera looking straight down, the views of the lifting and self-check tests."""

import numpy as np

from segfly.base.camera import Camera, Pose

CAM = Camera(80, 60, 60.0, 60.0, 39.5, 29.5)


def down_at(x, y, z=10.0):
    return Pose.from_center(np.diag([1.0, -1.0, -1.0]), [x, y, z])
