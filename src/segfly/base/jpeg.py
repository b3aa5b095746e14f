"""JPEG files as cameras write them: whether one is whole, and the segments and pictures inside.

A JPEG is a run of marker segments (``FF xx`` and a 2-byte length), entropy-coded data after SOS, and an
end-of-image marker (``FF D9``). A file cut short (a broken copy or download) lacks that marker, and decoders
only warn about it, so readers check it. DJI's R-JPEG is more: a multi-picture file (MPO: an ``APP2 MPF``
index of the pictures, each a JPEG of its own), its raw thermal frame in ``APP3`` segments, and padding after
the last picture to a multiple of 4096 bytes, so its last two bytes are not ``FF D9`` although nothing is
missing. :func:`cut_short` reads the pictures' index for such a file, and walks the first picture only where
there is none.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

SOI, EOI, SOS = b"\xff\xd8", b"\xff\xd9", 0xDA
HEADER_BYTES = 128 * 1024  # the metadata segments (EXIF, XMP, MPF) lie within this of a camera's JPEG
_STANDALONE = {0x01, *range(0xD0, 0xD8)}  # markers without a length: TEM, RST0-7


def segments(data: bytes) -> list[tuple[int, int, int]]:
    """(marker, offset of the marker, payload length) of each segment of the JPEG in ``data`` up to its first
    SOS (the scan), or to the end of ``data``."""
    found, at = [], 2
    while at + 4 <= len(data) and data[at] == 0xFF:
        marker = data[at + 1]
        if marker in _STANDALONE or marker == 0xFF:
            at += 1 if marker == 0xFF else 2  # fill bytes, or a marker with no length
            continue
        length = struct.unpack(">H", data[at + 2 : at + 4])[0]
        found.append((marker, at, length - 2))
        if marker == SOS:
            break
        at += 2 + length
    return found


def payloads(data: bytes, marker: int) -> list[bytes]:
    """The payloads of every ``marker`` segment (e.g. 0xE3, APP3) of the JPEG in ``data``, in order."""
    return [data[at + 4 : at + 4 + n] for m, at, n in segments(data) if m == marker]


def pictures(data: bytes) -> list[tuple[int, int]] | None:
    """(offset, size) of each picture of a multi-picture file from its MPF index (offsets from the file's start),
    or None when ``data`` (the file's header) has no readable index."""
    mpf = next((p for p in payloads(data, 0xE2) if p[:4] == b"MPF\x00"), None)
    if mpf is None or len(mpf) < 16:
        return None
    tiff, base = mpf[4:], next(at for m, at, _ in segments(data) if m == 0xE2 and data[at + 4 : at + 8] == b"MPF\x00")
    order = "<" if tiff[:2] == b"II" else ">"
    try:
        ifd = struct.unpack(order + "I", tiff[4:8])[0]
        for k in range(struct.unpack(order + "H", tiff[ifd : ifd + 2])[0]):
            tag, _, count, value = struct.unpack(order + "HHII", tiff[ifd + 2 + 12 * k : ifd + 14 + 12 * k])
            if tag == 0xB002:  # MPEntry: 16 bytes a picture (attribute, size, offset, two dependents)
                entries = [
                    struct.unpack(order + "III", tiff[value + 16 * e : value + 16 * e + 12]) for e in range(count // 16)
                ]
                # the first picture starts at the file's start; the others' offsets count from the MPF's TIFF header
                return [(offset + base + 8 if offset else 0, size) for _, size, offset in entries]
    except struct.error:
        return None
    return None


def _first_picture_ends(path: Path) -> bool:
    """Whether the first picture's scan reaches its end-of-image marker (reads the whole picture)."""
    data = path.read_bytes()
    scans = [at + 4 + n for m, at, n in segments(data) if m == SOS]
    if not scans:
        return False
    at = scans[0]
    while (at := data.find(b"\xff", at)) != -1 and at + 1 < len(data):
        following = data[at + 1]
        if following == 0xD9:
            return True
        at += 2  # a stuffed FF 00, a restart marker, or a further scan's header: the picture goes on
    return False


def cut_short(path: str | Path) -> bool:
    """Whether a JPEG file misses part of its pictures. The common file ends with its end-of-image marker (two
    bytes read); a padded multi-picture file is whole when its last picture, by its index, ends with one inside
    the file; any other file is walked to the first picture's end."""
    path = Path(path)
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        if size < 4 or f.read(2) != SOI:
            return True
        f.seek(size - 2)
        if f.read(2) == EOI:
            return False
        f.seek(0)
        header = f.read(HEADER_BYTES)
        index = pictures(header)
        if index:
            offset, length = max(index)
            if offset + length > size or length < 4:
                return True
            f.seek(offset + length - 2)
            return f.read(2) != EOI
    return not _first_picture_ends(path)
