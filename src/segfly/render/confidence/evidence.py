"""The evidence of a rendered pseudo label's confidence: what the chain knows about each pixel.

What the chain knows about a pixel, in two parts:

* its point (kept per point in the semantic cloud by lifting, :func:`point_evidence`): the number of
  source views that voted for it (``votes``), the vote margin (top minus second count over all votes,
  ``vote_margin``), for a point without votes the distance to the nearest voted point it took its
  class from (``knn_m``, 0 when voted), and the share of its ``denoise_k`` nearest points holding its
  final class (``agreement``);
* its rendering (:func:`pixel_evidence`, from ``render_labels(..., trace=...)``): the stage that
  labelled it (:data:`STAGES`), its distance in pixels to the nearest projected pixel (``source_px``:
  0 where projected, the fill distance elsewhere; its point's evidence is that projected pixel's),
  the distance to the nearest class boundary of the label map (``edge_px``) and the depth step to
  its 3x3 neighbours (``depth_step_m``).

The features are read by the model (segfly.render.confidence.model) and binned into strata
(segfly.render.confidence.strata).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from segfly.base.jit import njit
from segfly.labels.lift import denoise_neighbours, point_tree, vote_decisions
from segfly.render.semantic import CHANGED_BY_KNN, FILLED, PROJECTED, SPLATTED

STAGES = {
    0: "none",
    PROJECTED: "projected",
    SPLATTED: "splatted",
    FILLED: "depth-guided fill",
    CHANGED_BY_KNN: "final kNN",
}
POINT_FEATURES = ("votes", "vote_margin", "knn_m", "agreement")
PIXEL_FEATURES = ("stage", "source_px", "edge_px", "depth_step_m")
EDGE_CLIP_PX = 32.0  # distances beyond this all fall in the last bin


# --- point evidence, kept in the semantic cloud ---


def point_evidence(
    points: np.ndarray, votes: np.ndarray, labels: np.ndarray, denoise_k: int = 8, neighbours: dict | None = None
) -> dict:
    """Per point: ``votes`` (uint16), ``vote_margin``, ``knn_m`` and ``agreement`` (float32), see the module doc.

    ``votes`` are lifting's (N, C) vote counts, ``labels`` its final class per point; ``neighbours`` the kNN
    queries lifting made (segfly.labels.lift.labels_from_votes), which spare the same queries here.
    """
    neighbours = neighbours or {}
    total = votes.sum(axis=1, dtype=np.int64)
    voted = total > 0
    _, top, second = vote_decisions(votes, np.zeros(votes.shape[1]))
    margin = (top.astype(np.float32) - second) / np.maximum(total, 1)
    knn_m = np.zeros(len(points), np.float32)
    if voted.any() and (~voted).any():
        fill_m = neighbours.get("fill_m")
        knn_m[~voted] = fill_m if fill_m is not None else point_tree(points[voted]).query(points[~voted], k=1)[0]
    k = min(max(denoise_k, 2), len(points))
    nn = neighbours.get("denoise_nn")
    if nn is None or nn.shape[1] != k:
        nn = denoise_neighbours(points, k)
    agreement = (labels[nn] == labels[:, None]).mean(axis=1)
    return {
        "votes": np.minimum(total, np.iinfo(np.uint16).max).astype(np.uint16),
        "vote_margin": margin.astype(np.float32),
        "knn_m": knn_m,
        "agreement": agreement.astype(np.float32),
    }


# --- pixel evidence, from the renderer's trace ---

# Frames above this get their distance features on 2x2 blocks: per pixel they cost a demo frame (1000x750) more
# of its render time than issue 16's budget of a fifth
# (docs/decisions/0016-confidence-from-all-evidence-on-2x2-blocks.md). The demo's frames, on which the table is
# fitted, and full-size ones then share the blocks. Tiny test frames stay per pixel.
FULL_RESOLUTION_PX = 250_000


@dataclass
class PixelEvidence:
    """A rendered frame's per-pixel features (see the module doc). ``stage`` is per pixel; the others per block
    of ``step`` x ``step`` pixels (1: per pixel), in pixels of the frame. ``point`` indexes the points as
    rendered (tile order where a tile index was used), -1 where no point stands behind the pixel."""

    stage: np.ndarray  # (H, W) uint8, STAGES
    source_px: np.ndarray  # (H / step, W / step) float32
    edge_px: np.ndarray  # float32
    depth_step_m: np.ndarray  # float32
    point: np.ndarray  # int32
    step: int = 1

    def at(self, flat: np.ndarray) -> dict:
        """The features of the pixels ``flat`` (indices into the raveled frame), by name."""
        i, j = np.divmod(flat, self.stage.shape[1])
        block = (i // self.step, j // self.step)
        return {
            "stage": self.stage.ravel()[flat],
            "source_px": self.source_px[block],
            "edge_px": self.edge_px[block],
            "depth_step_m": self.depth_step_m[block],
            "point": self.point[block],
        }


@njit(cache=True, inline="always")
def _finite_or_zero(z):
    return z if z < np.inf else np.float32(0)


@njit(cache=True, inline="always")
def _differs(c, other):
    return (other != 0) & (other != c)


@njit(cache=True)
def _block_points_and_depths(index, zmap, step):
    """Per block of ``step`` (1 or 2) x ``step`` pixels: the point of its first projected pixel in raster order
    (-1: none), its least and largest finite depth. Row by row in branch-free loops (one per quantity, so that
    they vectorise): the frame's mix of projected and filled pixels is too irregular for branches to predict."""
    h, w = zmap.shape
    bh, bw = (h + step - 1) // step, (w + step - 1) // step
    point = np.full((bh, bw), -1, np.int32)
    low = np.full((bh, bw), 1e6, np.float32)
    high = np.zeros((bh, bw), np.float32)
    pairs = w // 2 if step == 2 else 0  # blocks with two pixels in a row (an odd last column stands alone)
    for i in range(h):
        ix, z = index[i], zmap[i]
        point_b, low_b, high_b = point[i // step], low[i // step], high[i // step]
        for b in range(pairs):
            p, left, right = point_b[b], ix[2 * b], ix[2 * b + 1]
            point_b[b] = p if p >= 0 else (left if left >= 0 else right)
        for b in range(pairs):
            low_b[b] = min(low_b[b], min(z[2 * b], z[2 * b + 1]))
        for b in range(pairs):
            high_b[b] = max(high_b[b], max(_finite_or_zero(z[2 * b]), _finite_or_zero(z[2 * b + 1])))
        if step == 1:
            for j in range(w):
                point_b[j] = ix[j]
            for j in range(w):
                low_b[j] = min(low_b[j], z[j])
            for j in range(w):
                high_b[j] = _finite_or_zero(z[j])
        elif w % 2:
            p = point_b[bw - 1]
            point_b[bw - 1] = p if p >= 0 else ix[w - 1]
            low_b[bw - 1] = min(low_b[bw - 1], z[w - 1])
            high_b[bw - 1] = max(high_b[bw - 1], _finite_or_zero(z[w - 1]))
    return point, low, high


@njit(cache=True)
def _block_boundaries(labels, step):
    """Per block, whether a pixel of it sits on a class boundary: labelled, with a labelled 4-neighbour of
    another class. The frame's inner columns in one loop without index clamps, so that it vectorises."""
    h, w = labels.shape
    edge = np.zeros(((h + step - 1) // step, (w + step - 1) // step), np.uint8)
    on_edge = np.empty(w, np.uint8)
    for i in range(h):
        row, above, below = labels[i], labels[max(i - 1, 0)], labels[min(i + 1, h - 1)]  # border rows: themselves
        for j in range(1, w - 1):
            c = row[j]
            on_edge[j] = (c != 0) & (
                _differs(c, row[j - 1]) | _differs(c, row[j + 1]) | _differs(c, above[j]) | _differs(c, below[j])
            )
        for j in (0, w - 1):  # (the same column twice in a one-column frame)
            c = row[j]
            on_edge[j] = (c != 0) & (
                _differs(c, row[max(j - 1, 0)])
                | _differs(c, row[min(j + 1, w - 1)])
                | _differs(c, above[j])
                | _differs(c, below[j])
            )
        edge_b = edge[i // step]
        if step == 1:
            for j in range(w):
                edge_b[j] |= on_edge[j]
            continue
        for b in range(w // 2):
            edge_b[b] |= on_edge[2 * b] | on_edge[2 * b + 1]
        if w % 2:
            edge_b[w // 2] |= on_edge[w - 1]
    return edge


@njit(cache=True)
def _point_of_nearest(unprojected, nearest, first_point):
    """Each block's point: that of the projected block OpenCV's distance transform names nearest (its label)."""
    point_of_label = np.full(unprojected.size + 1, -1, np.int32)
    for i in range(unprojected.shape[0]):
        for j in range(unprojected.shape[1]):
            if unprojected[i, j] == 0:
                point_of_label[nearest[i, j]] = first_point[i, j]
    out = np.empty(nearest.shape, np.int32)
    for i in range(nearest.shape[0]):
        for j in range(nearest.shape[1]):
            out[i, j] = point_of_label[nearest[i, j]]
    return out


def pixel_evidence(trace: dict, labels: np.ndarray, zmap: np.ndarray) -> PixelEvidence:
    """The features of every pixel of a frame rendered with ``render_labels(..., trace=trace)``: distances by
    OpenCV's distance transforms over blocks (single pixels up to :data:`FULL_RESOLUTION_PX`)."""
    step = 1 if labels.size <= FULL_RESOLUTION_PX else 2
    first_point, low, high = _block_points_and_depths(trace["index"], zmap, step)
    edge = _block_boundaries(labels, step)
    unprojected, no_edge = (first_point < 0).view(np.uint8), (edge == 0).view(np.uint8)
    if not unprojected.all():
        # Each block's nearest projected block (its own where projected): its distance and its point.
        dist, nearest = cv2.distanceTransformWithLabels(unprojected, cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
        point = _point_of_nearest(unprojected, nearest, first_point)
    else:
        dist, point = np.full(unprojected.shape, np.inf, np.float32), np.full(unprojected.shape, -1, np.int32)
    if no_edge.all():
        edge = np.full(no_edge.shape, EDGE_CLIP_PX, np.float32)
    else:
        edge = np.minimum(step * cv2.distanceTransform(no_edge, cv2.DIST_L2, 3), EDGE_CLIP_PX)
    kernel = np.ones((3, 3), np.uint8)
    depth = np.where(high > 0, np.clip(cv2.dilate(high, kernel) - cv2.erode(low, kernel), 0, 100), 0)
    return PixelEvidence(
        trace["stage"],
        (step * dist).astype(np.float32, copy=False),
        edge.astype(np.float32, copy=False),
        depth.astype(np.float32, copy=False),
        point,
        step,
    )
