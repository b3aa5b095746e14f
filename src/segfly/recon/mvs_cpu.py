"""Dense multi-view stereo on the CPU from calibrated, posed images.

Per reference view: the neighbours that share the most sparse points at a useful triangulation
angle (COLMAP's view selection idea) are chosen; with each of the best few, the pair is rectified
(OpenCV ``stereoRectify``, distortion included), matched with semi-global matching (SGBM), and the
disparities turned into world points and z-buffered into a depth map of the reference view; pairs
that disagree cancel. Fusion then keeps a depth only where it agrees with the depth maps of
``min_consistent`` other views (geometric consistency), and averages the kept points into voxels,
recording which views produced each voxel (visibility). No normals: nothing downstream reads them, and they cost a
tenth of the stage (docs/decisions/0039-mvs-cost-one-blas-thread-no-normals-thinned-thermal-views.md).

Depth maps are cached per view under a key of the view's pose, camera and settings, so an
interrupted run resumes and a rerun with the same inputs reuses them; so are the frames' voxels until they
are fused.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import scipy.sparse

from segfly.base.camera import Camera, Pose, project, unproject_normalized
from segfly.base.io import read_image, write_npy
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress
from segfly.geometry.cloud import Visibility, voxel_keys, voxel_mean
from segfly.geometry.zbuffer import zbuffer
from segfly.recon.mvs_settings import FUSION_STRIP, MvsSettings

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- view selection
_SHARED_MIN = 20  # sparse points a neighbour must share with the view
_ANGLE_SAMPLE = 200  # shared points (lowest ids first) that measure a pair's triangulation angle and scale


def choose_neighbours(
    frame_ids: list[str],
    centres: np.ndarray,
    sparse_xyz: np.ndarray,
    seen: dict[str, np.ndarray],
    count: int,
    min_angle_deg: float,
) -> dict[str, list[str]]:
    """Per frame, up to ``count`` neighbours ranked by shared sparse points weighted by the median
    triangulation angle (small angles give poor depth) and the scale ratio (similar distance).

    The frames' co-visibility is one sparse product (a frame's observations of a point counted as
    often as they occur) and each frame's candidates are measured together, not a loop over points and
    candidates (docs/decisions/0011-cpu-mvs-half-size-stereo-built-for-two-cores.md)."""
    n = len(frame_ids)
    observed = [np.asarray(seen.get(f, np.zeros(0, np.int64)), np.int64) for f in frame_ids]
    rows = np.repeat(np.arange(n), [len(o) for o in observed])
    views = scipy.sparse.csr_matrix(
        (np.ones(len(rows)), (rows, np.concatenate(observed) if n else rows)), shape=(n, len(sparse_xyz))
    )
    shared_counts = (views @ views.T).toarray()
    views.sort_indices()  # (duplicates summed on construction) each frame's points, ids ascending
    observers = views.T.tocsr()  # each point's frames
    out = {}
    for k, f in enumerate(frame_ids):
        shared = shared_counts[k]
        shared[k] = 0
        candidates = np.flatnonzero(shared >= _SHARED_MIN)
        if not len(candidates):
            out[f] = []
            continue
        mine = views.indices[views.indptr[k] : views.indptr[k + 1]]
        owner = observers.indices[_ranges(observers.indptr[mine], observers.indptr[mine + 1])]
        points = np.repeat(mine, np.diff(observers.indptr)[mine])
        pairs = np.sort((owner * len(sparse_xyz) + points)[shared[owner] >= _SHARED_MIN])  # by candidate, point
        pairs = pairs[np.r_[True, pairs[1:] != pairs[:-1]]]  # once each (np.unique's hashing is slower)
        owner, points = np.divmod(pairs, len(sparse_xyz))
        first = np.searchsorted(owner, candidates)  # each candidate's shared points, ids ascending
        sample = np.arange(len(owner)) - first[np.searchsorted(candidates, owner)] < _ANGLE_SAMPLE
        points, owner = points[sample], owner[sample]
        sizes = np.diff(np.searchsorted(owner, np.append(candidates, len(frame_ids))))
        xyz = sparse_xyz[points]
        a, b = xyz - centres[k], xyz - centres[owner]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        angles = np.arccos(np.clip((a * b).sum(1) / (na * nb), -1, 1))
        angle = np.degrees(_group_medians(angles, sizes))
        scale = np.abs(np.log(_group_medians(na, sizes) / _group_medians(nb, sizes)))
        scores = shared[candidates] * np.minimum(angle / min_angle_deg, 1.0) ** 2 * np.exp(-4.0 * scale)
        out[f] = [frame_ids[c] for c in candidates[np.argsort(scores)[::-1][:count]]]
    return out


def footprint_overlap(a: Pose, b: Pose, camera: Camera, height_m: float) -> float:
    """The share of ``a``'s ground footprint that ``b``'s covers, both looking down from ``height_m`` above the
    ground: their offset along ``a``'s image axes against the footprint's sides."""
    dx, dy, _ = a.R @ (b.center - a.center)
    side_x, side_y = height_m * camera.width / camera.fx, height_m * camera.height / camera.fy
    return max(0.0, 1 - abs(dx) / side_x) * max(0.0, 1 - abs(dy) / side_y)


def reference_views(
    frame_ids: list[str], poses: dict[str, Pose], camera: Camera, heights_m: dict[str, float], min_overlap: float
) -> list[str]:
    """The views whose depth maps are computed: in flight order, the views thinned so that each kept view's
    footprint overlaps the last kept one's by at least ``min_overlap`` (the view before the first that would not);
    every view where ``min_overlap`` >= 1. Flight lines and altitudes follow one another, so a new line starts
    with a kept view."""
    if min_overlap >= 1 or len(frame_ids) < 3:
        return list(frame_ids)
    kept, previous = [frame_ids[0]], frame_ids[0]
    for f in frame_ids[1:]:
        last = kept[-1]
        if footprint_overlap(poses[last], poses[f], camera, heights_m[last]) < min_overlap:
            if previous != last:
                kept.append(previous)
            if footprint_overlap(poses[kept[-1]], poses[f], camera, heights_m[kept[-1]]) < min_overlap:
                kept.append(f)
        previous = f
    if kept[-1] != frame_ids[-1]:
        kept.append(frame_ids[-1])
    return kept


def view_heights(frame_ids, poses: dict[str, Pose], camera: Camera, sparse_xyz, seen) -> dict[str, float]:
    """Per view the median depth of the sparse points it sees (its height above the ground, looking down)."""
    heights = {}
    for f in frame_ids:
        ids = seen.get(f, [])
        z = project(sparse_xyz[ids], poses[f], camera)[1] if len(ids) else np.zeros(0)
        heights[f] = float(np.median(z[z > 0])) if (z > 0).any() else np.inf
    return heights


def _ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The indices of every range [start, end), concatenated."""
    sizes = ends - starts
    return np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes - starts, sizes)


def _group_medians(values: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """np.median of each of the consecutive groups of ``sizes`` values (none empty, none NaN), as np.median
    computes it: the groups sorted as the rows of a table (padded at the end), faster than one argsort."""
    rows = np.arange(len(sizes))
    table = np.full((len(sizes), sizes.max()), np.inf)
    table[np.repeat(rows, sizes), _ranges(np.zeros_like(sizes), sizes)] = values
    table.sort(axis=1)
    upper, lower = table[rows, sizes // 2], table[rows, (sizes - 1) // 2]
    return np.where(sizes % 2 == 1, upper, (lower + upper) / 2)


# --------------------------------------------------------------------------- pair stereo
def _sgbm(left: np.ndarray, right: np.ndarray, min_disp: int, num_disp: int, block: int) -> np.ndarray:
    matcher = cv2.StereoSGBM_create(
        minDisparity=min_disp,
        numDisparities=num_disp,
        blockSize=block,
        P1=8 * block * block,
        P2=32 * block * block,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    raw = matcher.compute(left, right).astype(np.float32) / 16.0
    raw[raw < min_disp] = np.nan
    return raw


def refine_subpixel(
    left: np.ndarray, right: np.ndarray, disp: np.ndarray, window: int = 7, iterations: int = 3
) -> np.ndarray:
    """Lucas-Kanade refinement of disparities along x: SGBM's sub-pixel interpolation locks onto
    whole pixels (a true 80.25 px reads 80.06), which is a depth bias of several cm at survey altitude.
    Each step solves min sum_window (L(x) - R(x - d - delta))^2 linearised in delta."""
    L, R = left.astype(np.float32), right.astype(np.float32)
    grad = cv2.Sobel(R, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    rows, cols = np.indices(L.shape, dtype=np.float32)
    d = np.where(np.isfinite(disp), disp, 0).astype(np.float32)
    for _ in range(iterations):
        warped = cv2.remap(R, cols - d, rows, cv2.INTER_LINEAR)
        gx = cv2.remap(grad, cols - d, rows, cv2.INTER_LINEAR)
        err = L - warped
        num = cv2.boxFilter(err * gx, -1, (window, window), normalize=False)
        den = cv2.boxFilter(gx * gx, -1, (window, window), normalize=False)
        step = np.clip(num / np.maximum(den, 1e-3), -0.5, 0.5)  # R(x - d - delta) ~ warped - delta * gx
        d = d - step
    return np.where(np.isfinite(disp), d, np.nan)


def pair_points(
    camera: Camera,
    pose_r: Pose,
    pose_n: Pose,
    image_r: np.ndarray,
    image_n: np.ndarray,
    depth_range: tuple[float, float],
    settings: MvsSettings,
) -> np.ndarray:
    """World points (M, 3) matched between reference and neighbour by rectified SGBM."""
    K, D, size = camera.K, np.asarray(camera.dist, np.float64), camera.size
    R_rel = pose_n.R @ pose_r.R.T
    t_rel = (pose_n.t - R_rel @ pose_r.t).reshape(3, 1)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(K, D, K, D, size, R_rel, t_rel, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    horizontal = abs(P2[0, 3]) >= abs(P2[1, 3])
    shift = P2[0, 3] if horizontal else P2[1, 3]
    focal, baseline = P1[0, 0], abs(shift) / P1[0, 0]
    rect = []
    for image, R, P in ((image_r, R1, P1), (image_n, R2, P2)):
        mx, my = cv2.initUndistortRectifyMap(K, D, R, P, size, cv2.CV_32FC1)
        warped = cv2.remap(image, mx, my, cv2.INTER_LINEAR)
        warped = warped if horizontal else warped.T
        rect.append(np.ascontiguousarray(warped[:, ::-1] if shift > 0 else warped))
    # SGBM wants the second camera on the right: transposing/flipping makes it so; undone below.
    d_min = focal * baseline / depth_range[1]
    d_max = focal * baseline / depth_range[0]
    min_disp = max(int(np.floor(d_min)) - 2, 0)
    num_disp = int(np.ceil((d_max - min_disp + 2) / 16.0)) * 16
    num_disp = min(num_disp, settings.max_disparities)
    if min_disp + num_disp >= rect[0].shape[1] - settings.block_size:
        return np.zeros((0, 3))  # baseline too long for this image: nothing left to match
    disp = refine_subpixel(rect[0], rect[1], _sgbm(rect[0], rect[1], min_disp, num_disp, settings.block_size))
    if shift > 0:
        disp = -disp[:, ::-1]
    if not horizontal:
        disp = disp.T
    ok = np.isfinite(disp)
    points = cv2.reprojectImageTo3D(np.where(ok, disp, 0).astype(np.float32), Q)[ok].astype(np.float64)
    points_r = points @ R1  # rectified camera -> reference camera (R1 rotates reference into rectified)
    return (points_r - pose_r.t) @ pose_r.R  # -> world


def depth_map(camera: Camera, pose: Pose, point_sets: list[np.ndarray], tolerance: float) -> np.ndarray:
    """The reference view's depth (0 = none) from each pair's points; pairs that disagree cancel."""
    maps = []
    for points in point_sets:
        uv, z = project(points, pose, camera)
        inside = np.isfinite(uv[:, 0])
        zmap, _ = zbuffer(uv[inside], z[inside], camera)
        maps.append(np.where(np.isfinite(zmap), zmap, np.nan).astype(np.float32))
    if not maps:
        return np.zeros(camera.size[::-1], np.float32)
    stack = np.stack(maps)
    found = np.isfinite(stack)
    count = found.sum(0)
    mean = np.where(found, stack, 0).sum(0) / np.maximum(count, 1)
    spread = np.where(found, stack, -np.inf).max(0) - np.where(found, stack, np.inf).min(0)
    agree = (count > 0) & ~(spread > tolerance * mean)
    return np.where(agree, mean, 0).astype(np.float32)


# --------------------------------------------------------------------------- the whole scene
STEREO_FIELDS = ("stereo_neighbours", "depth_tolerance", "min_angle_deg", "scale", "block_size", "max_disparities")


class DepthCache:
    """Per-view depth maps on disk, keyed by what they depend on."""

    def __init__(self, root: Path, camera: Camera, settings: MvsSettings):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        stereo = {k: v for k, v in asdict(settings).items() if k in STEREO_FIELDS}  # fusion settings reuse maps
        self.common = json.dumps([camera.to_dict(), stereo], sort_keys=True, default=float)

    def path(self, frame_id: str, pose: Pose, neighbours: list[str], neighbour_poses: list[Pose]) -> Path:
        key = json.dumps(
            [
                self.common,
                pose.matrix().round(9).tolist(),
                neighbours,
                [p.matrix().round(9).tolist() for p in neighbour_poses],
            ]
        )
        return self.root / f"{frame_id}-{hashlib.sha1(key.encode()).hexdigest()[:12]}.npy"


def _depth_range(camera: Camera, pose: Pose, sparse_xyz: np.ndarray) -> tuple[float, float]:
    _, z = project(sparse_xyz, pose, camera)
    z = z[z > 0]
    lo, hi = np.percentile(z, [1, 99])
    return 0.8 * lo, 1.2 * hi


def compute_depth_maps(
    frame_ids,
    images: dict[str, str],
    camera: Camera,
    poses: dict[str, Pose],
    sparse_xyz: np.ndarray,
    seen: dict[str, np.ndarray],
    neighbours: dict[str, list[str]],
    cache: DepthCache,
    settings: MvsSettings,
    threads: int = 2,
) -> dict[str, Path]:
    """Depth map files of every frame (computed in parallel where not cached)."""
    cam = camera.scaled(settings.scale)
    paths, todo = {}, []
    for f in frame_ids:
        stereo = neighbours[f][: settings.stereo_neighbours]
        paths[f] = cache.path(f, poses[f], stereo, [poses[n] for n in stereo])
        if not paths[f].exists():
            todo.append(f)
    log.info("depth maps: %d views, %d cached, %d to compute", len(frame_ids), len(frame_ids) - len(todo), len(todo))
    progress = Progress("depth maps", len(todo), log)

    def load(f):
        image = cv2.cvtColor(read_image(images[f]), cv2.COLOR_RGB2GRAY)
        return image if settings.scale == 1.0 else cv2.resize(image, cam.size, interpolation=cv2.INTER_AREA)

    def one(f):
        ref = load(f)
        depth_range = _depth_range(cam, poses[f], sparse_xyz[seen[f]]) if len(seen.get(f, [])) else None
        sets = (
            []
            if depth_range is None
            else [
                pair_points(cam, poses[f], poses[n], ref, load(n), depth_range, settings)
                for n in neighbours[f][: settings.stereo_neighbours]
            ]
        )
        write_npy(paths[f], depth_map(cam, poses[f], sets, settings.depth_tolerance))

    # Forked processes, not threads: the numba kernels and the Python between OpenCV's calls hold the GIL, so
    # two threads kept 1.5 cores busy.
    for _ in map_frames(one, todo, threads):
        progress.step()
    return paths


def consistent_points(
    frame_id: str, camera: Camera, poses: dict[str, Pose], depth_of, others: list[str], settings: MvsSettings
) -> np.ndarray:
    """World points of ``frame_id``'s depth map confirmed by ``min_consistent`` of ``others``."""
    depth = depth_of(frame_id)
    s = settings.fusion_stride
    sub = depth[::s, ::s]
    rows, cols = np.nonzero(sub > 0)
    if len(rows) == 0:
        return np.zeros((0, 3))
    xy = camera.normalized_grid()[rows * s, cols * s]
    points = unproject_normalized(xy, sub[rows, cols].astype(np.float64), poses[frame_id])
    agree = np.zeros(len(points), np.int32)
    for other in others:
        d_other = depth_of(other)
        uv_o, z_o = project(points, poses[other], camera)
        r = np.rint(uv_o[:, 1])
        c = np.rint(uv_o[:, 0])
        inside = np.isfinite(r) & (r >= 0) & (r < d_other.shape[0]) & (c >= 0) & (c < d_other.shape[1])
        found = np.zeros(len(points))
        found[inside] = d_other[r[inside].astype(int), c[inside].astype(int)]
        agree += (found > 0) & (np.abs(found - z_o) <= settings.depth_tolerance * z_o)
    return points[agree >= settings.min_consistent]


def _frame_voxels(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One frame's samples reduced to a mean and a count per voxel (fusion's memory grows with voxels x views
    instead of pixels), with the voxel key of each mean, sorted by it: the key voxel_mean gives the mean."""
    _, inverse, counts = np.unique(voxel_keys(points, voxel_m), return_inverse=True, return_counts=True)
    means = np.stack([np.bincount(inverse, points[:, a], len(counts)) for a in range(3)], axis=1)
    means = means / np.maximum(counts, 1)[:, None]  # not in place: a frame without points gives int zeros
    keys = voxel_keys(means, voxel_m)
    order = np.argsort(keys, kind="stable")
    return keys[order], means[order], counts[order].astype(np.int32)


def fuse_voxels(keys, means, counts, frame_ids, voxel_m: float, min_views: int, strip: int = FUSION_STRIP):
    """voxel_mean over every frame's (keys, means, counts) (each sorted by key; ``frame_ids`` their frames, in
    order), one strip of keys at a time: (xyz, Visibility), the same as one voxel_mean over all of them (voxels
    in key order, each voxel's samples summed in frame order), at the memory of a strip."""
    total = sum(len(k) for k in keys)
    strips = -(-total // strip)
    sample = np.sort(np.concatenate([k[::64] for k in keys]))  # strip bounds: quantiles of every 64th key
    bounds = np.unique(sample[(np.arange(1, strips) * len(sample)) // strips])
    edges = [None, *bounds, None]
    parts, progress = [], Progress("fusion strips", len(edges) - 1, log)
    for lo, hi in zip(edges[:-1], edges[1:]):
        cut = [
            (0 if lo is None else np.searchsorted(k, lo), len(k) if hi is None else np.searchsorted(k, hi))
            for k in keys
        ]
        xyz, visibility, _ = voxel_mean(
            np.concatenate([m[a:b] for m, (a, b) in zip(means, cut)]),
            np.concatenate([np.full(b - a, i, np.int32) for i, (a, b) in enumerate(cut)]),
            voxel_m,
            np.asarray(frame_ids),
            min_views,
            weights=np.concatenate([c[a:b] for c, (a, b) in zip(counts, cut)]),
        )
        parts.append((xyz, visibility))
        progress.step()
    return np.concatenate([x for x, _ in parts]), Visibility.concatenate([v for _, v in parts])


_FUSION_CACHE = 8  # depth maps a fusion worker keeps: a frame and its neighbours (docs/decisions/0005-array-steps.md)
FUSION_FIELDS = ("fusion_stride", "depth_tolerance", "min_consistent", "voxel_m")
_MMAP_BYTES = 1 << 20  # frame voxel files at least this large are memory-mapped, not read


class FrameVoxels:
    """Each frame's voxels (keys, means, counts: _frame_voxels) in files, keyed by the depth maps and fusion
    settings they come from: fusion holds a strip of voxel-views at a time, not every frame's (36 B each: a
    SegFly-sized scene has billions), and a rerun after an interruption reuses the frames done."""

    def __init__(self, root: Path, settings: MvsSettings):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.common = json.dumps({k: v for k, v in asdict(settings).items() if k in FUSION_FIELDS}, sort_keys=True)

    def stem(self, frame_id: str, depth_paths: dict[str, Path], others: list[str]) -> Path:
        key = json.dumps([self.common, Path(depth_paths[frame_id]).name, [Path(depth_paths[o]).name for o in others]])
        return self.root / f"{frame_id}-{hashlib.sha1(key.encode()).hexdigest()[:12]}"

    @staticmethod
    def save(stem: Path, keys: np.ndarray, means: np.ndarray, counts: np.ndarray) -> None:
        for name, values in (("means", means), ("counts", counts), ("keys", keys)):  # keys last: they mark it done
            write_npy(stem.with_name(f"{stem.name}.{name}.npy"), values)

    @staticmethod
    def done(stem: Path) -> bool:
        return stem.with_name(f"{stem.name}.keys.npy").exists()

    @staticmethod
    def load(stem: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        def one(name):
            path = stem.with_name(f"{stem.name}.{name}.npy")
            return np.load(path, mmap_mode="r" if path.stat().st_size >= _MMAP_BYTES else None)

        return one("keys"), one("means"), one("counts")

    def clear(self) -> None:
        for path in self.root.glob("*.npy"):
            path.unlink()


def fuse(
    frame_ids,
    camera: Camera,
    poses: dict[str, Pose],
    depth_paths: dict[str, Path],
    neighbours: dict[str, list[str]],
    settings: MvsSettings,
    voxels_dir: Path,
    threads: int = 1,
):
    """(xyz, Visibility) of the fused cloud: each frame's consistent depths found on ``threads`` and
    reduced to voxels in ``voxels_dir`` (removed once fused), then fused a strip at a time from there."""
    cam = camera.scaled(settings.scale)
    store = FrameVoxels(voxels_dir, settings)
    others = {f: neighbours[f][: settings.consistency_neighbours] for f in frame_ids}
    stems = {f: store.stem(f, depth_paths, others[f]) for f in frame_ids}
    todo = [f for f in frame_ids if not store.done(stems[f])]
    log.info("fusion: %d views, %d done before, %d to check", len(frame_ids), len(frame_ids) - len(todo), len(todo))
    cache: dict[str, np.ndarray] = {}

    def depth_of(f):
        if f not in cache:
            if len(cache) >= _FUSION_CACHE:
                cache.pop(next(iter(cache)))
            cache[f] = np.load(depth_paths[f])
        return cache[f]

    def voxels_of(f):  # each worker holds its own cache of the depth maps it reads
        kept = consistent_points(f, cam, poses, depth_of, others[f], settings)
        store.save(stems[f], *_frame_voxels(kept, settings.voxel_m))

    progress = Progress("fusion", len(todo), log)
    for _ in map_frames(voxels_of, todo, threads):
        progress.step()
    cache.clear()
    loaded = [store.load(stems[f]) for f in frame_ids]
    keys, means, counts = ([frame[a] for frame in loaded] for a in range(3))
    samples = int(sum(int(c.sum()) for c in counts))
    xyz, visibility = fuse_voxels(keys, means, counts, frame_ids, settings.voxel_m, settings.min_views)
    del loaded, keys, means, counts  # the mapped files, before they go
    store.clear()
    log.info(
        "fused cloud: %d points (voxel %.2f m, from >= %d views) from %d consistent depths",
        len(xyz),
        settings.voxel_m,
        settings.min_views,
        samples,
    )
    return xyz, visibility
