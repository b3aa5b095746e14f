"""The paper's four-stage semantic rendering of a labelled point cloud into one view (section 3.3):

1. projection with full distortion and a per-pixel z-buffer keeping the nearest point;
2. occlusion filtering: a labelled pixel is dropped when a pixel of another class within a
   k x k window is nearer by more than tau;
3. splatting: each surviving pixel becomes a disk of radius r, drawn back to front so nearer
   labels win;
4. depth-guided fill: an unlabelled pixel takes the label of the nearest-to-camera of its k
   nearest labelled pixels; then a depth-agnostic kNN majority over all labelled pixels.

Pixels with no labelled pixel within ``max_fill_px`` (FILL_SHARE of the frame's width unless set) stay 0,
outside the reconstructed scene.
Each stage can be switched off (the rendering ablation).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from segfly.base.camera import Camera, Pose
from segfly.base.jit import njit
from segfly.geometry.tiles import PointTiles
from segfly.geometry.zbuffer import label_index_zbuffer, label_zbuffer

# Stage 4 fills a hole from labelled pixels up to FILL_SHARE of the frame's width away; farther from any label
# a pixel is outside the reconstructed scene and stays 0 (a nadir survey has no sky: a hole that large is
# where the frame looks past the cloud's edge). Measured on Brighton's held-out frames and the demo
# (docs/decisions/0014-render-fill-final-k-max-fill-and-ablation-scale.md).
FILL_SHARE = 0.125
# Reference renders of a classified cloud (the labels it stands in for) stay where the cloud is: a tight fill.
REFERENCE_FILL_SHARE = 0.01
_MAJORITY_RADIUS_PX = 12  # the final kNN looks this far for a labelled pixel's k nearest labelled pixels
# A traced render's stage map: the stage that gave each pixel its final label (confidence.evidence.STAGES).
PROJECTED, SPLATTED, FILLED, CHANGED_BY_KNN = 1, 2, 3, 4
_UNTRACED_INDEX = np.zeros((0, 0), np.int32)  # the occlusion filter's index argument when nothing is traced
# The kernels compile with numpy's error model: no zero-divisor test in the integer divisions of their inner
# loops (docs/decisions/0003-render-kernels.md); every divisor here is a frame's width or size.
# Their frame-sized outputs come from the wrappers, allocated by numpy (huge pages: see zbuffer.frame_maps).
_SCRATCH: dict = {}  # the stages' frame-sized temporaries, kept for the next frame (see _scratch)


def _scratch(name: str, shape: tuple, dtype) -> np.ndarray:
    """A temporary of one stage (``name``), never returned, kept for the next frame of this size: fresh memory
    faults its pages in, and the temporaries of a 4000x3000 frame are 170 MB. Renders run one frame at a time
    per process (forked workers each keep their own)."""
    key = (name, tuple(shape), np.dtype(dtype))
    if key not in _SCRATCH:
        if len(_SCRATCH) >= 16:  # frames of many sizes in one process: keep memory bounded
            _SCRATCH.clear()
        _SCRATCH[key] = np.empty(shape, dtype)
    return _SCRATCH[key]


@dataclass(frozen=True)
class RenderSettings:
    occlusion: bool = True
    occlusion_window: int = 9
    tau_m: float = 0.2
    splat: bool = True
    splat_radius: int = 3
    fill: bool = True
    fill_k: int = 5
    final_k: int = 25
    max_fill_px: int = round(FILL_SHARE * 5472)

    @classmethod
    def for_modality(
        cls, modality: str, width: int | None = None, fill_share: float = FILL_SHARE, **overrides
    ) -> RenderSettings:
        """The paper's defaults, scaled from its image width to ``width``; ``overrides`` are taken as given.

        The paper's pixel sizes (RGB: 9x9 window, r = 3 at 5472 px; thermal: 5x5, r = 1 at 640 px)
        describe neighbourhoods on the ground, so a 1000 px RGB frame gets 3x3 and r = 1; ``max_fill_px``
        is ``fill_share`` of the width. The final kNN's k (RGB 25, thermal 15: in the paper's ranges
        7-25 and 13-15, chosen on the demo) counts pixels and is not scaled.
        """
        window, radius, k, reference = (9, 3, 25, 5472) if modality == "rgb" else (5, 1, 15, 640)
        f = 1.0 if width is None else width / reference
        base = dict(
            occlusion_window=max(3, 2 * round((window * f - 1) / 2) + 1),
            splat_radius=max(1, round(radius * f)),
            final_k=k,
            max_fill_px=max(1, round(fill_share * (reference if width is None else width))),
        )
        return cls(**{**base, **overrides})

    @classmethod
    def for_reference(cls, width: int, **overrides) -> RenderSettings:
        """RGB settings for the reference renders of a classified cloud: its labels filled no farther than
        REFERENCE_FILL_SHARE of the width (``max_fill_px`` in ``overrides`` is for the pseudo labels)."""
        overrides.pop("max_fill_px", None)
        return cls.for_modality("rgb", width, fill_share=REFERENCE_FILL_SHARE, **overrides)

    def rescaled(self, modality: str, width: int, factor: float) -> RenderSettings:
        """These settings (for frames ``width`` pixels wide) for frames ``factor`` times larger: the
        paper's pixel sizes scaled anew, whatever differs from them kept as set."""
        native = RenderSettings.for_modality(modality, width)
        explicit = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(native, f.name)
        }
        return RenderSettings.for_modality(modality, round(width * factor), **explicit)


@njit(cache=True, error_model="numpy")
def _occlusion_filter_kernel(labels, depth, window_min, window, tau, index, out):
    h, w = labels.shape
    dropped = [0 for _ in range(0)]  # typed empty list: the pixels dropped, to clear in depth (and index) after
    r = window // 2
    suspect = np.empty(w, np.bool_)
    for i in range(h):
        row_labels, row_depth, row_min = labels[i], depth[i], window_min[i]
        for j in range(w):  # branch-free over the row, so that it vectorises: few pixels need a look
            suspect[j] = (row_labels[j] != 0) & (row_min[j] < row_depth[j] - tau)
        for j in range(w):
            if not suspect[j]:
                continue  # unlabelled, or nothing in the window is nearer by more than tau
            c, limit = row_labels[j], row_depth[j] - tau
            for di in range(-r, r + 1):
                ii = i + di
                if ii < 0 or ii >= h:
                    continue
                hidden = False
                for dj in range(-r, r + 1):
                    jj = j + dj
                    if 0 <= jj < w and labels[ii, jj] != 0 and labels[ii, jj] != c and depth[ii, jj] < limit:
                        hidden = True
                        break
                if hidden:
                    out[i, j] = 0
                    dropped.append(i * w + j)
                    break
    for q in dropped:  # after the scan, which reads the depths of the pixels it drops; a mask pass costs more
        depth[q // w, q % w] = np.inf
        if index.shape[0]:
            index[q // w, q % w] = -1
    return out


@njit(cache=True, error_model="numpy")
def _stage_map(projected, splatted, filled, final, stage):
    """The stage that gave each pixel its final label, from the label maps after each stage: changed by the
    final kNN, else projected, else splatted, else filled (0: unlabeled). A projected pixel stays labelled
    through the splat, so "else splatted" is ``3 - projected - splatted``; branch-free, so that it vectorises."""
    h, w = final.shape
    for i in range(h):
        p, s, f, c = projected[i], splatted[i], filled[i], final[i]
        for j in range(w):
            earlier = np.uint8(FILLED) - np.uint8(p[j] != 0) - np.uint8(s[j] != 0)
            stage[i, j] = np.uint8(c[j] != 0) * (np.uint8(CHANGED_BY_KNN) if c[j] != f[j] else earlier)
    return stage


def _occlusion_filter(labels, depth, window, tau, index=_UNTRACED_INDEX):
    """Drop labelled pixels that a pixel of another class in the window hides (nearer by > tau); their depth
    becomes inf and their ``index`` (where given) -1, in place."""
    window_min = cv2.erode(
        depth,
        np.ones((window, window), np.uint8),
        dst=_scratch("occlusion", depth.shape, depth.dtype),
        borderType=cv2.BORDER_REPLICATE,
    )
    return _occlusion_filter_kernel(labels, depth, window_min, window, tau, index, labels.copy())


@njit(cache=True, error_model="numpy")
def _splat_kernel(labels, depth, nearest, off_i, off_j, labelled_depth, out):
    """Each pixel with a disk's nearest depth takes the label of the first labelled pixel in raster order
    holding it. The disk's offsets are taken in reverse raster order, each one overwriting where it holds the
    nearest, so that the first in raster order is written last: no search per pixel, and a row's pixels at
    one offset are a loop over contiguous rows. The overwrite is a blend by a byte mask, and a labelled
    pixel's depth (NaN where unlabelled, which equals nothing) is compared alone: a conditional byte store
    does not vectorise without AVX-512, the blend does (docs/decisions/0003-render-kernels.md)."""
    h, w = labels.shape
    for i in range(h):
        for j in range(w):
            labelled_depth[i, j] = depth[i, j] if labels[i, j] != 0 and depth[i, j] != np.inf else np.nan
    for i in range(h):
        for m in range(off_i.shape[0] - 1, -1, -1):
            y, dj = i + off_i[m], off_j[m]
            if y < 0 or y >= h:
                continue
            lo, hi = max(0, -dj), min(w, w - dj)
            source, source_z = labels[y, lo + dj : hi + dj], labelled_depth[y, lo + dj : hi + dj]
            z, row = nearest[i, lo:hi], out[i, lo:hi]
            for j in range(hi - lo):
                holds = np.uint8(source_z[j] == z[j])  # 1 or 0; -holds is 0xFF or 0
                row[j] = (source[j] & -holds) | (row[j] & (holds - np.uint8(1)))
    return out


def _splat(labels, depth, radius):
    """Disks of ``radius`` around labelled pixels; where disks overlap the nearer label wins (depth ties: the
    first pixel in raster order), as drawing them back to front would.

    The nearest depth under each disk is a min filter (OpenCV's erosion, vectorised); only the label that
    holds it is looked up per pixel. Unlabelled pixels hold depth inf, so they never hold the minimum.
    """
    off_i, off_j, _ = _disk_offsets(radius)
    raster = np.lexsort((off_j, off_i))  # the source pixels in raster order, not nearest first
    off_i, off_j = off_i[raster], off_j[raster]
    disk = np.zeros((2 * radius + 1, 2 * radius + 1), np.uint8)
    disk[off_i + radius, off_j + radius] = 1
    nearest = cv2.erode(depth, disk, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)
    labelled_depth = _scratch("splat", depth.shape, depth.dtype)
    out = _splat_kernel(labels, depth, nearest, off_i, off_j, labelled_depth, np.zeros_like(labels))
    return out, nearest


@lru_cache(maxsize=4)
def _disk_offsets(max_r: int):
    """Pixel offsets within ``max_r``, nearest first, and their squared lengths: walking them finds the k
    nearest labelled pixels (ties in raster order)."""
    d = np.arange(-max_r, max_r + 1)
    di, dj = (a.ravel() for a in np.meshgrid(d, d, indexing="ij"))
    dist2 = di * di + dj * dj
    keep = dist2 <= max_r * max_r
    order = np.lexsort((dj[keep], di[keep], dist2[keep]))  # fixed order among equal distances
    return di[keep][order].astype(np.int64), dj[keep][order].astype(np.int64), dist2[keep][order].astype(np.int64)


@njit(cache=True, error_model="numpy")
def _nearest_labelled(labels, i, j, k, off_i, off_j, out_i, out_j, start=0):
    """Up to k nearest labelled pixels of (i, j), nearest first; returns how many were found.

    ``start`` skips offsets known to be unlabelled (inside the empty disk around the pixel).
    """
    h, w = labels.shape
    n = 0
    for m in range(start, off_i.shape[0]):
        y, x = i + off_i[m], j + off_j[m]
        if 0 <= y < h and 0 <= x < w and labels[y, x] != 0:
            out_i[n], out_j[n] = y, x
            n += 1
            if n == k:
                break
    return n


_CHAMFER_SLACK = 1.03  # the 5x5 chamfer distance over the Euclidean one, at most (see _surely_outside)
_CELL = 4  # pixels a side of the cells in which _surely_outside measures
_AROUND_PX = 3  # a hole first looks this far for its k nearest labelled pixels (speckle: most find them)
_BLOCK = 16  # columns whose nearest labelled pixels the fill's search passes over at once
_MAX_SIDE = 2**15 - 2  # the fill's column maps are int16, and a squared distance fits a key's upper 32 bits


@njit(cache=True, error_model="numpy")
def _column_neighbours(labels, up, down):
    """Fills ``up`` and ``down`` (int16 maps): per pixel the labelled row at or above it in its column (-1: none)
    and the one at or below (h: none); returns per row the least squared distance to them over each block of
    _BLOCK columns. Each row's pass runs over contiguous memory and vectorises."""
    h, w = labels.shape
    nb = (w + _BLOCK - 1) // _BLOCK
    block2 = np.empty((h, nb), np.int32)
    for j in range(w):
        up[0, j] = 0 if labels[0, j] != 0 else -1
        down[h - 1, j] = h - 1 if labels[h - 1, j] != 0 else h
    for i in range(1, h):
        for j in range(w):
            up[i, j] = i if labels[i, j] != 0 else up[i - 1, j]
    for i in range(h - 2, -1, -1):
        for j in range(w):
            down[i, j] = i if labels[i, j] != 0 else down[i + 1, j]
    far = np.int64(h * h + w * w + 1)  # beyond any distance in the frame
    for i in range(h):
        for b in range(nb):
            v = far
            for j in range(b * _BLOCK, min(w, (b + 1) * _BLOCK)):
                v = min(v, _near2(up, down, i, j, far))
            block2[i, b] = v
    return block2


@njit(inline="always", cache=True, error_model="numpy")
def _near2(up, down, i, c, far):
    """The squared distance from (i, c) to the nearest labelled pixel of column c (far: none)."""
    a, b = np.int64(up[i, c]), np.int64(down[i, c])
    v = (i - a) * (i - a) if a >= 0 else far
    return min(v, (b - i) * (b - i)) if b < up.shape[0] else v


# A candidate of the fill's search: its squared distance in the upper 32 bits, its row and column below, so that keys
# sort by distance, ties in raster order, and all three come back by shifts and masks, not a division.
_KEY_SHIFT, _ROW_SHIFT = 32, 16
_COORD = (1 << _ROW_SHIFT) - 1
_PIXEL = (1 << _KEY_SHIFT) - 1


@njit(inline="always", cache=True, error_model="numpy")
def _keep_nearest(best, n, k, key):
    """Insert ``key`` (squared distance << _KEY_SHIFT | row << _ROW_SHIFT | column) into the sorted ``best[:n]``,
    k at most."""
    if n == k:
        if key >= best[k - 1]:
            return n
        m = k - 1
    else:
        m = n
        n += 1
    while m > 0 and best[m - 1] > key:
        best[m] = best[m - 1]
        m -= 1
    best[m] = key
    return n


@njit(inline="always", cache=True, error_model="numpy")
def _column_candidates(i, c, s, up, down, best, n, k, kth):
    """The labelled pixels of column c (s columns from the hole at row i) that may be among its k nearest,
    walking up and down from row i while they are within the k-th's distance; returns (n, kth)."""
    h = up.shape[0]
    r = np.int64(up[i, c])
    while r >= 0 and (i - r) * (i - r) + s * s <= kth:
        n = _keep_nearest(best, n, k, (((i - r) * (i - r) + s * s) << _KEY_SHIFT) | (r << _ROW_SHIFT) | c)
        if n == k:
            kth = best[k - 1] >> _KEY_SHIFT
        r = np.int64(up[r - 1, c]) if r > 0 and (i - r + 1) * (i - r + 1) + s * s <= kth else -1
    r = np.int64(down[i + 1, c]) if i + 1 < h else h
    while r < h and (r - i) * (r - i) + s * s <= kth:
        n = _keep_nearest(best, n, k, (((r - i) * (r - i) + s * s) << _KEY_SHIFT) | (r << _ROW_SHIFT) | c)
        if n == k:
            kth = best[k - 1] >> _KEY_SHIFT
        r = np.int64(down[r + 1, c]) if r + 1 < h and (r + 1 - i) * (r + 1 - i) + s * s <= kth else h
    return n, kth


@njit(inline="always", cache=True, error_model="numpy")
def _farthest_of(pixels, i, j):
    """The largest squared distance from (i, j) of the labelled ``pixels`` (keys' row and column): the k-th
    nearest labelled pixel of (i, j) is no farther than the farthest of any k."""
    worst = np.int64(0)
    for m in range(pixels.shape[0]):
        r, c = (pixels[m] >> _ROW_SHIFT) & _COORD, pixels[m] & _COORD
        worst = max(worst, (r - i) * (r - i) + (c - j) * (c - j))
    return worst


@njit(cache=True, error_model="numpy")
def _depth_guided_fill_kernel(labels, depth, k, max_gap2, skip, up, down, block2, near, out_l, out_d):
    """For each hole, its k nearest labelled pixels column by column outwards (to the left, then to the
    right): in a column only the labelled pixels next above and below the hole's row can
    be nearest, a column or block of columns whose nearest labelled pixel is farther than the k-th found
    is passed over, and columns farther than the k-th end the search. The k-th's distance starts bounded by
    the farthest of the k nearest of the hole to the left or above, seen from this one: in a wide hole they
    are its neighbours too, so the search looks at the few columns that hold them."""
    h, w = labels.shape
    best = np.empty(k, np.int64)
    far = np.int64(h * h + w * w + 1)  # beyond any squared distance in the frame: no bound
    left = np.empty(k, np.int64)  # the k nearest pixels of the hole to the left, if has_left
    above = np.empty((w, k), np.int64)  # per column, those of the hole above, if has_above
    has_above = np.zeros(w, np.bool_)
    near_reach2 = near[2, near.shape[1] - 1]  # the walk around a hole finds what lies this near
    left_kth2 = far  # the squared distance of the k-th nearest of the hole to the left, if has_left
    for i in range(h):
        has_left = False
        for j in range(w):
            if labels[i, j] != 0 or skip[i // _CELL, j // _CELL]:
                has_left = has_above[j] = False
                continue
            n = 0
            if not has_left or left_kth2 <= near_reach2:  # likely closed in by labels close by: look there first
                n = _nearest_around(up, i, j, k, near, best)
            if n < k:
                kth = _farthest_of(left, i, j) if has_left else far
                if has_above[j]:
                    kth = min(kth, _farthest_of(above[j], i, j))
                n, kth = _column_candidates(i, j, 0, up, down, best, 0, k, kth)
                for step in (-1, 1):  # the columns to the left, then to the right (any order finds the same k)
                    s = 1
                    while s * s <= kth:
                        c = j + step * s
                        if c < 0 or c >= w:
                            break
                        b = c // _BLOCK
                        if block2[i, b] + s * s > kth:  # nothing in the rest of this block (this way) is near enough
                            s = j - b * _BLOCK + 1 if step < 0 else (b + 1) * _BLOCK - j
                            continue
                        if _near2(up, down, i, c, far) + s * s <= kth:
                            n, kth = _column_candidates(i, c, s, up, down, best, n, k, kth)
                        s += 1
            has_left = has_above[j] = n == k
            if has_left:
                left_kth2 = best[k - 1] >> _KEY_SHIFT
                for m in range(k):
                    left[m] = above[j, m] = best[m] & _PIXEL
            if n == 0 or best[0] >> _KEY_SHIFT > max_gap2:
                continue  # outside the reconstructed scene
            pick_r, pick_c, pick_z = 0, 0, np.inf
            for m in range(n):  # foreground priority: the nearest to the camera wins, ties to the nearest
                r, c = (best[m] >> _ROW_SHIFT) & _COORD, best[m] & _COORD
                if depth[r, c] < pick_z:
                    pick_r, pick_c, pick_z = r, c, depth[r, c]
            out_l[i, j] = labels[pick_r, pick_c]
            out_d[i, j] = pick_z
    return out_l, out_d


@njit(inline="always", cache=True, error_model="numpy")
def _nearest_around(up, i, j, k, near, best):
    """The k nearest labelled pixels of hole (i, j) (into ``best`` as keys) among the offsets ``near`` ((3, M): rows,
    columns, squared lengths; nearest first, ties in raster order as the keys sort), labelled where ``up`` holds
    its own row; returns how many were found. Where it finds k they are the k nearest: every pixel nearer, or
    as near and earlier in raster order, was looked at."""
    h, w = up.shape
    n = 0
    for m in range(near.shape[1]):
        y, x = i + near[0, m], j + near[1, m]
        if 0 <= y < h and 0 <= x < w and up[y, x] == y:
            best[n] = (near[2, m] << _KEY_SHIFT) | (y << _ROW_SHIFT) | x
            n += 1
            if n == k:
                break
    return n


@lru_cache(maxsize=1)
def _near_offsets() -> np.ndarray:
    """(3, M) rows, columns and squared lengths of the offsets within _AROUND_PX of a hole, nearest first
    (not the hole itself)."""
    return np.stack(_disk_offsets(_AROUND_PX))[:, 1:].copy()


def _surely_outside(labels, max_gap):
    """Per cell of _CELL x _CELL pixels, whether all its pixels are farther than ``max_gap`` from any labelled
    one: those are not searched, the exact distance decides the rest. Measured between the cells' centres, on
    a sixteenth of the pixels: a pixel and a labelled one lie within (_CELL - 1) / sqrt(2) of their cells'
    centres, and OpenCV's 5x5 chamfer distance is within 2 % of the Euclidean one (its worst case, 1.0192x,
    along (5, 1)), so past 1.03x of the cap plus both offsets a cell is safely out."""
    h, w = labels.shape
    pad = _scratch("outside", (-(-h // _CELL) * _CELL, -(-w // _CELL) * _CELL), np.uint8)
    pad[h:], pad[:, w:] = 0, 0  # beyond the frame: no labels
    np.minimum(labels, 1, out=pad[:h, :w])
    pad[:h, :w] *= 255
    size = (pad.shape[1] // _CELL, pad.shape[0] // _CELL)
    empty = cv2.resize(pad, size, interpolation=cv2.INTER_AREA) == 0  # the mean of a cell: 0 when none labelled
    cells = cv2.distanceTransform(empty.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)  # huge where none labelled
    return cells > _CHAMFER_SLACK * (max_gap + 1 + (_CELL - 1) * np.sqrt(2)) / _CELL


def _depth_guided_fill(labels, depth, k, max_gap, in_place=False):
    """Each unlabelled pixel takes the nearest-to-camera of its k nearest labelled pixels (ties in raster
    order); one with no labelled pixel within ``max_gap`` stays 0, outside the reconstructed scene. ``in_place``
    fills ``labels`` and ``depth`` themselves: a hole reads only pixels labelled before the fill, so it may.

    The cost follows the holes (a few columns each), not a disk of max_gap^2 offsets per pixel.
    """
    if max(labels.shape) > _MAX_SIDE:
        h, w = labels.shape
        raise ValueError(f"a {w}x{h} frame: the fill takes frames up to {_MAX_SIDE} px a side")
    skip = _surely_outside(labels, max_gap)
    up, down = _scratch("fill up", labels.shape, np.int16), _scratch("fill down", labels.shape, np.int16)
    block2 = _column_neighbours(labels, up, down)
    out = (labels, depth) if in_place else (labels.copy(), depth.copy())
    _depth_guided_fill_kernel(labels, depth, k, max_gap * max_gap, skip, up, down, block2, _near_offsets(), *out)
    return out


@njit(cache=True, error_model="numpy")
def _knn_majority_kernel(labels, k, off_i, off_j, uniform, out):
    """Away from the frame's edge the k nearest are read through flat offsets, without a bounds test each."""
    h, w = labels.shape
    flat, flat_off = labels.ravel(), off_i * w + off_j
    r = max(np.abs(off_i).max(), np.abs(off_j).max())
    ci, cj = np.empty(k, np.int64), np.empty(k, np.int64)
    near = np.empty(k, labels.dtype)  # the classes of the k nearest, nearest first
    for i in range(h):
        for j in range(w):
            if labels[i, j] == 0 or uniform[i, j]:
                continue  # unlabelled, or its k nearest all share its class
            if r <= i < h - r and r <= j < w - r:
                n, base = 0, i * w + j
                for m in range(flat_off.shape[0]):
                    c = flat[base + flat_off[m]]
                    if c != 0:
                        near[n] = c
                        n += 1
                        if n == k:
                            break
            else:
                n = _nearest_labelled(labels, i, j, k, off_i, off_j, ci, cj)
                for a in range(n):
                    near[a] = labels[ci[a], cj[a]]
            best, best_count = labels[i, j], 0
            for a in range(n):  # majority; candidates come nearest first, so ties go to the nearest
                count = 0
                for b in range(n):
                    count += near[b] == near[a]
                if count > best_count:
                    best, best_count = near[a], count
                if 2 * best_count > n:
                    break  # a strict majority cannot be beaten
            out[i, j] = best
    return out


def _knn_majority(labels, k):
    """The depth-agnostic final pass: each labelled pixel takes the majority of its k nearest labelled
    pixels (itself included, within _MAJORITY_RADIUS_PX). Where the square around a pixel holding its k nearest
    offsets is all one class, the answer is that class without a search."""
    off_i, off_j, off_d2 = _disk_offsets(_MAJORITY_RADIUS_PX)
    r = int(np.ceil(np.sqrt(off_d2[min(k, len(off_d2)) - 1])))
    box = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    lo = cv2.erode(
        labels, box, dst=_scratch("knn lo", labels.shape, np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0
    )
    hi = cv2.dilate(
        labels, box, dst=_scratch("knn hi", labels.shape, np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0
    )
    uniform = np.equal(lo, hi, out=_scratch("knn uniform", labels.shape, np.bool_))
    return _knn_majority_kernel(labels, k, off_i, off_j, uniform, labels.copy())


@lru_cache(maxsize=2)
def _ones(n: int) -> np.ndarray:
    """A label of 1 for each of n points (read-only: shared by every frame of a job)."""
    ones = np.ones(n, np.uint8)
    ones.flags.writeable = False
    return ones


def render_labels(
    points: np.ndarray,
    point_labels: np.ndarray | None,
    pose: Pose,
    camera: Camera,
    settings: RenderSettings = RenderSettings(),
    tiles: PointTiles | None = None,
    trace: dict | None = None,
):
    """Label map (uint8 class ids, 0 = none) and depth map (float32, inf = none) of one view.

    With ``tiles`` (an index over ``points``) only the points under the frustum are projected.
    An empty view (no point in front of the camera inside the image) gives an all-zero label map.
    A ``trace`` dict receives what segfly.render.confidence.model needs: ``index``, the point of each pixel projected
    and kept by the occlusion filter (in tile order with ``tiles``, -1 none), and ``stage``, the stage that
    gave each pixel its final label (PROJECTED ... CHANGED_BY_KNN, 0 unlabeled).
    ``point_labels`` None renders the cloud as one class (label 1): its label passes, the occlusion filter (a nearer
    pixel of another class) and the final kNN (a majority of classes), change nothing then and are left out.
    """
    one_class = point_labels is None
    if tiles is not None:  # only the points under the frustum, read in tile order
        ranges = tiles.candidate_ranges(pose, camera)
        ordered = _ones(len(tiles.sorted_points)) if one_class else tiles.in_tile_order(point_labels)
        view = (tiles.sorted_points, ordered, pose, camera, ranges)
    else:
        view = (points, _ones(len(points)) if one_class else point_labels, pose, camera)
    if trace is not None:  # the same z-buffer, keeping each pixel's point
        labels, zmap, trace["index"] = label_index_zbuffer(*view)
    else:
        labels, zmap = label_zbuffer(*view)
    if settings.occlusion and not one_class:
        index = trace["index"] if trace is not None else _UNTRACED_INDEX
        labels = _occlusion_filter(labels, zmap, settings.occlusion_window, settings.tau_m, index)
    projected = labels  # each stage returns a new map: those after each stage are kept without a copy
    if settings.splat and settings.splat_radius > 0:
        labels, zmap = _splat(labels, zmap, settings.splat_radius)
    splatted = filled = labels
    if settings.fill:
        # in place unless traced: the maps are this render's own, and only the stage map reads them after
        filled, zmap = _depth_guided_fill(labels, zmap, settings.fill_k, settings.max_fill_px, trace is None)
        labels = filled if one_class else _knn_majority(filled, settings.final_k)
    if trace is not None:
        trace["stage"] = _stage_map(projected, splatted, filled, labels, np.empty(labels.shape, np.uint8))
    return labels, zmap


def render_depth(
    points: np.ndarray, pose: Pose, camera: Camera, settings: RenderSettings = RenderSettings(), tiles=None
) -> np.ndarray:
    """The depth map (float32, inf = none) of the cloud in one view: :func:`render_labels` of it as one class."""
    return render_labels(points, None, pose, camera, settings, tiles)[1]
