"""What a job asks of the machine: the memory models behind the rules' ``resources: mem_mb``.

Each model is evaluated by Snakemake when it plans a job and again when the job starts, so it reads what exists
then. Before a synthetic scene's manifest is built (a dry run plans a whole project before any of it exists) its
frames are those of its flight plan (:class:`PlannedScene`); a real scene's jobs that need its frames are planned
once ingest has read them. A sparse model or cloud still to be built counts as empty. The measurements each model
was sized on are in docs/decisions/0002-job-memory-models.md.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from segfly.base.camera import Camera
from segfly.inputs.survey import load_cameras
from segfly.recon.healing import dense_remedy
from segfly.recon.mvs_settings import MvsSettings, mvs_memory_mb
from segfly.synth.config import SynthConfig
from segfly.synth.flight import plan_size

_INTEGER = "int64"
PLAN_COLUMNS = ["modality", "altitude_m", "camera_id", "width", "height"]


def _no_frames(columns) -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype="object" if c in ("modality", "camera_id") else _INTEGER) for c in columns})


@dataclass(frozen=True)
class PlannedScene:
    """A scene's frames before its manifest is built: a row per frame (PLAN_COLUMNS), and its cameras."""

    frames: pd.DataFrame = field(default_factory=lambda: _no_frames(PLAN_COLUMNS))
    cameras: dict[str, Camera] = field(default_factory=dict)

    @classmethod
    def synthetic(cls, settings: dict) -> PlannedScene:
        """A synthetic scene's frames from its flight plan: per altitude its lines times their frames, an RGB frame
        and, with thermal, its twin."""
        config = SynthConfig(**settings)
        cameras = config.cameras()
        rows = []
        for altitude in config.altitudes_m:
            lines, per_line = plan_size(
                config.size_m, altitude, cameras["rgb"], config.forward_overlap, config.side_overlap
            )
            for modality, camera in cameras.items():
                rows.append((modality, int(altitude), modality, camera.width, camera.height, lines * per_line))
        table = pd.DataFrame(rows, columns=[*PLAN_COLUMNS, "n"])
        return cls(table.loc[np.repeat(table.index, table.n), PLAN_COLUMNS].reset_index(drop=True), cameras)


def manifest_columns(frames_path: str, columns: list[str], planned: PlannedScene | None = None) -> pd.DataFrame:
    """A scene's manifest columns; while the manifest is still to be built, those of ``planned`` (none without)."""
    if not os.path.exists(frames_path):
        if planned is not None and set(columns) <= set(planned.frames.columns):
            return planned.frames[columns]
        return _no_frames(columns)
    return pd.read_parquet(frames_path, columns=columns)


def modality_frames(frames_path: str, modality: str, planned: PlannedScene | None = None) -> int:
    """The number of frames of one modality in a scene's manifest (``planned``'s before it is built)."""
    frames = manifest_columns(frames_path, ["modality"], planned)
    return int((frames.modality == modality).sum())


def synth_mem_mb(settings: dict, threads: int) -> int:
    """Generating a synthetic scene: per rendering process the world, the sun map and buffers of about 150 bytes
    a pixel of the larger camera, above 1.5 GB of interpreter and world."""
    defaults = SynthConfig()
    cameras = [settings.get("rgb_camera", defaults.rgb_camera)]
    if settings["thermal"]:
        cameras.append(settings.get("thermal_camera", defaults.thermal_camera))
    pixels = max(c["width"] * c["height"] for c in cameras)
    return int(1500 + threads * (1000 + 150 * pixels / 1e6))


def mvs_mem_mb(
    frames_path: str,
    cameras_path: str,
    modality: str,
    settings: MvsSettings,
    heal: bool,
    threads: int,
    planned: PlannedScene | None = None,
) -> int:
    """segfly.recon.mvs_settings.mvs_memory_mb for one modality's frames (their ground footprint from the sparse
    stage's cameras, ``planned``'s while those are still to be made; the samples alone bound fusion without
    either), at the larger of ``settings`` and those a retry takes where the gates heal (segfly.recon.healing)."""
    frames = manifest_columns(frames_path, PLAN_COLUMNS, planned)
    frames = frames[frames.modality == modality]
    cameras = load_cameras(cameras_path) if os.path.exists(cameras_path) else (planned.cameras if planned else {})
    focal = frames.camera_id.map({k: c.fx for k, c in cameras.items()}).astype(float) if cameras else None
    tried = [settings, dense_remedy(settings)[0]] if heal else [settings]
    return max(mvs_memory_mb(frames, focal, s, threads) for s in tried)


def render_mem_mb(
    frames_path: str, modality: str, cloud_path: str, threads: int = 1, planned: PlannedScene | None = None
) -> int:
    """Rendering one modality's frames at their full size, ``threads`` at a time: 60 B a pixel of the largest
    frame per worker (label, depth, each stage's copies and the temporaries a worker keeps for its next frame),
    three times the cloud file, 1 GB of interpreter and libraries."""
    frames = manifest_columns(frames_path, ["modality", "width", "height"], planned)
    pixels = (frames.width * frames.height)[frames.modality == modality]
    cloud_mb = os.path.getsize(cloud_path) / 1e6 if os.path.exists(cloud_path) else 0
    return int(1000 + 60 * threads * (pixels.max() if len(pixels) else 0) / 1e6 + 3 * cloud_mb)
