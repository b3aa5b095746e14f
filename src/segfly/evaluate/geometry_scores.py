"""How good a reconstruction is, on a synthetic survey whose truth is known.

Cloud accuracy is the distance of each reconstructed point to the true surface (the world's mesh,
exact point-to-triangle distance); completeness is the share of the true visible surface (the oracle
cloud: true depth of the RGB frames, voxels seen by >= geometry.oracle.min_views frames) that has a
reconstructed point within ``radius_m``. Pose errors compare refined and recorded poses with the true ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pandas as pd
from scipy.spatial import cKDTree

from segfly.base.camera import Camera, pose_error
from segfly.inputs.survey import pose_of
from segfly.synth import truth


def surface_distance(points: np.ndarray, survey: Path) -> np.ndarray:
    """Unsigned distance (m) of each point to the true surface."""
    vertices, triangles = truth.world_mesh(survey)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices), o3d.core.Tensor(triangles))
    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


def completeness(points: np.ndarray, reference: np.ndarray, radius_m: float) -> float:
    """Share of ``reference`` points with a point of ``points`` within ``radius_m``."""
    if len(reference) == 0:
        return float("nan")
    distance, _ = cKDTree(points).query(reference, distance_upper_bound=radius_m, workers=-1)
    return float(np.isfinite(distance).mean())


def refined_pose_errors(frames: pd.DataFrame, refined: pd.DataFrame, survey: Path) -> pd.DataFrame:
    """Per frame: position (m) and rotation (deg) error of the recorded and the refined pose."""
    true = truth.true_poses(survey)
    refined_of = {row.frame_id: pose_of(row) for row in refined.itertuples(index=False)}
    rows = []
    for row in frames.itertuples(index=False):
        t, recorded = true[row.frame_id], pose_of(row)
        entry = dict(frame_id=row.frame_id, altitude_m=row.altitude_m, refined_m=np.nan, refined_deg=np.nan)
        entry["recorded_m"], entry["recorded_deg"] = pose_error(recorded, t)
        if row.frame_id in refined_of:
            entry["refined_m"], entry["refined_deg"] = pose_error(refined_of[row.frame_id], t)
        rows.append(entry)
    return pd.DataFrame(rows)


def calibration_error_px(refined: Camera, true: Camera, samples: int = 41) -> float:
    """Largest pixel distance between where the refined and the true camera put the same ray."""
    u, v = np.meshgrid(np.linspace(0, true.width - 1, samples), np.linspace(0, true.height - 1, samples))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    rays = true.pixels_to_normalized(uv)
    uv_refined = refined.normalized_to_pixels(rays)
    return float(np.linalg.norm(uv_refined - uv, axis=1).max())


def evaluate(
    modality: str,
    frames: pd.DataFrame,
    points: np.ndarray,
    refined_poses: pd.DataFrame,
    refined_camera: Camera,
    true_camera: Camera,
    oracle_xyz: np.ndarray,
    survey: Path,
    radius_m: float = 0.2,
) -> pd.DataFrame:
    """One row per altitude plus an ``all`` row: cloud accuracy, completeness (share of the oracle
    cloud, the true surface seen by enough RGB frames, within ``radius_m``) and pose errors."""
    distance = surface_distance(points, survey)
    errors = refined_pose_errors(frames[frames.modality == modality], refined_poses, survey)
    cloud = {
        "points": len(points),
        "median_distance_m": float(np.median(distance)),
        "p90_distance_m": float(np.percentile(distance, 90)),
        "completeness": completeness(points, oracle_xyz, radius_m),
        "calibration_error_px": calibration_error_px(refined_camera, true_camera),
    }
    rows = []
    for altitude, group in [*errors.groupby("altitude_m"), ("all", errors)]:
        rows.append(
            {
                "modality": modality,
                "altitude_m": str(altitude),
                "frames": len(group),
                "registered": int(group.refined_m.notna().sum()),
                "recorded_median_m": group.recorded_m.median(),
                "recorded_median_deg": group.recorded_deg.median(),
                "refined_median_m": group.refined_m.median(),
                "refined_p90_m": group.refined_m.quantile(0.9),
                "refined_median_deg": group.refined_deg.median(),
                "refined_p90_deg": group.refined_deg.quantile(0.9),
                **(cloud if altitude == "all" else {}),
            }
        )
    return pd.DataFrame(rows)
