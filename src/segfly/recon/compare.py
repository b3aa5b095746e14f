"""Our dense cloud against another tool's (OpenDroneMap, Metashape, Pix4D) of the same flight.

The reference usually comes in another frame (UTM against our local ENU): it is moved onto ours by
its median offset, then by rigid ICP (``segfly.geometry.icp``, no scale), which also takes up the
small rotation between the frames (UTM's grid convergence, under a degree). Distances are measured
from each reference point to our nearest point over the common footprint: the reference points
whose ground cell (``cell_m``) holds points of ours.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from segfly.base.camera import Similarity
from segfly.geometry.cloud import voxel_keys
from segfly.geometry.icp import IcpSettings, align
from segfly.inputs.survey import pose_of

ICP = IcpSettings(voxels_m=(2.0, 0.8, 0.3), scale=False, max_translation_m=50.0)


def footprint_mask(points: np.ndarray, reference: np.ndarray, cell_m: float = 1.0) -> np.ndarray:
    """Reference points in ground cells that ``points`` occupy."""

    def cells(xyz):
        return voxel_keys(np.c_[xyz[:, :2], np.zeros(len(xyz))], cell_m)

    return np.isin(cells(reference), cells(points))


def compare_clouds(
    ours: np.ndarray, reference: np.ndarray, within_m: float = 0.5, cell_m: float = 1.0, settings: IcpSettings = ICP
) -> dict:
    """Alignment and distance figures of ``reference`` against ``ours``."""
    start = reference + (np.median(ours, axis=0) - np.median(reference, axis=0))
    alignment = align(start, ours, settings)
    moved = alignment.transform.apply(start)
    inside = footprint_mask(ours, moved, cell_m)
    distance, _ = cKDTree(ours).query(moved[inside], workers=-1)
    return {
        "points": len(ours),
        "reference_points": len(reference),
        "common_footprint_points": int(inside.sum()),
        "icp_fitness": alignment.fitness,
        "icp_rmse_m": alignment.rmse_m,
        "median_m": float(np.median(distance)),
        "p90_m": float(np.percentile(distance, 90)),
        f"within_{within_m:g}m": float(np.mean(distance <= within_m)),
    }


def camera_residuals(frames: pd.DataFrame, refined_poses: str | Path) -> np.ndarray:
    """Distance (m) of each refined camera centre to its recorded (GNSS) one after a similarity fit."""
    recorded = {row.frame_id: pose_of(row).center for row in frames.itertuples(index=False)}
    refined = {row.frame_id: pose_of(row).center for row in pd.read_parquet(refined_poses).itertuples(index=False)}
    ids = sorted(set(recorded) & set(refined))
    source, target = np.array([refined[f] for f in ids]), np.array([recorded[f] for f in ids])
    return np.linalg.norm(Similarity.fit(source, target).apply(source) - target, axis=1)
