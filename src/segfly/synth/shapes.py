"""Triangle-mesh primitives for the synthetic world, as (vertices (V, 3), triangles (T, 3)) arrays.

Winding is not relied on: the renderer turns every normal towards the viewer.
"""

from __future__ import annotations

import numpy as np

_BOX_TRIANGLES = np.array(
    [
        [0, 1, 2],
        [0, 2, 3],  # bottom
        [4, 6, 5],
        [4, 7, 6],  # top
        [0, 4, 5],
        [0, 5, 1],
        [1, 5, 6],
        [1, 6, 2],
        [2, 6, 7],
        [2, 7, 3],
        [3, 7, 4],
        [3, 4, 0],
    ]
)


def _yaw(points: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = points.copy()
    out[:, 0] = c * points[:, 0] - s * points[:, 1]
    out[:, 1] = s * points[:, 0] + c * points[:, 1]
    return out


def box(center_xy, z0: float, size, yaw: float = 0.0, top_scale: float = 1.0):
    """Box (or frustum, ``top_scale`` < 1) standing on z0, size (length, width, height), rotated by yaw."""
    lx, ly, h = size[0] / 2, size[1] / 2, size[2]
    base = np.array([[-lx, -ly], [lx, -ly], [lx, ly], [-lx, ly]])
    top = base * top_scale
    vertices = np.concatenate([np.c_[base, np.zeros(4)], np.c_[top, np.full(4, h)]])
    vertices = _yaw(vertices, yaw)
    vertices[:, :2] += center_xy
    vertices[:, 2] += z0
    return vertices, _BOX_TRIANGLES.copy()


def gable_roof(center_xy, z0: float, length: float, width: float, rise: float, yaw: float = 0.0):
    """Gabled roof on a length x width footprint at height z0: two slopes and two gable ends.

    Returns (slopes, gables): each a (vertices, triangles) pair, so the caller can class them apart.
    """
    lx, ly = length / 2, width / 2
    v = np.array([[-lx, -ly, 0], [lx, -ly, 0], [lx, ly, 0], [-lx, ly, 0], [-lx, 0, rise], [lx, 0, rise]], float)
    v = _yaw(v, yaw)
    v[:, :2] += center_xy
    v[:, 2] += z0
    slopes = np.array([[0, 1, 5], [0, 5, 4], [3, 4, 5], [3, 5, 2]])
    gables = np.array([[0, 4, 3], [1, 2, 5]])
    return (v, slopes), (v.copy(), gables)


def cylinder(p0, p1, radius: float, sides: int = 8):
    """Open-ended cylinder between two points."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = p1 - p0
    axis /= np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    a = np.cross(axis, helper)
    a /= np.linalg.norm(a)
    b = np.cross(axis, a)
    angles = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = radius * (np.cos(angles)[:, None] * a + np.sin(angles)[:, None] * b)
    vertices = np.concatenate([p0 + ring, p1 + ring])
    i = np.arange(sides)
    j = (i + 1) % sides
    triangles = np.concatenate([np.c_[i, j, j + sides], np.c_[i, j + sides, i + sides]])
    return vertices, triangles


def _icosphere(subdivisions: int):
    t = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ]
    )
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = len(v) + inverse.reshape(3, -1).T  # midpoint index of edges (01, 12, 20) per face
        v = np.concatenate([v, (v[unique[:, 0]] + v[unique[:, 1]]) / 2])
        a, b, c = f.T
        ab, bc, ca = mid.T
        f = np.concatenate([np.c_[a, ab, ca], np.c_[b, bc, ab], np.c_[c, ca, bc], np.c_[ab, bc, ca]])
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


_SPHERES = {s: _icosphere(s) for s in (1, 2)}


def blob(center, radii, rng: np.random.Generator, roughness: float = 0.15, subdivisions: int = 2):
    """Irregular ellipsoid (tree crown, bush, rock, pile): a unit icosphere, scaled and roughened."""
    unit, triangles = _SPHERES[subdivisions]
    # Smooth random bumps: a few random cosine lobes over the sphere.
    lobes = rng.normal(size=(4, 3))
    lobes /= np.linalg.norm(lobes, axis=1, keepdims=True)
    bump = (unit @ lobes.T).clip(0, None).sum(axis=1) * roughness * rng.uniform(0.5, 1.0)
    vertices = unit * (1.0 + bump - bump.mean())[:, None] * np.asarray(radii, float) + np.asarray(center, float)
    return vertices, triangles.copy()
