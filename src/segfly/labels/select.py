"""Source-view selection: which RGB frames a person should label (paper, section 3.3).

The ground plane is cut into square cells (25 m); per cell, the frame at the source altitude
(50 m) whose camera centre is nearest the cell centre is chosen. The cells tile the ground
footprint of the cloud (default) or only the flown extent (the source altitude's camera centres).
The cloud reaches half an image footprint beyond the outer flight lines, and only cells over it
choose the outer-line frames that see that rim: more frames to label, but every point gets votes
instead of a kNN guess from 20 m away.

Coverage is the paper's: the share of cloud points that project into at least one chosen frame
(its correspondences A_n; target > 99 %). ``coverage_zbuffer`` counts only the points that pass
the z-buffer test lifting votes with (not hidden by nearer points in their pixel).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from segfly.base.camera import POSE_FIELDS
from segfly.base.io import write_csv, write_parquet, write_table
from segfly.geometry.tiles import PointTiles
from segfly.geometry.zbuffer import in_frustum, visible_points
from segfly.inputs.survey import pose_of

CELL_EXTENTS = ("flown", "cloud")

log = logging.getLogger(__name__)


def source_altitude(frames: pd.DataFrame, altitude_m: int) -> int:
    """``altitude_m`` where RGB frames were flown there, else the highest level flown (said in the log):
    a survey flown at other levels than the demo's 50 m still gets sources."""
    flown = sorted(int(a) for a in frames[frames.modality == "rgb"].altitude_m.unique())
    if not flown:
        raise ValueError("no RGB frames to choose sources from")
    if altitude_m in flown:
        return altitude_m
    log.warning(
        "sources.altitude_m is %d m but RGB frames were flown at %s m: sources are chosen at %d m, the "
        "highest level flown",
        altitude_m,
        flown,
        flown[-1],
    )
    return flown[-1]


def _cell_centres(lo: np.ndarray, hi: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the cells tiling [lo, hi] (row-major) and the grid's shape."""
    # recorded-pose noise must not add a sliver row of cells
    n = np.maximum(1, np.ceil((hi - lo) / cell_m - 0.05)).astype(int)
    i, j = np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij")
    return lo + (np.c_[i.ravel(), j.ravel()] + 0.5) * cell_m, n


def _occupied(ground_xy: np.ndarray, lo: np.ndarray, n: np.ndarray, cell_m: float) -> np.ndarray:
    """Per cell of the grid from ``lo`` (row-major), whether it holds cloud points."""
    ij = np.floor((ground_xy - lo) / cell_m).astype(int)
    inside = ((ij >= 0) & (ij < n)).all(axis=1)
    return np.bincount(ij[inside, 0] * n[1] + ij[inside, 1], minlength=n[0] * n[1]) > 0


def select_sources(
    frames: pd.DataFrame, cell_m: float = 25.0, altitude_m: int = 50, ground_xy: np.ndarray | None = None
) -> pd.DataFrame:
    """One frame per cell: columns cell_x, cell_y (cell centre), frame_id, distance_m, cx_w, cy_w, ...

    ``ground_xy`` (the cloud's x, y): cells tile the cloud's footprint (0.1 to 99.9 percentile, so a
    stray point adds no cells) and only cells holding points choose a frame; None: the flown extent.
    """
    candidates = frames[(frames.modality == "rgb") & (frames.altitude_m == altitude_m)]
    if candidates.empty:
        raise ValueError(
            f"no RGB frames at {altitude_m} m to choose sources from "
            f"(altitudes present: {sorted(frames.altitude_m.unique())})"
        )
    xy = candidates[["cx_w", "cy_w"]].to_numpy()
    if ground_xy is None:
        centres, _ = _cell_centres(xy.min(axis=0), xy.max(axis=0), cell_m)
    else:
        if len(ground_xy) == 0:
            raise ValueError("the cloud has no points to choose sources over")
        lo, hi = np.percentile(ground_xy, [0.1, 99.9], axis=0)
        centres, n = _cell_centres(lo, hi, cell_m)
        centres = centres[_occupied(ground_xy, lo, n, cell_m)]
    distance, best = cKDTree(xy).query(centres)
    chosen = pd.DataFrame(
        {
            "cell_x": centres[:, 0],
            "cell_y": centres[:, 1],
            "frame_id": candidates.frame_id.to_numpy()[best],
            "distance_m": distance,
        }
    )
    chosen = chosen.drop_duplicates("frame_id", ignore_index=True)
    keep = ["frame_id", "altitude_m", "camera_id", "image_path", "cx_w", "cy_w", *POSE_FIELDS]
    return chosen.merge(candidates[keep], on="frame_id")


def coverage(
    points: np.ndarray, sources: pd.DataFrame, cameras: dict, tolerance_m: float = 0.2, occlusion: bool = True
) -> float:
    """Share of ``points`` that at least one source frame sees: z-buffer visibility, or (``occlusion``
    False) projection into the image, the paper's definition."""
    seen, tiles = np.zeros(len(points), bool), PointTiles(points) if occlusion and len(points) else None
    for row in sources.itertuples(index=False):
        pose, camera = pose_of(row), cameras[row.camera_id]
        if occlusion:
            seen[visible_points(points, pose, camera, tolerance_m, tiles=tiles)] = True
        else:
            seen[in_frustum(points, pose, camera, margin_px=0.0)[0]] = True
    return float(seen.mean()) if len(points) else 0.0


class LabelSourceMissing(RuntimeError):
    """A scene with no label source (no RGB frames to label, no classified cloud); the message says what it needs."""


LISTING_COLUMNS = ["frame_id", "altitude_m", "image_path", "cell_x", "cell_y", "distance_m"]


def write_selection(
    frames: pd.DataFrame,
    points: np.ndarray,
    cameras: dict,
    out_dir,
    cell_m: float = 25.0,
    altitude_m: int = 50,
    cells_over: str = "cloud",
    needs: str = "",
) -> pd.DataFrame:
    """``annotation_list.{parquet,csv}`` (frames to label) and ``coverage.{parquet,md}``. A scene without RGB
    frames has none to label: an empty list where its labels come from a classified cloud, else
    :class:`LabelSourceMissing` with ``needs`` (segfly.project.plan.ScenePlan.needs), the sentence of what it lacks."""
    if cells_over not in CELL_EXTENTS:
        raise ValueError(f"sources.cells_over is {cells_over!r}; expected one of {CELL_EXTENTS}")
    out_dir = Path(out_dir)
    if not (frames.modality == "rgb").any():
        if needs:
            raise LabelSourceMissing(needs)
        return _write_listing(
            out_dir, pd.DataFrame(columns=LISTING_COLUMNS), frames, points, cameras, cell_m, None, cells_over
        )
    altitude_m = source_altitude(frames, altitude_m)
    chosen = select_sources(frames, cell_m, altitude_m, points[:, :2] if cells_over == "cloud" else None)
    return _write_listing(out_dir, chosen, frames, points, cameras, cell_m, altitude_m, cells_over)


def _write_listing(out_dir, chosen, frames, points, cameras, cell_m, altitude_m, cells_over) -> pd.DataFrame:
    listing = chosen[LISTING_COLUMNS]
    write_parquet(out_dir / "annotation_list.parquet", listing)
    write_csv(out_dir / "annotation_list.csv", listing)
    n_rgb = int((frames.modality == "rgb").sum())
    summary = pd.DataFrame(
        [
            {
                "scene": frames.scene.iloc[0],
                "sources": len(chosen),
                "rgb_frames": n_rgb,
                "manual_share": len(chosen) / n_rgb if n_rgb else float("nan"),
                "cell_m": cell_m,
                "altitude_m": altitude_m,
                "cells_over": cells_over,
                "points": len(points),
                "coverage": coverage(points, chosen, cameras, occlusion=False) if len(chosen) else 0.0,
                "coverage_zbuffer": coverage(points, chosen, cameras) if len(chosen) else 0.0,
            }
        ]
    )
    write_table(out_dir / "coverage", summary)
    return summary
