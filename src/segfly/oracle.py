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
from .cloud import Visibility
from .progress import Progress
from .survey import load_cameras
from .synth import truth

log = logging.getLogger(__name__)


def _voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    cells = np.floor(points / voxel).astype(np.int64) + (1 << 20)  # non-negative for |coordinates| < 100 km
    return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]


def oracle_cloud(survey: str | Path, frames: pd.DataFrame, voxel_m: float = 0.1, stride: int = 3):
    """Back-project the true depth of ``frames`` (every ``stride``-th pixel) and average per voxel.

    Returns (xyz (N, 3) float64, Visibility over the frames in ``frames`` order, true labels (N,):
    the most frequent true class of each voxel's samples, for evaluating the lifting).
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
    votes = np.zeros((len(unique), 256), np.uint32)
    np.add.at(votes, (voxel_of, classes), 1)
    log.info("oracle cloud: %d points from %d frames (voxel %.2f m)", len(xyz), len(frames), voxel_m)
    return xyz, visibility, votes.argmax(axis=1).astype(np.uint8)
