"""The survey input format: what a drone survey hands over, and its validation.

One scene is one folder (docs/formats.md, "The survey input format")::

    survey.yaml                         format version, scene name, world frame (metric, z up)
    cameras.yaml                        calibration per camera id (camera.py conventions)
    poses.csv                           one row per frame (POSE_COLUMNS), world-to-camera poses
    images/<modality>/<alt>m/<frame_id>.<jpg|png>
    labels/<frame_id>.png               optional manual labels: 8-bit class ids or palette colours (labels_io)
    truth/                              synthetic surveys only: held-out ground truth

:func:`validate_survey` reads all of it and reports every problem with the file it is in.

Image paths in poses.csv are relative and lie under ``images/`` as written (no ``..``, no absolute
path); a symlink there may point anywhere (``ingest-dji`` links the drone's folder so). Altitudes are
whole metres, as the ``<alt>m`` folders that name them; a quaternion is a rotation when its norm is 1
within :data:`QUATERNION_TOLERANCE` (4-decimal CSVs are off by ~1e-4) and is stored normalised.
"""

from __future__ import annotations

import math
import posixpath
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from PIL import Image

from segfly.base.camera import POSE_FIELDS, QUATERNION_FIELDS, Camera, Pose, camera_problems, finite_number
from segfly.base.io import IMAGE_SUFFIXES, ImageReadError, decode_strictly, write_yaml
from segfly.base.jpeg import cut_short
from segfly.base.names import name_problem
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.labels_io import LabelFileError, read_label_file

FORMAT = "segfly-survey/1"
MODALITIES = ("rgb", "thermal")
POSE_COLUMNS = [
    "frame_id",
    "modality",
    "altitude_m",
    "image",
    "camera_id",
    "timestamp_s",
    *POSE_FIELDS,
]
OPTIONAL_POSE_COLUMNS = ["pair_id"]  # thermal frame <-> its RGB twin (RGB-T surveys)
NUMERIC_POSE_COLUMNS = ["altitude_m", "timestamp_s", *POSE_FIELDS]
QUATERNION_TOLERANCE = 0.01
_ALTITUDE_FOLDER = re.compile(r"(\d+(?:\.\d*)?)m")
MAX_REPORTED = 50


class SurveyError(ValueError):
    """A survey failed validation; ``problems`` lists each one as 'file: what is wrong'."""

    def __init__(self, root: Path, problems: list[str]):
        self.root, self.problems = root, problems
        shown = "\n".join(f"  - {p}" for p in problems[:MAX_REPORTED])
        more = f"\n  ... and {len(problems) - MAX_REPORTED} more" if len(problems) > MAX_REPORTED else ""
        super().__init__(f"survey {root} has {len(problems)} problem(s):\n{shown}{more}")


# --------------------------------------------------------------------------- readers
def read_yaml(path: Path):
    """A YAML file's content; a syntax error names the file, line and column (ValueError)."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not a text file ({err.reason} at byte {err.start})") from err
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err)
        raise ValueError(f"{path}: not valid YAML{where}: {problem}") from err


def load_metadata(root: Path) -> dict:
    path = root / "survey.yaml"
    data = read_yaml(path)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise SurveyError(root, [f"{path}: 'format: {FORMAT}' is missing"])
    return data


POSE_SOURCES = ("rtk", "gnss")  # survey.yaml pose_accuracy.source: RTK-corrected or plain (consumer) GNSS


def pose_accuracy(root: str | Path, modality: str | None = None) -> dict | None:
    """survey.yaml's optional ``pose_accuracy`` (source, position_m, attitude_deg: how far the recorded
    poses may be off, one standard deviation), checked; None when the survey states none. A modality may
    state its own ``position_m`` (``thermal: {position_m: 1.6}``: an unsynchronised camera's frames carry
    another trigger's position); with ``modality``, that one is the ``prior_position_m`` of its frames."""
    path = Path(root) / "survey.yaml"
    stated = (read_yaml(path) or {}).get("pose_accuracy")
    if stated is None:
        return None
    values = [finite_number(stated.get(k)) for k in ("position_m", "attitude_deg")] if isinstance(stated, dict) else []
    own = {m: stated.get(m) for m in MODALITIES if isinstance(stated, dict) and m in stated}
    own_values = [finite_number(v.get("position_m")) if isinstance(v, dict) else None for v in own.values()]
    own_ok = all(v is not None and v >= 0 for v in own_values)
    if not values or stated.get("source") not in POSE_SOURCES or any(v is None or v < 0 for v in values) or not own_ok:
        raise SurveyError(
            Path(root),
            [
                f"{path}: pose_accuracy must be {{source: {' | '.join(POSE_SOURCES)}, "
                f"position_m: metres >= 0, attitude_deg: degrees >= 0}} (and optionally per modality "
                f"{{position_m: metres >= 0}}), got {stated!r}"
            ],
        )
    accuracy = {"source": stated["source"], "position_m": values[0], "attitude_deg": values[1]}
    if modality in own:
        accuracy["prior_position_m"] = float(own[modality]["position_m"])
    return accuracy


def read_cameras(path: Path) -> tuple[dict[str, Camera], list[str]]:
    """cameras.yaml's usable cameras and every problem found in it ('file: camera id: problem')."""
    data = read_yaml(path)
    if data is None:
        return {}, [f"{path}: file is empty; expected one calibration per camera id"]
    if not isinstance(data, dict):
        return {}, [
            f"{path}: must map camera ids to calibrations (<camera id>: {{width: ..., fx: ...}}), "
            f"got a {type(data).__name__}: {str(data)[:60]}"
        ]
    cameras, problems = {}, []
    for camera_id, spec in data.items():
        found = camera_problems(spec)
        found += [p for p in [name_problem(str(camera_id), "camera id")] if p]
        problems += [f"{path}: camera {camera_id}: {p}" for p in found]
        if not found:
            cameras[str(camera_id)] = Camera.from_dict(spec, str(camera_id))
    return cameras, problems


def load_cameras(path: Path) -> dict[str, Camera]:
    cameras, problems = read_cameras(path)
    if problems:
        raise ValueError("; ".join(problems))
    return cameras


def write_cameras(path: Path, cameras: dict[str, Camera], notes: dict[str, dict] | None = None) -> None:
    """cameras.yaml; ``notes``: per camera id, keys written beside its calibration (the DJI ingest's
    ``focal_from`` and ``refine_focal``)."""
    notes = notes or {}
    write_yaml(path, {cid: {**cam.to_dict(), **notes.get(cid, {})} for cid, cam in cameras.items()})


def focal_to_refine(path: Path) -> set[str]:
    """The camera ids of cameras.yaml whose focal no calibration backs (``refine_focal: true``)."""
    data = read_yaml(path) or {}
    return {str(cid) for cid, spec in data.items() if isinstance(spec, dict) and spec.get("refine_focal") is True}


def load_poses(path: Path) -> pd.DataFrame:
    try:
        poses = pd.read_csv(
            path, dtype={"frame_id": str, "modality": str, "image": str, "camera_id": str, "pair_id": str}
        )
    except pd.errors.EmptyDataError as err:
        raise ValueError(
            f"{path}: file is empty; expected a header line with the columns "
            f"{','.join(POSE_COLUMNS)} and one row per frame"
        ) from err
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable CSV table ({str(err).strip()})") from err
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
        rec.update(zip(POSE_FIELDS, [*q, *t]))
        records.append(rec)
    table = pd.DataFrame.from_records(records)
    extra = [c for c in table.columns if c not in POSE_COLUMNS]
    return table[POSE_COLUMNS + extra]


# --------------------------------------------------------------------------- validation
def _numeric_cells(poses: pd.DataFrame, csv: Path) -> tuple[pd.DataFrame, list[str]]:
    """The numeric columns as floats; every cell that is not a finite number named by line and column."""
    poses, problems = poses.copy(), []
    for column in NUMERIC_POSE_COLUMNS:
        values = pd.to_numeric(poses[column], errors="coerce").astype(float)
        for i in np.flatnonzero(~np.isfinite(values.to_numpy())):
            raw = poses[column].iloc[i]
            shown = repr(raw) if isinstance(raw, str) else f"{float(raw):g}"
            what = "is empty" if pd.isna(raw) else f"{shown} is not a finite number"
            problems.append(f"{csv} line {i + 2} ({poses.frame_id.iloc[i]}): {column} {what}")
        poses[column] = values
    return poses, problems


def _image_path_problem(image) -> str | None:
    """Why a poses.csv image path cannot be opened safely (None when it can): it must be written
    relative to the survey, under images/, without leaving it."""
    if not isinstance(image, str) or not image.strip():
        return "no image path given"
    normal = posixpath.normpath(image)
    if posixpath.isabs(image) or Path(image).is_absolute() or normal == ".." or normal.startswith("../"):
        return f"image path {image!r} leaves the survey folder (paths are relative to it, under images/)"
    if not normal.startswith("images/"):
        return f"image path {image!r} is not under images/ (images/<modality>/<altitude>m/<file>)"
    return None


def _folder_problems(row) -> list[str]:
    """A row whose images/<modality>/<alt>m/ folder says otherwise than its columns."""
    parts = posixpath.normpath(row.image).split("/")
    problems = []
    if len(parts) >= 3 and parts[1] in MODALITIES and row.modality in MODALITIES and parts[1] != row.modality:
        problems.append(f"modality {row.modality} contradicts its image folder images/{parts[1]}/ ({row.image})")
    level = _ALTITUDE_FOLDER.fullmatch(parts[2]) if len(parts) >= 4 else None
    if level and math.isfinite(row.altitude_m) and float(level.group(1)) != row.altitude_m:
        problems.append(f"altitude_m {row.altitude_m:g} contradicts its image folder {parts[2]}/ ({row.image})")
    return problems


def _pose_problems(row) -> list[str]:
    values = [row.qw, row.qx, row.qy, row.qz]
    problems = []
    if all(math.isfinite(v) for v in values):
        norm = math.hypot(*values)
        if norm < 1e-9:
            problems.append("quaternion is zero (not a rotation)")
        elif abs(norm - 1.0) > QUATERNION_TOLERANCE:
            problems.append(
                f"quaternion ({', '.join(f'{v:g}' for v in values)}) has norm {norm:.4g}, a rotation's "
                f"is 1 (within {QUATERNION_TOLERANCE}): check the values and the column order qw,qx,qy,qz"
            )
    if math.isfinite(row.altitude_m) and (row.altitude_m <= 0 or not float(row.altitude_m).is_integer()):
        problems.append(
            f"altitude_m {row.altitude_m:g} must be a positive whole number of metres: altitude levels "
            "name the images/<modality>/<alt>m/ folders and every output (round it)"
        )
    return problems


def _pair_problems(row, modality_of: dict) -> list[str]:
    """A pair_id must name a frame of the other modality (a thermal frame's RGB twin, or the reverse)."""
    pair = getattr(row, "pair_id", None)
    if not isinstance(pair, str) or not pair:
        return []
    if pair not in modality_of:
        return [f"pair_id {pair!r} names no frame of poses.csv"]
    if modality_of[pair] == row.modality:
        return [f"pair_id {pair!r} is another {row.modality} frame (a pair is one RGB and one thermal frame)"]
    return []


def _check_rows(poses: pd.DataFrame, camera_ids: set | None, root: Path) -> tuple[list[str], np.ndarray]:
    """Problems of the rows (numeric columns already floats) and which rows have an image path to open.

    ``camera_ids``: those of cameras.yaml; None when it has problems of its own (reported on their own)."""
    csv = root / "poses.csv"
    problems = [] if len(poses) else [f"{csv}: has a header but no frame rows"]
    for dup in poses.loc[poses.frame_id.duplicated() & poses.frame_id.notna(), "frame_id"].unique():
        problems.append(f"{csv}: frame_id {dup} appears more than once")
    for image in poses.loc[poses.image.duplicated() & poses.image.notna(), "image"].unique():
        sharing = ", ".join(poses.frame_id[poses.image == image].astype(str))
        problems.append(f"{csv}: frames {sharing} share one image {image} (each frame has its own)")
    modality_of = dict(zip(poses.frame_id, poses.modality))
    openable = np.ones(len(poses), bool)
    for i, row in enumerate(poses.itertuples(index=False)):
        where = f"{csv} line {i + 2} ({row.frame_id})"  # line 1 is the header
        found = []
        if not isinstance(row.frame_id, str) or not row.frame_id.strip():
            found.append("no frame_id given")
        elif problem := name_problem(row.frame_id, "frame_id"):
            found.append(f"{problem}: it names the frame's output files")
        found += _pair_problems(row, modality_of)
        if row.modality not in MODALITIES:
            found.append(f"modality {row.modality!r} is not one of {MODALITIES}")
        if camera_ids is not None and row.camera_id not in camera_ids:
            found.append(f"camera_id {row.camera_id!r} is not in cameras.yaml")
        path_problem = _image_path_problem(row.image)
        openable[i] = path_problem is None
        found += [path_problem] if path_problem else _folder_problems(row)
        problems += [f"{where}: {p}" for p in found + _pose_problems(row)]
    return problems, openable


def _image_size(path: Path, decode: bool) -> tuple[int, int]:
    """(width, height) from the header; ``decode``: the whole image decoded, a decoding error fatal."""
    try:
        with Image.open(path) as im:
            size, jpeg = im.size, im.format in ("JPEG", "MPO")
            if jpeg and cut_short(path):
                raise ImageReadError(f"{path}: JPEG is cut short (no end-of-image marker): a broken copy or download")
            im.load() if decode and not jpeg else im.verify()
    except ImageReadError:
        raise
    except Exception as err:  # PIL raises many types for a broken file
        raise ImageReadError(f"{path}: cannot read image ({err})") from err
    if decode and jpeg:
        decode_strictly(path)  # libjpeg's warnings are errors here (libtiff's about unknown tags are not)
    return size


def _check_images(
    poses: pd.DataFrame, cameras: dict[str, Camera], root: Path, decode: bool, threads: int
) -> tuple[list[str], dict[str, tuple[int, int]]]:
    """``poses``: the rows whose image path may be opened."""
    problems, sizes = [], {}
    csv = root / "poses.csv"
    existing = []
    for row in poses.itertuples(index=False):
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
                problems.append(
                    f"{root / row.image}: image is {size[0]}x{size[1]} but camera "
                    f"{row.camera_id} is {camera.width}x{camera.height}"
                )

    referenced = {(root / p).resolve() for p in poses.image}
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
            problems.append(f"{path}: labels must be PNG files (8-bit class ids, or colours of the taxonomy's palette)")
            continue
        frame_id = path.stem
        if frame_id not in frame_ids:
            problems.append(f"{path}: label for frame {frame_id}, which is not in poses.csv")
            continue
        try:
            read_label_file(path, taxonomy, sizes.get(frame_id))
        except LabelFileError as err:
            problems.append(str(err))
            continue
        labels[frame_id] = path
    return problems, labels


def _normalised_quaternions(poses: pd.DataFrame) -> pd.DataFrame:
    """Quaternions within QUATERNION_TOLERANCE of unit length, stored at unit length."""
    q = poses[QUATERNION_FIELDS].to_numpy(float)
    poses[QUATERNION_FIELDS] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return poses


def validate_survey(
    root: str | Path, taxonomy: Taxonomy, decode_images: bool = False, threads: int = 4
) -> tuple[dict, dict[str, Camera], pd.DataFrame]:
    """Check a survey folder; return (metadata, cameras, frames) or raise :class:`SurveyError`.

    ``frames`` is poses.csv (unit quaternions, numeric columns as floats) plus ``width``, ``height``
    and ``label`` (manual label path or None).
    """
    root = Path(root)
    if not root.is_dir():
        raise SurveyError(root, [f"{root}: survey folder does not exist"])
    for name in ("survey.yaml", "cameras.yaml", "poses.csv"):
        if not (root / name).is_file():
            raise SurveyError(root, [f"{root / name}: required file is missing"])
    try:
        metadata = load_metadata(root)
        pose_accuracy(root)  # checked here, though only SfM reads it
        cameras, problems = read_cameras(root / "cameras.yaml")
        poses, cell_problems = _numeric_cells(load_poses(root / "poses.csv"), root / "poses.csv")
    except SurveyError:
        raise
    except ValueError as err:
        raise SurveyError(root, [str(err)]) from err

    row_problems, openable = _check_rows(poses, None if problems else set(cameras), root)
    image_problems, sizes = _check_images(poses[openable], cameras, root, decode_images, threads)
    label_problems, labels = _check_labels(poses, sizes, root, taxonomy)
    problems += cell_problems + row_problems + image_problems + label_problems
    if problems:
        raise SurveyError(root, problems)

    frames = _normalised_quaternions(poses.copy())
    frames["width"] = [sizes[f][0] for f in frames.frame_id]
    frames["height"] = [sizes[f][1] for f in frames.frame_id]
    frames["label"] = [str(labels[f].relative_to(root)) if f in labels else None for f in frames.frame_id]
    return metadata, cameras, frames
