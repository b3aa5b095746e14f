"""2D -> 3D label lifting (paper, section 3.3, after OccuFly).

Every point collects one vote per labelled source view that sees it: by a z-buffer test (default: it
measured better on the demo scenes, docs/decisions/0013-sources-over-the-cloud-votes-by-zbuffer-occufly-prior.md),
or through the reconstruction's correspondences (visibility.npz: the views whose depth maps produced the point, as
the paper votes) where the geometry records them (``LiftSettings.visibility``). The
majority wins; ties go to the class that comes first in a class-frequency prior (:func:`class_prior`,
by default OccuFly's, as the paper). Points without votes take an inverse-distance-weighted kNN vote
of the labelled points; a second kNN majority pass over all points removes isolated mistakes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from segfly.base.camera import Camera, Pose, project
from segfly.base.jit import njit
from segfly.base.progress import Progress
from segfly.geometry.cloud import Visibility
from segfly.geometry.neighbours import nearest_of_every_point
from segfly.geometry.tiles import PointTiles
from segfly.geometry.zbuffer import visible_points
from segfly.inputs.labels_io import read_label_file

log = logging.getLogger(__name__)


class LabelledView(NamedTuple):
    """A frame with a label map: where it was taken from, through which camera, and its class ids."""

    pose: Pose
    camera: Camera
    labels: np.ndarray  # (H, W) uint8 class ids


@dataclass(frozen=True)
class LiftSettings:
    tolerance_m: float = 0.2  # z-buffer visibility depth tolerance
    window: int = 3  # z-buffer visibility window (pixels)
    fill_k: int = 8  # IDW kNN for points without votes
    denoise_k: int = 8  # second, majority kNN pass
    visibility: str = "zbuffer"  # which views vote for a point: see VISIBILITY_MODES


# zbuffer: every view in whose z-buffer the point is (measured best:
# docs/decisions/0013-sources-over-the-cloud-votes-by-zbuffer-occufly-prior.md); auto: the reconstruction's
# correspondences where the geometry records them (MVS, a densified import), the z-buffer where it does not
# (oracle, an imported cloud); correspondences: forced.
VISIBILITY_MODES = ("auto", "correspondences", "zbuffer")
PRIORS = ("occufly", "scene")  # or an explicit list of class names, most preferred first


def class_prior(setting, taxonomy, sources: list[LabelledView]) -> list[int]:
    """The class ids in tie-break order (first wins) that ``lift.class_prior`` names: ``occufly``, OccuFly's
    class frequencies (the paper's prior, config/taxonomy.yaml); ``scene``, the pixel frequencies of the
    scene's manual labels ``sources`` (classes absent from them after, by OccuFly's); or a list of names."""
    if not isinstance(setting, str):
        return [taxonomy.id_of(name) for name in setting]
    if setting not in PRIORS:
        raise ValueError(f"lift.class_prior: {setting!r} is not one of {list(PRIORS)} or a list of class names")
    occufly = taxonomy.occufly_frequency
    pixels = np.zeros(256, np.int64)
    if setting == "scene":
        for view in sources:
            pixels += np.bincount(view.labels.ravel(), minlength=256)
    ids = [int(i) for i in taxonomy.ids if i != taxonomy.unlabeled_id]
    return sorted(ids, key=lambda i: (-pixels[i], -occufly.get(i, 0.0), i))


def voting_views(
    mode: str, visibility_path: str | Path | None, correspondences: bool, source_ids: list[str], n_points: int
):
    """Per source, the indices of the points it votes for (None: by z-buffer), and the choice in words.

    ``visibility_path`` is the geometry's visibility.npz; ``correspondences`` whether it records which views
    produced each point (rather than a z-buffer test of its own); ``n_points`` the size of the cloud lifted
    onto. A source it does not name votes by z-buffer; so does every source (auto) on a cloud it is not of.
    """
    if mode not in VISIBILITY_MODES:
        raise ValueError(f"lift.visibility: {mode!r} is not one of {list(VISIBILITY_MODES)}")
    if mode == "zbuffer" or (mode == "auto" and not correspondences):
        why = "lift.visibility: zbuffer" if mode == "zbuffer" else "the geometry records no correspondences"
        return None, f"votes through the z-buffer test: {why}"
    if visibility_path is None or not Path(visibility_path).is_file():
        raise ValueError(
            f"lift.visibility: correspondences, but the geometry has no visibility.npz "
            f"({visibility_path}); use auto or zbuffer"
        )
    visibility = Visibility.load(visibility_path)
    if len(visibility.indptr) - 1 != n_points:
        why = f"{visibility_path} is of another cloud ({len(visibility.indptr) - 1} points, {n_points} here)"
        if mode == "correspondences":
            raise ValueError(f"lift.visibility: correspondences, but {why}; use auto or zbuffer")
        return None, f"votes through the z-buffer test: {why}"
    seen = seen_by_sources(visibility, source_ids)
    missing = [f for f, s in zip(source_ids, seen) if s is None]
    how = "auto: the geometry records them" if mode == "auto" else "forced (lift.visibility: correspondences)"
    text = f"votes through the reconstruction's correspondences ({how})"
    if missing:
        text += f"; {len(missing)} source(s) it does not name vote by z-buffer: {missing[:5]}"
    return seen, text


def seen_by_sources(visibility: Visibility, source_ids: list[str]) -> list[np.ndarray | None]:
    """Per source frame, the indices of the points the reconstruction produced from it (None: not one of its views)."""
    index = {f: k for k, f in enumerate(visibility.frame_ids)}
    wanted = np.array([index.get(f, -1) for f in source_ids], np.int64)
    rows = np.repeat(np.arange(len(visibility.indptr) - 1, dtype=np.int32), np.diff(visibility.indptr))
    keep = np.isin(visibility.indices, wanted[wanted >= 0])  # the pairs of source views only
    rows, frames = rows[keep], visibility.indices[keep]
    return [rows[frames == k].astype(np.int64) if k >= 0 else None for k in wanted]


def prior_rank(class_ids: np.ndarray, prior: list[int]) -> np.ndarray:
    """Tie-break bonus per class column: below one vote, larger for classes earlier in the prior."""
    rank = {c: k for k, c in enumerate(prior)}
    order = np.array([rank.get(int(c), len(prior)) for c in class_ids], float)
    return 0.5 * (1.0 - (order + 1) / (len(prior) + 2))


def vote(
    points: np.ndarray,
    sources: list[LabelledView],
    class_ids: np.ndarray,
    settings: LiftSettings,
    seen: list[np.ndarray] | None = None,
    tiles: PointTiles | None = None,
) -> np.ndarray:
    """(N, C) vote counts of the labelled ``sources``; ``seen``: per source the points it votes for (see
    :func:`voting_views`), where None or None for a source, those its z-buffer test finds visible, among the
    points under its frustum (``tiles``, a tile index of ``points``; built here when not given)."""
    column = class_columns(class_ids)
    votes = np.zeros((len(points), len(class_ids)), np.uint16)
    progress = Progress("lift votes", len(sources), log)
    if tiles is None and len(points) and (seen is None or any(s is None for s in seen)):
        tiles = PointTiles(points)
    for k, source in enumerate(sources):
        np.add.at(votes, source_votes_of(points, source, column, settings, None if seen is None else seen[k], tiles), 1)
        progress.step()
    return votes


def class_columns(class_ids) -> np.ndarray:
    """Per label id (0-255) its column among ``class_ids`` in the vote counts; -1: not a class that votes."""
    column = np.full(256, -1, np.int64)
    column[np.asarray(class_ids, np.int64)] = np.arange(len(class_ids))
    return column


def source_votes_of(
    points: np.ndarray, source: LabelledView, column: np.ndarray, settings: LiftSettings, seen=None, tiles=None
) -> tuple[np.ndarray, np.ndarray]:
    """One source's votes as (point indices, class columns): the points it sees (``seen``, else its z-buffer test
    among ``tiles``) that project into its frame onto a pixel whose label has a ``column`` (:func:`class_columns`)."""
    pose, camera, labels = source
    idx = (
        seen if seen is not None else visible_points(points, pose, camera, settings.tolerance_m, settings.window, tiles)
    )
    uv, _ = project(points[idx], pose, camera)
    inside = camera.contains(uv)
    idx, uv = idx[inside], uv[inside]
    col, row = np.floor(uv + 0.5).astype(np.int64).T
    c = column[labels[row, col]]
    ok = c >= 0
    return idx[ok], c[ok]


def point_tree(points: np.ndarray) -> cKDTree:
    """The k-d tree of the kNN passes between two sets of points (lifting's fill, the self-check's leave-one-out,
    the confidence features). Sliding-midpoint splits (``balanced_tree=False``) build faster than median splits
    and query as fast, with the same neighbours (docs/decisions/0005-array-steps.md);
    only among equally distant points does the tree's build pick, so every pass builds its trees here."""
    return cKDTree(points, balanced_tree=False)


def knn(tree: cKDTree, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(M, k) distances and indices of the ``k`` (at most the tree's size) nearest tree points of each query."""
    k = min(k, tree.n)
    dist, nn = tree.query(queries, k=k)
    return dist.reshape(len(queries), k), nn.reshape(len(queries), k)


def knn_majority(neighbour_classes: np.ndarray, dist: np.ndarray | None, n_classes: int) -> np.ndarray:
    """Per row the class column with the most neighbours (weighted by inverse distance where ``dist`` is
    given); ties go to the lower column."""
    classes = np.ascontiguousarray(neighbour_classes, np.int64)
    weights = _NO_WEIGHTS if dist is None else np.asarray(1.0 / np.maximum(dist, 1e-3), np.float64)
    return _majority(classes, weights, n_classes, np.empty(len(classes), np.int64))


_NO_WEIGHTS = np.zeros((0, 0))


@njit(cache=True)
def _majority(classes, weights, n_classes, out):
    """knn_majority's count per row in one pass: the weights summed in neighbour order (as numpy would add them),
    the first largest score wins."""
    scores = np.zeros(n_classes)
    weighted = weights.shape[0] > 0
    for i in range(classes.shape[0]):
        scores[:] = 0.0
        for j in range(classes.shape[1]):
            scores[classes[i, j]] += weights[i, j] if weighted else 1.0
        out[i] = np.argmax(scores)
    return out


def vote_decisions(votes: np.ndarray, rank: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point of the (N, C) ``votes``: the winning column (most votes, ties by the :func:`prior_rank` bonus
    ``rank``: ``(votes + rank).argmax(axis=1)``), and the largest and second largest vote counts (0 for one
    class). One pass over the votes, without the (N, C) float scores or a sort of each row."""
    n = len(votes)
    out = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    return _decisions(np.ascontiguousarray(votes), np.asarray(rank, np.float64), *out)


@njit(cache=True)
def _decisions(votes, rank, column, top, second):
    for i in range(votes.shape[0]):
        best, best_score, first, next_ = 0, -np.inf, 0, 0
        for j in range(votes.shape[1]):
            v = np.int64(votes[i, j])
            score = np.float64(v) + rank[j]
            if score > best_score:
                best, best_score = j, score
            if v > first:
                first, next_ = v, first
            elif v > next_:
                next_ = v
        column[i], top[i], second[i] = best, first, next_
    return column, top, second


def denoise_neighbours(points: np.ndarray, k: int) -> np.ndarray:
    """(N, k) int32: every point's ``k`` nearest points (itself or a duplicate first; ties to the lower index), the
    denoising pass's neighbours (geometry.neighbours). They depend on the points only: lifts of other sources over
    the same cloud reuse them."""
    return nearest_of_every_point(points, k)


def lift(
    points: np.ndarray,
    sources,
    class_ids,
    prior: list[int],
    settings: LiftSettings = LiftSettings(),
    seen=None,
    denoise_nn: np.ndarray | None = None,
):
    """Labels (uint8 class ids) of every point, and statistics of how they were decided (``denoise_nn``: see
    :func:`labels_from_votes`)."""
    class_ids = np.asarray(class_ids, dtype=np.int64)
    votes = vote(points, sources, class_ids, settings, seen)
    return labels_from_votes(points, votes, class_ids, prior, settings, denoise_nn=denoise_nn)


def labels_from_votes(
    points: np.ndarray,
    votes: np.ndarray,
    class_ids,
    prior: list[int],
    settings: LiftSettings = LiftSettings(),
    neighbours: dict | None = None,
    denoise_nn: np.ndarray | None = None,
):
    """:func:`lift` from its (N, C) vote counts (the self-check reuses it on votes less one source's);
    ``denoise_nn``, :func:`denoise_neighbours` of ``points``, saves its query for the denoising pass. A ``neighbours``
    dict receives the kNN queries made, for :func:`~segfly.render.confidence.evidence.point_evidence` to
    reuse: ``fill_m`` (the
    unvoted points' distances to their nearest voted ones) and ``denoise_nn`` (every point's ``denoise_k``
    nearest points)."""
    class_ids = np.asarray(class_ids, dtype=np.int64)
    column, top, second = vote_decisions(votes, prior_rank(class_ids, prior))
    voted = top > 0
    ties = voted & (top == second)
    stats = {
        "points": len(points),
        "voted": int(voted.sum()),
        "ties": int(ties.sum()),
        "filled_by_knn": int((~voted).sum()),
    }
    if not voted.any():
        raise ValueError("no point is seen by any labelled source view: nothing to lift")
    neighbours = {} if neighbours is None else neighbours
    if (~voted).any():
        dist, nn = knn(point_tree(points[voted]), points[~voted], settings.fill_k)
        column[~voted] = knn_majority(column[voted][nn], dist, len(class_ids))
        neighbours["fill_m"] = dist[:, 0]
    if settings.denoise_k > 1:
        nn = denoise_nn if denoise_nn is not None else denoise_neighbours(points, settings.denoise_k)
        denoised = knn_majority(column[nn], None, len(class_ids))
        stats["changed_by_denoise"] = int((denoised != column).sum())
        column, neighbours["denoise_nn"] = denoised, nn
    return class_ids[column].astype(np.uint8), stats


def load_sources(annotation_list, labels_dir: Path, poses: dict, cameras: dict, camera_of: dict, taxonomy):
    """The labelled view of every annotated frame; bad label files stop with their name."""
    sources = []
    for frame_id in annotation_list.frame_id:
        path = Path(labels_dir) / f"{frame_id}.png"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: manual label of source frame {frame_id} is missing")
        camera = cameras[camera_of[frame_id]]
        labels = read_label_file(path, taxonomy, camera.size)  # ids or palette colours, size and ids checked
        sources.append(LabelledView(poses[frame_id], camera, labels))
    return sources
