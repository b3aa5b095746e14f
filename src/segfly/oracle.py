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

from .camera import unproject
from .cloud import Visibility, write_ply
from .io import write_npy, write_parquet
from .progress import Progress
from .survey import load_cameras
from .synth import truth

log = logging.getLogger(__name__)

POSE_TABLE_COLUMNS = ["frame_id", "qw", "qx", "qy", "qz", "tx", "ty", "tz"]  # a geometry stage's refined poses


def _voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    cells = np.floor(points / voxel).astype(np.int64) + (1 << 20)  # non-negative for |coordinates| < 100 km
    return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]


def oracle_cloud(survey: str | Path, frames: pd.DataFrame, voxel_m: float = 0.1, stride: int = 3,
                 min_views: int = 1):
    """Back-project the true depth of ``frames`` (every ``stride``-th pixel) and average per voxel.

    Returns (xyz (N, 3) float64, Visibility over the frames in ``frames`` order, true labels (N,):
    the most frequent true class of each voxel's samples, for evaluating the lifting). Voxels seen
    by fewer than ``min_views`` frames are dropped, as MVS fusion drops weakly supported points
    (COLMAP's stereo fusion needs 5 images by default).
    """
    survey = Path(survey)
    cameras, poses = load_cameras(survey / "cameras.yaml"), truth.true_poses(survey)
    keys, sums, owners, classes = [], [], [], []
    progress = Progress("oracle cloud", len(frames), log)
    for k, row in enumerate(frames.itertuples(index=False)):
        camera = cameras[row.camera_id]
        depth = truth.read_depth(survey, row.frame_id)[::stride, ::stride]
        uv = camera.pixel_grid()[::stride, ::stride][depth > 0]
        points = unproject(uv, depth[depth > 0], poses[row.frame_id], camera)
        keys.append(_voxel_keys(points, voxel_m))
        sums.append(points)
        owners.append(np.full(len(points), k, np.int32))
        classes.append(truth.read_label(survey, row.frame_id)[::stride, ::stride][depth > 0])
        progress.step()
    keys, sums, owners, classes = (np.concatenate(a) for a in (keys, sums, owners, classes))
    unique, voxel_of = np.unique(keys, return_inverse=True)
    counts = np.bincount(voxel_of, minlength=len(unique)).astype(np.float64)
    xyz = np.stack([np.bincount(voxel_of, sums[:, a], len(unique)) for a in range(3)], axis=1) / counts[:, None]
    visibility = Visibility.from_pairs(voxel_of, owners, len(unique), frames.frame_id.to_numpy())
    labels = _majority(voxel_of, classes, len(unique))
    views = np.diff(visibility.indptr)
    if min_views > 1:
        keep = views >= min_views
        new_index = np.cumsum(keep) - 1
        rows = np.repeat(np.arange(len(unique)), views)
        pair_keep = keep[rows]
        visibility = Visibility.from_pairs(new_index[rows[pair_keep]], visibility.indices[pair_keep],
                                           int(keep.sum()), visibility.frame_ids)
        xyz, labels = xyz[keep], labels[keep]
    log.info("oracle cloud: %d points from %d frames (voxel %.2f m, seen by >= %d frames)", len(xyz), len(frames),
             voxel_m, min_views)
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


def write_oracle_geometry(survey: str | Path, frames: pd.DataFrame, out_dir: str | Path, voxel_m: float = 0.1,
                          stride: int = 3, min_views: int = 1) -> dict:
    """The geometry stage's outputs from truth: ``points.ply`` (xyz), ``visibility.npz``, ``poses.parquet``
    (the RGB frames' true poses, standing in for refined ones) and, for evaluation only,
    ``truth_labels.npy`` (the true class of each point)."""
    out_dir = Path(out_dir)
    rgb = frames[frames.modality == "rgb"]
    xyz, visibility, labels = oracle_cloud(survey, rgb, voxel_m, stride, min_views)
    write_ply(out_dir / "points.ply", xyz)
    visibility.save(out_dir / "visibility.npz")
    poses = truth.true_pose_table(survey)
    write_parquet(out_dir / "poses.parquet", poses[poses.frame_id.isin(rgb.frame_id)][POSE_TABLE_COLUMNS])
    write_npy(out_dir / "truth_labels.npy", labels)
    return {"points": len(xyz), "frames": len(rgb)}

