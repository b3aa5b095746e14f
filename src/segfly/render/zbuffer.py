"""Per-pixel z-buffer of a point cloud in one camera, and the point visibility test built on it.

Cost grows with the points handed in and the pixels of the frame: callers pass only the points
near the frustum (:func:`in_frustum`), so a frame of a large scene costs what its view holds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..camera import Camera, Pose, project


@njit(inline="always", cache=True)
def pixel_of(u, v, z, width, height):
    """(row, col) of the pixel whose centre is nearest (u, v), or (-1, -1) if outside or behind."""
    if not (z > 0 and u >= -0.5 and u < width - 0.5 and v >= -0.5 and v < height - 0.5):
        return -1, -1
    return int(v + 0.5), int(u + 0.5)  # pixel centres at integers


@njit(cache=True)
def _zbuffer(uv, depth, width, height):
    """Nearest point per pixel: (depth map, index map); pixels without points have depth inf, index -1."""
    zmap = np.full((height, width), np.inf, np.float32)
    imap = np.full((height, width), -1, np.int64)
    for k in range(uv.shape[0]):
        z = depth[k]
        i, j = pixel_of(uv[k, 0], uv[k, 1], z, width, height)
        if i >= 0 and z < zmap[i, j]:
            zmap[i, j] = z
            imap[i, j] = k
    return zmap, imap


@njit(cache=True)
def _visible(uv, depth, zmap, window, tolerance):
    """A point is visible when nothing in the window around its pixel is nearer by more than tolerance."""
    height, width = zmap.shape
    out = np.zeros(uv.shape[0], np.bool_)
    r = window // 2
    for k in range(uv.shape[0]):
        z = depth[k]
        i, j = pixel_of(uv[k, 0], uv[k, 1], z, width, height)
        if i < 0:
            continue
        nearest = np.inf
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                ii, jj = i + di, j + dj
                if 0 <= ii < height and 0 <= jj < width and zmap[ii, jj] < nearest:
                    nearest = zmap[ii, jj]
        out[k] = z <= nearest + tolerance
    return out


def in_frustum(points: np.ndarray, pose: Pose, camera: Camera, margin_px: float = 2.0):
    """Indices of points in front of the camera that project into the image (plus a margin)."""
    uv, depth = project(points, pose, camera)
    inside = (depth > 0) & camera.contains(uv, margin_px)
    return np.flatnonzero(inside), uv, depth


def zbuffer(uv: np.ndarray, depth: np.ndarray, camera: Camera):
    """Depth map and index map (nearest point per pixel) of already projected points."""
    return _zbuffer(np.ascontiguousarray(uv, np.float64), np.ascontiguousarray(depth, np.float64),
                    camera.width, camera.height)


def visible_points(points: np.ndarray, pose: Pose, camera: Camera, tolerance_m: float = 0.2,
                   window: int = 3) -> np.ndarray:
    """Indices of the points that the camera sees (z-buffer test with a depth tolerance).

    ``window`` > 1 lets nearer surfaces hide points seen through the gaps of a sparse cloud.
    """
    index, uv, depth = in_frustum(points, pose, camera, margin_px=0.0)
    uv, depth = uv[index], depth[index]
    zmap, _ = zbuffer(uv, depth, camera)
    return index[_visible(uv, depth, zmap, window, tolerance_m)]
