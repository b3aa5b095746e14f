"""File I/O with one rule: a target appears complete or not at all.

Every writer goes through :func:`atomic_output`: the data goes to a temporary name in the target's
folder and is renamed over the target only when complete, so an interrupted run leaves no
half-written file behind (only a ``.tmp-*`` file that the next write of the same target deletes).
Images are RGB in memory; OpenCV's BGR order stays inside this module.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import html
import os
import re
import shutil
import sys
import tempfile
import threading
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import yaml

if TYPE_CHECKING:  # tables are written through their own methods: a job that writes images starts without pandas
    import pandas as pd


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE, _DIR_MODE = 0o666 & ~_umask(), 0o777 & ~_umask()


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")  # the image files surveys and label folders hold


class ImageReadError(OSError):
    pass


class DiskFullError(OSError):
    """A write ran out of space (ENOSPC, or EDQUOT: over quota); the message names the target."""


_DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
_SHORT_WRITE = re.compile(r"\d+ requested and \d+ written")  # numpy's write cut short; it sets no errno


def _disk_full(err: OSError) -> int | None:
    """The errno to report when ``err`` is a write that ran out of space, else None."""
    if err.errno in _DISK_FULL:
        return err.errno
    return errno.ENOSPC if err.errno is None and _SHORT_WRITE.search(str(err)) else None


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path: str | Path):
    """Yield a temporary path beside ``path`` (same suffix); rename it to ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in path.parent.glob(glob.escape(f".{path.stem}.tmp-") + "*" + glob.escape(path.suffix)):
        stale.unlink(missing_ok=True)  # left by a killed run (kill -9, power loss): never renamed into place
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, _FILE_MODE)  # mkstemp makes 0600 files; outputs get the usual umask-based mode
        _fsync(tmp)  # on disk before the rename: after a power loss the target is the old or the new, never empty
        os.replace(tmp, path)
    except OSError as err:
        full = _disk_full(err)
        if full:  # the writers' own messages (pyarrow, numpy) name no file
            raise DiskFullError(
                full, f"{path}: disk full ({os.strerror(full)}): nothing was written to it; free space and rerun"
            ) from err
        raise
    finally:
        tmp.unlink(missing_ok=True)


def _remove(path: Path) -> None:
    """Delete a file, link or folder tree (symlinks are removed, never followed)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def _backup(path: Path) -> Path:
    """Where :func:`replace_folder` puts the old folder aside; one a killed run left there is put back (or, when
    the new folder made it into place, deleted)."""
    backup = path.parent / f".{path.name}.replaced"
    if backup.exists() or backup.is_symlink():
        if path.exists() or path.is_symlink():
            _remove(backup)
        else:
            os.rename(backup, path)
    return backup


def replace_folder(new: Path, path: Path) -> None:
    """Put the complete folder ``new`` (beside ``path``) in place of ``path``. The old ``path`` stays intact until
    the swap: two renames, old aside to ``.<name>.replaced``, new into place, then the old is deleted."""
    backup = _backup(path)
    if path.exists() or path.is_symlink():
        os.rename(path, backup)
    os.rename(new, path)
    if backup.exists() or backup.is_symlink():
        _remove(backup)


@contextlib.contextmanager
def atomic_folder(path: str | Path):
    """Yield an empty temporary folder beside ``path``; when the block completes it replaces ``path``
    (:func:`replace_folder`). A failed block deletes the temporary folder; stale temporary folders
    (``.<name>.tmp-folder-*``) of killed runs are deleted."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _backup(path)
    for stale in path.parent.glob(f".{path.name}.tmp-folder-*"):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-folder-", dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, _DIR_MODE)  # mkdtemp makes 0700 folders
        replace_folder(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class SourceOverwriteError(OSError):
    """A write would land on one of its own inputs."""


def link(source: str | Path, target: str | Path, symbolic: bool = False) -> None:
    """``target`` as a link to ``source`` (hard, falling back to a copy across file systems; or
    symbolic), replaced atomically. Not through :func:`atomic_output`: its chmod would change a hard-
    linked source's mode too, and inputs are never modified.

    A ``target`` that is the source's own directory entry (the same path, reached through a symlinked
    folder, or the file a symlinked ``source`` resolves to) is refused: replacing it would destroy the
    input. A ``target`` that is already another link to the same file (hard link, symlink) is left as it
    is: it already holds what the link would write."""
    source, target = Path(source), Path(target)
    if target.exists() and os.path.samefile(source, target):
        entry = target.parent.resolve() / target.name
        if entry in (source.parent.resolve() / source.name, source.resolve()):
            raise SourceOverwriteError(
                f"{target}: is the input file {source} itself; linking or copying "
                "it onto itself would replace the input: refused (write elsewhere)"
            )
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp-link")
    tmp.unlink(missing_ok=True)
    try:
        if symbolic:
            os.symlink(source.resolve(), tmp)
        else:
            try:
                os.link(source, tmp)
            except OSError:
                shutil.copyfile(source, tmp)
        os.replace(tmp, target)
    except OSError as err:
        tmp.unlink(missing_ok=True)  # a copy cut short (disk full) leaves nothing behind
        full = _disk_full(err)
        if full:
            raise DiskFullError(
                full,
                f"{target}: disk full ({os.strerror(full)}) copying {source}: "
                "nothing was written to it; free space and rerun",
            ) from err
        raise


_STDERR = threading.Lock()


def decode_strictly(path: str | Path) -> np.ndarray:
    """Decode a whole image as stored; what the decoder only warns about (libjpeg's "Corrupt JPEG data",
    "Premature end of JPEG file") is an :class:`ImageReadError`. The decoders print such warnings on
    file descriptor 2, which is caught for the call: decodes run one at a time in the process."""
    with _STDERR, tempfile.TemporaryFile() as capture:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(capture.fileno(), 2)
        try:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        capture.seek(0)
        warnings = capture.read().decode("utf-8", "replace").strip()
    if image is None:
        raise ImageReadError(f"{path}: cannot read image (missing, truncated or not an image)")
    if warnings:
        raise ImageReadError(f"{path}: cannot read image, the decoder reports it damaged: {warnings.splitlines()[0]}")
    return image


# PNGs (label maps, confidence maps, previews) as zlib level 1 of the row differences (the "up" filter) in runs:
# faster to write than OpenCV's default and smaller, as label and confidence maps are flat patches
# (docs/decisions/0006-files-and-jobs.md). PNG is lossless: the pixels are the same either way.
PNG_PARAMS = [
    cv2.IMWRITE_PNG_COMPRESSION,
    1,
    cv2.IMWRITE_PNG_STRATEGY,
    cv2.IMWRITE_PNG_STRATEGY_RLE,
    cv2.IMWRITE_PNG_FILTER,
    cv2.IMWRITE_PNG_FILTER_UP,
]


def write_image(path: str | Path, image: np.ndarray, params: list[int] | None = None) -> None:
    """Write an (H, W) or (H, W, 3) RGB image; the format follows the suffix (.png: PNG_PARAMS unless given, .jpg)."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    suffix = Path(path).suffix
    if params is None:
        params = PNG_PARAMS if suffix.lower() == ".png" else []
    # Encoded in memory, then written by Python: cv2.imwrite reports a full disk as a bare False.
    ok, encoded = cv2.imencode(suffix, image, params)
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the image")
    with atomic_output(path) as tmp:
        tmp.write_bytes(encoded.tobytes())


def read_image(path: str | Path, grayscale: bool = False) -> np.ndarray:
    """Read an image as RGB (H, W, 3) uint8, or as stored (H, W) when ``grayscale``."""
    flag = cv2.IMREAD_UNCHANGED if grayscale else cv2.IMREAD_COLOR
    image = cv2.imread(str(path), flag)
    if image is None:
        raise ImageReadError(f"{path}: cannot read image (missing, truncated or not an image)")
    if grayscale:
        if image.ndim != 2:
            raise ImageReadError(f"{path}: expected a single-channel image, got {image.shape[2]} channels")
        return image
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_thermal(path: str | Path) -> np.ndarray:
    """A thermal image as one channel (H, W) uint8: as stored, or the grey of a three-channel visual (a DJI
    ``_T.JPG`` holds its thermal picture as a colour JPEG)."""
    image = read_image(path)
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


class InputChangedError(OSError):
    """An input file changed while a job was reading it."""


def _fingerprint(path: Path):
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


@contextlib.contextmanager
def unchanged_during(paths):
    """Fail, naming the file, if any of ``paths`` changes (replaced, rewritten, removed) while the block
    reads them. Snakemake decides a rerun by comparing modification times: a label edited after a job
    read it but before its output was written would be older than that output and never be used, so
    the job fails instead and the next run reads the new version. Write the outputs after the block, or
    inside it into a folder output (Snakemake deletes a failed job's outputs)."""
    paths = [Path(p) for p in paths]
    before = {p: _fingerprint(p) for p in paths}
    try:
        yield
    finally:
        changed = [p for p in paths if _fingerprint(p) != before[p]]
        if changed:
            more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
            raise InputChangedError(
                f"{changed[0]}{more}: changed while this job was reading it; nothing was "
                "written from it: rerun to use the new version"
            )


def write_label(path: str | Path, labels: np.ndarray) -> None:
    """Write a class-id map as a single-channel 8-bit PNG."""
    if labels.dtype != np.uint8 or labels.ndim != 2:
        raise ValueError(f"{path}: label maps are (H, W) uint8, got {labels.dtype} {labels.shape}")
    write_image(path, labels)


def write_parquet(path: str | Path, frame: pd.DataFrame) -> None:
    with atomic_output(path) as tmp:
        frame.to_parquet(tmp, index=False)


def write_csv(path: str | Path, frame: pd.DataFrame) -> None:
    with atomic_output(path) as tmp:
        frame.to_csv(tmp, index=False)


def write_text(path: str | Path, text: str) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def write_yaml(path: str | Path, data) -> None:
    write_text(path, yaml.safe_dump(data, sort_keys=False))


def write_npy(path: str | Path, array: np.ndarray) -> None:
    with atomic_output(path) as tmp:
        np.save(tmp, array)


def write_npz(path: str | Path, **arrays) -> None:
    """``np.savez_compressed``'s file, deflated at level 1: faster than its level 6 for a slightly larger file
    (docs/decisions/0006-files-and-jobs.md); ``np.load`` reads either."""
    with atomic_output(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)


def markdown_table(frame: pd.DataFrame, floatfmt: str = "{:.3f}") -> str:
    """A GitHub-flavoured Markdown table of ``frame`` (floats formatted with ``floatfmt``)."""

    def cell(value):
        if isinstance(value, (float, np.floating)):
            return floatfmt.format(value)
        return str(value)

    header = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    rows = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *rows]) + "\n"


def write_html_tables(path: str | Path, title: str, tables: dict[str, pd.DataFrame]) -> None:
    """One HTML page of headed tables (what ``snakemake --report`` shows of the Markdown tables)."""
    parts = [
        f"<h2>{html.escape(name)}</h2>\n" + table.to_html(index=False, float_format="{:.3f}".format, border=0)
        for name, table in tables.items()
        if table is not None and not table.empty
    ]
    style = "table{border-collapse:collapse;font:13px sans-serif}td,th{padding:2px 8px;border-bottom:1px solid #ddd}"
    head = f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{style}</style>"
    write_text(path, f"{head}</head><body><h1>{html.escape(title)}</h1>\n" + "\n".join(parts) + "</body></html>\n")


def write_table(path_stem: str | Path, frame: pd.DataFrame) -> None:
    """Write ``frame`` as ``<stem>.parquet`` and ``<stem>.md``."""
    path_stem = Path(path_stem)
    write_parquet(path_stem.with_suffix(".parquet"), frame)
    write_text(path_stem.with_suffix(".md"), markdown_table(frame))


def write_optional_table(path_stem: str | Path, frame: pd.DataFrame | None) -> None:
    """:func:`write_table`, or where there is no table (None) remove ``<stem>``'s: an earlier run's (another config,
    other scenes) would read as this run's."""
    if frame is not None:
        write_table(path_stem, frame)
    else:
        for suffix in (".parquet", ".md"):
            Path(path_stem).with_suffix(suffix).unlink(missing_ok=True)
