"""Oracle geometry: the synthetic survey's true depth back-projected into one voxelised point cloud.

A real mode, kept beside reconstruction for ablations that separate rendering error from
reconstruction error. Reads ``truth/`` (the only stage besides evaluation that may). The cloud
comes with visibility like an MVS fusion gives: a frame sees a voxel when one of its sampled
pixels back-projects into it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from segfly.base.camera import unproject_normalized
from segfly.base.io import write_npy, write_parquet
from segfly.base.progress import Progress
from segfly.geometry.cloud import voxel_mean, write_ply
from segfly.inputs.manifest import POSE_TABLE_COLUMNS
from segfly.inputs.survey import load_cameras, write_cameras
from segfly.synth import truth

log = logging.getLogger(__name__)


def oracle_cloud(survey: str | Path, frames: pd.DataFrame, voxel_m: float = 0.1, stride: int = 3, min_views: int = 1):
    """Back-project the true depth of ``frames`` (every ``stride``-th pixel) and average per voxel.

    Returns (xyz (N, 3) float64, Visibility over the frames in ``frames`` order, true labels (N,):
    the most frequent true class of each voxel's samples, for evaluating the lifting). Voxels seen
    by fewer than ``min_views`` frames are dropped, as MVS fusion drops weakly supported points
    (COLMAP's stereo fusion needs 5 images by default).
    """
    survey = Path(survey)
    cameras, poses = load_cameras(survey / "cameras.yaml"), truth.true_poses(survey)
    sums, owners, classes = [], [], []
    progress = Progress("oracle cloud", len(frames), log)
    for k, row in enumerate(frames.itertuples(index=False)):
        camera = cameras[row.camera_id]
        depth = truth.read_depth(survey, row.frame_id)[::stride, ::stride]
        xy = camera.normalized_grid()[::stride, ::stride][depth > 0]
        points = unproject_normalized(xy, depth[depth > 0], poses[row.frame_id])
        sums.append(points)
        owners.append(np.full(len(points), k, np.int32))
        classes.append(truth.read_label(survey, row.frame_id)[::stride, ::stride][depth > 0])
        progress.step()
    sums, owners, classes = (np.concatenate(a) for a in (sums, owners, classes))
    xyz, visibility, voxel_of = voxel_mean(sums, owners, voxel_m, frames.frame_id.to_numpy(), min_views)
    kept = voxel_of >= 0
    labels = _majority(voxel_of[kept], classes[kept], len(xyz))
    log.info(
        "oracle cloud: %d points from %d frames (voxel %.2f m, seen by >= %d frames)",
        len(xyz),
        len(frames),
        voxel_m,
        min_views,
    )
    return xyz, visibility, labels


def _majority(group: np.ndarray, value: np.ndarray, n_groups: int) -> np.ndarray:
    """Most frequent uint8 value per group (ties: the smaller value)."""
    pairs, counts = np.unique(group.astype(np.int64) * 256 + value, return_counts=True)
    g, v = pairs // 256, (pairs % 256).astype(np.uint8)
    order = np.lexsort((-counts, g))  # per group, the largest count first
    first = np.ones(len(order), bool)
    first[1:] = g[order][1:] != g[order][:-1]
    out = np.zeros(n_groups, np.uint8)
    out[g[order][first]] = v[order][first]
    return out


def write_oracle_geometry(
    survey: str | Path,
    frames: pd.DataFrame,
    out_dir: str | Path,
    voxel_m: float = 0.1,
    stride: int = 3,
    min_views: int = 1,
) -> dict:
    """The geometry stage's outputs from truth: ``points.ply`` (xyz), ``visibility.npz``, ``poses.parquet``
    (the RGB frames' true poses, standing in for refined ones) and, for evaluation only,
    ``truth_labels.npy`` (the true class of each point); ``cameras.yaml`` is the survey's (exact)."""
    survey, out_dir = Path(survey), Path(out_dir)
    rgb = frames[frames.modality == "rgb"]
    xyz, visibility, labels = oracle_cloud(survey, rgb, voxel_m, stride, min_views)
    write_ply(out_dir / "points.ply", xyz)
    visibility.save(out_dir / "visibility.npz")
    write_cameras(out_dir / "cameras.yaml", load_cameras(survey / "cameras.yaml"))
    poses = truth.true_pose_table(survey)
    write_parquet(out_dir / "poses.parquet", poses[poses.frame_id.isin(rgb.frame_id)][POSE_TABLE_COLUMNS])
    write_npy(out_dir / "truth_labels.npy", labels)
    return {"points": len(xyz), "frames": len(rgb)}


def transfer_labels(
    points: np.ndarray, oracle_xyz: np.ndarray, oracle_labels: np.ndarray, max_distance_m: float
) -> np.ndarray:
    """Each point's true class: its nearest oracle point's, or 0 (unknown) beyond ``max_distance_m``."""
    distance, nearest = cKDTree(oracle_xyz).query(points, distance_upper_bound=max_distance_m, workers=-1)
    found = np.isfinite(distance)
    out = np.zeros(len(points), np.uint8)
    out[found] = oracle_labels[nearest[found]]
    return out
