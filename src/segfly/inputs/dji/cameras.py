"""A DJI photo's camera and its focal length in pixels, from what the file says and the camera table
(``cameras.yaml`` beside this module, extendable from the config).

The focal comes from the best source the photo has; each camera's is named in the ingest report:

1. ``DewarpData`` (XMP): DJI's calibration of this very camera, principal point and distortion too.
2. The camera table: the model's sensor (width in mm, or the size of a pixel) with the photo's EXIF
   ``FocalLength`` (else the table's lens). An image of another aspect than the sensor is a crop of it: a
   16:9 image of a 4:3 sensor spans its width, a 4:3 image of a 3:2 sensor its height.
3. EXIF's 35 mm-equivalent focal, on the diagonal of the full sensor the image is cut from (35 mm film's
   43.27 mm diagonal): a model the table lacks. Its sensor is taken as 4:3 for a visual camera (DJI's), the
   image's own for a thermal one. SfM refines this focal (``refine_focal``).
4. Nothing usable: a field of view typical of the kind of camera, which SfM refines.

The 35 mm equivalent taken on the width instead (``f35 / 36 x width``) is 7 % short on a 5:4 thermal frame
and 4-11 % on DJI's 4:3 and 16:9 visual frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from segfly.base.camera import Camera
from segfly.inputs.dji.metadata import ImageMetadata

TABLE = Path(__file__).with_name("cameras.yaml")
FILM_DIAGONAL_MM = math.hypot(36.0, 24.0)
SENSOR_ASPECT = {"rgb": 4 / 3}  # an unknown visual camera's sensor; a thermal core's is its image's
TYPICAL_DIAGONAL_FOV_DEG = {"rgb": 84.0, "thermal": 50.0}  # a DJI wide camera; a 640x512 core's 9-13 mm lens


@dataclass(frozen=True)
class Focal:
    """A focal length in pixels, where it came from, and whether SfM should refine it."""

    px: float
    source: str
    refine: bool


def table_problems(table: dict, where: str = "camera table") -> list[str]:
    """Every entry of a camera table (model -> rgb|thermal -> entry) that cannot give a focal, one line each."""
    problems = []
    for model, cameras in (table or {}).items():
        if not isinstance(cameras, dict) or not set(cameras) <= {"rgb", "thermal"}:
            problems.append(f"{where}: {model}: give its rgb and/or thermal camera, got {cameras!r}")
            continue
        for modality, entry in cameras.items():
            at = f"{where}: {model}.{modality}"
            if not isinstance(entry, dict):
                problems.append(f"{at}: must be a mapping (name, sensor_mm and pixels or pixel_um, focal_mm)")
                continue
            sizes = [entry.get("sensor_mm"), entry.get("pixels")]
            pair = all(isinstance(v, list) and len(v) == 2 and all(_positive(x) for x in v) for v in sizes)
            if not (pair or _positive(entry.get("pixel_um"))):
                problems.append(f"{at}: needs sensor_mm: [width, height] and pixels: [width, height], or pixel_um")
            if "focal_mm" in entry and not _positive(entry["focal_mm"]):
                problems.append(f"{at}: focal_mm {entry['focal_mm']!r} is not a focal length in mm")
    return problems


def _positive(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def load_table(extra: dict | None = None, path: Path = TABLE) -> dict:
    """The camera table, ``extra`` (the same form: model -> modality -> entry) over the shipped one; a
    ValueError names each entry of ``extra`` that cannot give a focal."""
    problems = table_problems(extra or {}, "cameras given")
    if problems:
        raise ValueError("; ".join(problems))
    table = {str(k): dict(v) for k, v in (yaml.safe_load(path.read_text()) or {}).items()}
    for model, cameras in (extra or {}).items():
        table.setdefault(str(model), {}).update(cameras)
    return table


def _from_table(meta: ImageMetadata, entry: dict) -> Focal | None:
    focal_mm = meta.focal_mm if meta.focal_mm and meta.focal_mm > 0 else entry.get("focal_mm")
    if not focal_mm:
        return None
    lens = f"EXIF FocalLength {focal_mm:g} mm" if focal_mm == meta.focal_mm else f"the lens's {focal_mm:g} mm"
    if "pixel_um" in entry:
        px = focal_mm / (entry["pixel_um"] / 1000.0)
        where = f"{entry['pixel_um']:g} um pixels"
    else:
        (sensor_w, sensor_h), (pixels_w, pixels_h) = entry["sensor_mm"], entry["pixels"]
        if meta.width / meta.height >= pixels_w / pixels_h - 1e-3:  # spans the sensor's width
            px, where = focal_mm / sensor_w * meta.width, f"a {sensor_w:g} mm wide sensor"
        else:
            px, where = focal_mm / sensor_h * meta.height, f"a {sensor_h:g} mm high sensor"
    return Focal(px, f"camera table ({entry.get('name', meta.model)}: {lens} on {where})", refine=False)


def _from_35mm(meta: ImageMetadata, modality: str) -> Focal | None:
    if not meta.focal_35mm or meta.focal_35mm <= 0:
        return None
    aspect = SENSOR_ASPECT.get(modality, meta.width / meta.height)
    if meta.width / meta.height >= aspect:  # the image spans the sensor's width
        full = (meta.width, meta.width / aspect)
    else:
        full = (meta.height * aspect, meta.height)
    px = meta.focal_35mm / FILM_DIAGONAL_MM * math.hypot(*full)
    return Focal(
        px,
        f"EXIF 35 mm-equivalent {meta.focal_35mm:g} mm on the diagonal of a {full[0]:.0f}x{full[1]:.0f} sensor "
        f"(model {meta.model!r} is not in the camera table; SfM refines it)",
        refine=True,
    )


def focal(meta: ImageMetadata, modality: str, table: dict) -> Focal:
    """The focal length in pixels of ``meta``'s image (module docstring: sources 2 to 4)."""
    entry = table.get(meta.model, {}).get(modality)
    found = (_from_table(meta, entry) if entry else None) or _from_35mm(meta, modality)
    if found:
        return found
    fov = TYPICAL_DIAGONAL_FOV_DEG[modality]
    return Focal(
        math.hypot(meta.width, meta.height) / 2 / math.tan(math.radians(fov / 2)),
        f"none in the file (model {meta.model!r} is not in the camera table, no focal length in EXIF): "
        f"assumed {fov:g} deg diagonal, SfM refines it",
        refine=True,
    )


def dewarp_camera(meta: ImageMetadata, camera_id: str) -> Camera | None:
    """The camera of DJI's DewarpData (fx, fy, principal point offset from the centre, k1, k2, p1, p2, k3), or
    None when the photo has none."""
    dewarp = meta.xmp.get("DewarpData", "")
    try:
        values = [float(v) for v in dewarp.split(";", 1)[1].split(",")] if ";" in dewarp else []
    except ValueError:
        return None
    if len(values) != 9 or not all(math.isfinite(v) for v in values) or min(values[:2]) <= 0:
        return None
    w, h = meta.width, meta.height
    fx, fy, dcx, dcy, *dist = values
    return Camera(w, h, fx, fy, (w - 1) / 2 + dcx, (h - 1) / 2 + dcy, tuple(dist), id=camera_id)


def camera_from_metadata(meta: ImageMetadata, camera_id: str, modality: str, table: dict) -> tuple[Camera, Focal]:
    """The camera of a photo and where its focal came from: DewarpData, else :func:`focal` with the principal
    point at the image's centre and no distortion (which SfM then refines)."""
    calibrated = dewarp_camera(meta, camera_id)
    if calibrated is not None:
        return calibrated, Focal(calibrated.fx, "DJI DewarpData (this camera's calibration)", refine=False)
    found = focal(meta, modality, table)
    w, h = meta.width, meta.height
    return Camera(w, h, found.px, found.px, (w - 1) / 2, (h - 1) / 2, id=camera_id), found
