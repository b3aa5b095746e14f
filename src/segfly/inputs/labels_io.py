"""Reading a manual label file: the one place a user's label PNG becomes a map of class ids.

Two encodings are accepted, told apart by the PNG's mode:

- class ids (segfly's own format): single-channel 8-bit (mode ``L``), or indexed whose palette is
  the grey ramp (entry i is (i, i, i)), as some tools save a grey image;
- colours of the taxonomy's palette (``config/taxonomy.yaml``), what annotation tools such as CVAT
  and Label Studio export for semantic masks: RGB, RGBA (fully transparent pixels are unlabeled) or
  indexed (``P``) with any palette. Each colour must be exactly a class colour: anti-aliased edges
  or blended overlays are refused with the unknown colours and their pixel counts named.

The file is only read, never rewritten: conversion happens in memory on every read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from segfly.base.io import IMAGE_SUFFIXES
from segfly.base.taxonomy import Taxonomy

MAX_COLOURS_NAMED = 8


class LabelFileError(ValueError):
    """A manual label file that cannot be used; the message names the file and the problem."""


def read_label_file(path: str | Path, taxonomy: Taxonomy, size: tuple[int, int] | None = None) -> np.ndarray:
    """The (H, W) uint8 class ids of a manual label PNG (ids or palette colours, see module docstring).

    ``size`` (width, height): the size of the label's image, checked. Raises :class:`LabelFileError`.
    """
    path = Path(path)
    try:
        with Image.open(path) as image:
            image.load()
            ids = _decode(path, image, taxonomy)
    except (OSError, UnidentifiedImageError, SyntaxError) as err:
        raise LabelFileError(f"{path}: cannot read label ({err})") from err
    if size is not None and (ids.shape[1], ids.shape[0]) != tuple(size):
        raise LabelFileError(f"{path}: label is {ids.shape[1]}x{ids.shape[0]} but its image is {size[0]}x{size[1]}")
    bad = taxonomy.invalid_ids(ids)
    if bad:
        raise LabelFileError(f"{path}: class ids {bad} are not in the taxonomy ({taxonomy.source})")
    return ids


def _decode(path: Path, image: Image.Image, taxonomy: Taxonomy) -> np.ndarray:
    if image.mode == "L":
        return np.asarray(image, dtype=np.uint8).copy()
    if image.mode == "P":
        return _indexed(path, image, taxonomy)
    if image.mode in ("RGB", "RGBA"):
        pixels = np.asarray(image)
        transparent = pixels[..., 3] == 0 if image.mode == "RGBA" else None
        return _colours_to_ids(path, pixels[..., :3], transparent, taxonomy)
    depth = "16-bit grey" if image.mode.startswith("I") else f"PNG mode {image.mode}"
    raise LabelFileError(
        f"{path}: a label must be 8-bit class ids (single channel) or colours of the taxonomy's "
        f"palette (RGB, RGBA or indexed), got {depth}"
    )


def _indexed(path: Path, image: Image.Image, taxonomy: Taxonomy) -> np.ndarray:
    """Indexed PNG: the grey-ramp palette holds ids; any other palette holds class colours."""
    index = np.asarray(image, dtype=np.uint8)
    counts = np.bincount(index.ravel(), minlength=256)
    used = np.flatnonzero(counts)
    palette = np.zeros((256, 3), np.uint8)
    entries = np.asarray(image.getpalette() or [], np.uint8).reshape(-1, 3)[:256]
    palette[: len(entries)] = entries
    if (palette[used] == used[:, None]).all():
        return index.copy()
    alpha = np.full(256, 255, np.uint8)
    transparency = image.info.get("transparency")
    if isinstance(transparency, int):
        alpha[transparency] = 0
    elif isinstance(transparency, bytes):
        alpha[: len(transparency)] = np.frombuffer(transparency, np.uint8)[:256]
    entry_ids = _colours_to_ids(path, palette[None, used], alpha[None, used] == 0, taxonomy, counts[used][None])
    lut = np.zeros(256, np.uint8)
    lut[used] = entry_ids[0]
    return lut[index]


def _colours_to_ids(
    path: Path, rgb: np.ndarray, transparent: np.ndarray | None, taxonomy: Taxonomy, weights: np.ndarray | None = None
) -> np.ndarray:
    """(..., 3) colours -> ids; colours outside the palette are named with their pixel counts.

    ``weights``: how many pixels each entry stands for (an indexed image's palette entries).
    """
    packed = _packed(rgb)
    found = _colour_lut(taxonomy)[packed]
    known = found != UNKNOWN
    if transparent is not None:
        known |= transparent
    if not known.all():
        raise LabelFileError(
            _unknown_colours(path, packed[~known], weights[~known] if weights is not None else None, taxonomy)
        )
    out = found.astype(np.uint8)
    if transparent is not None:
        out[transparent] = taxonomy.unlabeled_id
    return out


def _packed(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 -> (...) uint32 keys r | g << 8 | b << 16 (one copy, no arithmetic per channel)."""
    quad = np.zeros(rgb.shape[:-1] + (4,), np.uint8)
    quad[..., :3] = rgb
    return quad.view("<u4")[..., 0]


def _unknown_colours(path: Path, unknown: np.ndarray, weights: np.ndarray | None, taxonomy: Taxonomy) -> str:
    colours, inverse = np.unique(unknown, return_inverse=True)
    totals = np.bincount(inverse.ravel(), weights=None if weights is None else weights.ravel()).astype(np.int64)
    order = np.argsort(-totals, kind="stable")[:MAX_COLOURS_NAMED]
    rgb = np.stack([colours & 255, (colours >> 8) & 255, colours >> 16], axis=1)
    named = ", ".join(f"({r}, {g}, {b}) in {n} px" for (r, g, b), n in zip(rgb[order].tolist(), totals[order]))
    more = f" and {len(colours) - MAX_COLOURS_NAMED} more" if len(colours) > MAX_COLOURS_NAMED else ""
    grey = bool(((rgb[:, 0] == rgb[:, 1]) & (rgb[:, 1] == rgb[:, 2])).all())
    hint = (
        "; these look like class ids saved as a colour image: save them as a single-channel 8-bit PNG"
        if grey
        else "; every pixel must be exactly a class colour (no anti-aliasing or blending)"
    )
    return f"{path}: {len(colours)} colour(s) not in the taxonomy's palette ({taxonomy.source}): {named}{more}{hint}"


UNKNOWN = np.uint16(0xFFFF)
_LUTS: dict[tuple, np.ndarray] = {}


def _colour_lut(taxonomy: Taxonomy) -> np.ndarray:
    """Packed colour (2^24 entries) -> class id, UNKNOWN elsewhere; built once per palette (32 MiB)."""
    palette = tuple((c.id, c.name, tuple(c.color)) for c in taxonomy.classes)
    if palette not in _LUTS:
        lut = np.full(1 << 24, UNKNOWN, np.uint16)
        owner = {}
        for class_id, name, colour in palette:
            key = int(_packed(np.array(colour, np.uint8)))
            if key in owner:
                raise LabelFileError(
                    f"{taxonomy.source}: classes {owner[key]!r} and {name!r} share colour {colour}, "
                    "so colour labels cannot be read"
                )
            owner[key], lut[key] = name, class_id
        _LUTS[palette] = lut
    return _LUTS[palette]


def label_files(labels_dir: str | Path) -> list[Path]:
    """The image files a person put in ``labels_dir`` (PNG or not; none when the folder does not exist)."""
    folder = Path(labels_dir)
    if not folder.is_dir():
        return []
    return [p for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")]
