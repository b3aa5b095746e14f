"""Reading the held-out ground truth of a synthetic survey (``<survey>/truth/``).

Only oracle geometry and evaluation may use this; every other stage sees what a real survey has.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from segfly.base.io import read_image

if TYPE_CHECKING:
    import pandas as pd

    from segfly.base.camera import Pose

DEPTH_UNIT_M = 0.002  # depth PNGs: uint16 camera-frame z in 2 mm steps (to 131 m), 0 = no surface


def label_path(survey: Path, frame_id: str) -> Path:
    return Path(survey) / "truth" / "labels" / f"{frame_id}.png"


def depth_path(survey: Path, frame_id: str) -> Path:
    return Path(survey) / "truth" / "depth" / f"{frame_id}.png"


def encode_depth(depth_m: np.ndarray) -> np.ndarray:
    steps = np.round(depth_m / DEPTH_UNIT_M)
    return np.where(steps < 65536, steps, 0).astype(np.uint16)


def read_depth(survey: Path, frame_id: str) -> np.ndarray:
    """True depth in metres (float32), 0 where the ray hit nothing."""
    return read_image(depth_path(survey, frame_id), grayscale=True).astype(np.float32) * DEPTH_UNIT_M


def read_label(survey: Path, frame_id: str) -> np.ndarray:
    return read_image(label_path(survey, frame_id), grayscale=True)


def true_poses(survey: Path) -> dict[str, Pose]:
    from segfly.inputs.survey import pose_of

    return {row.frame_id: pose_of(row) for row in true_pose_table(survey).itertuples(index=False)}


def true_pose_table(survey: Path) -> pd.DataFrame:
    # Imported here: the label and depth readers above serve the one-frame annotation jobs (61 in the demo, 140 in
    # the test suite), which then start faster, without pandas and numba
    # (docs/decisions/0027-annotation-jobs-start-without-pandas-and-numba.md).
    from segfly.inputs.survey import load_poses

    return load_poses(Path(survey) / "truth" / "poses.csv")


def world_mesh(survey: Path) -> tuple[np.ndarray, np.ndarray]:
    """The true surface: (vertices (V, 3) float32, triangles (T, 3) uint32) of terrain and objects."""
    with np.load(Path(survey) / "truth" / "world.npz") as w:
        offset = len(w["terrain_vertices"])
        vertices = np.concatenate([w["terrain_vertices"], w["object_vertices"]]).astype(np.float32)
        triangles = np.concatenate([w["terrain_triangles"], w["object_triangles"] + offset]).astype(np.uint32)
    return vertices, triangles
