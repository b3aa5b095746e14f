"""A synthetic survey written as a DJI Mavic 3 Thermal folder would hold it, and its truth beside the folder.

The scene is generated in segfly's survey format (:func:`segfly.synth.generate_survey`: same world, flight,
recorded poses and late thermal trigger) and then written as DJI writes a flight: per altitude one folder
``DJI_<yyyymmddHHMM>_<nnn>/`` of ``DJI_<yyyymmddHHMMSS>_<nnnn>_W.JPG`` (wide camera) and ``..._T.JPG``
(thermal twin) pairs, each with EXIF GPS and DJI's XMP (:mod:`segfly.inputs.dji.write`):

- position: the recorded camera centre (consumer GNSS noise where ``gnss: consumer``) as WGS84 in the
  precision of DJI's EXIF; the thermal frame states the RGB trigger's position, as the drone does;
- attitude: the recorded rotation as gimbal yaw/pitch/roll (0.01 degree); the aircraft's yaw along track;
- RelativeAltitude: the barometer's height of the aircraft above take-off (the ground at the scene centre);
- lens: the generator's calibration as DJI's DewarpData, and its focal as EXIF FocalLength and 35 mm equivalent
  through the camera table's sensor of the model written (segfly.inputs.dji.cameras); ``RtkFlag`` 0 (no RTK);
- thermal frames as DJI's R-JPEG: the 8-bit visual, raw counts in APP3, a second picture, padding.

RGB pixels are the survey's JPEG bytes (not encoded again); the 8-bit thermal PNG becomes a JPEG, as DJI's
``_T`` visual. A real DJI folder has no truth, so it goes beside the folder (``truth_dir``): ``labels/`` and
``depth/`` per DJI frame id, ``poses.csv`` (true poses, the generator's world frame), ``world.npz`` and
``frames.csv`` (DJI frame id -> the generator's frame id).
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
from datetime import datetime, timedelta
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from segfly.base.camera import Camera
from segfly.base.geodesy import EnuFrame
from segfly.base.io import atomic_folder, link, read_image, write_csv, write_yaml
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.dji.cameras import FILM_DIAGONAL_MM, load_table
from segfly.inputs.dji.write import DjiShot, gimbal_from_rotation, r_jpeg, shot_jpeg
from segfly.inputs.survey import load_cameras, load_metadata, load_poses, pose_of
from segfly.synth.generate import SynthConfig, generate_survey

log = logging.getLogger(__name__)

MODEL = "M3T"
START = datetime(2026, 12, 16, 10, 15, 0)  # the first flight's take-off
FLIGHT_GAP_S = 120.0  # landing, battery, take-off between two altitude flights
CAMERAS = {"rgb": ("W", "WideCamera"), "thermal": ("T", "InfraredCamera")}
RAW_OFFSET, RAW_GAIN = 19000, 4  # the raw counts of DJI's R-JPEG from the 8-bit thermal image (a DJI core's range)


def dji_names(recorded: pd.DataFrame, start: datetime = START) -> pd.DataFrame:
    """Per frame of the generated survey: its DJI frame id, flight folder and capture time. One capture (an
    RGB frame and its thermal twin) shares a number; flights (altitudes) follow each other."""
    rows, number, offset = [], 0, 0.0
    rgb = recorded[recorded.modality == "rgb"]
    for flight, (_, group) in enumerate(rgb.groupby("altitude_m", sort=True), start=1):
        began = start + timedelta(seconds=offset)
        folder = f"DJI_{began:%Y%m%d%H%M}_{flight:03d}"
        for row in group.itertuples(index=False):
            number += 1
            time = began + timedelta(seconds=float(row.timestamp_s))
            stem = f"DJI_{time:%Y%m%d%H%M%S}_{number:04d}"
            twins = [(row.frame_id, "rgb")] + ([(row.pair_id, "thermal")] if _paired(row) else [])
            rows += [
                {
                    "frame_id": f,
                    "dji_id": f"{stem}_{CAMERAS[m][0]}",
                    "folder": folder,
                    "time": time,
                    "capture": row.frame_id,
                }
                for f, m in twins
            ]
        offset += float(group.timestamp_s.max()) + FLIGHT_GAP_S
    return pd.DataFrame(rows)


def _paired(row) -> bool:
    return isinstance(getattr(row, "pair_id", None), str) and row.pair_id != ""


def lens_exif(camera: Camera, entry: dict) -> tuple[float, int]:
    """(FocalLength in mm, FocalLengthIn35mmFilm) a camera of the table ``entry`` writes for ``camera``'s focal:
    through the size of its pixels (segfly.inputs.dji.cameras in reverse), on the 35 mm film's diagonal."""
    if "pixel_um" in entry:
        pixel_mm = entry["pixel_um"] / 1000.0
    else:
        (sensor_w, sensor_h), (pixels_w, pixels_h) = entry["sensor_mm"], entry["pixels"]
        spans_width = camera.width / camera.height >= pixels_w / pixels_h - 1e-3
        pixel_mm = sensor_w / camera.width if spans_width else sensor_h / camera.height
    focal_mm = camera.fx * pixel_mm
    sensor_diagonal = float(np.hypot(camera.width, camera.height)) * pixel_mm
    return focal_mm, int(round(focal_mm * FILM_DIAGONAL_MM / sensor_diagonal))


def _shot(row, names, frame: EnuFrame, camera: Camera, relative_m: float, model: str, dewarp: bool) -> DjiShot:
    lat, lon, h = frame.to_geodetic(pose_of(row).center)
    gimbal = gimbal_from_rotation(pose_of(row).R)
    focal_mm, focal_35 = lens_exif(camera, load_table()[model][row.modality])
    return DjiShot(
        "DJI",
        model,
        names.time,
        float(lat),
        float(lon),
        float(h),
        relative_m,
        gimbal,
        (gimbal[0], 0.0, 0.0),
        camera,
        focal_35,
        focal_mm,
        CAMERAS[row.modality][1],
        dewarp=dewarp,
    )


def _jpeg(survey: Path, row, quality: int) -> bytes:
    path = survey / row.image
    if row.modality == "rgb":
        return path.read_bytes()
    grey = read_image(path, grayscale=True)
    ok, encoded = cv2.imencode(".jpg", cv2.merge([grey] * 3), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"{path}: cannot encode as JPEG")
    return encoded.tobytes()


def _file(survey: Path, row, shot: DjiShot, quality: int) -> bytes:
    """The photo's bytes as the drone writes them: the JPEG with its metadata, a thermal one as an R-JPEG (raw
    counts in APP3, a second picture, padding)."""
    visual = shot_jpeg(_jpeg(survey, row, quality), shot)
    if row.modality == "rgb":
        return visual
    grey = read_image(survey / row.image, grayscale=True)
    return r_jpeg(visual, RAW_OFFSET + RAW_GAIN * grey.astype(np.uint16), _jpeg(survey, row, quality))


def _relative_altitudes(recorded: pd.DataFrame, true: pd.DataFrame) -> dict[str, float]:
    """The barometric height above take-off of each capture's aircraft (its RGB trigger), per frame id."""
    z = {r.frame_id: pose_of(r).center[2] for r in true.itertuples(index=False)}
    rgb = recorded[recorded.modality == "rgb"]
    takeoff = float(np.median([z[f] - a for f, a in zip(rgb.frame_id, rgb.altitude_m)]))
    heights = {}
    for row in rgb.itertuples(index=False):
        heights[row.frame_id] = z[row.frame_id] - takeoff
        if _paired(row):
            heights[row.pair_id] = heights[row.frame_id]
    return heights


def write_dji_folder(
    survey: str | Path,
    dji_dir: str | Path,
    truth_dir: str | Path,
    jpeg_quality: int = 95,
    model: str = MODEL,
    dewarp: bool = True,
) -> int:
    """The generated ``survey`` as a DJI folder ``dji_dir`` of the camera ``model`` (segfly.inputs.dji.cameras: its EXIF
    focal lengths; ``dewarp``: DewarpData written, as an Enterprise drone calibrated in DJI Terra does) and its
    truth ``truth_dir`` (both replaced atomically); returns the number of images written."""
    survey, dji_dir, truth_dir = Path(survey), Path(dji_dir), Path(truth_dir)
    origin = load_metadata(survey)["world_frame"]["origin_wgs84"]
    frame = EnuFrame(origin["lat"], origin["lon"], origin["height_m"])
    cameras = load_cameras(survey / "cameras.yaml")
    recorded, true = load_poses(survey / "poses.csv"), load_poses(survey / "truth" / "poses.csv")
    names = dji_names(recorded).set_index("frame_id")
    relative = _relative_altitudes(recorded, true)
    progress = Progress(f"DJI folder {dji_dir.name}", len(recorded), log)
    with atomic_folder(dji_dir) as images, atomic_folder(truth_dir) as staging:
        for row in recorded.itertuples(index=False):
            n = names.loc[row.frame_id]
            shot = _shot(row, n, frame, cameras[row.camera_id], round(relative[row.frame_id], 2), model, dewarp)
            target = images / n.folder / f"{n.dji_id}.JPG"
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(_file(survey, row, shot, jpeg_quality))
            for kind in ("labels", "depth"):
                link(survey / "truth" / kind / f"{row.frame_id}.png", staging / kind / f"{n.dji_id}.png")
            progress.step()
        rename = names.dji_id.to_dict()
        renamed = true.assign(
            frame_id=true.frame_id.map(rename),
            image=[f"{names.loc[f, 'folder']}/{names.loc[f, 'dji_id']}.JPG" for f in true.frame_id],
        )
        if "pair_id" in true:
            renamed["pair_id"] = true.pair_id.map(rename).fillna("")
        write_csv(staging / "poses.csv", renamed)
        write_csv(staging / "frames.csv", names.reset_index()[["dji_id", "frame_id", "folder", "time"]])
        link(survey / "truth" / "world.npz", staging / "world.npz")
        write_yaml(
            staging / "truth.yaml",
            {
                "dji_folder": str(dji_dir),
                "labels": "labels/<dji frame id>.png",
                "depth": "depth/<dji frame id>.png",
                "world_frame": {
                    "type": "local_enu",
                    "origin_wgs84": origin,
                    "note": "poses.csv and world.npz: the generator's frame, not the ingest's (whose "
                    "origin is the first image's position)",
                },
                "generated": load_metadata(survey)["source"],
            },
        )
    log.info(
        "wrote %s (%d images in %d flights) and its truth %s", dji_dir, len(recorded), names.folder.nunique(), truth_dir
    )
    return len(recorded)


def _generated_with(survey: Path, cfg: SynthConfig) -> bool:
    try:
        return load_metadata(survey)["source"]["config"] == dataclasses.asdict(cfg)
    except (OSError, ValueError, KeyError, TypeError):
        return False


def generate_dji_folder(
    dji_dir: str | Path, truth_dir: str | Path, scene: str, cfg: SynthConfig, taxonomy: Taxonomy, workers: int = 1
) -> int:
    """Generate the scene (in a survey folder beside ``dji_dir``, resumable) and write it as a DJI folder."""
    dji_dir = Path(dji_dir)
    survey = dji_dir.parent / f".{dji_dir.name}.survey"
    if not _generated_with(survey, cfg):  # a run interrupted while writing the DJI folder keeps its survey
        generate_survey(survey, scene, cfg, taxonomy, workers)
    count = write_dji_folder(survey, dji_dir, truth_dir, cfg.jpeg_quality, cfg.dji_model, cfg.dji_dewarp)
    shutil.rmtree(survey)
    return count
