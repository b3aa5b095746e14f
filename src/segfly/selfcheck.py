"""Leave-one-source-out self-check: how good a scene's pseudo labels are, from its manual labels alone.

Each held-out source frame gets the labels of the other sources lifted (exactly as the lift rule lifts)
and rendered into it (as the render rule renders), and is scored against its own manual label. The
estimate pools the held-out frames' confusion matrices; its interval is a percentile bootstrap over the
held-out frames (frames resampled with replacement, their matrices summed, accuracy / FWmIoU taken).

Lifting once per held-out source would cost sources x points visibility tests. The votes are additive per
source, so every source's votes are counted once and a held-out source's are subtracted from the total:
the same vote counts lifting without that source would count, decided by the same code
(:func:`segfly.lift.labels_from_votes`: tie-break, kNN fill and denoising), hence exactly its labels.

Bias: a held-out frame loses its own votes, so points only it sees (scene borders, the ends of flight
lines) are filled by kNN and the estimate is pessimistic there; where many sources overlap, the others
see almost all of it and the estimate approaches the accuracy of a frame between sources.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from .lift import LiftSettings, labels_from_votes, vote
from .metrics import confusion, scores
from .progress import Progress
from .render.semantic import RenderSettings, render_labels
from .render.tiles import PointTiles
from .taxonomy import Taxonomy

log = logging.getLogger(__name__)

METHOD = "percentile bootstrap over held-out source frames"


@dataclass(frozen=True)
class SelfcheckSettings:
    enabled: bool = True
    max_sources: int | None = 30   # held-out sources, spread over the annotation list (None: all)
    resamples: int = 2000          # bootstrap resamples of the held-out frames
    confidence: float = 0.95       # two-sided level of the interval
    seed: int = 0                  # of the bootstrap's resampling


def source_votes(points: np.ndarray, sources: list, class_ids, settings: LiftSettings, seen=None) -> list[tuple]:
    """Each source's votes, sparse: (point index, class column, count); they sum to lifting's votes (``seen``:
    the points each source votes for, as :func:`segfly.lift.vote` takes them)."""
    per_source = []
    for k, source in enumerate(sources):
        votes = vote(points, [source], np.asarray(class_ids, np.int64), settings, None if seen is None else [seen[k]])
        rows, cols = np.nonzero(votes)
        per_source.append((rows, cols, votes[rows, cols]))
    return per_source


def leave_one_out(points: np.ndarray, sources: list, class_ids, prior: list[int], settings: LiftSettings,
                  held_out, seen=None):
    """Yield (k, labels of every point lifted from all sources but source k) for k in ``held_out``."""
    if len(sources) < 2:
        raise ValueError(f"the self-check needs at least 2 source frames, the annotation list has {len(sources)}")
    per_source = source_votes(points, sources, class_ids, settings, seen)
    total = np.zeros((len(points), len(class_ids)), np.uint16)
    for rows, cols, counts in per_source:
        total[rows, cols] += counts  # (row, col) pairs are unique within one source
    tree = cKDTree(points)
    for k in held_out:
        rows, cols, counts = per_source[k]
        votes = total.copy()
        votes[rows, cols] -= counts
        yield k, labels_from_votes(points, votes, class_ids, prior, settings, tree)[0]


def spread(n_items: int, k: int | None) -> np.ndarray:
    """Indices of ``k`` of ``n_items`` items evenly spread over them (all where k is None or >= n_items)."""
    k = n_items if k is None else min(k, n_items)
    return np.unique(np.linspace(0, n_items - 1, k).round().astype(int))


def held_out_scores(points: np.ndarray, sources: list, source_ids: list[str], modality_of: dict,
                    render: dict[str, RenderSettings], taxonomy: Taxonomy, prior: list[int], lift: LiftSettings,
                    max_sources: int | None = None, seen=None) -> tuple[pd.DataFrame, list[np.ndarray]]:
    """Per held-out source frame: accuracy, FWmIoU and pixels scored on its manual label; and its confusion."""
    ids = taxonomy.segfly_ids
    picks = spread(len(sources), max_sources)
    tiles = PointTiles(points)
    rows, matrices = [], []
    progress = Progress("self-check", len(picks), log)
    for k, labels in leave_one_out(points, sources, taxonomy.ids[1:], prior, lift, picks, seen):
        pose, camera, manual = sources[k]
        settings = render[modality_of[source_ids[k]]]
        rendered, _ = render_labels(points, labels, pose, camera, settings, tiles)
        m = confusion(taxonomy.to_segfly(manual), taxonomy.to_segfly(rendered), ids)
        s = scores(m, ids)
        rows.append({"frame_id": source_ids[k], "accuracy": s.accuracy, "fwmiou": s.fwmiou, "pixels": s.pixels})
        matrices.append(m)
        progress.step()
    return pd.DataFrame(rows), matrices


def bootstrap_interval(matrices: list[np.ndarray], ids, resamples: int = 2000, confidence: float = 0.95,
                       seed: int = 0) -> dict[str, float]:
    """Pooled accuracy / FWmIoU of the frames' confusion matrices and their percentile bootstrap interval."""
    stack = np.asarray(matrices, np.float64)
    pooled = scores(stack.sum(axis=0), ids)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(stack), size=(resamples, len(stack)))
    boot = [scores(stack[d].sum(axis=0), ids) for d in draws]
    tail = 100 * (1 - confidence) / 2
    acc_lo, acc_hi = np.nanpercentile([b.accuracy for b in boot], [tail, 100 - tail])
    fw_lo, fw_hi = np.nanpercentile([b.fwmiou for b in boot], [tail, 100 - tail])
    return {"accuracy": pooled.accuracy, "accuracy_low": float(acc_lo), "accuracy_high": float(acc_hi),
            "fwmiou": pooled.fwmiou, "fwmiou_low": float(fw_lo), "fwmiou_high": float(fw_hi)}


def selfcheck_summary(scene: str, per_frame: pd.DataFrame, matrices: list[np.ndarray], n_sources: int, ids,
                      settings: SelfcheckSettings) -> pd.DataFrame:
    """One row: the scene's estimated accuracy / FWmIoU with the interval, and what it was computed from
    (NaN where no frame was held out: an annotation list of one frame)."""
    keys = ("accuracy", "accuracy_low", "accuracy_high", "fwmiou", "fwmiou_low", "fwmiou_high")
    estimate = (bootstrap_interval(matrices, ids, settings.resamples, settings.confidence, settings.seed)
                if matrices else dict.fromkeys(keys, np.nan))
    return pd.DataFrame([{"scene": scene, "sources": n_sources, "held_out": len(per_frame), **estimate,
                          "confidence": settings.confidence, "interval": METHOD,
                          "pixels": int(per_frame.pixels.sum()) if len(per_frame) else 0}])


def with_truth(summary: pd.DataFrame, truth: pd.DataFrame | None) -> pd.DataFrame:
    """``summary`` beside each scene's measured RGB accuracy of frames that are no source: ``truth`` holds
    evaluation tables (``transfer`` of synthetic scenes, ``held_out`` of real ones: scene, modality,
    altitude, accuracy, fwmiou) with a ``truth`` column saying which; the rgb 'combined' row is used."""
    out = summary.copy()
    known = pd.DataFrame(columns=["scene", "true_accuracy", "true_fwmiou", "truth"])
    if truth is not None and not truth.empty:
        rows = truth[(truth.modality == "rgb") & (truth.altitude == "combined")]
        known = rows.rename(columns={"accuracy": "true_accuracy", "fwmiou": "true_fwmiou"})[list(known.columns)]
    out = out.merge(known, on="scene", how="left")
    out["accuracy_error"] = out.accuracy - out.true_accuracy
    inside = (out.accuracy_low <= out.true_accuracy) & (out.true_accuracy <= out.accuracy_high)
    out["truth_in_interval"] = inside.astype("boolean").mask(out.true_accuracy.isna())
    return out
