"""The confidence maps against the truth of synthetic scenes (issue 16): fitting samples and calibration scores.

Fitting (``snakemake confidence_fit``): :func:`frame_samples` renders sampled frames with the renderer's
trace and keeps, per sampled labelled pixel, its features (segfly.render.confidence.model) and whether its class is the
true one; :func:`choose_and_fit` compares feature groups on held-out frames and fits the chosen one.

Scoring (part of ``snakemake all``): :func:`confidence_counts` reads the rendered label and confidence maps
of the non-source frames and counts labelled pixels and right ones per stored confidence value (0..255);
:func:`reliability`, :func:`expected_calibration_error` and :func:`coverage` follow from those counts.
Pixels counted: labelled ones (class != 0) whose truth is a class (truth 0 is not scored, as in transfer).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import read_image
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.tiles import PointTiles
from segfly.render.confidence.evidence import POINT_FEATURES, pixel_evidence
from segfly.render.confidence.model import FEATURE_GROUPS, ConfidenceModel, decode, fit_model, predict
from segfly.render.semantic import RenderSettings, render_labels
from segfly.synth import truth

log = logging.getLogger(__name__)
THRESHOLDS = (0.5, 0.7, 0.9, 0.95)
LEVELS = 256


def _spread(frames: pd.DataFrame, n: int) -> pd.DataFrame:
    if n >= len(frames):
        return frames
    return frames.iloc[np.round(np.linspace(0, len(frames) - 1, n)).astype(int)]


def frame_samples(
    points,
    labels,
    evidence: dict | None,
    frames: pd.DataFrame,
    poses: dict,
    cameras: dict,
    settings: RenderSettings,
    survey: Path,
    taxonomy: Taxonomy,
    n_frames: int = 24,
    n_pixels: int = 4000,
    seed: int = 0,
    threads: int = 1,
) -> pd.DataFrame:
    """Features and correctness of ``n_pixels`` random labelled pixels in each of ``n_frames`` frames spread
    over ``frames`` (one modality), rendered as the render rule does."""
    tiles = PointTiles(points)
    ordered = {name: tiles.in_tile_order(evidence[name]) for name in POINT_FEATURES} if evidence else None
    batch = list(_spread(frames, n_frames).itertuples(index=False))

    def sample_one(k):
        row, trace = batch[k], {}
        rendered, zmap = render_labels(
            points, labels, poses[row.frame_id], cameras[row.camera_id], settings, tiles, trace
        )
        e = pixel_evidence(trace, rendered, zmap)
        true = taxonomy.to_segfly(truth.read_label(survey, row.frame_id))
        scored = np.flatnonzero(((rendered != 0) & (true != 0)).ravel())
        pick = np.random.default_rng([seed, k]).choice(scored, min(n_pixels, len(scored)), replace=False)
        table = {
            "frame_id": row.frame_id,
            "altitude_m": row.altitude_m,
            "correct": taxonomy.to_segfly(rendered).ravel()[pick] == true.ravel()[pick],
        }
        features = e.at(pick)
        point = features.pop("point")
        table.update(features)
        for name in POINT_FEATURES:
            table[name] = ordered[name][point] if ordered else np.zeros(len(pick), np.float32)
        return pd.DataFrame(table)

    parts, progress = [], Progress(f"confidence samples of {len(batch)} frames", len(batch), log)
    for part in map_frames(sample_one, range(len(batch)), threads):
        parts.append(part)
        progress.step()
    return pd.concat(parts, ignore_index=True)


def _log_loss(confidence: np.ndarray, correct: np.ndarray) -> float:
    c = np.clip(confidence, 1e-4, 1 - 1e-4)
    return float(-np.mean(np.where(correct, np.log(c), np.log(1 - c))))


def _held_out_scores(train: pd.DataFrame, test: pd.DataFrame, names) -> dict:
    confidence = predict(fit_model(train, names), test)
    correct = test.correct.to_numpy()
    levels = np.round(confidence * (LEVELS - 1)).astype(int)
    counts = np.bincount(levels, minlength=LEVELS), np.bincount(levels, weights=correct, minlength=LEVELS)
    kept = coverage(*counts, [0.9]).iloc[0]
    return {
        "log_loss": _log_loss(confidence, correct),
        "ece": expected_calibration_error(*counts),
        "kept_at_0.9": kept.kept_share,
        "accuracy_at_0.9": kept.accuracy,
    }


def choose_and_fit(samples: pd.DataFrame, groups: dict = FEATURE_GROUPS) -> tuple[ConfidenceModel, pd.DataFrame]:
    """The model of the feature group with the least held-out log loss, refitted on all ``samples``, and the
    comparison (two-fold by frame: every other sampled frame held out, both ways, scores averaged)."""
    frames = np.sort(samples.frame_id.unique())
    fold = samples.frame_id.isin(frames[::2]).to_numpy()
    rows = []
    for group, names in groups.items():
        halves = [
            _held_out_scores(samples[fold], samples[~fold], names),
            _held_out_scores(samples[~fold], samples[fold], names),
        ]
        rows.append({"features": group, **{k: float(np.mean([h[k] for h in halves])) for k in halves[0]}})
    comparison = pd.DataFrame(rows)
    best = comparison.features[comparison.log_loss.idxmin()]
    comparison["chosen"] = comparison.features == best
    return fit_model(samples, groups[best]), comparison


# --- scores of the stored maps ---


def confidence_counts(
    rendered_dir: Path, frames: pd.DataFrame, survey: Path, taxonomy: Taxonomy, threads: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Labelled pixels and right ones per stored confidence value (two arrays of 256) over ``frames``
    (rendered under ``rendered_dir/<modality>/<alt>m``)."""
    batch = list(frames.itertuples(index=False))

    def count_one(k):
        row = batch[k]
        folder = Path(rendered_dir) / row.modality / f"{row.altitude_m}m"
        rendered = taxonomy.to_segfly(read_image(folder / f"{row.frame_id}.png", grayscale=True))
        stored = read_image(folder / "confidence" / f"{row.frame_id}.png", grayscale=True)
        true = taxonomy.to_segfly(truth.read_label(survey, row.frame_id))
        scored = (rendered != 0) & (true != 0)
        return (
            np.bincount(stored[scored], minlength=LEVELS),
            np.bincount(stored[scored], weights=(rendered == true)[scored], minlength=LEVELS),
        )

    pixels, right = np.zeros(LEVELS), np.zeros(LEVELS)
    for p, r in map_frames(count_one, range(len(batch)), threads):
        pixels, right = pixels + p, right + r
    return pixels, right


def _values() -> np.ndarray:
    return decode(np.arange(LEVELS, dtype=np.uint8)).astype(np.float64)


def reliability(pixels: np.ndarray, right: np.ndarray, bins: int = 10) -> pd.DataFrame:
    """Per confidence bin [low, high) (the last one closed): share of the pixels, accuracy, mean confidence."""
    values = _values()
    which = np.minimum((values * bins).astype(int), bins - 1)
    n = np.bincount(which, weights=pixels, minlength=bins)
    r = np.bincount(which, weights=right, minlength=bins)
    c = np.bincount(which, weights=pixels * values, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return pd.DataFrame(
            {
                "low": np.arange(bins) / bins,
                "high": np.arange(1, bins + 1) / bins,
                "share": n / max(n.sum(), 1),
                "accuracy": r / n,
                "mean_confidence": c / n,
                "pixels": n.astype(np.int64),
            }
        )


def expected_calibration_error(pixels: np.ndarray, right: np.ndarray, bins: int = 10) -> float:
    """Share-weighted mean |accuracy - mean confidence| over the reliability bins (0..1)."""
    table = reliability(pixels, right, bins)
    table = table[table.pixels > 0]
    return float((table.share * (table.accuracy - table.mean_confidence).abs()).sum())


def coverage(pixels: np.ndarray, right: np.ndarray, thresholds=THRESHOLDS) -> pd.DataFrame:
    """Keeping pixels of confidence >= t: the share kept and their accuracy, per threshold t."""
    values = _values()
    rows = []
    for t in thresholds:
        keep = values >= t - 1e-9
        n = pixels[keep].sum()
        rows.append(
            {
                "threshold": float(t),
                "kept_share": float(n / max(pixels.sum(), 1)),
                "accuracy": float(right[keep].sum() / n) if n else float("nan"),
            }
        )
    return pd.DataFrame(rows)


def confidence_tables(scenes, taxonomy: Taxonomy, bins: int = 10, threads: int = 1) -> dict:
    """``calibration`` (per scene and modality, and per modality over all scenes: pixels, accuracy, ECE,
    kept share and accuracy at 0.9), ``reliability`` and ``coverage`` (per modality, all scenes pooled),
    and ``counts`` for the plot; ``scenes`` are (name, non-source frames, rendered dir, survey) tuples."""
    pooled, rows = {}, []
    for scene, frames, rendered_dir, survey in scenes:
        for modality, group in frames.groupby("modality", sort=False):
            counts = confidence_counts(rendered_dir, group, survey, taxonomy, threads)
            rows.append(_calibration_row(scene, modality, len(group), *counts, bins))
            n, r, f = pooled.get(modality, (0, 0, 0))
            pooled[modality] = (n + counts[0], r + counts[1], f + len(group))
    rows += [_calibration_row("all", m, f, n, r, bins) for m, (n, r, f) in pooled.items()]
    reliability_rows = [reliability(n, r, bins).assign(modality=m) for m, (n, r, _) in pooled.items()]
    coverage_rows = [coverage(n, r).assign(modality=m) for m, (n, r, _) in pooled.items()]

    def modality_first(parts):
        table = pd.concat(parts, ignore_index=True)
        return table[["modality", *[c for c in table.columns if c != "modality"]]]

    return {
        "calibration": pd.DataFrame(rows),
        "reliability": modality_first(reliability_rows),
        "coverage": modality_first(coverage_rows),
        "counts": {m: (n, r) for m, (n, r, _) in pooled.items()},
    }


def _calibration_row(scene, modality, frames, pixels, right, bins) -> dict:
    kept = coverage(pixels, right, [0.9]).iloc[0]
    return {
        "scene": scene,
        "modality": modality,
        "frames": frames,
        "pixels": int(pixels.sum()),
        "accuracy": float(right.sum() / max(pixels.sum(), 1)),
        "ece": expected_calibration_error(pixels, right, bins),
        "kept_at_0.9": kept.kept_share,
        "accuracy_at_0.9": kept.accuracy,
    }


def confidence_plot(tables: dict, path: str | Path) -> None:
    """Reliability diagram and accuracy-coverage curve per modality, side by side (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from segfly.base.io import atomic_output

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    left.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--")
    for modality, (pixels, good) in tables["counts"].items():
        rel = tables["reliability"][tables["reliability"].modality == modality]
        rel = rel[rel.pixels > 0]
        left.plot(rel.mean_confidence, rel.accuracy, marker="o", label=modality)
        curve = coverage(pixels, good, _values()[1:])
        right.plot(curve.kept_share, curve.accuracy, label=modality)
    left.set(xlabel="confidence (bin mean)", ylabel="accuracy", title="Reliability", xlim=(0, 1), ylim=(0, 1))
    right.set(
        xlabel="share of labelled pixels kept (confidence >= t)",
        ylabel="accuracy of those kept",
        title="Accuracy-coverage",
        xlim=(0, 1),
    )
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
