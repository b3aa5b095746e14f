"""DJI shots written as a model of the camera table writes its EXIF (segfly.inputs.dji.write), for the tests that
read them back."""

import io
from datetime import datetime

import numpy as np
from PIL import Image

from segfly.base.camera import Camera
from segfly.inputs.dji.cameras import load_table
from segfly.inputs.dji.write import DjiShot
from segfly.synth.dji_folder import lens_exif

TABLE = load_table()


def plain_jpeg(width: int, height: int) -> bytes:
    """A grey JPEG of the size given."""
    buffer = io.BytesIO()
    Image.fromarray(np.full((height, width, 3), 100, np.uint8)).save(buffer, "JPEG")
    return buffer.getvalue()


def table_shot(model: str, modality: str, camera: Camera, written: str | None = None, **changes) -> DjiShot:
    """A shot of ``camera`` with the EXIF focal lengths of the table's ``model``, written as model ``written``."""
    focal_mm, focal_35 = lens_exif(camera, TABLE[model][modality])
    values = dict(
        make="DJI",
        model=written or model,
        time=datetime(2026, 5, 1, 12, 0, 0),
        latitude=50.8,
        longitude=-0.1,
        altitude_m=90.0,
        relative_altitude_m=60.0,
        gimbal_deg=(0.0, -90.0, 0.0),
        flight_deg=(0.0, 0.0, 0.0),
        camera=camera,
        focal_35mm=focal_35,
        focal_mm=focal_mm,
        image_source="InfraredCamera" if modality == "thermal" else "WideCamera",
        dewarp=False,
    )
    return DjiShot(**{**values, **changes})
