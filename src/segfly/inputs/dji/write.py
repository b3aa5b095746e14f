"""What a DJI camera writes into its JPEGs, written by us: EXIF (make, model, capture time, focal lengths,
GPS as degrees-minutes-seconds rationals) and DJI's XMP packet (drone-dji:* altitudes, gimbal and flight
attitude, RTK state, calibrated lens), the inverse of :mod:`segfly.inputs.dji.metadata`.

Precision is DJI's: GPS seconds in 1/10000 (3 mm), GPS altitude in mm, XMP angles and altitudes with two
decimals (0.01 degree, 1 cm). The metadata goes into an encoded JPEG as APP1 segments after its start marker,
so the pixels are not encoded again (:func:`with_metadata`).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from datetime import datetime

import numpy as np
from PIL import ExifTags, Image
from PIL.TiffImagePlugin import IFDRational

from segfly.base.camera import Camera

SECONDS_DENOMINATOR = 10000  # DJI's GPSLatitude/GPSLongitude seconds: 1/10000 arcsecond
ALTITUDE_DENOMINATOR = 1000  # GPSAltitude in millimetres
_XMP_HEADER = b"http://ns.adobe.com/xap/1.0/\x00"
_EXIF_APP1, _OTHER_APP = b"\xff\xe1", (b"\xff\xe0", b"\xff\xe1")  # APP0 (JFIF) and APP1 are replaced
_ENU_FROM_NED = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
_BODY_FROM_CAMERA = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # as segfly.inputs.dji.ingest.rotation_from_gimbal


@dataclass(frozen=True)
class DjiShot:
    """What one DJI image states about itself."""

    make: str
    model: str
    time: datetime
    latitude: float
    longitude: float
    altitude_m: float  # EXIF GPS altitude and XMP AbsoluteAltitude
    relative_altitude_m: float  # XMP RelativeAltitude (above take-off, barometric)
    gimbal_deg: tuple  # yaw, pitch, roll (DJI: NED, yaw from north clockwise, pitch -90 nadir)
    flight_deg: tuple  # the aircraft's yaw, pitch, roll
    camera: Camera  # image size and calibrated lens (XMP DewarpData)
    focal_35mm: int | None  # EXIF FocalLengthIn35mmFilm; None: not written (as some thermal cameras do)
    focal_mm: float | None  # EXIF FocalLength; None: not written
    image_source: str  # XMP ImageSource: WideCamera, InfraredCamera
    rtk_flag: int = 0  # XMP RtkFlag: 0 no RTK (50 fixed)
    dewarp: bool = True  # XMP DewarpData (an Enterprise drone's calibrated lens); consumer drones write none


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def gimbal_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """DJI gimbal (yaw, pitch, roll) in degrees of a world(ENU)-to-camera rotation: the inverse of
    :func:`segfly.inputs.dji.ingest.rotation_from_gimbal`. Of the two Z-Y-X solutions the one with |roll| <= 90
    is taken (a nadir camera tilted just past -90 keeps roll near 0, as a gimbal reports it)."""
    m = _ENU_FROM_NED.T @ np.asarray(R, float).T @ _BODY_FROM_CAMERA.T  # Rz(yaw) Ry(pitch) Rx(roll)
    pitch = math.atan2(-m[2, 0], math.hypot(m[0, 0], m[1, 0]))  # atan2: exact near -90, unlike asin
    yaw, roll = math.atan2(m[1, 0], m[0, 0]), math.atan2(m[2, 1], m[2, 2])
    yaw, pitch, roll = (math.degrees(a) for a in (yaw, pitch, roll))
    if abs(roll) > 90:
        yaw, pitch, roll = yaw + 180, _wrap(180 - pitch), roll + 180
    return _wrap(yaw), pitch, _wrap(roll)


def _dms(value: float) -> tuple:
    """Degrees, minutes, seconds as EXIF rationals, seconds in 1/10000 (carried into minutes at 60)."""
    total = round(abs(value) * 3600 * SECONDS_DENOMINATOR)
    per_degree, per_minute = 3600 * SECONDS_DENOMINATOR, 60 * SECONDS_DENOMINATOR
    degrees, rest = divmod(total, per_degree)
    minutes, seconds = divmod(rest, per_minute)
    return IFDRational(degrees, 1), IFDRational(minutes, 1), IFDRational(seconds, SECONDS_DENOMINATOR)


def exif_bytes(shot: DjiShot) -> bytes:
    """The EXIF APP1 payload (``Exif\\0\\0`` and the TIFF structure) of one shot."""
    exif, stamp = Image.Exif(), shot.time.strftime("%Y:%m:%d %H:%M:%S")
    exif[ExifTags.Base.Make], exif[ExifTags.Base.Model] = shot.make, shot.model
    exif[ExifTags.Base.DateTime], exif[ExifTags.Base.Orientation] = stamp, 1
    sub = exif.get_ifd(ExifTags.IFD.Exif)
    sub[ExifTags.Base.DateTimeOriginal] = sub[ExifTags.Base.DateTimeDigitized] = stamp
    if shot.focal_mm is not None:
        sub[ExifTags.Base.FocalLength] = IFDRational(round(shot.focal_mm * 100), 100)
    if shot.focal_35mm is not None:
        sub[ExifTags.Base.FocalLengthIn35mmFilm] = int(shot.focal_35mm)
    sub[ExifTags.Base.ExifImageWidth], sub[ExifTags.Base.ExifImageHeight] = shot.camera.width, shot.camera.height
    gps = exif.get_ifd(ExifTags.IFD.GPSInfo)
    gps[ExifTags.GPS.GPSVersionID] = b"\x02\x03\x00\x00"
    gps[ExifTags.GPS.GPSLatitudeRef] = "N" if shot.latitude >= 0 else "S"
    gps[ExifTags.GPS.GPSLatitude] = _dms(shot.latitude)
    gps[ExifTags.GPS.GPSLongitudeRef] = "E" if shot.longitude >= 0 else "W"
    gps[ExifTags.GPS.GPSLongitude] = _dms(shot.longitude)
    gps[ExifTags.GPS.GPSAltitudeRef] = b"\x00" if shot.altitude_m >= 0 else b"\x01"
    gps[ExifTags.GPS.GPSAltitude] = IFDRational(
        round(abs(shot.altitude_m) * ALTITUDE_DENOMINATOR), ALTITUDE_DENOMINATOR
    )
    return exif.tobytes()


def _signed(value: float) -> str:
    return f"{value:+.2f}"


def dewarp_data(camera: Camera, date: datetime) -> str:
    """DJI's DewarpData: calibration date; fx, fy, principal point offset from the centre, k1, k2, p1, p2, k3
    (the centre as :func:`segfly.inputs.dji.ingest.camera_from_metadata` reads it: (size - 1) / 2)."""
    values = (
        camera.fx,
        camera.fy,
        camera.cx - (camera.width - 1) / 2,
        camera.cy - (camera.height - 1) / 2,
        *camera.dist,
    )
    return f"{date:%Y-%m-%d};" + ",".join(f"{v:.12f}" for v in values)


def xmp_fields(shot: DjiShot) -> dict[str, str]:
    """The drone-dji:* fields a Mavic 3 Thermal writes that segfly reads or a user would look for."""
    (gy, gp, gr), (fy, fp, fr) = shot.gimbal_deg, shot.flight_deg
    return {
        "GpsStatus": "Normal",
        "AltitudeType": "GpsFusionAlt",
        "GpsLatitude": f"{shot.latitude:.10f}",
        "GpsLongitude": f"{shot.longitude:.10f}",
        "AbsoluteAltitude": f"{shot.altitude_m:+.3f}",
        "RelativeAltitude": _signed(shot.relative_altitude_m),
        "GimbalRollDegree": _signed(gr),
        "GimbalYawDegree": _signed(gy),
        "GimbalPitchDegree": _signed(gp),
        "FlightRollDegree": _signed(fr),
        "FlightYawDegree": _signed(fy),
        "FlightPitchDegree": _signed(fp),
        "CamReverse": "0",
        "GimbalReverse": "0",
        "RtkFlag": str(int(shot.rtk_flag)),
        "DewarpFlag": "0",
        **({"DewarpData": dewarp_data(shot.camera, shot.time)} if shot.dewarp else {}),
        "ImageSource": shot.image_source,
    }


def xmp_bytes(shot: DjiShot) -> bytes:
    """DJI's XMP packet: the drone-dji fields as attributes of one rdf:Description."""
    attributes = "\n".join(f'   drone-dji:{k}="{v}"' for k, v in xmp_fields(shot).items())
    packet = (
        '<?xpacket begin="\ufeff" id="W5M0MpCehiHzreSzNTczkc9d"?>\n<x:xmpmeta xmlns:x="adobe:ns:meta/">\n'
        ' <rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">\n'
        '  <rdf:Description rdf:about="DJI Meta Data"\n    xmlns:tiff="http://ns.adobe.com/tiff/1.0/"\n'
        '    xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"\n'
        f'   tiff:Make="{shot.make}"\n   tiff:Model="{shot.model}"\n{attributes}>\n  </rdf:Description>\n'
        ' </rdf:RDF>\n</x:xmpmeta>\n<?xpacket end="w"?>'
    )
    return packet.encode("utf-8")


def _segment(marker: bytes, payload: bytes) -> bytes:
    if len(payload) + 2 > 0xFFFF:
        raise ValueError(f"metadata of {len(payload)} bytes does not fit one JPEG segment")
    return marker + (len(payload) + 2).to_bytes(2, "big") + payload


def with_metadata(jpeg: bytes, exif: bytes, xmp: bytes) -> bytes:
    """``jpeg`` with its APP0/APP1 segments replaced by the EXIF and XMP APP1 segments (pixels untouched)."""
    if jpeg[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG (no start-of-image marker)")
    at = 2
    while jpeg[at : at + 2] in _OTHER_APP:
        at += 2 + int.from_bytes(jpeg[at + 2 : at + 4], "big")
    return jpeg[:2] + _segment(_EXIF_APP1, exif) + _segment(_EXIF_APP1, _XMP_HEADER + xmp) + jpeg[at:]


def shot_jpeg(jpeg: bytes, shot: DjiShot) -> bytes:
    """An encoded JPEG as the DJI camera of ``shot`` would have written it."""
    return with_metadata(jpeg, exif_bytes(shot), xmp_bytes(shot))


R_JPEG_BLOCK = 4096  # DJI pads its R-JPEGs to a multiple of this


def _mpf(first_size: int, second_offset: int, second_size: int) -> bytes:
    """An APP2 MPF payload indexing two pictures (offsets from the TIFF header, which starts 8 bytes into the
    segment: marker, length and ``MPF\\0``)."""
    entries = struct.pack("<IIIHH", 0x030000, first_size, 0, 0, 0) + struct.pack(
        "<IIIHH", 0x010001, second_size, second_offset, 0, 0
    )
    ifd = struct.pack("<H", 3) + struct.pack("<HHI4s", 0xB000, 7, 4, b"0100") + struct.pack("<HHII", 0xB001, 4, 1, 2)
    ifd += struct.pack("<HHII", 0xB002, 7, len(entries), 8 + 2 + 3 * 12 + 4) + struct.pack("<I", 0)
    return b"MPF\x00" + b"II*\x00" + struct.pack("<I", 8) + ifd + entries


def r_jpeg(visual: bytes, raw: np.ndarray, second: bytes) -> bytes:
    """DJI's R-JPEG layout around an encoded ``visual`` (with its metadata segments): the MPF index and the raw
    uint16 frame in APP3 segments after the metadata, a second picture after the first (padded to a block),
    and the file padded to a multiple of R_JPEG_BLOCK, so its last bytes are not the end-of-image marker."""
    at = 2
    while visual[at : at + 2] == _EXIF_APP1:
        at += 2 + int.from_bytes(visual[at + 2 : at + 4], "big")
    data = np.ascontiguousarray(raw, "<u2").tobytes()
    app3 = b"".join(_segment(b"\xff\xe3", data[k : k + 65532]) for k in range(0, len(data), 65532))
    mpf_length = 4 + len(_mpf(0, 0, 0))
    first_size = len(visual) + mpf_length + len(app3)
    first_padded = -(-first_size // R_JPEG_BLOCK) * R_JPEG_BLOCK
    mpf_start = at + 8  # the TIFF header inside the MPF segment
    mpf = _segment(b"\xff\xe2", _mpf(first_padded, first_padded - mpf_start, len(second)))
    first = visual[:at] + mpf + app3 + visual[at:]
    body = first + b"\x00" * (first_padded - len(first)) + second
    return body + b"\x00" * (-len(body) % R_JPEG_BLOCK)
