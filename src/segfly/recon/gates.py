"""Quality gates between reconstruction and labels: a scene's geometry is judged by the figures of its
sparse model (sfm.sparse_quality) and the coverage of its dense cloud, and a geometry that fails is
stopped with the figures named and the setting to try, so no pseudo label is made from it.

The gate file (``gate.yaml``) is written only when the geometry passes, or fails with
``reconstruction.accept_poor: true`` (then it says so, and the dataset manifest marks the frames).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from scipy.spatial import Delaunay

from segfly.base.io import markdown_table, write_text, write_yaml
from segfly.inputs.survey import pose_of
from segfly.recon.mvs_settings import MvsSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GateSettings:
    """Thresholds (reconstruction.gates), from a synthetic consumer-GNSS RGB-T scene: the reprojection error
    stops the scene triangulated from recorded poses metres off and passes its good geometry. Real frames
    triangulate far fewer of their features than synthetic ones, so the share only stops a geometry that barely
    holds together (docs/decisions/0012-sfm-start-and-priors-follow-stated-pose-accuracy.md)."""

    max_reprojection_error_px: float = 1.0
    min_triangulated_share: float = 0.1  # of each frame's features observing a 3D point (points per frame
    # in proportion to the features the frame has)
    min_registered_share: float = 0.8
    max_pose_residual_m: float = 5.0  # refined centres from the recorded, median, after a similarity
    min_cloud_coverage: float = 0.8  # share of the camera centres' footprint cells holding dense points
    coverage_cell_m: float = 2.0


class GateError(RuntimeError):
    """A geometry failed its gates; the message names the figures and the setting to try."""


def cloud_coverage(points: np.ndarray, centres: np.ndarray, cell_m: float) -> float:
    """Share of the ``cell_m`` cells inside the camera centres' convex hull (xy) holding a dense point;
    NaN when the centres span no area (a single line of flight cannot be judged)."""
    xy = np.asarray(centres, float)[:, :2]
    try:
        hull = Delaunay(xy)
    except Exception:  # scipy raises QhullError for collinear or too few centres
        return float("nan")
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], cell_m) + cell_m / 2, np.arange(lo[1], hi[1], cell_m) + cell_m / 2)
    cells = np.c_[gx.ravel(), gy.ravel()]
    cells = cells[hull.find_simplex(cells) >= 0]
    if not len(cells):
        return float("nan")
    occupied = {tuple(c) for c in np.floor((np.asarray(points)[:, :2] - lo) / cell_m).astype(np.int64)}
    keys = np.floor((cells - lo) / cell_m).astype(np.int64)
    return float(np.mean([tuple(k) in occupied for k in keys]))


def failures(figures: dict, settings: GateSettings) -> list[str]:
    """Each threshold the figures miss, as 'what measured vs the bound (the setting)'."""
    checks = [
        (
            "mean_reprojection_error_px",
            lambda v: v <= settings.max_reprojection_error_px,
            "mean reprojection error {v:.2f} px > {b:g} px (max_reprojection_error_px)",
            settings.max_reprojection_error_px,
        ),
        (
            "triangulated_share",
            lambda v: v >= settings.min_triangulated_share,
            "{v:.0%} of the features triangulated < {b:.0%} (min_triangulated_share)",
            settings.min_triangulated_share,
        ),
        (
            "registered_share",
            lambda v: v >= settings.min_registered_share,
            "{v:.0%} of the frames registered < {b:.0%} (min_registered_share)",
            settings.min_registered_share,
        ),
        (
            "pose_residual_m",
            lambda v: v <= settings.max_pose_residual_m,
            "refined camera centres {v:.2f} m (median) from the recorded after a similarity > {b:g} m "
            "(max_pose_residual_m)",
            settings.max_pose_residual_m,
        ),
        (
            "cloud_coverage",
            lambda v: v >= settings.min_cloud_coverage,
            "dense cloud covers {v:.0%} of the flown area < {b:.0%} (min_cloud_coverage)",
            settings.min_cloud_coverage,
        ),
    ]
    missed = []
    for key, ok, text, bound in checks:
        value = figures.get(key)
        if value is not None and np.isfinite(value) and not ok(value):
            missed.append(text.format(v=value, b=bound))
    return missed


def advice(summary: dict, modality: str, sparse_passed: bool = False, mvs: dict | None = None) -> str:
    """The setting to try for a failed geometry: the dense step's (``mvs``: its fields set in the config) where the
    sparse model passed and only its cloud is thin, else by how its SfM started."""
    if sparse_passed:
        scale, key = (mvs or {}).get("scale", MvsSettings.scale), f"reconstruction.mvs.{modality}"
        finer = (
            f"try {key}.scale: 1 (now {scale:g}; small or flat frames need the stereo at full size), or "
            if scale < 1
            else "check the overlap and texture of the frames, or try "
        )
        return f"The sparse model passed its gates and the dense cloud is thin: {finer}a lower {key}.min_views"
    key = f"reconstruction.sfm.{modality}"
    if summary.get("start") == "recorded":
        return (
            f"The SfM started from the recorded poses ({summary.get('reason')}): try {key}.start: incremental "
            "(or auto), which maps the images first and fits them to the recorded positions"
        )
    return (
        f"The SfM started from incremental mapping ({summary.get('reason')}): check the overlap and texture of "
        f"the frames, or try more features ({key}.max_features, a lower peak_threshold)"
    )


def judge(
    summary_path: str | Path,
    points: np.ndarray,
    poses: pd.DataFrame,
    settings: GateSettings,
    accept_poor: bool,
    where: str,
    mvs: dict | None = None,
    dense_tried: list[str] = (),
) -> dict:
    """The gate record of one scene and modality, or GateError naming the figures and the setting to try
    (unless ``accept_poor``: then the record says accepted_poor and lists what failed). ``mvs``: the dense step's
    fields set in the config, for the advice; ``dense_tried``: what its retries changed."""
    summary = yaml.safe_load(Path(summary_path).read_text())
    centres = _centres(poses)
    figures = {
        k: summary.get(k)
        for k in (
            "mean_reprojection_error_px",
            "triangulated_share",
            "points_per_frame",
            "registered_share",
            "pose_residual_m",
        )
    }
    figures["cloud_coverage"] = round(cloud_coverage(points, centres, settings.coverage_cell_m), 4)
    missed = failures(figures, settings)
    record = {
        "passed": not missed,
        "accepted_poor": bool(missed),
        "start": summary.get("start"),
        "reason": summary.get("reason"),
        "figures": figures,
        "failed": missed,
        "thresholds": asdict(settings),
    }
    if missed and not accept_poor:
        sparse_passed = not failures({**figures, "cloud_coverage": None}, settings)
        tried = [a for a in summary.get("attempts", []) if a != "as configured"]
        raise GateError(
            f"{where}: the {summary.get('modality', '')} reconstruction failed its quality gates, so no "
            f"labels are made from it: {'; '.join(missed)}. "
            + (f"SfM ran again with {', '.join(tried)} (sparse/report.md has both). " if tried else "")
            + (f"MVS ran again with {', '.join(dense_tried)} (dense/report.md). " if dense_tried else "")
            + f"{advice(summary, summary.get('modality', ''), sparse_passed, mvs)}."
            " To make labels from it anyway set reconstruction.accept_poor: true (the dataset manifest "
            "then marks its frames)."
        )
    if missed:
        log.warning(
            "%s: accepted although it failed its quality gates (reconstruction.accept_poor): %s",
            where,
            "; ".join(missed),
        )
    else:
        log.info("%s: quality gates passed: %s", where, figures)
    return record


def _centres(poses: pd.DataFrame) -> np.ndarray:
    return np.array([pose_of(r).center for r in poses.itertuples(index=False)]).reshape(-1, 3)


def write_gate(
    summary_path: str | Path,
    points: np.ndarray,
    poses: pd.DataFrame,
    out_path: str | Path,
    settings: GateSettings,
    accept_poor: bool = False,
    mvs: dict | None = None,
    dense_tried: list[str] = (),
) -> dict:
    """Judge one geometry and write ``out_path`` (atomically) when it may be labelled from."""
    record = judge(summary_path, points, poses, settings, accept_poor, str(Path(out_path).parent), mvs, dense_tried)
    write_yaml(out_path, record)
    return record


def accepted_poor(gate_paths) -> bool:
    """Whether any of these gate files let a failed geometry through (reconstruction.accept_poor)."""
    return any(yaml.safe_load(Path(p).read_text()).get("accepted_poor") for p in gate_paths)


def write_gate_table(gate_paths, out_path: str | Path) -> pd.DataFrame:
    """One row per gate file (modality, passed, accepted_poor, start and figures) as a Markdown table."""
    rows = []
    for path in gate_paths:
        record = yaml.safe_load(Path(path).read_text())
        rows.append(
            {
                "modality": Path(path).parent.name,
                "passed": record["passed"],
                "accepted_poor": record["accepted_poor"],
                "start": record.get("start"),
                **record["figures"],
            }
        )
    table = pd.DataFrame(rows)
    write_text(out_path, markdown_table(table))
    return table
