"""What a DJI image says about itself: EXIF (GPS, camera, focal lengths, capture time) and DJI's XMP
(altitudes, gimbal and flight attitude, RTK state, calibrated lens where the drone has one).

One image is read at a time and fails alone: :class:`MetadataError` names the file and the problem.
Only the header is read (EXIF and XMP sit in the first 128 KiB of a JPEG) and the last two bytes (a
JPEG cut short has no end marker), so a folder of thousands of images is scanned in seconds.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from PIL import ExifTags, Image, UnidentifiedImageError

from segfly.base.jpeg import cut_short

HEADER_BYTES = 128 * 1024
_XMP = re.compile(rb"<x:xmpmeta.*?</x:xmpmeta>", re.S)
_DJI_ATTRIBUTE = re.compile(r'drone-dji:(\w+)\s*=\s*"([^"]*)"')
_DJI_ELEMENT = re.compile(r"<drone-dji:(\w+)>([^<]*)</drone-dji:\1>")


class MetadataError(ValueError):
    def __init__(self, path: Path, problem: str):
        self.path, self.problem = Path(path), problem
        super().__init__(f"{path}: {problem}")


@dataclass
class ImageMetadata:
    path: Path
    make: str
    model: str
    width: int
    height: int
    latitude: float
    longitude: float
    altitude_m: float  # EXIF GPS altitude (ellipsoidal or MSL, as the drone wrote it)
    time: datetime | None
    focal_mm: float | None
    focal_35mm: float | None
    xmp: dict = field(default_factory=dict)  # drone-dji:* values (strings)

    def xmp_float(self, name: str) -> float | None:
        """A drone-dji value as a finite number; None when absent, not a number, NaN or infinite."""
        value = self.xmp.get(name)
        try:
            number = float(value) if value is not None else None
        except ValueError:
            return None
        return number if number is not None and math.isfinite(number) else None

    @property
    def camera_key(self) -> str:
        """One calibration per camera model and image size."""
        return f"{self.model}_{self.width}x{self.height}"


RTK_FIXED = 50  # DJI XMP RtkFlag: 0 none, 16 single point, 34 float, 50 fixed
RTK_ATTITUDE_DEG = 0.3  # assumed for an RTK drone's gimbal (DJI writes no attitude accuracy)
CONSUMER_GNSS = {"source": "gnss", "position_m": 3.0, "attitude_deg": 2.0}  # no RTK fix: metres, degrees


def pose_accuracy(metas: list[ImageMetadata]) -> dict:
    """What a survey of these images can state about its recorded poses (survey.yaml pose_accuracy):
    RTK when every image has a fixed RTK solution (RtkFlag 50), within its largest RtkStdLon/Lat/Hgt;
    otherwise consumer GNSS (metres and degrees off)."""
    if not metas or any(m.xmp_float("RtkFlag") != RTK_FIXED for m in metas):
        return dict(CONSUMER_GNSS)
    stds = [m.xmp_float(k) for m in metas for k in ("RtkStdLon", "RtkStdLat", "RtkStdHgt")]
    known = [v for v in stds if v is not None]
    return {"source": "rtk", "position_m": round(max(known), 4) if known else 0.05, "attitude_deg": RTK_ATTITUDE_DEG}


def _rational(value) -> float:
    return float(value[0]) / float(value[1]) if isinstance(value, tuple) and len(value) == 2 else float(value)


def _degrees(dms, ref: str) -> float:
    d, m, s = (_rational(v) for v in dms)
    value = d + m / 60 + s / 3600
    return -value if ref in ("S", "W") else value


def _text(value) -> str:
    return str(value or "").replace("\x00", "").strip()


def read_xmp(header: bytes) -> dict[str, str]:
    """drone-dji:* fields of the XMP packet (attributes or elements); {} when there is none."""
    match = _XMP.search(header)
    if not match:
        return {}
    text = match.group(0).decode("utf-8", "replace")
    return {**dict(_DJI_ELEMENT.findall(text)), **dict(_DJI_ATTRIBUTE.findall(text))}


def read_metadata(path: str | Path) -> ImageMetadata:
    """Metadata of one image; raises :class:`MetadataError` naming what is missing or broken."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            header = f.read(HEADER_BYTES)
        with Image.open(path) as image:
            width, height, exif, kind = *image.size, image.getexif(), image.format
    except (OSError, UnidentifiedImageError, SyntaxError) as err:
        raise MetadataError(path, f"not a readable image ({err})") from err
    if kind in ("JPEG", "MPO") and cut_short(path):  # MPO: the multi-picture JPEG DJI writes
        raise MetadataError(path, "JPEG is cut short (no end-of-image marker): a broken copy or download")
    gps = exif.get_ifd(ExifTags.IFD.GPSInfo)
    sub = exif.get_ifd(ExifTags.IFD.Exif)
    tags = ExifTags.GPS
    if tags.GPSLatitude not in gps or tags.GPSLongitude not in gps:
        raise MetadataError(path, "no GPS position in EXIF")
    try:
        latitude = _degrees(gps[tags.GPSLatitude], _text(gps.get(tags.GPSLatitudeRef, "N")))
        longitude = _degrees(gps[tags.GPSLongitude], _text(gps.get(tags.GPSLongitudeRef, "E")))
        below = gps.get(tags.GPSAltitudeRef, b"\x00") in (1, b"\x01")
        altitude = _rational(gps.get(tags.GPSAltitude, 0.0)) * (-1 if below else 1)
    except (TypeError, ValueError, ZeroDivisionError) as err:
        raise MetadataError(path, f"unreadable GPS position in EXIF ({err})") from err
    position = {"latitude": (latitude, 90), "longitude": (longitude, 180), "altitude": (altitude, 100_000)}
    for name, (value, limit) in position.items():
        if not (math.isfinite(value) and abs(value) <= limit):  # a 0/0 rational reads as NaN
            raise MetadataError(path, f"EXIF GPS {name} {value} is not a position (a damaged or zeroed GPS tag)")
    stamp = _text(sub.get(ExifTags.Base.DateTimeOriginal) or exif.get(ExifTags.Base.DateTime))
    try:
        time = datetime.strptime(stamp, "%Y:%m:%d %H:%M:%S") if stamp else None
    except ValueError:
        time = None
    focal = sub.get(ExifTags.Base.FocalLength)
    focal35 = sub.get(ExifTags.Base.FocalLengthIn35mmFilm)
    return ImageMetadata(
        path,
        _text(exif.get(ExifTags.Base.Make)),
        _text(exif.get(ExifTags.Base.Model)),
        width,
        height,
        latitude,
        longitude,
        altitude,
        time,
        _rational(focal) if focal else None,
        float(focal35) if focal35 else None,
        read_xmp(header),
    )
