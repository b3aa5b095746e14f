"""The paper's four-stage semantic rendering of a labelled point cloud into one view (section 3.3):

1. projection with full distortion and a per-pixel z-buffer keeping the nearest point;
2. occlusion filtering: a labelled pixel is dropped when a pixel of another class within a
   k x k window is nearer by more than tau;
3. splatting: each surviving pixel becomes a disk of radius r, drawn back to front so nearer
   labels win;
4. depth-guided fill: an unlabelled pixel takes the label of the nearest-to-camera of its k
   nearest labelled pixels; then a depth-agnostic kNN majority over all labelled pixels.

Pixels with no labelled pixel within ``max_fill_px`` stay 0 (outside the reconstructed scene).
Each stage can be switched off (the rendering ablation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..camera import Camera, Pose
from .zbuffer import in_frustum, zbuffer


@dataclass(frozen=True)
class RenderSettings:
    occlusion: bool = True
    occlusion_window: int = 9
    tau_m: float = 0.2
    splat: bool = True
    splat_radius: int = 3
    fill: bool = True
    fill_k: int = 5
    final_k: int = 9
    max_fill_px: int = 40

    @classmethod
    def for_modality(cls, modality: str, **overrides) -> RenderSettings:
        """The paper's defaults: 9x9 / r=3 for RGB, 5x5 / r=1 / k=13 for thermal."""
        base = {} if modality == "rgb" else dict(occlusion_window=5, splat_radius=1, final_k=13)
        return cls(**{**base, **overrides})


@njit(cache=True)
def _occlusion_filter(labels, depth, window, tau):
    h, w = labels.shape
    out = labels.copy()
    r = window // 2
    for i in range(h):
        for j in range(w):
            c = labels[i, j]
            if c == 0:
                continue
            limit = depth[i, j] - tau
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
                    break
    return out


@njit(cache=True)
def _splat(labels, depth, radius):
    h, w = labels.shape
    ii, jj = np.nonzero(labels)
    order = np.argsort(-depth[ii, jj])  # far to near: nearer labels are drawn last and win
    out_l = np.zeros_like(labels)
    out_d = np.full(depth.shape, np.inf, np.float32)
    r2 = radius * radius
    for n in order:
        i, j = ii[n], jj[n]
        c, z = labels[i, j], depth[i, j]
        for di in range(-radius, radius + 1):
            for dj in range(-radius, radius + 1):
                if di * di + dj * dj > r2:
                    continue
                y, x = i + di, j + dj
                if 0 <= y < h and 0 <= x < w:
                    out_l[y, x] = c
                    out_d[y, x] = z
    return out_l, out_d


@njit(cache=True)
def _neighbours(labels, i, j, k, max_r, cand_i, cand_j, cand_d):
    """The k nearest labelled pixels of (i, j) (Euclidean), written into cand_*; returns their count."""
    h, w = labels.shape
    found = 0
    reach = -1
    for r in range(0, max_r + 1):  # smallest square that holds k labelled pixels
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                if max(abs(di), abs(dj)) != r:
                    continue
                y, x = i + di, j + dj
                if 0 <= y < h and 0 <= x < w and labels[y, x] != 0:
                    found += 1
        if found >= k:
            reach = r
            break
    if reach < 0:
        return 0
    # the k nearest by Euclidean distance may lie up to reach * sqrt(2) away
    R = min(max_r, int(np.ceil(reach * 1.4143)))
    n = 0
    for di in range(-R, R + 1):
        for dj in range(-R, R + 1):
            y, x = i + di, j + dj
            if 0 <= y < h and 0 <= x < w and labels[y, x] != 0 and n < cand_i.shape[0]:
                cand_i[n], cand_j[n], cand_d[n] = y, x, di * di + dj * dj
                n += 1
    order = np.argsort(cand_d[:n])[:k]
    cand_i[:len(order)], cand_j[:len(order)], cand_d[:len(order)] = (cand_i[order].copy(), cand_j[order].copy(),
                                                                       cand_d[order].copy())
    return len(order)


@njit(cache=True)
def _depth_guided_fill(labels, depth, k, max_r):
    h, w = labels.shape
    out_l, out_d = labels.copy(), depth.copy()
    size = (2 * max_r + 1) ** 2
    ci, cj, cd = np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size, np.int64)
    for i in range(h):
        for j in range(w):
            if labels[i, j] != 0:
                continue
            n = _neighbours(labels, i, j, k, max_r, ci, cj, cd)
            best, best_z = -1, np.inf
            for m in range(n):  # foreground priority: the nearest to the camera wins
                z = depth[ci[m], cj[m]]
                if z < best_z:
                    best, best_z = m, z
            if best >= 0:
                out_l[i, j] = labels[ci[best], cj[best]]
                out_d[i, j] = best_z
    return out_l, out_d


@njit(cache=True)
def _knn_majority(labels, k, max_r):
    h, w = labels.shape
    out = labels.copy()
    size = (2 * max_r + 1) ** 2
    ci, cj, cd = np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size, np.int64)
    for i in range(h):
        for j in range(w):
            if labels[i, j] == 0:
                continue
            n = _neighbours(labels, i, j, k, max_r, ci, cj, cd)
            best, best_count = labels[i, j], 0
            for a in range(n):  # majority; candidates are sorted by distance, so ties go to the nearest
                c = labels[ci[a], cj[a]]
                count = 0
                for b in range(n):
                    if labels[ci[b], cj[b]] == c:
                        count += 1
                if count > best_count:
                    best, best_count = c, count
            out[i, j] = best
    return out


def render_labels(points: np.ndarray, point_labels: np.ndarray, pose: Pose, camera: Camera,
                  settings: RenderSettings = RenderSettings()):
    """Label map (uint8 class ids, 0 = none) and depth map (float32, inf = none) of one view.

    An empty view (no point in front of the camera inside the image) gives an all-zero label map.
    """
    index, uv, depth = in_frustum(points, pose, camera, margin_px=0.0)
    zmap, imap = zbuffer(uv[index], depth[index], camera)
    labels = np.zeros((camera.height, camera.width), np.uint8)
    hit = imap >= 0
    labels[hit] = point_labels[index[imap[hit]]]
    zmap = zmap.astype(np.float32)
    zmap[labels == 0] = np.inf
    if settings.occlusion:
        labels = _occlusion_filter(labels, zmap, settings.occlusion_window, settings.tau_m)
        zmap[labels == 0] = np.inf
    if settings.splat and settings.splat_radius > 0:
        labels, zmap = _splat(labels, zmap, settings.splat_radius)
    if settings.fill:
        labels, zmap = _depth_guided_fill(labels, zmap, settings.fill_k, settings.max_fill_px)
        labels = _knn_majority(labels, settings.final_k, settings.max_fill_px)
    return labels, zmap
