"""A 2D tile index over a point cloud, so a frame loads only the points under its frustum.

Rendering cost then grows with the points in view, not with the scene: the frustum's ground
footprint (image border rays cut by the cloud's lowest and highest planes) picks the tiles.
The index keeps a copy of the points in tile order (float32 where that is exact, as for clouds read
from PLY; x, y and z as rows), so a frame reads the rows of tiles it needs as contiguous ranges of memory.
"""

from __future__ import annotations

import numpy as np

from segfly.base.camera import Camera, Pose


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
        # x, y and z rows: a frame's ranges then read three contiguous runs (segfly.base.camera.project_rows_chunk)
        self.sorted_coords = _compact(points.T[:, self.order])
        self._sorted_values = []  # (array, its values in tile order): the label arrays seen last

    @property
    def sorted_points(self) -> np.ndarray:
        """The points (N, 3) in tile order: a view of :attr:`sorted_coords`."""
        return self.sorted_coords.T

    def in_tile_order(self, values: np.ndarray) -> np.ndarray:
        """``values`` (one per point) in tile order, as :attr:`sorted_points`; the last few are kept (the
        same labels are rendered into every frame of a job). Arrays are matched by identity: do not
        modify one in place between frames."""
        for array, ordered in self._sorted_values:
            if array is values:
                return ordered
        ordered = np.asarray(values)[self.order]
        self._sorted_values = [(values, ordered), *self._sorted_values[:3]]
        return ordered

    def _footprint(self, pose: Pose, camera: Camera):
        """World xy points whose convex hull holds what the camera sees between the cloud's lowest and
        highest z (the camera centre and the border rays cut by both planes); None where that is unbounded."""
        w, h = camera.width, camera.height
        s = np.linspace(0, 1, 9)
        border = np.concatenate(
            [
                np.c_[s * (w - 1), np.zeros(9)],
                np.c_[s * (w - 1), np.full(9, h - 1)],
                np.c_[np.zeros(9), s * (h - 1)],
                np.c_[np.full(9, w - 1), s * (h - 1)],
            ]
        )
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
        return np.vstack(corners)

    def candidate_ranges(self, pose: Pose, camera: Camera) -> np.ndarray:
        """[start, stop) pairs (M, 2) into :attr:`sorted_points` of the tiles under the frustum (all points
        where that is unbounded), in tile order."""
        corners = self._footprint(pose, camera)
        if corners is None:
            return np.array([[0, len(self.points)]], np.int64)
        rows = np.arange(
            np.floor((corners[:, 0].min() - FOOTPRINT_MARGIN_M) / self.tile_m),
            np.floor((corners[:, 0].max() + FOOTPRINT_MARGIN_M) / self.tile_m) + 1,
        ).astype(np.int64)
        y_lo, y_hi = _y_range_per_strip(
            _hull(corners), rows * self.tile_m - FOOTPRINT_MARGIN_M, (rows + 1) * self.tile_m + FOOTPRINT_MARGIN_M
        )
        seen = y_lo <= y_hi  # the rows of tiles the footprint crosses, each from its lowest to its highest tile
        rows, y_lo, y_hi = rows[seen] - self.origin[0], y_lo[seen], y_hi[seen]
        lo = np.floor((y_lo - FOOTPRINT_MARGIN_M) / self.tile_m).astype(np.int64) - self.origin[1]
        hi = np.floor((y_hi + FOOTPRINT_MARGIN_M) / self.tile_m).astype(np.int64) - self.origin[1]
        keep = (rows >= 0) & (rows < self.shape[0]) & (hi >= 0) & (lo < self.shape[1])
        rows, lo, hi = rows[keep], np.maximum(lo[keep], 0), np.minimum(hi[keep], self.shape[1] - 1)
        first = rows * self.shape[1]
        return np.c_[self.starts[first + lo], self.starts[first + hi + 1]].astype(np.int64)

    def candidates(self, pose: Pose, camera: Camera) -> np.ndarray:
        """Indices (into the points given) of the points in the tiles under the frustum, in tile order."""
        ranges = self.candidate_ranges(pose, camera)
        return np.concatenate([self.order[a:b] for a, b in ranges]) if len(ranges) else np.zeros(0, np.int64)


FOOTPRINT_MARGIN_M = 1.0  # beyond the sampled footprint: the border is sampled at 9 points a side


def _hull(xy: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of ``xy`` in order (all of them where they are degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return xy[ConvexHull(xy).vertices]
    except QhullError:  # collinear footprint (a camera looking along a plane): its box is as good
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        return np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])


def _y_range_per_strip(polygon: np.ndarray, x0: np.ndarray, x1: np.ndarray):
    """Least and greatest y of a convex polygon within each strip x0 <= x <= x1 (strips may miss it: lo > hi)."""
    p, q = polygon, np.roll(polygon, -1, axis=0)
    lo, hi = np.full(len(x0), np.inf), np.full(len(x0), -np.inf)
    for k, (a, b) in enumerate(zip(x0, x1)):
        ys = [polygon[(polygon[:, 0] >= a) & (polygon[:, 0] <= b), 1]]
        for x in (a, b):  # where the edges cross the strip's sides
            dx = q[:, 0] - p[:, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                f = (x - p[:, 0]) / dx
            cross = (dx != 0) & (f >= 0) & (f <= 1)
            ys.append(p[cross, 1] + f[cross] * (q[cross, 1] - p[cross, 1]))
        ys = np.concatenate(ys)
        if len(ys):
            lo[k], hi[k] = ys.min(), ys.max()
    return lo, hi


def _compact(points: np.ndarray) -> np.ndarray:
    """``points`` as float32 where that loses nothing (halves the memory a frame reads), else as given."""
    points = np.ascontiguousarray(points)
    if points.dtype == np.float64:
        single = points.astype(np.float32)
        if np.array_equal(single, points):
            return single
    return points
