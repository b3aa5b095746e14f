"""The frame manifest (``frames.parquet``): one row per frame of every scene, the index later stages read.

Columns: scene, split, season, environment, modality, altitude_m, frame_id, survey (folder),
image_path, label_path (manual label or null), is_manual, width, height, camera_id, timestamp_s,
the world-to-camera pose (qw, qx, qy, qz, tx, ty, tz), the camera centre (cx_w, cy_w, cz_w) and
pair_id (the RGB-T twin, or null). Paths are as given in the scene sheet joined with the survey's
relative paths, so the manifest is valid from the workflow's working directory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.camera import POSE_FIELDS
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.survey import pose_of, validate_survey

COLUMNS = [
    "scene",
    "split",
    "season",
    "environment",
    "modality",
    "altitude_m",
    "frame_id",
    "survey",
    "image_path",
    "label_path",
    "is_manual",
    "width",
    "height",
    "camera_id",
    "timestamp_s",
    *POSE_FIELDS,
    "cx_w",
    "cy_w",
    "cz_w",
    "pair_id",
]
POSE_TABLE_COLUMNS = ["frame_id", *POSE_FIELDS]  # a geometry stage's refined poses


def scene_manifest(
    scene: str,
    survey: str | Path,
    taxonomy: Taxonomy,
    split: str,
    season: str = "",
    environment: str = "",
    decode_images: bool = False,
    threads: int = 4,
) -> pd.DataFrame:
    """Validate one scene's survey and return its manifest rows (raises SurveyError on bad input)."""
    survey = Path(survey)
    _, _, frames = validate_survey(survey, taxonomy, decode_images=decode_images, threads=threads)
    centres = np.array([pose_of(r).center for r in frames.itertuples(index=False)]).reshape(-1, 3)
    out = pd.DataFrame(
        {
            "scene": scene,
            "split": split,
            "season": season,
            "environment": environment,
            "modality": frames.modality,
            "altitude_m": frames.altitude_m.astype("int32"),
            "frame_id": frames.frame_id,
            "survey": str(survey),
            "image_path": [str(survey / p) for p in frames.image],
            "label_path": [str(survey / p) if isinstance(p, str) else None for p in frames.label],
            "is_manual": frames.label.notna(),
            "width": frames.width.astype("int32"),
            "height": frames.height.astype("int32"),
            "camera_id": frames.camera_id,
            "timestamp_s": frames.timestamp_s.astype(float),
        }
    )
    for c in POSE_FIELDS:
        out[c] = frames[c].astype(float)
    out["cx_w"], out["cy_w"], out["cz_w"] = centres[:, 0], centres[:, 1], centres[:, 2]
    out["pair_id"] = frames["pair_id"].where(frames["pair_id"].notna(), None) if "pair_id" in frames else None
    return out[COLUMNS].sort_values(["modality", "altitude_m", "frame_id"], ignore_index=True)


def combine(manifests: list[pd.DataFrame]) -> pd.DataFrame:
    """All scenes in one table; frame ids must be unique within a scene (checked at ingest)."""
    return pd.concat(manifests, ignore_index=True)[COLUMNS]


def summary(frames: pd.DataFrame) -> pd.DataFrame:
    """Frame counts per scene, modality and altitude, with the number of manual labels."""
    return frames.groupby(["scene", "split", "modality", "altitude_m"], as_index=False).agg(
        frames=("frame_id", "size"), manual=("is_manual", "sum")
    )


def pose_table(poses: dict) -> pd.DataFrame:
    """frame_id -> Pose as a geometry stage's pose table (POSE_TABLE_COLUMNS), sorted by frame."""
    rows = [(frame_id, *pose.quaternion, *pose.t) for frame_id, pose in sorted(poses.items())]
    return pd.DataFrame(rows, columns=POSE_TABLE_COLUMNS)


def frame_poses(frames: pd.DataFrame, refined: pd.DataFrame | None = None) -> dict:
    """frame_id -> Pose: a geometry stage's refined pose where it has one, else the recorded pose."""
    poses = {row.frame_id: pose_of(row) for row in frames.itertuples(index=False)}
    if refined is not None:
        poses.update({row.frame_id: pose_of(row) for row in refined.itertuples(index=False)})
    return poses
