"""Per-pixel z-buffer of a point cloud in one camera, and the point visibility test built on it.

Cost grows with the points handed in and the pixels of the frame: callers pass only the points
near the frustum (a tile index's candidates), so a frame of a large scene costs what its view holds.
The fused kernels project and z-buffer in one pass over the points as stored (float32 or float64), read
in index ranges (a tile index's, whose points lie in tile order as x, y and z rows, so a frame reads
contiguous memory): no projected copy of the cloud, no gathered copy, no second projection.
"""

from __future__ import annotations

import numpy as np

from segfly.base.camera import Camera, Pose, project, project_rows_chunk, valid_radius2
from segfly.base.jit import njit
from segfly.geometry.prefetch import prefetch_for_write

# Points the z-buffer projects at a time (32 KB of scratch); project() keeps 256, faster there
# (docs/decisions/0003-render-kernels.md)
ZBUFFER_CHUNK = 1024
# Points ahead of its write whose pixel the z-buffer prefetches (docs/decisions/0003-render-kernels.md)
PREFETCH_AHEAD = 128


@njit(inline="always", cache=True)
def _in_frame(u, v, z, width, height):
    """In front of the camera and within the frame's pixels (centres at integers: edges at -0.5); no branch."""
    return (z > 0) & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)


@njit(inline="always", cache=True)
def pixel_of(u, v, z, width, height):
    """(row, col) of the pixel whose centre is nearest (u, v), or (-1, -1) if outside or behind."""
    if not _in_frame(u, v, z, width, height):
        return -1, -1
    return int(v + 0.5), int(u + 0.5)  # pixel centres at integers


@njit(inline="always", cache=True)
def _pixels_of_chunk(uvz, n, width, height, pix):
    """``pix[:n]``: the raster index of each projected point's pixel (pixel_of), -1 outside or behind; branch-free,
    so that it runs in SIMD lanes and the z-buffer's loop is left one test per point."""
    for q in range(n):
        u, v = uvz[0, q], uvz[1, q]
        pix[q] = np.int64(v + 0.5) * width + np.int64(u + 0.5) if _in_frame(u, v, uvz[2, q], width, height) else -1


@njit(inline="always", cache=True)
def _prefetch_pixel(p, label, flat_z, flat_l, flat_i, keep_index):
    """The map lines that a point's write to raster index ``p`` (-1: none) may touch, asked for ahead of it
    (none for an unlabelled point: the z-buffer skips those)."""
    if p >= 0 and label != 0:
        prefetch_for_write(flat_z, p)
        prefetch_for_write(flat_l, p)
        if keep_index:
            prefetch_for_write(flat_i, p)


@njit(cache=True)
def _label_zbuffer(
    coords, ranges, point_labels, labels, zmap, imap, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, width, height
):
    """Projection (a chunk of points at a time, in SIMD lanes) + z-buffer (each write's map lines prefetched
    PREFETCH_AHEAD points before it) fused into ``labels`` (0), ``zmap`` (inf) and ``imap`` (-1) as given: per
    pixel the label and depth of the nearest labelled point in ``ranges`` of ``coords`` ((3, N) coordinate rows,
    camera.project_rows_chunk), and where ``imap`` is not empty its index (int32; a 0x0 dummy otherwise: the
    loop-invariant test costs nothing measurable, a second index map per frame would cost its memory traffic)."""
    keep_index = imap.size > 0
    flat_l, flat_z, flat_i = labels.ravel(), zmap.ravel(), imap.ravel()
    uvz = np.empty((3, ZBUFFER_CHUNK))
    pix = np.empty(ZBUFFER_CHUNK, np.int64)
    for m in range(ranges.shape[0]):
        for start in range(ranges[m, 0], ranges[m, 1], ZBUFFER_CHUNK):
            n = min(ZBUFFER_CHUNK, ranges[m, 1] - start)
            project_rows_chunk(coords, start, n, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, uvz)
            _pixels_of_chunk(uvz, n, width, height, pix)
            for q in range(min(PREFETCH_AHEAD, n)):
                _prefetch_pixel(pix[q], point_labels[start + q], flat_z, flat_l, flat_i, keep_index)
            for q in range(n):
                ahead = q + PREFETCH_AHEAD
                if ahead < n:
                    _prefetch_pixel(pix[ahead], point_labels[start + ahead], flat_z, flat_l, flat_i, keep_index)
                p, c = pix[q], point_labels[start + q]
                if p >= 0 and c != 0 and uvz[2, q] < flat_z[p]:
                    flat_z[p] = uvz[2, q]
                    flat_l[p] = c
                    if keep_index:
                        flat_i[p] = start + q


def _camera_args(pose: Pose, camera: Camera, min_depth: float = 1e-6):
    return (
        np.ascontiguousarray(pose.R, np.float64),
        np.ascontiguousarray(pose.t, np.float64),
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        np.asarray(camera.dist, np.float64),
        min_depth,
        valid_radius2(camera.dist),
        camera.width,
        camera.height,
    )


def frame_maps(height: int, width: int, index: bool = False):
    """A z-buffer's label (0), depth (inf) and index (-1; 0x0 unless ``index``) maps. Frame-sized arrays are
    allocated by numpy, not in the compiled kernels: numpy asks the kernel for huge pages, numba's allocator
    does not, and faulting in 4 KB pages is a large part of a full-size frame's z-buffer pass
    (docs/decisions/0003-render-kernels.md)."""
    return (
        np.zeros((height, width), np.uint8),
        np.full((height, width), np.inf, np.float32),
        np.full((height, width) if index else (0, 0), -1, np.int32),
    )


def _coords_and_ranges(points: np.ndarray, ranges: np.ndarray | None):
    """The kernels' coordinate rows of ``points`` (N, 3): their transpose, no copy (contiguous rows where
    ``points`` is itself the transpose of rows, as a tile index's), and the ranges to read."""
    if points.dtype not in (np.float32, np.float64) or points.ndim != 2 or points.shape[1] != 3:
        points = np.asarray(points, np.float64).reshape(-1, 3)
    ranges = np.array([[0, len(points)]], np.int64) if ranges is None else np.asarray(ranges, np.int64).reshape(-1, 2)
    return points.T, ranges


def label_zbuffer(
    points: np.ndarray, point_labels: np.ndarray, pose: Pose, camera: Camera, ranges: np.ndarray | None = None
):
    """Label map (uint8, 0 = none) and depth map (float32, inf = none) of the nearest labelled point per pixel.

    ``points`` (N, 3) float32 or float64 are read in place, only those in ``ranges`` ((M, 2) [start, stop)
    index pairs, in order) where given. Ties in depth go to the first point read.
    """
    coords, ranges = _coords_and_ranges(points, ranges)
    labels, zmap, imap = frame_maps(camera.height, camera.width)
    _label_zbuffer(coords, ranges, np.asarray(point_labels), labels, zmap, imap, *_camera_args(pose, camera))
    return labels, zmap


def label_index_zbuffer(
    points: np.ndarray, point_labels: np.ndarray, pose: Pose, camera: Camera, ranges: np.ndarray | None = None
):
    """:func:`label_zbuffer` plus the index map (int32 into ``points``, -1 = none) of each pixel's point."""
    coords, ranges = _coords_and_ranges(points, ranges)
    if coords.shape[1] > np.iinfo(np.int32).max:
        raise ValueError(f"{coords.shape[1]} points: the index map holds at most 2**31 - 1")
    maps = frame_maps(camera.height, camera.width, index=True)
    _label_zbuffer(coords, ranges, np.asarray(point_labels), *maps, *_camera_args(pose, camera))
    return maps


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
    return _zbuffer(
        np.ascontiguousarray(uv, np.float64), np.ascontiguousarray(depth, np.float64), camera.width, camera.height
    )


def visible_points(
    points: np.ndarray, pose: Pose, camera: Camera, tolerance_m: float = 0.2, window: int = 3, tiles=None
) -> np.ndarray:
    """Indices of the points that the camera sees (z-buffer test with a depth tolerance).

    ``window`` > 1 lets nearer surfaces hide points seen through the gaps of a sparse cloud. With ``tiles``
    (a segfly.geometry.tiles.PointTiles of ``points``) only the points under the frustum are projected, so a
    frame costs what it sees, not the scene; the same indices (read in the same order: ties alike).
    """
    if tiles is not None:
        near = np.sort(tiles.candidates(pose, camera))
        return near[visible_points(points[near], pose, camera, tolerance_m, window)]
    index, uv, depth = in_frustum(points, pose, camera, margin_px=0.0)
    uv, depth = uv[index], depth[index]
    zmap, _ = zbuffer(uv, depth, camera)
    return index[_visible(uv, depth, zmap, window, tolerance_m)]
