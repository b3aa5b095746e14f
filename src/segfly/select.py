"""Source-view selection: which RGB frames a person should label (paper, section 3.3).

The ground plane under the flight is cut into square cells (25 m); per cell, the frame at the
source altitude (50 m) whose camera centre is nearest the cell centre is chosen. Coverage is
the share of cloud points that at least one chosen frame sees (the paper's target: > 99 %).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .io import write_csv, write_parquet, write_table
from .render.zbuffer import visible_points
from .survey import pose_of


def select_sources(frames: pd.DataFrame, cell_m: float = 25.0, altitude_m: int = 50) -> pd.DataFrame:
    """One frame per cell: columns cell_x, cell_y (cell centre), frame_id, distance_m, cx_w, cy_w."""
    candidates = frames[(frames.modality == "rgb") & (frames.altitude_m == altitude_m)]
    if candidates.empty:
        raise ValueError(f"no RGB frames at {altitude_m} m to choose sources from "
                         f"(altitudes present: {sorted(frames.altitude_m.unique())})")
    xy = candidates[["cx_w", "cy_w"]].to_numpy()
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    # cells tile the flown extent; recorded-pose noise must not add a sliver row of cells
    n = np.maximum(1, np.ceil((hi - lo) / cell_m - 0.05)).astype(int)
    rows = []
    for i in range(n[0]):
        for j in range(n[1]):
            centre = lo + (np.array([i, j]) + 0.5) * cell_m
            d = np.linalg.norm(xy - centre, axis=1)
            best = int(np.argmin(d))
            rows.append({"cell_x": centre[0], "cell_y": centre[1], "frame_id": candidates.frame_id.iloc[best],
                         "distance_m": float(d[best])})
    chosen = pd.DataFrame(rows).drop_duplicates("frame_id", ignore_index=True)
    keep = ["frame_id", "altitude_m", "camera_id", "image_path", "cx_w", "cy_w", "qw", "qx", "qy", "qz", "tx", "ty", "tz"]
    return chosen.merge(candidates[keep], on="frame_id")


def coverage(points: np.ndarray, sources: pd.DataFrame, cameras: dict, tolerance_m: float = 0.2) -> float:
    """Share of ``points`` that at least one source frame sees (z-buffer visibility)."""
    seen = np.zeros(len(points), bool)
    for row in sources.itertuples(index=False):
        seen[visible_points(points, pose_of(row), cameras[row.camera_id], tolerance_m)] = True
    return float(seen.mean()) if len(points) else 0.0


def write_selection(frames: pd.DataFrame, points: np.ndarray, cameras: dict, out_dir, cell_m: float = 25.0,
                    altitude_m: int = 50) -> pd.DataFrame:
    """``annotation_list.{parquet,csv}`` (frames to label) and ``coverage.{parquet,md}``."""
    out_dir = Path(out_dir)
    chosen = select_sources(frames, cell_m, altitude_m)
    listing = chosen[["frame_id", "altitude_m", "image_path", "cell_x", "cell_y", "distance_m"]]
    write_parquet(out_dir / "annotation_list.parquet", listing)
    write_csv(out_dir / "annotation_list.csv", listing)
    n_rgb = int((frames.modality == "rgb").sum())
    summary = pd.DataFrame([{"scene": frames.scene.iloc[0], "sources": len(chosen), "rgb_frames": n_rgb,
                             "manual_share": len(chosen) / n_rgb, "cell_m": cell_m, "altitude_m": altitude_m,
                             "coverage": coverage(points, chosen, cameras)}])
    write_table(out_dir / "coverage", summary)
    return summary
