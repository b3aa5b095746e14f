"""Segmentation metrics as the SegFly paper defines them (supplement, "Benchmark Implementation Details").

Evaluation runs over the SegFly classes (``Taxonomy.segfly_classes``); pixels whose ground truth is
unlabeled (0) are ignored, and a prediction of 0 on a labelled pixel counts as wrong.

- global pixel accuracy: correctly labelled pixels / evaluated pixels;
- per-class IoU: TP / (TP + FP + FN) from the confusion matrix;
- FWmIoU: the IoUs weighted by each class's ground-truth pixel frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from segfly.base.jit import njit


@dataclass
class Scores:
    accuracy: float
    fwmiou: float
    iou: dict[int, float]  # class id -> IoU (NaN where the class is absent from truth and prediction)
    frequency: dict[int, float]  # class id -> share of evaluated ground-truth pixels
    pixels: int


def confusion(truth: np.ndarray, prediction: np.ndarray, class_ids, ignore_id: int = 0) -> np.ndarray:
    """(C + 1) x C matrix: rows = predicted class index (last row: anything else, e.g. 0), cols = true class.

    Pixels whose truth is ``ignore_id`` or outside ``class_ids`` are not counted.
    """
    truth, prediction = np.asarray(truth).ravel(), np.asarray(prediction).ravel()
    if truth.shape != prediction.shape:
        raise ValueError(f"truth and prediction differ in size: {truth.size} vs {prediction.size}")
    ids = np.asarray(class_ids, dtype=np.int64)
    index = np.full(256, len(ids), dtype=np.int64)  # id -> class index; others -> C ("other")
    index[ids] = np.arange(len(ids))
    if truth.dtype == prediction.dtype == np.uint8:  # label maps: every (predicted, true) id pair counted in one pass
        rows = (index == np.arange(len(ids) + 1)[:, None]).astype(np.int64)  # which predicted ids go to which row
        counts = rows @ _id_pairs(prediction, truth)[:, ids]
        counts[:, ids == ignore_id] = 0
        return counts
    t = index[truth.astype(np.int64)]
    keep = (t < len(ids)) & (truth != ignore_id)
    p = index[prediction.astype(np.int64)][keep]
    counts = np.bincount(p * len(ids) + t[keep], minlength=(len(ids) + 1) * len(ids))
    return counts.reshape(len(ids) + 1, len(ids))


@njit(cache=True)
def _id_pairs(prediction, truth):
    """(256, 256) counts of the pixels per (predicted id, true id): one pass over the pixels, where the general path's
    casts, lookups, mask and bincount make several (docs/decisions/0005-array-steps.md)."""
    counts = np.zeros((256, 256), np.int64)
    for i in range(truth.size):
        counts[prediction[i], truth[i]] += 1
    return counts


def scores(matrix: np.ndarray, class_ids) -> Scores:
    """Accuracy, per-class IoU and FWmIoU of a confusion matrix from :func:`confusion`."""
    matrix = np.asarray(matrix, dtype=np.float64)
    n = matrix.shape[1]
    tp = np.diag(matrix[:n])
    true_total = matrix.sum(axis=0)  # per class: TP + FN
    pred_total = matrix[:n].sum(axis=1)  # per class: TP + FP
    union = true_total + pred_total - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, tp / union, np.nan)
    pixels = true_total.sum()
    frequency = true_total / pixels if pixels else np.zeros(n)
    accuracy = tp.sum() / pixels if pixels else np.nan
    fwmiou = float(np.nansum(frequency * np.nan_to_num(iou))) if pixels else np.nan
    ids = [int(i) for i in class_ids]
    return Scores(
        float(accuracy), fwmiou, dict(zip(ids, iou.tolist())), dict(zip(ids, frequency.tolist())), int(pixels)
    )


# ---- edges: where the small classes and the errors are


EDGE_TOLERANCES_PX = (1, 3)  # a predicted edge within this many pixels of a true one matches it (and back)
EDGE_DISTANCE_BINS_PX = (1, 3, 5, 10)  # accuracy by distance to the nearest true edge: <= 1, <= 3, ..., beyond


def class_edges(labels: np.ndarray, ignore_id: int = 0) -> np.ndarray:
    """Pixels on a class boundary: labelled, with a labelled 4-neighbour of another class (the edge of the
    labelled area against ``ignore_id`` is no class boundary)."""
    labels = np.asarray(labels)
    edge = np.zeros(labels.shape, bool)
    across = (labels[:, :-1] != labels[:, 1:]) & (labels[:, :-1] != ignore_id) & (labels[:, 1:] != ignore_id)
    down = (labels[:-1] != labels[1:]) & (labels[:-1] != ignore_id) & (labels[1:] != ignore_id)
    edge[:, :-1] |= across
    edge[:, 1:] |= across
    edge[:-1] |= down
    edge[1:] |= down
    return edge


def _distance_to(mask: np.ndarray) -> np.ndarray:
    """Each pixel's Euclidean distance to the nearest pixel of ``mask`` (inf where the mask is empty)."""
    if not mask.any():
        return np.full(mask.shape, np.inf, np.float32)
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def edge_counts(truth: np.ndarray, prediction: np.ndarray, ignore_id: int = 0) -> dict[str, np.ndarray]:
    """What the boundary F-score and the accuracy by edge distance add up from, per frame (summed over frames):
    ``boundary`` (len(EDGE_TOLERANCES_PX), 4): predicted edge pixels within the tolerance of a true edge, predicted
    edge pixels, true edge pixels within the tolerance of a predicted edge, true edge pixels (predicted edges only
    where the truth is labelled); ``distance`` (len(EDGE_DISTANCE_BINS_PX) + 1, 2): correct and scored pixels by
    their distance to the nearest true edge (scored: labelled in the truth, as :func:`confusion` counts)."""
    truth, prediction = np.asarray(truth), np.asarray(prediction)
    labelled = truth != ignore_id
    true_edge = class_edges(truth, ignore_id)
    pred_edge = class_edges(prediction, ignore_id) & labelled
    to_true, to_pred = _distance_to(true_edge), _distance_to(pred_edge)
    boundary = np.array(
        [
            [(pred_edge & (to_true <= d)).sum(), pred_edge.sum(), (true_edge & (to_pred <= d)).sum(), true_edge.sum()]
            for d in EDGE_TOLERANCES_PX
        ],
        np.int64,
    )
    bins = np.searchsorted(np.asarray(EDGE_DISTANCE_BINS_PX, np.float64), to_true[labelled], side="left")
    right = (truth == prediction)[labelled]
    n = len(EDGE_DISTANCE_BINS_PX) + 1
    distance = np.stack([np.bincount(bins, right, n), np.bincount(bins, minlength=n)], axis=1).astype(np.int64)
    return {"boundary": boundary, "distance": distance}


def boundary_f(boundary: np.ndarray) -> np.ndarray:
    """Boundary F-score per tolerance from summed :func:`edge_counts` ``boundary`` rows (NaN without edges)."""
    b = np.asarray(boundary, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision, recall = b[:, 0] / b[:, 1], b[:, 2] / b[:, 3]
        return np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), np.nan)


WITHIN_PX = (1, 3, 5)  # registration checkpoints within this many pixels: the form cross-spectral results take


def within_shares(errors_px: np.ndarray) -> dict:
    """The checkpoints' count, the share within each of WITHIN_PX and the median error (inf: missed)."""
    e = np.asarray(errors_px, np.float64)
    row = dict(checkpoints=len(e))
    row.update({f"within_{px}px": float((e <= px).mean()) if len(e) else np.nan for px in WITHIN_PX})
    row["median_px"] = float(np.median(e)) if len(e) else np.nan
    return row
