"""DJI's radiometric JPEG (R-JPEG, the ``_T.JPG`` of its thermal cameras): the 8-bit visual is the JPEG's first
picture, and the camera's raw 16-bit frame lies in the ``APP3`` segments, one after the other (little-endian
counts, row by row, at the visual's size). :func:`raw_counts` reads it; the visual is what every reader of
the file sees and what the dataset keeps as the thermal image.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from segfly.base.jpeg import HEADER_BYTES, SOS, payloads, segments

APP3 = 0xE3
_SOF = {0xC0, 0xC1, 0xC2}  # baseline, extended, progressive frame headers


def _size(data: bytes) -> tuple[int, int] | None:
    """(width, height) of the first picture, from its frame header."""
    for marker, at, _ in segments(data):
        if marker in _SOF:
            height, width = int.from_bytes(data[at + 5 : at + 7], "big"), int.from_bytes(data[at + 7 : at + 9], "big")
            return width, height
        if marker == SOS:
            break
    return None


def raw_counts(path: str | Path) -> np.ndarray | None:
    """The raw (H, W) uint16 frame of an R-JPEG, or None when the file holds none (no APP3, or not one frame's
    worth of it at the visual's size)."""
    with open(path, "rb") as f:
        header = f.read(HEADER_BYTES * 8)  # ten 64 KB APP3 segments follow the metadata
    size = _size(header)
    raw = b"".join(payloads(header, APP3))
    if size is None or len(raw) != 2 * size[0] * size[1]:
        return None
    return np.frombuffer(raw, "<u2").reshape(size[1], size[0])
