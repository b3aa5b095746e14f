"""A 2D tile index over a point cloud, so a frame loads only the points under its frustum.

Rendering cost then grows with the points in view, not with the scene: the frustum's ground
footprint (image border rays cut by the cloud's lowest and highest planes) picks the tiles.
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera, Pose


class PointTiles:
    def __init__(self, points: np.ndarray, tile_m: float = 10.0):
        self.tile_m = tile_m
        self.points = points
        cells = np.floor(points[:, :2] / tile_m).astype(np.int64)
        self.origin = cells.min(axis=0) if len(points) else np.zeros(2, np.int64)
        cells -= self.origin
        self.shape = tuple(cells.max(axis=0) + 1) if len(points) else (0, 0)
        key = cells[:, 0] * max(1, self.shape[1]) + cells[:, 1]
        self.order = np.argsort(key, kind="stable")
        self.starts = np.searchsorted(key[self.order], np.arange(self.shape[0] * self.shape[1] + 1))
        self.z_range = (points[:, 2].min(), points[:, 2].max()) if len(points) else (0.0, 0.0)

    def _footprint(self, pose: Pose, camera: Camera):
        """World xy bounding box of what the camera can see between the cloud's lowest and highest z."""
        w, h = camera.width, camera.height
        s = np.linspace(0, 1, 9)
        border = np.concatenate([np.c_[s * (w - 1), np.zeros(9)], np.c_[s * (w - 1), np.full(9, h - 1)],
                                 np.c_[np.zeros(9), s * (h - 1)], np.c_[np.full(9, w - 1), s * (h - 1)]])
        xy = camera.pixels_to_normalized(border)
        rays = np.c_[xy, np.ones(len(xy))] @ pose.R  # world directions
        centre = pose.center
        corners = [centre[:2]]
        for z in self.z_range:
            with np.errstate(divide="ignore", invalid="ignore"):
                s_hit = (z - centre[2]) / rays[:, 2]
            if not np.all(np.isfinite(s_hit) & (s_hit > 0)):
                return None  # some border ray never reaches this plane (looks above the horizon)
            corners.append(centre[:2] + s_hit[:, None] * rays[:, :2])
        corners = np.vstack(corners)
        return corners.min(axis=0), corners.max(axis=0)

    def candidates(self, pose: Pose, camera: Camera) -> np.ndarray:
        """Indices of the points in the tiles under the frustum (all points where that is unbounded)."""
        box = self._footprint(pose, camera)
        if box is None:
            return np.arange(len(self.points))
        lo = np.clip(np.floor(box[0] / self.tile_m).astype(np.int64) - self.origin, 0, np.array(self.shape) - 1)
        hi = np.clip(np.floor(box[1] / self.tile_m).astype(np.int64) - self.origin, -1, np.array(self.shape) - 1)
        if np.any(hi < lo):
            return np.zeros(0, np.int64)
        ranges = [(self.starts[i * self.shape[1] + lo[1]], self.starts[i * self.shape[1] + hi[1] + 1])
                  for i in range(lo[0], hi[0] + 1)]
        return np.concatenate([self.order[a:b] for a, b in ranges]) if ranges else np.zeros(0, np.int64)
