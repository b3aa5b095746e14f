"""The CPU MVS's settings (``reconstruction.mvs``) and the memory they ask for, apart from the MVS itself: the
Snakefile sizes the MVS jobs at every start without loading open3d."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from segfly.inputs.survey import MODALITIES


@dataclass(frozen=True)
class MvsSettings:
    stereo_neighbours: int = 2  # pairs matched per reference view
    consistency_neighbours: int = 6  # views a depth is checked against
    min_consistent: int = 1  # ... of which this many must agree (pairs already agree in 3 views)
    depth_tolerance: float = 0.01  # relative depth agreement (between pairs and across views)
    min_angle_deg: float = 5.0  # neighbours below this triangulation angle are down-weighted
    scale: float = 1.0  # image scale for matching (0.5: 4x faster, coarser depth)
    block_size: int = 5  # SGBM matching window
    max_disparities: int = 320  # SGBM search range cap (pixels)
    fusion_stride: int = 2  # every n-th depth pixel enters fusion
    voxel_m: float = 0.1
    min_views: int = 2  # a voxel needs depths from this many views
    reference_overlap: float = 1.0  # depth maps of the views left when thinned to this footprint overlap along the
    # flight (1: every view); each still matches its stereo partners among all views (segfly.recon.mvs_cpu)


def modality_settings(mvs: dict, modality: str) -> dict:
    """The fields of ``reconstruction.mvs`` for ``modality``: those for every modality, its own entry's over them."""
    return {**{k: v for k, v in mvs.items() if k not in MODALITIES}, **mvs.get(modality, {})}


# Voxel-views fused at a time: fusion averages the frames' per-voxel means a strip of voxel keys (a band of the
# scene along x) at a time, so that voxel_mean's temporaries (STRIP_BYTES a voxel-view) stay this size.
FUSION_STRIP = 5_000_000
STRIP_BYTES = 100  # voxel_mean's temporaries per voxel-view of a strip
# The fused cloud per voxel-view: the frame index of its visibility (4 B), and its point and normal (with open3d's
# copies and tree) shared among the ~10 views of a voxel. The frames' voxels wait for fusion on disk (36 B each).
OUTPUT_BYTES = 16
RELIEF = 1.3  # voxels over a frame's ground footprint: a third more for slopes, walls and trees


def fused_voxel_views(frames: pd.DataFrame, focal_px: pd.Series | None, settings: MvsSettings) -> int:
    """Voxel-views fusion keeps for ``frames`` (width, height, altitude_m; ``focal_px`` per frame, or None), at most:
    per frame its samples (every fusion_stride-th pixel at the MVS scale), or the voxels of its ground footprint
    where fewer (fine frames put many samples into a voxel, and a frame keeps one mean per voxel)."""
    per_side = settings.scale / settings.fusion_stride
    samples = (frames.width * per_side) * (frames.height * per_side)
    if focal_px is not None:
        footprint_m2 = frames.width * frames.height * (frames.altitude_m / focal_px) ** 2
        samples = np.minimum(samples, RELIEF * footprint_m2 / settings.voxel_m**2)
    return int(round(samples.sum()))


def mvs_memory_mb(frames: pd.DataFrame, focal_px: pd.Series | None, settings: MvsSettings, threads: int) -> int:
    """Peak memory of a CPU MVS job: 2 GB of interpreter and libraries, per thread two frames and their maps
    (~60 B a pixel at the MVS scale), and fusion (the fused cloud of fused_voxel_views, and a strip's
    temporaries). The frames' voxel files mapped from disk are not counted: the kernel may drop their pages.
    What it was sized on: docs/decisions/0002-job-memory-models.md."""
    pixels = (frames.width * frames.height).max() * settings.scale**2 if len(frames) else 0
    fusion = OUTPUT_BYTES * fused_voxel_views(frames, focal_px, settings) + STRIP_BYTES * FUSION_STRIP
    return int(2000 + (threads * 60 * pixels + fusion) / 1e6)
