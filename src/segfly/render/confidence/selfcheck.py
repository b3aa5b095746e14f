"""Leave-one-source-out self-check: how good a scene's pseudo labels are, from its manual labels alone.

Each held-out source frame gets the labels of the other sources lifted (exactly as the lift rule lifts)
and rendered into it (as the render rule renders), and is scored against its own manual label. The
estimate pools the held-out frames' confusion matrices; its interval is a percentile bootstrap over the
held-out frames (frames resampled with replacement, their matrices summed, accuracy / FWmIoU taken).

Lifting once per held-out source would cost sources x points visibility tests. The votes are additive per
source, so every source's votes are counted once and a held-out source's are subtracted from the total:
the same vote counts lifting without that source would count, decided as
:func:`segfly.labels.lift.labels_from_votes` decides (tie-break, kNN fill and denoising), hence exactly its labels;
:class:`AllButOne` redoes only the points the held-out source's votes can change.

Bias: a held-out frame loses its own votes, so points only it sees (scene borders, the ends of flight
lines) are filled by kNN and the estimate is pessimistic there; where many sources overlap, the others
see almost all of it and the estimate approaches the accuracy of a frame between sources. Pixels where no
label is rendered (the frame looks past the cloud) are not scored: the sources, spread to the rim at the
highest altitude, see past it far more often than the frames between them, which made the estimate low
(docs/decisions/0017-selfcheck-pooled-estimate-reweighted-beside.md).

The mix of pixels differs too: a source at the rim has more of its frame filled from far off than a frame
between sources, and a lower frame sees the cloud at a finer pixel, so more of it is filled from near.
``accuracy_reweighted`` corrects for that mix (confidence.strata): the held-out pixels' accuracy per stratum (render
stage and distance to the nearest projected pixel), weighted by how the non-source RGB frames' labelled pixels
spread over the strata (the render rule counts them, strata.parquet; no truth needed). It brings the synthetic
scenes' estimates nearer their truth, but reads Brighton's low, whose frames beyond the list have many of their
pixels filled from far away. So the pooled ``accuracy`` stays the estimate and the reweighted one stands beside
it (docs/decisions/0017-selfcheck-pooled-estimate-reweighted-beside.md).

The accuracy so measured is that of the labelled pixels, and is compared with the truth's accuracy of the
pixels it labels; ``coverage`` is the non-source RGB frames' labelled share (known without truth) and
``accuracy_all`` the estimate times it: every pixel's accuracy where the frames lie wholly in the scene
(synthetic truth labels every pixel; a real scene's manual labels may leave the rim void).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from segfly.base.metrics import confusion, scores
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.tiles import PointTiles
from segfly.labels.lift import (
    LiftSettings,
    class_columns,
    denoise_neighbours,
    knn,
    knn_majority,
    point_tree,
    prior_rank,
    source_votes_of,
    vote_decisions,
)
from segfly.render.confidence.evidence import pixel_evidence
from segfly.render.confidence.strata import STRATA, stratified_accuracy, stratum_counts
from segfly.render.semantic import RenderSettings, render_labels

log = logging.getLogger(__name__)

METHOD = "percentile bootstrap over held-out source frames"
ESTIMATE = "in sample, pooled; its interval widened by the gap to the leave-one-out accuracy"


@dataclass(frozen=True)
class SelfcheckSettings:
    enabled: bool = True
    max_sources: int | None = 30  # held-out sources, spread over the annotation list (None: all)
    resamples: int = 2000  # bootstrap resamples of the held-out frames
    confidence: float = 0.95  # two-sided level of the interval
    seed: int = 0  # of the bootstrap's resampling


def source_votes(points: np.ndarray, sources: list, class_ids, settings: LiftSettings, seen=None) -> list[tuple]:
    """Each source's votes, sparse: (point index, class column, count), point indices ascending; they sum to
    lifting's votes (``seen``: the points each source votes for, as :func:`segfly.labels.lift.vote` takes them)."""
    per_source, tiles, column = [], PointTiles(points), class_columns(class_ids)
    progress, n = Progress("self-check votes", len(sources), log), len(class_ids)
    for k, source in enumerate(sources):
        rows, cols = source_votes_of(points, source, column, settings, None if seen is None else seen[k], tiles)
        keys, counts = np.unique(rows * n + cols, return_counts=True)  # a point seen twice counts twice, as in vote
        per_source.append((keys // n, keys % n, counts.astype(np.uint16)))
        progress.step()
    return per_source


def _fill_neighbours(tree, queries, k: int):
    """Lifting's fill neighbours of ``queries`` (:func:`segfly.labels.lift.knn`) and per query whether they are its only
    k nearest (the k+1-th is farther): then a tree of any subset of the points that keeps them finds the same."""
    if tree.n <= k:
        dist, nn = knn(tree, queries, k)
        return dist, nn, np.ones(len(queries), bool)
    dist, nn = knn(tree, queries, k + 1)  # one query: the k nearest, and the next to see whether it ties
    unique = dist[:, k] > dist[:, k - 1]
    dist, nn = dist[:, :k], nn[:, :k]
    if not unique.all():  # which of the tied points a query of k takes is the tree's choice: ask as lifting asks
        dist[~unique], nn[~unique] = knn(tree, queries[~unique], k)
    return dist, nn, unique


def leave_one_out(
    points: np.ndarray, sources: list, class_ids, prior: list[int], settings: LiftSettings, held_out, seen=None
):
    """Yield (k, labels of every point lifted from all sources but source k) for k in ``held_out``."""
    lifted = AllButOne(points, sources, class_ids, prior, settings, seen)
    for k in held_out:
        yield k, lifted.without(k)[0]


class AllButOne:
    """Lifting with one source's votes taken out, recomputed only where that can change anything.

    :func:`segfly.labels.lift.labels_from_votes` decides every point by its votes, fills the unvoted by IDW kNN among
    the voted and denoises every point by kNN among all. Without source k only the points it votes for are
    decided anew; the fill changes only where one of those is a fill neighbour, or where a fill neighbour lost its
    last vote (those points are filled now too): the k nearest of those among the points still voted for are taken
    from the tree of lifting with every source, not a tree rebuilt. That is exact where the k nearest are the only
    ones (the k+1-th is farther): among equally distant points a tree's build picks, so with any such tie the fill is
    redone as lifting does it. The denoising changes only where a neighbour's class changed. The neighbour lists of
    lifting with every source are found once, so each held-out source costs what it touches, not a kNN query of the
    whole cloud: the same labels, faster still as held-out sources keep the fill's tree
    (docs/decisions/0017-selfcheck-pooled-estimate-reweighted-beside.md).
    """

    def __init__(self, points, sources, class_ids, prior, settings: LiftSettings, seen=None):
        if len(sources) < 2:
            raise ValueError(f"the self-check needs at least 2 source frames, the annotation list has {len(sources)}")
        self.points, self.settings = points, settings
        self.class_ids = np.asarray(class_ids, np.int64)
        self.per_source = source_votes(points, sources, self.class_ids, settings, seen)
        self.rank = prior_rank(self.class_ids, prior)
        self.votes = np.zeros((len(points), len(self.class_ids)), np.uint16)
        for rows, cols, counts in self.per_source:
            self.votes[rows, cols] += counts  # (row, col) pairs are unique within one source
        self.decided, top, _ = vote_decisions(self.votes, self.rank)
        self.voted = top > 0
        if not self.voted.any():
            raise ValueError("no point is seen by any labelled source view: nothing to lift")
        self.voted_ids = np.flatnonzero(self.voted)
        self.fill_tree = point_tree(points[self.voted])
        self.fill_dist, nn, self.fill_unique = _fill_neighbours(self.fill_tree, points[~self.voted], settings.fill_k)
        self.fill_nn = self.voted_ids[nn]  # point indices
        self.filled = self.decided.copy()
        self.filled[~self.voted] = self._majority(self.decided, self.fill_nn, self.fill_dist)
        self.denoise_nn = denoise_neighbours(points, settings.denoise_k) if settings.denoise_k > 1 else None
        self.denoised = self._denoised(self.filled, None)

    def _majority(self, decided, nn, dist):
        """The fill's IDW vote of the points ``nn`` (point indices) at ``dist``."""
        return knn_majority(decided[nn], dist, len(self.class_ids))

    def _denoised(self, column, changed):
        """``column`` after the denoising pass; ``changed``: where it differs from lifting with every source."""
        if self.denoise_nn is None:
            return column
        if changed is None:
            return knn_majority(column[self.denoise_nn], None, len(self.class_ids))
        out = self.denoised.copy()
        rows = np.flatnonzero(changed[self.denoise_nn].any(axis=1))  # the point or a neighbour changed
        out[rows] = knn_majority(column[self.denoise_nn[rows]], None, len(self.class_ids))
        return out

    def without(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Labels of every point lifted from all sources but k; and which points only source k votes for."""
        rows, cols, counts = self.per_source[k]  # rows ascending (np.nonzero of a C-order array)
        seen = rows[np.r_[True, rows[1:] != rows[:-1]]] if len(rows) else rows
        rest = self.votes[seen].astype(np.int32)
        np.subtract.at(rest, (np.searchsorted(seen, rows), cols), counts)
        decided, voted = self.decided.copy(), self.voted.copy()
        decided[seen], top, _ = vote_decisions(rest, self.rank)
        voted[seen] = top > 0
        if not voted.any():
            raise ValueError("no point is seen by any labelled source view: nothing to lift")
        column = self._filled(decided, voted)
        labels = self.class_ids[self._denoised(column, column != self.filled)].astype(np.uint8)
        return labels, self.voted & ~voted

    def _filled(self, decided, voted):
        """Every point's class after lifting's fill, from the ``decided`` classes of the ``voted`` points."""
        column, unvoted, lost = decided.copy(), np.flatnonzero(~self.voted), self.voted & ~voted
        column[unvoted] = self.filled[unvoted]
        redo = (decided != self.decided)[self.fill_nn].any(axis=1)  # a fill neighbour changed class
        if lost.any():
            moved = lost[self.fill_nn].any(axis=1)  # a fill neighbour lost its last vote
            queries = np.r_[unvoted[moved], np.flatnonzero(lost)]
            found = self._nearest_kept(queries, lost) if self.fill_unique.all() else None
            if found is None:  # a tie: the fill as lifting does it, on a tree of the points still voted for
                dist, nn = knn(point_tree(self.points[voted]), self.points[~voted], self.settings.fill_k)
                column[~voted] = self._majority(decided, np.flatnonzero(voted)[nn], dist)
                return column
            column[queries] = self._majority(decided, found[1], found[0])
            redo &= ~moved
        again = np.flatnonzero(redo)
        column[unvoted[again]] = self._majority(decided, self.fill_nn[again], self.fill_dist[again])
        return column

    def _nearest_kept(self, queries, lost):
        """(distances, point indices) of the fill_k nearest voted points of each query point but the ``lost``, from
        lifting's fill tree (asked for more neighbours until fill_k + 1 are kept); None where the fill_k are not the
        only nearest (a tie with the next) or too few points stay voted for."""
        k, tree = self.settings.fill_k, self.fill_tree
        if tree.n - int(lost.sum()) <= k:
            return None
        dist_out, nn_out = np.empty((len(queries), k)), np.empty((len(queries), k), np.int64)
        todo, m = np.arange(len(queries)), 2 * k + 8
        while len(todo):
            m = min(m, tree.n)  # all tree points: at least k + 1 kept
            dist, nn = (a.reshape(len(todo), m) for a in tree.query(self.points[queries[todo]], k=m))
            ids = self.voted_ids[nn]
            kept = ~lost[ids]
            enough = kept.sum(axis=1) > k
            first = np.argsort(~kept[enough], axis=1, kind="stable")[:, : k + 1]  # the kept, nearest first
            d, g = np.take_along_axis(dist[enough], first, 1), np.take_along_axis(ids[enough], first, 1)
            if (d[:, k] <= d[:, k - 1]).any():
                return None
            dist_out[todo[enough]], nn_out[todo[enough]] = d[:, :k], g[:, :k]
            todo, m = todo[~enough], 2 * m
        return dist_out, nn_out


def spread(n_items: int, k: int | None) -> np.ndarray:
    """Indices of ``k`` of ``n_items`` items evenly spread over them (all where k is None or >= n_items)."""
    k = n_items if k is None else min(k, n_items)
    return np.unique(np.linspace(0, n_items - 1, k).round().astype(int))


class HeldOut(NamedTuple):
    per_frame: pd.DataFrame  # frame_id, accuracy, fwmiou, pixels, uncovered, accuracy_in_sample
    matrices: list[np.ndarray]  # each held-out frame's confusion, lifted without it
    tallies: list[np.ndarray]  # its (2, STRATA) correct and scored pixels
    in_sample: list[np.ndarray]  # the same frames' confusion rendered from every source's lifting (its own too)
    in_sample_tallies: list[np.ndarray]


def held_out_scores(
    points: np.ndarray,
    sources: list,
    source_ids: list[str],
    modality_of: dict,
    render: dict[str, RenderSettings],
    taxonomy: Taxonomy,
    prior: list[int],
    lift: LiftSettings,
    max_sources: int | None = None,
    seen=None,
    threads: int = 1,
) -> HeldOut:
    """Per held-out source frame: accuracy, FWmIoU and pixels scored on its manual label where a label is rendered,
    the share of its labelled pixels left out as no label is rendered there (uncovered); its confusion; and its
    correct and scored pixels per stratum ((2, STRATA) counts, confidence.strata). The held-out sources are lifted
    without and rendered into on ``threads`` forked workers (base.parallel), sharing the lifting of all sources."""
    ids = taxonomy.segfly_ids
    picks = spread(len(sources), max_sources)
    tiles = PointTiles(points)
    lifted = AllButOne(points, sources, taxonomy.ids[1:], prior, lift, seen)

    full = lifted.class_ids[lifted.denoised].astype(np.uint8)  # lifting with every source: the shipped cloud

    def scored(k, labels):
        """(confusion, strata tally, accuracy figures) of source k rendered from ``labels``."""
        pose, camera, manual = sources[k]
        trace = {}
        rendered, zmap = render_labels(points, labels, pose, camera, render[modality_of[source_ids[k]]], tiles, trace)
        # Pixels the cloud does not reach (no label rendered) are left out: sources are spread to the rim, where
        # they look past the reconstruction far more than the frames between them
        # (docs/decisions/0017-selfcheck-pooled-estimate-reweighted-beside.md).
        covered = rendered != 0
        truth, pseudo = taxonomy.to_segfly(manual), taxonomy.to_segfly(rendered)
        m = confusion(truth[covered], pseudo[covered], ids)
        evidence = pixel_evidence(trace, rendered, zmap)
        hit = covered & (truth != 0)  # as the confusion scores them: a pseudo 0 (a class SegFly drops) is wrong
        tally = np.stack([stratum_counts(evidence, hit & (truth == pseudo)), stratum_counts(evidence, hit)])
        uncovered = float(((~covered) & (manual != 0)).sum() / max(1, int((manual != 0).sum())))
        return m, tally, scores(m, ids), uncovered

    def held_out(k):
        m, tally, s, uncovered = scored(k, lifted.without(k)[0])
        m_in, tally_in, s_in, _ = scored(k, full)  # with its own votes: the bound from above
        row = dict(
            frame_id=source_ids[k],
            accuracy=s.accuracy,
            fwmiou=s.fwmiou,
            pixels=s.pixels,
            uncovered=uncovered,
            accuracy_in_sample=s_in.accuracy,
        )
        return row, np.stack([m, m_in]), np.stack([tally, tally_in])

    rows, matrices, tallies = [], [], []
    progress = Progress("self-check", len(picks), log)
    for row, m, tally in map_frames(held_out, picks, threads):
        rows.append(row)
        matrices.append(m)
        tallies.append(tally)
        progress.step()
    return HeldOut(
        pd.DataFrame(rows),
        [m[0] for m in matrices],
        [t[0] for t in tallies],
        [m[1] for m in matrices],
        [t[1] for t in tallies],
    )


def bootstrap_interval(
    matrices: list[np.ndarray],
    ids,
    resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    tallies: list[np.ndarray] | None = None,
    weights: np.ndarray | None = None,
    in_sample: list[np.ndarray] | None = None,
    in_sample_tallies: list[np.ndarray] | None = None,
) -> dict[str, float]:
    """Pooled accuracy / FWmIoU of the frames' confusion matrices and their percentile bootstrap interval; with
    the frames' ``tallies`` (held_out_scores) and the population's ``weights`` (pixels per stratum) also the
    accuracy reweighted to them (strata.stratified_accuracy) and its interval, NaN without."""
    stack = np.asarray(matrices, np.float64)
    pooled = scores(stack.sum(axis=0), ids)
    per_stratum = None if tallies is None or weights is None else np.asarray(tallies, np.float64)

    def reweighted(frames) -> float:
        if per_stratum is None:
            return float("nan")
        right, pixels = per_stratum[frames].sum(axis=0)
        return stratified_accuracy(right, pixels, weights)

    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(stack), size=(resamples, len(stack)))
    boot = [scores(stack[d].sum(axis=0), ids) for d in draws]
    tail = 100 * (1 - confidence) / 2

    def interval(values):
        values = np.asarray(values, np.float64)
        return (
            [float(v) for v in np.nanpercentile(values, [tail, 100 - tail])]
            if np.isfinite(values).any()
            else [np.nan] * 2
        )

    inside = None if in_sample is None else np.asarray(in_sample, np.float64)
    inside_strata = None if in_sample_tallies is None or weights is None else np.asarray(in_sample_tallies, np.float64)

    def in_sample_of(frames) -> tuple[float, float]:
        if inside is None:
            return float("nan"), float("nan")
        pooled_in = scores(inside[frames].sum(axis=0), ids).accuracy
        if inside_strata is None:
            return pooled_in, float("nan")
        right, pixels = inside_strata[frames].sum(axis=0)
        return pooled_in, stratified_accuracy(right, pixels, weights)

    boot_in = np.array([in_sample_of(d) for d in draws]) if inside is not None else np.full((1, 2), np.nan)
    in_lo, in_hi = interval(boot_in[:, 0])
    in_re_lo, in_re_hi = interval(boot_in[:, 1])
    acc_lo, acc_hi = interval([b.accuracy for b in boot])
    fw_lo, fw_hi = interval([b.fwmiou for b in boot])
    re_lo, re_hi = interval([reweighted(d) for d in draws]) if per_stratum is not None else (np.nan, np.nan)
    every_in_sample = in_sample_of(np.arange(len(stack)))
    return {
        "accuracy": pooled.accuracy,
        "accuracy_low": acc_lo,
        "accuracy_high": acc_hi,
        "accuracy_reweighted": reweighted(np.arange(len(stack))),
        "accuracy_reweighted_low": re_lo,
        "accuracy_reweighted_high": re_hi,
        "fwmiou": pooled.fwmiou,
        "fwmiou_low": fw_lo,
        "fwmiou_high": fw_hi,
        "accuracy_in_sample": every_in_sample[0],
        "accuracy_in_sample_low": in_lo,
        "accuracy_in_sample_high": in_hi,
        "accuracy_in_sample_reweighted": every_in_sample[1],
        "accuracy_in_sample_reweighted_low": in_re_lo,
        "accuracy_in_sample_reweighted_high": in_re_hi,
    }


def labelled_share(coverage: pd.DataFrame, frames: pd.DataFrame) -> float:
    """The share of these frames' pixels that hold a label, from the render rule's coverage tables (frame_id,
    labelled_fraction) weighted by the frames' sizes (width, height); NaN for no frame."""
    rows = frames[["frame_id", "width", "height"]].merge(coverage, on="frame_id")
    pixels = rows.width * rows.height
    return float((rows.labelled_fraction * pixels).sum() / pixels.sum()) if len(rows) else float("nan")


def strata_weights(tables, frame_ids) -> np.ndarray | None:
    """The labelled pixels per stratum of the frames ``frame_ids``, summed from the render rule's strata tables
    (paths; frame_id, stratum, pixels); None where a table is missing (labels rendered without confidence)."""
    if not all(Path(t).is_file() for t in tables):
        return None
    rows = pd.concat([pd.read_parquet(t) for t in tables], ignore_index=True)
    rows = rows[rows.frame_id.isin(set(frame_ids))]
    return np.bincount(rows.stratum.to_numpy(np.int64), rows.pixels.to_numpy(np.float64), minlength=STRATA)


def estimate_interval(figures: dict) -> dict[str, float]:
    """The self-check's estimate and interval from :func:`bootstrap_interval`'s figures: the pooled in-sample
    accuracy and its interval widened on both sides by the gap to the pooled leave-one-out accuracy. A frame between
    sources has the others' votes and not its own, so the truth lies near the in-sample figure; the sources, at the
    rim and at the top altitude, read below the frames between them even in sample, by about what a frame's own
    votes add. Pooled, not reweighted: the reweighting read Brighton's held-out frames 2.7 points low
    (docs/decisions/0037-selfcheck-in-sample-bound.md)."""
    inside, left_out = figures["accuracy_in_sample"], figures["accuracy"]
    gap = max(0.0, inside - left_out) if np.isfinite(inside) and np.isfinite(left_out) else np.nan
    low, high = figures["accuracy_in_sample_low"] - gap, min(figures["accuracy_in_sample_high"] + gap, 1.0)
    return {"estimate": inside, "estimate_low": low, "estimate_high": high, "interval_width": high - low}


def selfcheck_summary(
    scene: str,
    per_frame: pd.DataFrame,
    matrices: list[np.ndarray],
    n_sources: int,
    ids,
    settings: SelfcheckSettings,
    coverage: float = 1.0,
    altitude: str = "combined",
    tallies: list[np.ndarray] | None = None,
    weights: np.ndarray | None = None,
    in_sample: list[np.ndarray] | None = None,
    in_sample_tallies: list[np.ndarray] | None = None,
) -> pd.DataFrame:
    """One row: the scene's estimated accuracy / FWmIoU of the labelled pixels with the interval (and the accuracy
    reweighted to the non-source frames' strata where ``tallies`` and ``weights`` are given and hold pixels), the
    accuracy of all pixels (``coverage``: the labelled share of the frames it stands for, unlabelled ones counted
    wrong) and what it was computed from: ``altitude`` the held-out sources' (e.g. "50m"; "combined" for several),
    NaN where no frame was held out (an annotation list of one frame)."""
    keys = ("accuracy", "accuracy_low", "accuracy_high", "accuracy_reweighted", "accuracy_reweighted_low")
    keys += ("accuracy_reweighted_high", "fwmiou", "fwmiou_low", "fwmiou_high")
    keys += tuple(f"accuracy_in_sample{k}" for k in ("", "_low", "_high", "_reweighted", "_reweighted_low"))
    keys += ("accuracy_in_sample_reweighted_high",)
    reweighted = tallies is not None and weights is not None and np.sum(weights) > 0
    estimate = (
        bootstrap_interval(
            matrices,
            ids,
            settings.resamples,
            settings.confidence,
            settings.seed,
            tallies if reweighted else None,
            weights if reweighted else None,
            in_sample,
            in_sample_tallies if reweighted else None,
        )
        if matrices
        else dict.fromkeys(keys, np.nan)
    )
    return pd.DataFrame(
        [
            {
                "scene": scene,
                "altitude": altitude,
                "sources": n_sources,
                "held_out": len(per_frame),
                **estimate_interval(estimate),
                "estimate_method": ESTIMATE,
                **estimate,
                "coverage": coverage,
                **{f"accuracy_all{end}": estimate[f"accuracy{end}"] * coverage for end in ("", "_low", "_high")},
                "confidence": settings.confidence,
                "interval": METHOD,
                "pixels": int(per_frame.pixels.sum()) if len(per_frame) else 0,
            }
        ]
    )


def with_truth(summary: pd.DataFrame, truth: pd.DataFrame | None) -> pd.DataFrame:
    """``summary`` beside each scene's measured RGB accuracy of frames that are no source: ``truth`` holds
    evaluation tables (``transfer`` of synthetic scenes, ``held_out`` of real ones: scene, modality, altitude,
    accuracy, fwmiou, labelled_share) with a ``truth`` column saying which; the rgb 'combined' row is the scene's
    truth (the frames the estimate stands for). The truth counts a pixel it labels and the pseudo
    label leaves 0 as wrong;
    the estimate is of the labelled pixels, so it is set against the truth's accuracy of its labelled pixels
    (``true_accuracy_labelled``: accuracy / labelled_share), which a real scene's partly void labels need."""
    out = summary.copy()
    columns = ["scene", "altitude", "accuracy", "fwmiou", "labelled_share", "truth"]
    rgb = pd.DataFrame(columns=columns)
    if truth is not None and not truth.empty:
        rgb = truth[truth.modality == "rgb"][columns]
    rgb = rgb.assign(labelled=rgb.accuracy / rgb.labelled_share)
    combined = rgb[rgb.altitude == "combined"].drop(columns="altitude")
    named = {"accuracy": "true_accuracy", "fwmiou": "true_fwmiou", "labelled": "true_accuracy_labelled"}
    out = out.merge(combined.rename(columns=named).drop(columns="labelled_share"), on="scene", how="left")
    out["estimate_error"] = out.estimate - out.true_accuracy_labelled
    out["accuracy_error"] = out.accuracy - out.true_accuracy_labelled
    out["reweighted_error"] = out.accuracy_reweighted - out.true_accuracy_labelled
    labelled_truth = out.true_accuracy_labelled
    inside = (out.estimate_low <= labelled_truth) & (labelled_truth <= out.estimate_high)
    out["truth_in_interval"] = inside.astype("boolean").mask(labelled_truth.isna())
    return out
