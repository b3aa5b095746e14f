"""The one camera model of segfly. Every module projects, unprojects and remaps through here.

Conventions (stated once, used everywhere):

- Poses are world-to-camera: ``X_cam = R @ X_world + t``; the camera centre is ``C = -R.T @ t``.
- Camera axes are OpenCV/COLMAP's: x right, y down, z forward (viewing direction).
- Pixel coordinates are OpenCV's: the centre of the pixel in column ``j``, row ``i`` is at
  ``(u, v) = (j, i)``, so an image spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``. COLMAP puts pixel
  centres at ``+0.5``; converting a principal point is ``c_colmap = c_segfly + 0.5``
  (:func:`Camera.to_colmap_params` / :func:`Camera.from_colmap_params`).
- Distortion is OpenCV's radial-tangential model ``(k1, k2, p1, p2, k3)`` on normalised
  coordinates ``(x, y) = (X/Z, Y/Z)``::

      r2 = x^2 + y^2,  radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
      x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
      y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y
      u = fx x_d + cx,  v = fy y_d + cy

- Depth is the camera-frame z of a point (not its range along the ray).
- Quaternions are Hamilton, scalar first ``(qw, qx, qy, qz)``, as in COLMAP's ``images.txt``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from segfly.base.jit import njit

DIST_NAMES = ("k1", "k2", "p1", "p2", "k3")


# --------------------------------------------------------------------------- distortion
# One implementation, compiled: the scalar model below is used by every vectorised function and kernel.
# Single-threaded on purpose: jobs run in parallel (Snakemake, forked renderers), and numba's
# thread pools are not safe across fork.
@njit(inline="always", cache=True)
def _distort_xy(x, y, k1, k2, p1, p2, k3):
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )


@njit(inline="always", cache=True)
def _undistort_xy(xd, yd, k1, k2, p1, p2, k3, iterations, tol):
    """Newton's method on the 2x2 system distort(x, y) = (xd, yd), started at (xd, yd)."""
    x, y = xd, yd
    for _ in range(iterations):
        fx, fy = _distort_xy(x, y, k1, k2, p1, p2, k3)
        ex, ey = fx - xd, fy - yd
        if abs(ex) < tol and abs(ey) < tol:
            return x, y
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
        j11 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        j12 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        j22 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        det = j11 * j22 - j12 * j12  # the Jacobian is symmetric
        x -= (j22 * ex - j12 * ey) / det
        y -= (-j12 * ex + j11 * ey) / det
    fx, fy = _distort_xy(x, y, k1, k2, p1, p2, k3)
    if abs(fx - xd) > 1e-9 or abs(fy - yd) > 1e-9:
        return np.nan, np.nan  # outside the invertible part of the lens
    return x, y


@njit(cache=True)
def _distort_many(xy, dist):
    out = np.empty_like(xy)
    for i in range(xy.shape[0]):
        out[i, 0], out[i, 1] = _distort_xy(xy[i, 0], xy[i, 1], dist[0], dist[1], dist[2], dist[3], dist[4])
    return out


@njit(cache=True)
def _undistort_many(xy_d, dist, iterations, tol):
    out = np.empty_like(xy_d)
    for i in range(xy_d.shape[0]):
        out[i, 0], out[i, 1] = _undistort_xy(
            xy_d[i, 0], xy_d[i, 1], dist[0], dist[1], dist[2], dist[3], dist[4], iterations, tol
        )
    return out


PROJECT_CHUNK = 256  # points project() hands project_chunk at once: its scratch stays in L1 (the z-buffer: 1024)


@njit(cache=True, error_model="numpy")
def project_chunk(points, start, n, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, xyz, uvz):
    """World points ``points[start:start + n]`` ((N, 3)) -> ``uvz[:, :n]`` (u, v, depth); u, v are NaN at depth
    <= ``min_depth`` or beyond the lens's fold. The one projection every compiled kernel calls (or
    :func:`project_rows_chunk`, the same on coordinate rows).

    Without branches, so that the arithmetic runs in SIMD lanes (docs/decisions/0003-render-kernels.md): the points are
    first copied out of their interleaved rows into ``xyz`` ((3, n) or wider float64 scratch), and the
    NaNs are set after the fact (numpy's error model: a zero depth divides to inf instead of raising)."""
    for q in range(n):
        xyz[0, q], xyz[1, q], xyz[2, q] = points[start + q, 0], points[start + q, 1], points[start + q, 2]
    _project_xyz(xyz[0], xyz[1], xyz[2], n, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, uvz)


@njit(cache=True, error_model="numpy")
def project_rows_chunk(coords, start, n, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, uvz):
    """:func:`project_chunk` of the points ``coords[:, start:start + n]`` held as (3, N) rows of x, y and z (a
    tile index's, or an (N, 3) cloud's transpose): contiguous rows are read in SIMD lanes as they lie, no
    scratch copy (faster in the z-buffer's pass than interleaved points; project() keeps (N, 3) and its copy,
    the transposed view's strided reads being slower there; docs/decisions/0003-render-kernels.md)."""
    end = start + n  # sliced first: an index of range()'s own needs no test for a negative value, so it vectorises
    xs, ys, zs = coords[0, start:end], coords[1, start:end], coords[2, start:end]
    _project_xyz(xs, ys, zs, n, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, uvz)


@njit(inline="always", cache=True, error_model="numpy")
def _project_xyz(xs, ys, zs, n, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, uvz):
    """The projection's arithmetic on the first ``n`` points of coordinate arrays ``xs``, ``ys``, ``zs`` (1-d)."""
    for q in range(n):
        X, Y, Z = np.float64(xs[q]), np.float64(ys[q]), np.float64(zs[q])
        xc = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z + t[0]
        yc = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z + t[1]
        zc = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z + t[2]
        x, y = xc / zc, yc / zc
        xd, yd = _distort_xy(x, y, dist[0], dist[1], dist[2], dist[3], dist[4])
        valid = (zc > min_depth) & (x * x + y * y <= r2_max)  # beyond the lens's fold it would wrap back in
        uvz[0, q] = fx * xd + cx if valid else np.nan
        uvz[1, q] = fy * yd + cy if valid else np.nan
        uvz[2, q] = zc


@njit(cache=True)
def _project_many(points, R, t, fx, fy, cx, cy, dist, min_depth, r2_max):
    """World points -> (u, v, depth) in one pass over memory; NaN pixels outside the lens's domain."""
    n = points.shape[0]
    uv = np.empty((n, 2))
    depth = np.empty(n)
    xyz, uvz = np.empty((3, PROJECT_CHUNK)), np.empty((3, PROJECT_CHUNK))
    for start in range(0, n, PROJECT_CHUNK):
        m = min(PROJECT_CHUNK, n - start)
        project_chunk(points, start, m, R, t, fx, fy, cx, cy, dist, min_depth, r2_max, xyz, uvz)
        for q in range(m):
            uv[start + q, 0], uv[start + q, 1], depth[start + q] = uvz[0, q], uvz[1, q], uvz[2, q]
    return uv, depth


@functools.lru_cache(maxsize=64)
def valid_radius2(dist: tuple) -> float:
    """Squared normalised radius up to which the radial model is monotonic (at most 25).

    Polynomial lens models turn back beyond some field angle, so points far outside the field
    of view would project into the image; projection treats them as outside.
    """
    k1, k2, _, _, k3 = dist
    r = np.linspace(0.0, 5.0, 50001)
    r2 = r * r
    slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 + 7.0 * k3 * r2**3  # d(r * radial) / dr
    fold = np.flatnonzero(slope <= 0.0)
    return float(r[fold[0]] ** 2) if len(fold) else 25.0


def _flat2(a) -> tuple[np.ndarray, tuple]:
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.reshape(-1, 2), a.shape


def distort(xy: np.ndarray, dist) -> np.ndarray:
    """Apply the radial-tangential model to normalised coordinates ``xy`` (..., 2)."""
    flat, shape = _flat2(xy)
    return _distort_many(flat, np.asarray(dist, dtype=np.float64)).reshape(shape)


def undistort(xy_d: np.ndarray, dist, iterations: int = 20, tol: float = 1e-14) -> np.ndarray:
    """Invert :func:`distort` by Newton's method (converges in a few steps for lens-like models).

    Returns the undistorted normalised coordinates; points where the model is not invertible
    (outside the monotonic part of the lens, which no real image reaches) come back as NaN.
    """
    flat, shape = _flat2(xy_d)
    return _undistort_many(flat, np.asarray(dist, dtype=np.float64), iterations, tol).reshape(shape)


# --------------------------------------------------------------------------- rotations
def quaternion_to_matrix(q) -> np.ndarray:
    """Hamilton quaternion (qw, qx, qy, qz) -> 3x3 rotation matrix (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix -> Hamilton quaternion (qw, qx, qy, qz) with qw >= 0."""
    R = np.asarray(R, dtype=np.float64)
    # Shepperd's method: pivot on the largest diagonal term for numerical stability.
    trace = np.trace(R)
    diag = np.array([trace, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(diag))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def axis_angle_to_matrix(rotvec) -> np.ndarray:
    """Rodrigues: rotation vector (axis * angle in radians) -> 3x3 matrix."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec)
    if angle < 1e-15:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix in degrees (e.g. of ``R_a @ R_b.T`` for a pose error)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


# --------------------------------------------------------------------------- pose
QUATERNION_FIELDS = ["qw", "qx", "qy", "qz"]
POSE_FIELDS = QUATERNION_FIELDS + ["tx", "ty", "tz"]  # a pose's columns in every table (poses.csv, frames.parquet)


@dataclass(frozen=True)
class Pose:
    """World-to-camera rigid transform: ``X_cam = R @ X_world + t``."""

    R: np.ndarray
    t: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "R", np.asarray(self.R, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=np.float64).reshape(3))

    @classmethod
    def from_quaternion(cls, q, t) -> Pose:
        return cls(quaternion_to_matrix(q), t)

    @classmethod
    def from_center(cls, R, center) -> Pose:
        """Pose from a world-to-camera rotation and the camera centre in the world."""
        R = np.asarray(R, dtype=np.float64)
        return cls(R, -R @ np.asarray(center, dtype=np.float64))

    @property
    def center(self) -> np.ndarray:
        return -self.R.T @ self.t

    @property
    def quaternion(self) -> np.ndarray:
        return matrix_to_quaternion(self.R)

    def inverse(self) -> Pose:
        return Pose(self.R.T, -self.R.T @ self.t)

    def compose(self, other: Pose) -> Pose:
        """``self o other``: apply ``other`` first, then ``self``."""
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def transform(self, points: np.ndarray) -> np.ndarray:
        """Map (N, 3) points through the transform."""
        return np.asarray(points, dtype=np.float64) @ self.R.T + self.t

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t
        return T


def pose_error(pose: Pose, reference: Pose) -> tuple[float, float]:
    """(camera-centre distance in metres, rotation angle in degrees) of ``pose`` from ``reference``."""
    return float(np.linalg.norm(pose.center - reference.center)), rotation_angle_deg(pose.R @ reference.R.T)


@dataclass(frozen=True)
class Similarity:
    """A similarity of the world, ``X -> scale R X + t`` (one reconstruction's frame into another's)."""

    scale: float
    R: np.ndarray
    t: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "scale", float(self.scale))

    @classmethod
    def fit(cls, source: np.ndarray, target: np.ndarray) -> Similarity:
        """Umeyama's least-squares similarity with ``target ~ scale R source + t``."""
        ms, mt = source.mean(0), target.mean(0)
        U, S, Vt = np.linalg.svd((target - mt).T @ (source - ms) / len(source))
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
        R = U @ D @ Vt
        scale = float(np.trace(np.diag(S) @ D) / np.mean(np.sum((source - ms) ** 2, axis=1)))
        return cls(scale, R, mt - scale * R @ ms)

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.scale * self.R, self.t
        return T

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(points, np.float64) @ self.R.T + self.t

    def move(self, pose: Pose) -> Pose:
        """A world-to-camera pose carried along: its centre through the similarity, rotation by R."""
        return Pose.from_center(pose.R @ self.R.T, self.apply(pose.center[None])[0])


# --------------------------------------------------------------------------- camera
CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy")


def finite_number(value) -> float | None:
    """A finite float, or None for anything else (text, bool, null, inf, nan)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if np.isfinite(value) else None


def camera_problems(spec) -> list[str]:
    """What makes a calibration (a cameras.yaml entry, a synthetic camera) an impossible camera; empty when usable."""
    if not isinstance(spec, dict):
        return [f"must be a mapping of {', '.join(CAMERA_KEYS)} (and k1, k2, p1, p2, k3), got {spec!r}"]
    problems = []
    if spec.get("model", "OPENCV") not in ("OPENCV", "PINHOLE"):
        problems.append(f"model must be OPENCV or PINHOLE, got {spec.get('model')!r}")
    missing = [k for k in CAMERA_KEYS if k not in spec]
    if missing:
        problems.append(f"missing {', '.join(missing)}")
    values = {k: finite_number(spec[k]) for k in CAMERA_KEYS + DIST_NAMES if k in spec}
    for key, value in values.items():
        if value is None:
            problems.append(f"{key} {spec[key]!r} is not a finite number")
        elif key in ("width", "height") and (value <= 0 or not value.is_integer()):
            problems.append(f"{key} {spec[key]!r} must be a positive whole number of pixels")
        elif key in ("fx", "fy") and value <= 0:
            problems.append(f"{key} {spec[key]!r} must be positive (focal length in pixels)")
    for centre, size in (("cx", "width"), ("cy", "height")):  # pixel centres run from 0 to size - 1
        c, n = values.get(centre), values.get(size)
        if c is not None and n is not None and n > 0 and not -0.5 <= c <= n - 0.5:
            problems.append(f"{centre} {spec[centre]!r} is outside the image (0 to {size} - 1 = {n - 1:g})")
    return problems


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics plus OpenCV radial-tangential distortion (see module docstring)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    id: str = field(default="camera", compare=False)

    def __post_init__(self):
        dist = tuple(float(d) for d in self.dist)
        if len(dist) != 5:
            raise ValueError(f"camera {self.id}: distortion needs 5 coefficients {DIST_NAMES}, got {len(dist)}")
        object.__setattr__(self, "dist", dist)

    # ---- construction and serialisation
    @classmethod
    def from_dict(cls, d: dict, camera_id: str = "camera") -> Camera:
        dist = tuple(float(d.get(name, 0.0)) for name in DIST_NAMES)
        return cls(
            int(d["width"]),
            int(d["height"]),
            float(d["fx"]),
            float(d["fy"]),
            float(d["cx"]),
            float(d["cy"]),
            dist,
            id=camera_id,
        )

    def to_dict(self) -> dict:
        d = {
            "model": "OPENCV",
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
        }
        d.update(zip(DIST_NAMES, self.dist))
        return d

    def to_colmap_params(self) -> tuple[str, list[float]]:
        """COLMAP model name and parameter list (principal point shifted to COLMAP's +0.5 centres).

        COLMAP's ``OPENCV`` has no k3; ``FULL_OPENCV`` with k4 = k5 = k6 = 0 is exactly this model.
        """
        k1, k2, p1, p2, k3 = self.dist
        base = [self.fx, self.fy, self.cx + 0.5, self.cy + 0.5, k1, k2, p1, p2]
        if k3 == 0.0:
            return "OPENCV", base
        return "FULL_OPENCV", base + [k3, 0.0, 0.0, 0.0]

    @classmethod
    def from_colmap_params(cls, model: str, width: int, height: int, params, camera_id="camera") -> Camera:
        p = list(map(float, params))
        if model == "SIMPLE_PINHOLE":
            f, cx, cy = p
            return cls(width, height, f, f, cx - 0.5, cy - 0.5, id=camera_id)
        if model == "PINHOLE":
            return cls(width, height, p[0], p[1], p[2] - 0.5, p[3] - 0.5, id=camera_id)
        if model == "SIMPLE_RADIAL":
            f, cx, cy, k = p
            return cls(width, height, f, f, cx - 0.5, cy - 0.5, (k, 0, 0, 0, 0), id=camera_id)
        if model == "RADIAL":
            f, cx, cy, k1, k2 = p
            return cls(width, height, f, f, cx - 0.5, cy - 0.5, (k1, k2, 0, 0, 0), id=camera_id)
        if model == "OPENCV":
            return cls(width, height, p[0], p[1], p[2] - 0.5, p[3] - 0.5, (*p[4:8], 0.0), id=camera_id)
        if model == "FULL_OPENCV":
            if any(abs(k) > 0 for k in p[9:12]):
                raise ValueError(f"camera {camera_id}: FULL_OPENCV with rational terms k4..k6 is not supported")
            return cls(width, height, p[0], p[1], p[2] - 0.5, p[3] - 0.5, tuple(p[4:9]), id=camera_id)
        raise ValueError(f"camera {camera_id}: unsupported COLMAP camera model {model!r}")

    @staticmethod
    def fit_distortion(xy: np.ndarray, xy_d: np.ndarray) -> tuple[tuple, float]:
        """Least-squares (k1, k2, p1, p2, k3) taking normalised points ``xy`` to distorted ``xy_d``
        (the model is linear in its coefficients), and the largest residual (normalised units).

        Converts another lens model (COLMAP's rational FULL_OPENCV after bundle adjustment) to this one.
        """
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        ax = np.stack([x * r2, x * r2 * r2, 2 * x * y, r2 + 2 * x * x, x * r2**3], axis=1)
        ay = np.stack([y * r2, y * r2 * r2, r2 + 2 * y * y, 2 * x * y, y * r2**3], axis=1)
        A = np.concatenate([ax, ay])
        b = np.concatenate([xy_d[:, 0] - x, xy_d[:, 1] - y])
        k1, k2, p1, p2, k3 = np.linalg.lstsq(A, b, rcond=None)[0]
        return (float(k1), float(k2), float(p1), float(p2), float(k3)), float(
            np.abs(A @ [k1, k2, p1, p2, k3] - b).max()
        )

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), the order OpenCV's functions take."""
        return (self.width, self.height)

    def scaled(self, factor: float) -> Camera:
        """The same lens on an image resized by ``factor`` (pixel edges, not centres, scale)."""
        w, h = round(self.width * factor), round(self.height * factor)
        sx, sy = w / self.width, h / self.height
        return Camera(
            w,
            h,
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            self.dist,
            id=self.id,
        )

    # ---- pixels <-> normalised coordinates
    def normalized_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Undistorted normalised coordinates -> distorted pixel coordinates."""
        xd = distort(xy, self.dist)
        return np.stack([self.fx * xd[..., 0] + self.cx, self.fy * xd[..., 1] + self.cy], axis=-1)

    def pixels_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixel coordinates -> undistorted normalised coordinates (iterative)."""
        uv = np.asarray(uv, dtype=np.float64)
        xd = np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], axis=-1)
        return undistort(xd, self.dist)

    def pixel_grid(self) -> np.ndarray:
        """(H, W, 2) pixel-centre coordinates ``(u, v)``."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        return np.stack([u, v], axis=-1)

    def normalized_grid(self) -> np.ndarray:
        """(H, W, 2) undistorted normalised coordinates of every pixel centre, read-only: undistorted once per
        camera (:func:`_normalized_grid`), so that whole-image back-projections of its frames skip the iteration."""
        return _normalized_grid(self)

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) camera-frame ray through every pixel centre, scaled to z = 1.

        Because z = 1, a ray parameter ``s`` at a surface hit *is* that point's depth.
        """
        xy = self.pixels_to_normalized(self.pixel_grid())  # not the shared grid: callers keep the rays themselves
        return np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)

    def contains(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Mask of pixel coordinates that fall inside the image (pixel edges at -0.5, W-0.5)."""
        u, v = uv[..., 0], uv[..., 1]
        return (
            (u >= -0.5 - margin)
            & (u < self.width - 0.5 + margin)
            & (v >= -0.5 - margin)
            & (v < self.height - 0.5 + margin)
        )

    # ---- camera frame <-> pixels
    def project_camera_points(self, points_cam: np.ndarray, min_depth: float = 1e-6):
        """Camera-frame points (N, 3) -> pixel coordinates (N, 2) and depth (N,).

        Points at depth <= ``min_depth`` (behind the camera) or beyond the lens model's fold
        (:func:`valid_radius2`) get NaN pixel coordinates.
        """
        points_cam = np.asarray(points_cam, dtype=np.float64)
        z = points_cam[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = points_cam[..., :2] / z[..., None]
        uv = self.normalized_to_pixels(xy)
        uv[(z <= min_depth) | (np.sum(xy * xy, axis=-1) > valid_radius2(self.dist))] = np.nan
        return uv, z

    # ---- remap grids (cv2.remap takes, per output pixel, the source pixel to sample)
    def undistort_maps(self, K_new: np.ndarray | None = None, size: tuple[int, int] | None = None):
        """Maps that resample this camera's (distorted) image into a pinhole image.

        ``K_new``/``size`` describe the pinhole target (default: this camera's K and size).
        Returns ``(map_x, map_y)`` float32 arrays for ``cv2.remap``.
        """
        K_new = self.K if K_new is None else np.asarray(K_new, dtype=np.float64)
        w, h = self.size if size is None else size
        pinhole = Camera(w, h, K_new[0, 0], K_new[1, 1], K_new[0, 2], K_new[1, 2])
        xy = pinhole.pixels_to_normalized(pinhole.pixel_grid())
        uv = self.normalized_to_pixels(xy)
        return uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32)

    def distort_maps(self, K_src: np.ndarray):
        """Maps that resample a pinhole image with intrinsics ``K_src`` into this (distorted) camera.

        The inverse of :meth:`undistort_maps`; pixels whose source falls outside the pinhole
        image sample nothing (cv2.remap's border value).
        """
        K_src = np.asarray(K_src, dtype=np.float64)
        xy = self.pixels_to_normalized(self.pixel_grid())  # once per remap: no grid held beside the maps
        u = K_src[0, 0] * xy[..., 0] + K_src[0, 2]
        v = K_src[1, 1] * xy[..., 1] + K_src[1, 2]
        return u.astype(np.float32), v.astype(np.float32)


# --------------------------------------------------------------------------- world <-> pixels
def project(points_world: np.ndarray, pose: Pose, camera: Camera, min_depth: float = 1e-6):
    """World points (N, 3) -> pixel coordinates (N, 2) and depth (N,) in ``camera`` at ``pose``.

    Points at depth <= ``min_depth`` or beyond the lens model's fold get NaN pixel coordinates.
    """
    points = np.asarray(points_world)
    points = np.ascontiguousarray(points, points.dtype if points.dtype in (np.float32, np.float64) else np.float64)
    return _project_many(
        points.reshape(-1, 3),
        pose.R,
        pose.t,
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        np.asarray(camera.dist),
        min_depth,
        valid_radius2(camera.dist),
    )


@functools.lru_cache(maxsize=4)  # a job's cameras (RGB, thermal); 16 B a pixel: 320 MB at 5472x3648
def _normalized_grid(camera: Camera) -> np.ndarray:
    xy = camera.pixels_to_normalized(camera.pixel_grid())
    xy.flags.writeable = False  # shared by every caller of this camera
    return xy


def unproject(uv: np.ndarray, depth: np.ndarray, pose: Pose, camera: Camera) -> np.ndarray:
    """Pixel coordinates (N, 2) with depth (N,) -> world points (N, 3)."""
    return unproject_normalized(camera.pixels_to_normalized(uv), depth, pose)


def unproject_normalized(xy: np.ndarray, depth: np.ndarray, pose: Pose) -> np.ndarray:
    """Undistorted normalised coordinates (N, 2) with depth (N,) -> world points (N, 3)."""
    depth = np.asarray(depth, dtype=np.float64)
    points_cam = np.concatenate([xy * depth[..., None], depth[..., None]], axis=-1)
    return (points_cam - pose.t) @ pose.R  # R^T (X_cam - t), row-vector form
