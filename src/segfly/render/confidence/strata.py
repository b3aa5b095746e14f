"""Pixel strata of a rendered label map: what the self-check reweights its held-out sources by (``selfcheck``).

A labelled pixel's stratum is the rendering stage that labelled it (segfly.render.confidence.evidence.STAGES: projected,
splatted, depth-guided fill, final kNN) and its distance to the nearest projected pixel (the confidence's
``source_px``) in SOURCE_PX_BINS. The held-out sources and the frames between them spread differently over
these strata: sources are spread to the scene's rim at the highest altitude, where more of a frame is filled
from far away, and lower frames see the cloud at a finer pixel, so more of theirs is filled from near. Accuracy
within a stratum carries over on the synthetic scenes, the mix does not; on Brighton's few frames it did not
carry over (docs/decisions/0017-selfcheck-pooled-estimate-reweighted-beside.md), so the self-check reports the
reweighted accuracy beside its pooled estimate.
"""

from __future__ import annotations

import numpy as np

from segfly.base.jit import njit
from segfly.render.confidence.evidence import PixelEvidence

# Distance bins (pixels): v falls in bin searchsorted(SOURCE_PX_BINS, v, side="right"), as the confidence model bins;
# 0 (the pixel itself projected) in the first.
SOURCE_PX_BINS = np.array([0.5, 1.5, 2.5, 4.0, 6.0, 10.0, 16.0, 25.0, 40.0, 64.0], np.float32)
STRATUM_BINS = len(SOURCE_PX_BINS) + 1
STRATA = 4 * STRATUM_BINS  # stages 1-4 times the distance bins


@njit(cache=True)
def _block_strata(source_px, edges):
    """Per block, its distance bin minus ``bins`` (see block_strata)."""
    bins = edges.shape[0] + 1
    out = np.empty(source_px.shape, np.int64)
    for bi in range(source_px.shape[0]):
        for bj in range(source_px.shape[1]):
            d, b = source_px[bi, bj], 0
            while b < edges.shape[0] and d >= edges[b]:
                b += 1
            out[bi, bj] = b - bins
    return out


def block_strata(evidence: PixelEvidence) -> np.ndarray:
    """Each block's stratum offset: a stage-s pixel of block (i, j) is in stratum ``s * bins + out[i, j]``, that
    is ``(s - 1) * bins`` plus its distance bin (bins: STRATUM_BINS)."""
    return _block_strata(evidence.source_px, SOURCE_PX_BINS)


@njit(cache=True)
def _strata_kernel(stage, offsets, step, bins, mask):
    """Per-stratum pixel counts of the labelled pixels (stage > 0) where ``mask`` holds (a 1x1 mask: all)."""
    counts = np.zeros(4 * bins, np.int64)
    every = mask.shape[0] == 1 and mask.shape[1] == 1
    block_of = np.arange(stage.shape[1]) // step  # a column's block, looked up: no division per pixel
    for i in range(stage.shape[0]):
        row = offsets[i // step]
        for j in range(stage.shape[1]):
            s = stage[i, j]
            if s != 0 and (every or mask[i, j]):
                counts[s * bins + row[block_of[j]]] += 1
    return counts


def stratum_counts(evidence: PixelEvidence, mask: np.ndarray | None = None) -> np.ndarray:
    """Labelled pixels per stratum (STRATA int64 counts) of a rendered frame, of those in ``mask`` if given."""
    where = np.ones((1, 1), np.bool_) if mask is None else np.ascontiguousarray(mask, np.bool_)
    return _strata_kernel(evidence.stage, block_strata(evidence), evidence.step, STRATUM_BINS, where)


def strata_rows(frame_id: str, counts: np.ndarray) -> list[dict]:
    """A frame's non-empty strata as table rows (frame_id, stratum, pixels): the render rule's strata.parquet."""
    return [{"frame_id": frame_id, "stratum": int(s), "pixels": int(counts[s])} for s in np.flatnonzero(counts)]


def stratified_accuracy(right: np.ndarray, pixels: np.ndarray, weights: np.ndarray) -> float:
    """Accuracy of a population whose pixels spread over the strata as ``weights`` do, from a sample's correct
    and scored pixels per stratum. A stratum the sample has no pixel of takes the sample's pooled accuracy."""
    right, pixels, weights = (np.asarray(a, np.float64) for a in (right, pixels, weights))
    if pixels.sum() == 0 or weights.sum() == 0:
        return float("nan")
    pooled = right.sum() / pixels.sum()
    within = np.divide(right, pixels, out=np.full(len(pixels), pooled), where=pixels > 0)
    return float((weights * within).sum() / weights.sum())
