"""A folder of DJI images -> a survey in segfly's input format (docs/formats.md, "The survey input format").

- Poses: the camera centre from EXIF GPS in a local ENU frame (origin: the first image's position,
  kept in ``survey.yaml`` to map back to WGS84); the attitude from the gimbal's yaw, pitch and roll
  (DJI: degrees, Z-Y-X Euler angles in North-East-Down, yaw from north clockwise, pitch -90 = nadir).
- Cameras: one per camera model and image size, its focal from the best source the photos have
  (:mod:`segfly.inputs.dji.cameras`: DewarpData, the camera table, the 35 mm equivalent on the diagonal), named in
  ``cameras.yaml`` (``focal_from``, and ``refine_focal`` where SfM should free a focal no calibration backs)
  and in the report. One camera per modality: the frames of a second camera of the same modality (another
  drone's photos in the folder) are skipped by name, to be ingested as a scene of their own.
- Modalities: ``_T`` frames are thermal, ``_W`` / ``_V`` (and unsuffixed) RGB; a thermal frame pairs
  with the RGB frame of the same capture (file name without the suffix, else the nearest capture
  time within ``pair_window_s``). Zoom (``_Z``) and other frames are skipped and named.
- Altitude levels from DJI's RelativeAltitude: sorted, a new level where consecutive values differ by
  more than ``level_gap_m``; a level is named by its median, rounded to whole metres.

Every image that cannot be used (no GPS, no XMP, broken file, not a DJI camera, a name seen
before) is listed in ``ingest_report.md`` with the reason; the rest of the folder is ingested.

The user's data is never written through: the survey is built in a temporary folder beside the output
and renamed into place (:func:`segfly.base.io.atomic_folder`). An output folder that is or contains the DJI
folder is refused; one that already holds something else is refused unless ``force``. "Something
else" is anything but this ingest's own earlier output, recognised by its ``survey.yaml`` naming the
same DJI folder (``source.dji_folder``) and holding nothing but what the ingest writes, so a rerun
replaces its own output. An output inside the DJI folder, and any other ingest output there, is not
scanned.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from segfly.base.camera import Camera, Pose
from segfly.base.geodesy import EnuFrame
from segfly.base.io import (
    IMAGE_SUFFIXES,
    atomic_folder,
    link,
    markdown_table,
    write_csv,
    write_parquet,
    write_text,
    write_yaml,
)
from segfly.base.names import safe_name
from segfly.inputs.dji.cameras import camera_from_metadata, load_table
from segfly.inputs.dji.metadata import ImageMetadata, MetadataError, pose_accuracy, read_metadata
from segfly.inputs.survey import FORMAT, poses_table, write_cameras

log = logging.getLogger(__name__)

_SUFFIX = re.compile(r"^(?P<stem>.+?)_(?P<kind>[A-Z])$")
RGB_KINDS, THERMAL_KINDS = ("W", "V"), ("T",)
# What an ingest writes into its output folder (and Snakemake's stamp of a directory output).
WRITTEN = {
    "images",
    "poses.csv",
    "cameras.yaml",
    "survey.yaml",
    "ingest_report.md",
    "ingest_report.parquet",
    ".snakemake_timestamp",
}


class IngestError(ValueError):
    def __init__(self, path: Path, problem: str):
        self.path, self.problem = Path(path), problem
        super().__init__(f"{path}: {problem}")


@dataclass(frozen=True)
class IngestSettings:
    level_gap_m: float = 5.0
    pair_window_s: float = 1.0
    cameras: dict = field(default_factory=dict)  # entries over the camera table (segfly.inputs.dji.cameras)


def rotation_from_gimbal(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """World(ENU)-to-camera rotation of a camera with DJI gimbal angles (camera axes: OpenCV)."""
    y, p, r = np.radians([yaw_deg, pitch_deg, roll_deg])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    enu_from_ned = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
    body_from_camera = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # camera x right, y down, z forward
    return (enu_from_ned @ rz @ ry @ rx @ body_from_camera).T


def _modality(meta: ImageMetadata) -> tuple[str | None, str]:
    """(modality or None to skip, capture key shared by the twins of one trigger)."""
    match = _SUFFIX.match(meta.path.stem)
    if not match:
        return "rgb", meta.path.stem
    kind = match.group("kind")
    if kind in THERMAL_KINDS:
        return "thermal", match.group("stem")
    return ("rgb" if kind in RGB_KINDS else None), match.group("stem")


def _usable(meta: ImageMetadata) -> str | None:
    """Why an image with readable EXIF still cannot be used (None when it can)."""
    if not meta.make.upper().startswith("DJI"):
        return f"not a DJI camera (Make {meta.make!r}, Model {meta.model!r}): no gimbal attitude to pose it"
    if not meta.xmp:
        return "no DJI XMP metadata (gimbal attitude, relative altitude): was it stripped by an editor?"
    needed = ("GimbalYawDegree", "GimbalPitchDegree", "GimbalRollDegree", "RelativeAltitude")
    missing = [n for n in needed if n not in meta.xmp]
    if missing:
        return f"DJI XMP lacks {missing}"
    bad = [f"{n}={meta.xmp[n]!r}" for n in needed if meta.xmp_float(n) is None or abs(meta.xmp_float(n)) > 1e4]
    return f"DJI XMP {', '.join(bad)} is not a finite angle or altitude: a damaged file" if bad else None


def altitude_levels(relative_m: np.ndarray, gap_m: float) -> np.ndarray:
    """Level name (whole metres) per frame: clusters of the sorted relative altitudes."""
    order = np.argsort(relative_m)
    sorted_alt = relative_m[order]
    cluster = np.concatenate([[0], np.cumsum(np.diff(sorted_alt) > gap_m)])
    names = np.empty(len(relative_m), np.int64)
    for c in np.unique(cluster):
        names[order[cluster == c]] = int(round(float(np.median(sorted_alt[cluster == c]))))
    return names


def ingested_from(folder: Path) -> str | None:
    """The DJI folder an ingest output was made from (its survey.yaml's ``source.dji_folder``), else None."""
    try:
        survey = yaml.safe_load((folder / "survey.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return None
    source = survey.get("source") if isinstance(survey, dict) else None
    recorded = source.get("dji_folder") if isinstance(source, dict) else None
    return recorded if isinstance(recorded, str) else None


def _image_files(folder: Path, skip: set[Path]) -> list[Path]:
    """Image files under ``folder`` (symlinked folders not followed, as rglob), without the folders in
    ``skip``, ingest outputs and the temporary folders beside them."""
    found = []
    for root, dirs, files in os.walk(folder):
        root = Path(root)
        dirs[:] = sorted(
            d
            for d in dirs
            if (root / d).resolve() not in skip
            and ".tmp-folder-" not in d
            and not d.endswith(".replaced")
            and ingested_from(root / d) is None
        )
        found += [root / f for f in files if Path(f).suffix.lower() in IMAGE_SUFFIXES and (root / f).is_file()]
    return sorted(found)


def scan(folder: Path, skip: set[Path] = frozenset()) -> tuple[list[ImageMetadata], list[dict]]:
    """Metadata of every image under ``folder`` and the list of those skipped, with reasons."""
    metas, skipped, seen = [], [], {}
    for path in _image_files(folder, set(skip)):
        try:
            meta = read_metadata(path)
        except MetadataError as err:
            skipped.append({"file": str(path), "problem": err.problem})
            continue
        reason = _usable(meta)
        if reason is None and safe_name(path.stem) in seen:
            reason = f"file name seen before ({seen[safe_name(path.stem)]}): frame ids must be unique"
        if reason is None and _modality(meta)[0] is None:
            reason = "a zoom or other auxiliary camera frame (suffix not W, V or T)"
        if reason:
            skipped.append({"file": str(path), "problem": reason})
            continue
        seen[safe_name(path.stem)] = path
        metas.append(meta)
    return metas, skipped


def _some(names: list[str], n: int = 5) -> str:
    return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")


def _not_ours(out_dir: Path, source: Path) -> str | None:
    """Why the existing ``out_dir`` is not this ingest's own earlier output (None when it is, or is empty)."""
    entries = sorted(p.name for p in out_dir.iterdir())
    if not entries:
        return None
    recorded = ingested_from(out_dir)
    if recorded is None:
        held = "a survey" if {"survey.yaml", "poses.csv", "cameras.yaml"} & set(entries) else "files"
        return f"already holds {held} not written by segfly ingest-dji ({_some(entries)})"
    if Path(recorded) != source:
        return f"already holds the survey ingested from another folder ({recorded})"
    foreign = [e for e in entries if e not in WRITTEN]
    if (out_dir / "images").is_dir():
        foreign += [
            str(p.relative_to(out_dir))
            for p in sorted((out_dir / "images").rglob("*"))
            if not p.is_symlink() and not p.is_dir()
        ]
    if foreign:
        return f"holds files the ingest did not write ({_some(foreign)}), which replacing the survey would delete"
    return None


def check_output_folder(folder: Path, out_dir: Path, force: bool = False) -> str | None:
    """Refuse an output folder whose replacement would lose data (module docstring); returns what ``force``
    replaces (None: nothing but the ingest's own output)."""
    if not folder.exists():
        raise IngestError(folder, "no such folder: the folder of DJI images is missing")
    if not folder.is_dir():
        raise IngestError(folder, "not a folder: give the folder that holds the DJI images")
    source, out = folder.resolve(), out_dir.resolve()
    if out == source or out in source.parents:
        what = "is the DJI folder" if out == source else f"contains the DJI folder {folder}"
        raise IngestError(
            out_dir,
            f"the output folder {what}: writing the survey there would replace the "
            "photos (refused, also with --force); choose an output folder outside it",
        )
    if not (out_dir.exists() or out_dir.is_symlink()):
        return None
    if not out_dir.is_dir():
        why = "exists and is not a folder"
    else:
        why = _not_ours(out_dir, source)
    if why and not force:
        raise IngestError(
            out_dir,
            f"{why}: refusing to replace it (choose another output folder, or pass "
            "--force to replace the folder and everything in it)",
        )
    return why


def _pairs(rows: list[dict], window_s: float) -> None:
    """Set ``pair_id`` of thermal rows (and of their RGB twins) in place."""
    rgb = [r for r in rows if r["modality"] == "rgb"]
    by_key = {r["capture"]: r for r in rgb}
    for r in (r for r in rows if r["modality"] == "thermal"):
        twin = by_key.get(r["capture"])
        if twin is None and rgb:
            nearest = min(rgb, key=lambda t: abs(t["timestamp_s"] - r["timestamp_s"]))
            twin = nearest if abs(nearest["timestamp_s"] - r["timestamp_s"]) <= window_s else None
        if twin is not None:
            r["pair_id"], twin["pair_id"] = twin["frame_id"], r["frame_id"]


def camera_id_of(meta: ImageMetadata) -> str:
    return f"{_modality(meta)[0]}_{safe_name(meta.camera_key)}"


def one_camera_per_modality(metas: list[ImageMetadata]) -> tuple[list[ImageMetadata], list[dict]]:
    """The photos of each modality's most frequent camera, and the others as skipped with the reason: the
    reconstruction takes one camera a modality, and another drone's photos make a scene of their own."""
    counts = pd.Series([camera_id_of(m) for m in metas]).value_counts()
    kept_of = {}
    for camera_id in counts.index:  # most frames first
        kept_of.setdefault(camera_id.split("_", 1)[0], camera_id)
    kept, skipped = [], []
    for meta in metas:
        camera_id, modality = camera_id_of(meta), _modality(meta)[0]
        if camera_id == kept_of[modality]:
            kept.append(meta)
            continue
        skipped.append(
            {
                "file": str(meta.path),
                "problem": f"another {modality} camera ({meta.model} {meta.width}x{meta.height}, "
                f"{counts[camera_id]} frames) than the folder's {counts[kept_of[modality]]} frames of "
                f"{kept_of[modality].split('_', 1)[1]}: put its flight in a scene of its own",
            }
        )
    return kept, skipped


def usable_photos(folder: Path, skip: set[Path] = frozenset()) -> tuple[list[ImageMetadata], list[dict]]:
    """The photos the ingest takes (:func:`scan`, one camera a modality) and the skipped ones with reasons."""
    metas, skipped = scan(folder, skip)
    metas, other_cameras = one_camera_per_modality(metas)
    return metas, skipped + other_cameras


def posed_frames(
    metas: list[ImageMetadata], settings: IngestSettings, table: dict
) -> tuple[EnuFrame, dict, dict, list[dict]]:
    """The ENU frame, the cameras (their focal from the camera ``table``), where each camera's focal came from,
    and one pose row per image (``capture`` kept for pairing)."""
    frame = EnuFrame(metas[0].latitude, metas[0].longitude, metas[0].altitude_m)
    centres = frame.from_geodetic(
        np.array([m.latitude for m in metas]),
        np.array([m.longitude for m in metas]),
        np.array([m.altitude_m for m in metas]),
    )
    levels = altitude_levels(np.array([m.xmp_float("RelativeAltitude") for m in metas]), settings.level_gap_m)
    start = min((m.time for m in metas if m.time), default=None)
    cameras, focals, rows = {}, {}, []
    for meta, centre, level in zip(metas, centres, levels):
        modality, capture = _modality(meta)
        camera_id = camera_id_of(meta)
        frame_id = safe_name(meta.path.stem)  # a file name with a space or a bracket: the id names output files
        if camera_id not in cameras:
            cameras[camera_id], focals[camera_id] = camera_from_metadata(meta, camera_id, modality, table)
        R = rotation_from_gimbal(
            meta.xmp_float("GimbalYawDegree"), meta.xmp_float("GimbalPitchDegree"), meta.xmp_float("GimbalRollDegree")
        )
        rows.append(
            dict(
                frame_id=frame_id,
                modality=modality,
                altitude_m=int(level),
                image=str(Path("images") / modality / f"{level}m" / f"{frame_id}{meta.path.suffix}"),
                camera_id=camera_id,
                capture=capture,
                pair_id="",
                timestamp_s=(meta.time - start).total_seconds() if meta.time and start else 0.0,
                pose=Pose.from_center(R, centre),
                source=meta.path,
            )
        )
    _pairs(rows, settings.pair_window_s)
    return frame, cameras, focals, rows


def camera_table(cameras: dict[str, Camera], focals: dict, rows: list[dict]) -> pd.DataFrame:
    """The ingest report's cameras: size, focal in pixels, where it came from, frames."""
    return pd.DataFrame(
        [
            {
                "camera_id": cid,
                "width": cam.width,
                "height": cam.height,
                "fx": round(cam.fx, 2),
                "focal_from": focals[cid].source,
                "refine_focal": focals[cid].refine,
                "frames": sum(r["camera_id"] == cid for r in rows),
            }
            for cid, cam in cameras.items()
        ]
    )


def write_report(stem: Path, cameras: pd.DataFrame, skipped: pd.DataFrame) -> None:
    """``<stem>.md`` (the cameras, then the skipped images) and ``<stem>.parquet`` (the skipped images)."""
    write_parquet(stem.with_suffix(".parquet"), skipped)
    parts = ["## Cameras\n", markdown_table(cameras), f"\n## Skipped images ({len(skipped)})\n"]
    parts += [markdown_table(skipped) if len(skipped) else "none\n"]
    write_text(stem.with_suffix(".md"), "\n".join(parts))


def ingest_folder(
    folder: str | Path,
    out_dir: str | Path,
    scene: str,
    settings: IngestSettings = IngestSettings(),
    force: bool = False,
) -> pd.DataFrame:
    """Write the survey (images linked, not copied); returns the report of skipped images.

    ``out_dir`` is replaced as a whole, atomically; ``force`` replaces one that holds something else."""
    folder, out_dir = Path(folder), Path(out_dir)
    table = load_table(settings.cameras)  # a camera given that gives no focal is refused first
    forced = check_output_folder(folder, out_dir, force)
    metas, skipped = usable_photos(folder, skip={out_dir.resolve()})
    inside = [m.path for m in metas if out_dir.resolve() in m.path.resolve().parents]
    if inside:  # links in the DJI folder to photos kept in the output folder
        raise IngestError(
            out_dir,
            f"holds the photos that {_some([str(p) for p in inside], 3)} link to: "
            "replacing it would delete them (refused, also with --force)",
        )
    for s in skipped:
        log.warning("%s: %s (skipped)", s["file"], s["problem"])
    if not metas:
        raise MetadataError(folder, f"no usable DJI image ({len(skipped)} skipped; see the messages above)")
    frame, cameras, focals, rows = posed_frames(metas, settings, table)
    table = poses_table([{k: v for k, v in r.items() if k not in ("capture", "source")} for r in rows])
    report = pd.DataFrame(skipped, columns=["file", "problem"])
    camera_report = camera_table(cameras, focals, rows)
    for camera in camera_report.itertuples():
        log.info("camera %s: focal %.1f px from %s", camera.camera_id, camera.fx, camera.focal_from)
    if forced:  # said only now that nothing else refuses the folder
        log.warning("%s: %s; replacing it (--force)", out_dir, forced)
    with atomic_folder(out_dir.resolve()) as staging:  # resolved: a symlinked output folder stays a link
        for r in rows:
            link(r["source"], staging / r["image"], symbolic=True)  # inputs are never copied or changed
        write_csv(staging / "poses.csv", table)
        write_cameras(
            staging / "cameras.yaml",
            cameras,
            {c: {"focal_from": f.source, "refine_focal": f.refine} for c, f in focals.items()},
        )
        write_yaml(
            staging / "survey.yaml",
            {
                "format": FORMAT,
                "scene": scene,
                "modalities": sorted(set(table.modality)),
                "altitudes_m": sorted(int(a) for a in set(table.altitude_m)),
                "pose_accuracy": pose_accuracy(metas),
                "world_frame": frame.to_dict(),
                "source": {
                    "dji_folder": str(folder.resolve()),
                    "images": len(metas),
                    "skipped": len(skipped),
                    "cameras": {cid: sum(r["camera_id"] == cid for r in rows) for cid in cameras},
                },
            },
        )
        write_report(staging / "ingest_report", camera_report, report)
    log.info(
        "%s: %d images ingested (%s), %d skipped",
        folder,
        len(metas),
        ", ".join(f"{cid}: {n}" for cid, n in table.camera_id.value_counts().items()),
        len(skipped),
    )
    return report
