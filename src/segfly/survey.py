"""The survey input format: what a drone survey hands over, and its validation.

One scene is one folder (README, "Survey input format")::

    survey.yaml                         format version, scene name, world frame (metric, z up)
    cameras.yaml                        calibration per camera id (camera.py conventions)
    poses.csv                           one row per frame (POSE_COLUMNS), world-to-camera poses
    images/<modality>/<alt>m/<frame_id>.<jpg|png>
    labels/<frame_id>.png               optional manual labels: 8-bit class ids (taxonomy.yaml)
    truth/                              synthetic surveys only: held-out ground truth

:func:`validate_survey` reads all of it and reports every problem with the file it is in.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from PIL import Image

from .camera import Camera, Pose
from .io import ImageReadError, read_image, write_yaml
from .taxonomy import Taxonomy

FORMAT = "segfly-survey/1"
MODALITIES = ("rgb", "thermal")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")
POSE_COLUMNS = ["frame_id", "modality", "altitude_m", "image", "camera_id", "timestamp_s",
                "qw", "qx", "qy", "qz", "tx", "ty", "tz"]
OPTIONAL_POSE_COLUMNS = ["pair_id"]  # thermal frame <-> its RGB twin (RGB-T surveys)
MAX_REPORTED = 50


class SurveyError(ValueError):
    """A survey failed validation; ``problems`` lists each one as 'file: what is wrong'."""

    def __init__(self, root: Path, problems: list[str]):
        self.root, self.problems = root, problems
        shown = "\n".join(f"  - {p}" for p in problems[:MAX_REPORTED])
        more = f"\n  ... and {len(problems) - MAX_REPORTED} more" if len(problems) > MAX_REPORTED else ""
        super().__init__(f"survey {root} has {len(problems)} problem(s):\n{shown}{more}")


# --------------------------------------------------------------------------- readers
def load_metadata(root: Path) -> dict:
    path = root / "survey.yaml"
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise SurveyError(root, [f"{path}: 'format: {FORMAT}' is missing"])
    return data


def load_cameras(path: Path) -> dict[str, Camera]:
    data = yaml.safe_load(Path(path).read_text()) or {}
    cameras = {}
    for camera_id, spec in data.items():
        if spec.get("model", "OPENCV") not in ("OPENCV", "PINHOLE"):
            raise ValueError(f"{path}: camera {camera_id}: model must be OPENCV or PINHOLE")
        try:
            cameras[str(camera_id)] = Camera.from_dict(spec, str(camera_id))
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: camera {camera_id}: {err!r}") from err
    return cameras


def write_cameras(path: Path, cameras: dict[str, Camera]) -> None:
    write_yaml(path, {cid: cam.to_dict() for cid, cam in cameras.items()})


def load_poses(path: Path) -> pd.DataFrame:
    poses = pd.read_csv(path, dtype={"frame_id": str, "modality": str, "image": str,
                                     "camera_id": str, "pair_id": str})
    missing = [c for c in POSE_COLUMNS if c not in poses.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    return poses


def pose_of(row) -> Pose:
    """The world-to-camera pose of a poses.csv / frames.parquet row."""
    return Pose.from_quaternion([row.qw, row.qx, row.qy, row.qz], [row.tx, row.ty, row.tz])


def poses_table(rows: list[dict]) -> pd.DataFrame:
    """Build a poses.csv table from dicts holding the columns and a ``pose`` (:class:`Pose`)."""
    records = []
    for r in rows:
        q, t = r["pose"].quaternion, r["pose"].t
        rec = {k: v for k, v in r.items() if k != "pose"}
        rec.update(qw=q[0], qx=q[1], qy=q[2], qz=q[3], tx=t[0], ty=t[1], tz=t[2])
        records.append(rec)
    table = pd.DataFrame.from_records(records)
    extra = [c for c in table.columns if c not in POSE_COLUMNS]
    return table[POSE_COLUMNS + extra]


# --------------------------------------------------------------------------- validation
def _check_rows(poses: pd.DataFrame, cameras: dict[str, Camera], root: Path) -> list[str]:
    csv = root / "poses.csv"
    problems = []
    for dup in poses.loc[poses.frame_id.duplicated(), "frame_id"].unique():
        problems.append(f"{csv}: frame_id {dup} appears more than once")
    for i, row in enumerate(poses.itertuples(index=False), start=2):  # line 1 is the header
        where = f"{csv} line {i} ({row.frame_id})"
        if not isinstance(row.image, str) or not row.image.strip():
            problems.append(f"{where}: no image path given")
        if row.modality not in MODALITIES:
            problems.append(f"{where}: modality {row.modality!r} is not one of {MODALITIES}")
        if row.camera_id not in cameras:
            problems.append(f"{where}: camera_id {row.camera_id!r} is not in cameras.yaml")
        values = [row.qw, row.qx, row.qy, row.qz, row.tx, row.ty, row.tz, row.altitude_m]
        if not all(isinstance(v, (int, float, np.number)) and math.isfinite(v) for v in values):
            problems.append(f"{where}: pose and altitude must be finite numbers")
        elif math.hypot(row.qw, row.qx, row.qy, row.qz) < 1e-9:
            problems.append(f"{where}: quaternion is zero")
    return problems


def _image_size(path: Path, decode: bool) -> tuple[int, int]:
    if decode:
        image = read_image(path)
        return image.shape[1], image.shape[0]
    try:
        with Image.open(path) as im:
            size = im.size
            im.verify()
        return size
    except Exception as err:  # PIL raises many types for a broken file
        raise ImageReadError(f"{path}: cannot read image ({err})") from err


def _check_images(poses: pd.DataFrame, cameras: dict[str, Camera], root: Path, decode: bool,
                  threads: int) -> tuple[list[str], dict[str, tuple[int, int]]]:
    problems, sizes = [], {}
    csv = root / "poses.csv"
    existing = []
    for row in poses.itertuples(index=False):
        if not isinstance(row.image, str):
            continue  # reported by _check_rows
        if not (root / row.image).is_file():
            problems.append(f"{csv}: frame {row.frame_id}: image {root / row.image} does not exist")
        else:
            existing.append(row)

    def check(row):
        try:
            return row, _image_size(root / row.image, decode), None
        except ImageReadError as err:
            return row, None, str(err)

    with ThreadPoolExecutor(max(1, threads)) as pool:
        for row, size, error in pool.map(check, existing):
            if error:
                problems.append(error)
                continue
            sizes[row.frame_id] = size
            camera = cameras.get(row.camera_id)
            if camera is not None and size != camera.size:
                problems.append(f"{root / row.image}: image is {size[0]}x{size[1]} but camera "
                                f"{row.camera_id} is {camera.width}x{camera.height}")

    referenced = {(root / p).resolve() for p in poses.image if isinstance(p, str)}
    images_dir = root / "images"
    if images_dir.is_dir():
        for path in sorted(images_dir.rglob("*")):
            if path.suffix.lower() in IMAGE_SUFFIXES and path.resolve() not in referenced:
                problems.append(f"{path}: image has no row in {csv}")
    return problems, sizes


def _check_labels(poses: pd.DataFrame, sizes: dict, root: Path, taxonomy: Taxonomy) -> tuple[list[str], dict]:
    problems, labels = [], {}
    labels_dir = root / "labels"
    if not labels_dir.is_dir():
        return problems, labels
    frame_ids = set(poses.frame_id)
    for path in sorted(labels_dir.glob("*")):
        if path.name.startswith("."):
            continue
        if path.suffix.lower() != ".png":
            problems.append(f"{path}: labels must be single-channel 8-bit PNG files")
            continue
        frame_id = path.stem
        if frame_id not in frame_ids:
            problems.append(f"{path}: label for frame {frame_id}, which is not in poses.csv")
            continue
        try:
            label = read_image(path, grayscale=True)
        except ImageReadError as err:
            problems.append(str(err))
            continue
        if label.dtype != np.uint8:
            problems.append(f"{path}: label must be 8-bit, got {label.dtype}")
            continue
        if frame_id in sizes and (label.shape[1], label.shape[0]) != sizes[frame_id]:
            w, h = sizes[frame_id]
            problems.append(f"{path}: label is {label.shape[1]}x{label.shape[0]} but its image is {w}x{h}")
            continue
        bad = taxonomy.invalid_ids(label)
        if bad:
            problems.append(f"{path}: class ids {bad} are not in the taxonomy ({taxonomy.source})")
            continue
        labels[frame_id] = path
    return problems, labels


def validate_survey(root: str | Path, taxonomy: Taxonomy, decode_images: bool = False,
                    threads: int = 4) -> tuple[dict, dict[str, Camera], pd.DataFrame]:
    """Check a survey folder; return (metadata, cameras, frames) or raise :class:`SurveyError`.

    ``frames`` is poses.csv plus ``width``, ``height`` and ``label`` (manual label path or None).
    """
    root = Path(root)
    if not root.is_dir():
        raise SurveyError(root, [f"{root}: survey folder does not exist"])
    for name in ("survey.yaml", "cameras.yaml", "poses.csv"):
        if not (root / name).is_file():
            raise SurveyError(root, [f"{root / name}: required file is missing"])
    try:
        metadata = load_metadata(root)
        cameras = load_cameras(root / "cameras.yaml")
        poses = load_poses(root / "poses.csv")
    except (ValueError, yaml.YAMLError, pd.errors.ParserError) as err:
        if isinstance(err, SurveyError):
            raise
        raise SurveyError(root, [str(err)]) from err

    problems = _check_rows(poses, cameras, root)
    image_problems, sizes = _check_images(poses, cameras, root, decode_images, threads)
    label_problems, labels = _check_labels(poses, sizes, root, taxonomy)
    problems += image_problems + label_problems
    if problems:
        raise SurveyError(root, problems)

    frames = poses.copy()
    frames["width"] = [sizes[f][0] for f in frames.frame_id]
    frames["height"] = [sizes[f][1] for f in frames.frame_id]
    frames["label"] = [str(labels[f].relative_to(root)) if f in labels else None for f in frames.frame_id]
    return metadata, cameras, frames
