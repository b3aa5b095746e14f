"""Outputs damaged after they were written, found by their format and rebuilt.

Every output is written atomically (segfly.base.io), so no run leaves half a file; a disk error, a copy cut short
or a hand can still damage one later, and every rerun would then fail in a reader whose message names no file
("buffer is smaller than requested size"). At start-up the workflow reads the end of each file it owns (a few
bytes: Parquet's footer, PLY's and NumPy's stated size, a zip's directory, PNG's and JPEG's end marker) and moves
a damaged one, or the folder output holding it, into ``.snakemake/damaged/``: Snakemake then rebuilds it and
what depends on it, and nothing is deleted.
"""

from __future__ import annotations

import os
import struct
import time
import zipfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from segfly.base.jpeg import cut_short
from segfly.geometry.cloud import CloudError, read_ply_header

PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # the IEND chunk every PNG ends with
FOLDER_STAMP = ".snakemake_timestamp"  # Snakemake's mark of a directory() output


def _tail(path: Path, n: int) -> bytes:
    with open(path, "rb") as f:
        f.seek(max(0, os.path.getsize(path) - n))
        return f.read(n)


def _parquet(path: Path) -> str | None:
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(4)
        f.seek(max(0, size - 8))
        footer_length, tail = struct.unpack("<I4s", f.read(8)) if size >= 12 else (0, b"")
    if head != b"PAR1" or tail != b"PAR1" or footer_length > size - 12:
        return "not a whole Parquet file (its footer is missing)"
    return None


def _ply(path: Path) -> str | None:
    with open(path, "rb") as f:
        try:
            fmt, count, props = read_ply_header(f, path)
        except (CloudError, KeyError, ValueError, IndexError):
            return "its PLY header is unreadable"
        if fmt != "binary_little_endian":
            return None
        needed = count * np.dtype([(n, "<" + t) for n, t in props]).itemsize
        held = path.stat().st_size - f.tell()
    return f"cut short ({held:,} of {needed:,} bytes of points)" if held < needed else None


def _npy(path: Path) -> str | None:
    with open(path, "rb") as f:
        try:
            version = np.lib.format.read_magic(f)
            header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = header(f)
        except (ValueError, OSError, SyntaxError):
            return "its NumPy header is unreadable"
        needed = int(np.prod(shape)) * dtype.itemsize
        held = path.stat().st_size - f.tell()
    return f"cut short ({held:,} of {needed:,} bytes)" if held < needed and not dtype.hasobject else None


def _zip(path: Path) -> str | None:
    return None if zipfile.is_zipfile(path) else "not a whole zip archive (its directory is missing)"


def _png(path: Path) -> str | None:
    return None if _tail(path, len(PNG_END)) == PNG_END else "cut short (no PNG end chunk)"


def _jpeg(path: Path) -> str | None:
    return "cut short (a picture misses its end-of-image marker)" if cut_short(path) else None  # R-JPEGs too


CHECKS = {".parquet": _parquet, ".ply": _ply, ".npy": _npy, ".npz": _zip, ".png": _png, ".jpg": _jpeg}


def damage(path: str | Path) -> str | None:
    """Why the file at ``path`` is damaged, or None (whole, or of a format not checked)."""
    path = Path(path)
    check = CHECKS.get(path.suffix.lower())
    if check is None:
        return None
    if path.stat().st_size == 0:
        return "empty"
    return check(path)


def _files(root: Path) -> Iterator[Path]:
    """The files under ``root`` that the workflow wrote: links (a DJI survey's links to the photos) and the
    temporary files of writes in progress (dot files) are not followed."""
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        for name in files:
            path = Path(folder, name)
            if not name.startswith(".") and path.suffix.lower() in CHECKS and not path.is_symlink():
                yield path


def find_damaged(roots: Iterable[str | Path]) -> list[tuple[Path, str]]:
    """Every damaged file under ``roots`` (those that exist), with what is wrong."""
    found = []
    for root in (Path(r) for r in roots):
        if root.is_dir() and not root.is_symlink():
            found += [(path, why) for path in _files(root) if (why := damage(path))]
    return found


def output_of(path: Path, root: Path) -> Path:
    """The output ``path`` belongs to: the directory() output holding it (the nearest folder with Snakemake's
    stamp, up to ``root``), else the file itself."""
    for folder in path.parents:
        if (folder / FOLDER_STAMP).exists():
            return folder
        if folder == root:
            break
    return path


def quarantine(target: Path, project: Path, store: Path) -> Path:
    """Move ``target`` (a file or folder inside ``project``) to ``store``/<time>/<its path>; returns where."""
    moved = store / time.strftime("%Y%m%d-%H%M%S") / target.resolve().relative_to(project.resolve())
    moved.parent.mkdir(parents=True, exist_ok=True)
    os.replace(target, moved)
    return moved


def rebuild_damaged(roots: Iterable[str | Path], project: str | Path = ".", store: str = ".snakemake/damaged"):
    """Move each damaged file's output under ``roots`` into ``store`` (:func:`quarantine`), so that the run
    rebuilds it; one line per output moved, naming the file and what is wrong."""
    project = Path(project)
    lines, moved = [], {}
    for path, why in find_damaged(roots):
        target = output_of(path, project)
        if target not in moved:
            moved[target] = quarantine(target, project, project / store)
            lines.append(f"{path}: damaged ({why}); moved {target} to {moved[target]}: this run rebuilds it")
    return lines
