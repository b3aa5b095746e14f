"""What a job asks of the machine: the memory models behind the rules' ``resources: mem_mb``.

Each model is evaluated by Snakemake when it plans a job and again when the job starts, so it reads what exists
then: a manifest or a sparse model still to be built counts as empty (a dry run plans a whole project before
any of it exists). The measurements each model was sized on are in docs/decisions/0002-job-memory-models.md.
"""

from __future__ import annotations

import os

import pandas as pd

from segfly.inputs.survey import load_cameras
from segfly.recon.healing import dense_remedy
from segfly.recon.mvs_settings import MvsSettings, mvs_memory_mb
from segfly.synth.config import SynthConfig

_INTEGER = "int64"


def manifest_columns(frames_path: str, columns: list[str]) -> pd.DataFrame:
    """A scene's manifest columns; no rows while the manifest is still to be built."""
    if not os.path.exists(frames_path):
        return pd.DataFrame({c: pd.Series(dtype=_INTEGER if c != "modality" else "object") for c in columns})
    return pd.read_parquet(frames_path, columns=columns)


def modality_frames(frames_path: str, modality: str) -> int:
    """The number of frames of one modality in a scene's manifest."""
    frames = manifest_columns(frames_path, ["modality"])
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
    frames_path: str, cameras_path: str, modality: str, settings: MvsSettings, heal: bool, threads: int
) -> int:
    """segfly.recon.mvs_settings.mvs_memory_mb for one modality's frames (their ground footprint from the sparse
    stage's cameras; the samples alone bound fusion while those are still to be made), at the larger of
    ``settings`` and those a retry takes where the gates heal (segfly.recon.healing)."""
    frames = manifest_columns(frames_path, ["modality", "width", "height", "altitude_m", "camera_id"])
    frames = frames[frames.modality == modality]
    cameras = load_cameras(cameras_path) if os.path.exists(cameras_path) else {}
    focal = frames.camera_id.map({k: c.fx for k, c in cameras.items()}).astype(float) if cameras else None
    tried = [settings, dense_remedy(settings)[0]] if heal else [settings]
    return max(mvs_memory_mb(frames, focal, s, threads) for s in tried)


def render_mem_mb(frames_path: str, modality: str, cloud_path: str, threads: int = 1) -> int:
    """Rendering one modality's frames at their full size, ``threads`` at a time: 60 B a pixel of the largest
    frame per worker (label, depth, each stage's copies and the temporaries a worker keeps for its next frame),
    three times the cloud file, 1 GB of interpreter and libraries."""
    frames = manifest_columns(frames_path, ["modality", "width", "height"])
    pixels = (frames.width * frames.height)[frames.modality == modality]
    cloud_mb = os.path.getsize(cloud_path) / 1e6 if os.path.exists(cloud_path) else 0
    return int(1000 + 60 * threads * (pixels.max() if len(pixels) else 0) / 1e6 + 3 * cloud_mb)
