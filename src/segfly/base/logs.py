"""Logging set-up shared by the CLI and the workflow scripts (one log file per Snakemake job)."""

from __future__ import annotations

import contextlib
import logging
import re
import sys
from pathlib import Path

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
_RECORD = re.compile(rb"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} [A-Z]+ ")  # how a FORMAT line starts


def log_refused(path: str | Path) -> str | None:
    """Why ``path`` cannot take a log (None when it can): a log goes to a new or empty file, or is appended to a
    log (its first line a log record); anything else there, a poses.csv or a photo, is never written over."""
    path = Path(path)
    if path.is_dir():
        return f"{path}: is a folder; give the log a file name"
    if not path.exists() or path.stat().st_size == 0:
        return None
    with open(path, "rb") as f:
        first = f.read(64)
    if _RECORD.match(first):
        return None
    return f"{path}: already exists and is not a segfly log: refusing to write the log over it (give a new file)"


class FrameError(RuntimeError):
    """A per-frame step failed; the message starts with the frame."""


@contextlib.contextmanager
def naming_frame(frame_id: str, step: str):
    """Re-raise any error of one frame's ``step`` as a FrameError that names the frame."""
    try:
        yield
    except FrameError:
        raise
    except Exception as err:
        raise FrameError(f"frame {frame_id}: {step} failed: {type(err).__name__}: {err}") from err


class _FileOnly(logging.Filter):
    """Lets through the records not marked ``file_only``: the console gets the error line, not the traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not getattr(record, "file_only", False)


@contextlib.contextmanager
def logging_to(
    path: str | Path | None = None,
    level: int = logging.INFO,
    expected: tuple[type[Exception], ...] = (),
    append: bool = False,
):
    """Send log records and Python warnings to stderr and, if given, to ``path`` (a job's log, rewritten; with
    ``append``, a user's --log, checked first by :func:`log_refused`, added to). An exception is logged before
    it propagates: its message first (a FrameError names the frame), then, in the file only, its traceback.
    ``expected`` errors are stops their message explains (labels to make, a geometry to improve, bad input
    named): logged without a traceback, the job then exits with status 1."""
    console = logging.StreamHandler(sys.stderr)
    console.addFilter(_FileOnly())
    handlers: list[logging.Handler] = [console]
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(path, mode="a" if append else "w"))
    logging.basicConfig(level=level, format=FORMAT, handlers=handlers, force=True)
    logging.captureWarnings(True)  # a warnings.warn() of any library becomes a "py.warnings" record in the log
    log = logging.getLogger("segfly")
    try:
        yield log
    except expected as err:
        log.error("%s%s", err, f" (log: {path})" if path else "")
        raise SystemExit(1) from None
    except Exception as err:
        log.error("%s%s", err, f" (log: {path})" if path else "")
        log.error("traceback:", exc_info=err, extra={"file_only": True})
        raise
    finally:
        logging.captureWarnings(False)
        for h in handlers:
            h.flush()
