"""The k nearest points of every point of a cloud, among the cloud's own points: exact, by a grid of columns.

A survey's cloud is a surface seen from above, so its points are bucketed into square columns on the ground
(about POINTS_PER_COLUMN each, from the cloud's ground extent) and each point searches the columns around its
own in rings, until the k-th nearest found is nearer than any column not yet searched can be. The cost grows
with the points, not with the depth of a tree: faster than scipy's ``cKDTree`` build and query, with the same
neighbours (docs/decisions/0026-column-grid-neighbours-and-depth-only-warp-maps.md).

Distances are squared Euclidean in float64, summed x, y, z (as cKDTree sums them); equally distant points go
by index, the lower first, so the answer is defined for clouds with duplicate or grid-aligned points.
"""

from __future__ import annotations

import numpy as np

from segfly.base.jit import njit

# Fewer columns to look into against more points in each (docs/decisions/0005-array-steps.md)
POINTS_PER_COLUMN = 4


def nearest_of_every_point(points: np.ndarray, k: int) -> np.ndarray:
    """(N, min(k, N)) int32: per point the indices of its k nearest points (itself or a duplicate first),
    nearest first, ties to the lower index."""
    xyz = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    n, k = len(xyz), min(k, len(xyz))
    out = np.empty((n, k), np.int32)
    if n == 0 or k == 0:
        return out
    if n > np.iinfo(np.int32).max:
        raise ValueError(f"{n} points: the neighbour indices are int32, at most 2**31 - 1 points")
    if not np.isfinite(xyz).all():
        raise ValueError("the cloud holds points with NaN or infinite coordinates: no nearest points for them")
    lo, extent = xyz[:, :2].min(axis=0), np.ptp(xyz[:, :2], axis=0)
    size = _column_size(extent, n)
    shape = np.minimum(np.floor(extent / size).astype(np.int64) + 1, n)
    column = _column_of(xyz, lo, size, shape[0], shape[1])
    order = np.argsort(column, kind="stable")  # by column, then index
    starts = np.searchsorted(column[order], np.arange(shape[0] * shape[1] + 1))
    # float slack of the stopping test: assigning a point to a column rounds by about this much
    slack = 1e-9 * (1.0 + np.abs(xyz[:, :2]).max() + size)
    _search(xyz[order], order, starts, lo, size, shape[0], shape[1], slack, out)
    return out


def _column_size(extent: np.ndarray, n: int) -> float:
    """The side of a column holding about POINTS_PER_COLUMN points of a cloud spread over ``extent`` (x, y); a
    cloud along one line gets columns along it."""
    area = float(extent[0] * extent[1])
    size = max(np.sqrt(area * POINTS_PER_COLUMN / n), float(extent.max()) * POINTS_PER_COLUMN / n)
    return size if size > 0 else 1.0  # every point in one place: one column


@njit(cache=True)
def _column_of(xyz, lo, size, nx, ny):
    """Each point's column (row-major: y, then x), clipped into the grid against rounding at its far edges."""
    column = np.empty(len(xyz), np.int64)
    for p in range(len(xyz)):
        i = min(max(np.int64(np.floor((xyz[p, 0] - lo[0]) / size)), 0), nx - 1)
        j = min(max(np.int64(np.floor((xyz[p, 1] - lo[1]) / size)), 0), ny - 1)
        column[p] = j * nx + i
    return column


@njit(cache=True)
def _search(xyz, index, starts, lo, size, nx, ny, slack, out):
    """Every point's k nearest (into ``out`` at its own row): ``xyz`` and ``index`` in column order, ``starts``
    each column's first position. Columns are taken in rings around the point's own; after ring r, a point
    not yet seen lies at least r columns plus the point's distance to its own column's edge away."""
    k = out.shape[1]
    best_d, best_i = np.empty(k), np.empty(k, np.int64)
    for c in range(nx * ny):
        ci, cj = c % nx, c // nx
        x0, y0 = lo[0] + ci * size, lo[1] + cj * size
        for s in range(starts[c], starts[c + 1]):
            qx, qy = xyz[s, 0], xyz[s, 1]
            edge = max(0.0, min(qx - x0, x0 + size - qx, qy - y0, y0 + size - qy))
            n, r = 0, 0
            while True:
                for dj in range(-r, r + 1):
                    jj = cj + dj
                    if jj < 0 or jj >= ny:
                        continue
                    step = 1 if dj == -r or dj == r else 2 * r  # the ring's top and bottom rows whole, its sides
                    for di in range(-r, r + 1, step):
                        ii = ci + di
                        if 0 <= ii < nx:
                            col = jj * nx + ii
                            n = _take_column(xyz, index, starts[col], starts[col + 1], s, best_d, best_i, n)
                reach = r * size + edge - slack  # nothing unseen is nearer
                r += 1
                if (n == k and reach > 0 and best_d[k - 1] < reach * reach) or (r >= nx and r >= ny):
                    break
            for m in range(k):
                out[index[s], m] = best_i[m]
    return out


@njit(inline="always", cache=True)
def _take_column(xyz, index, start, stop, s, best_d, best_i, n):
    """Insert the points xyz[start:stop] into the sorted ``best_d[:n]`` / ``best_i[:n]`` (k at most) by
    (squared distance from point ``s``, index); returns the new count."""
    k = best_d.shape[0]
    qx, qy, qz = xyz[s, 0], xyz[s, 1], xyz[s, 2]
    for p in range(start, stop):
        dx, dy, dz = xyz[p, 0] - qx, xyz[p, 1] - qy, xyz[p, 2] - qz
        d, i = dx * dx + dy * dy + dz * dz, index[p]
        if n == k and (d > best_d[k - 1] or (d == best_d[k - 1] and i > best_i[k - 1])):
            continue
        m = n if n < k else k - 1
        if n < k:
            n += 1
        while m > 0 and (best_d[m - 1] > d or (best_d[m - 1] == d and best_i[m - 1] > i)):
            best_d[m], best_i[m] = best_d[m - 1], best_i[m - 1]
            m -= 1
        best_d[m], best_i[m] = d, i
    return n
