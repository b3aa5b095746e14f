"""Logging set-up shared by the CLI and the workflow scripts (one log file per Snakemake job)."""

from __future__ import annotations

import contextlib
import logging
import sys
from pathlib import Path

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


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


@contextlib.contextmanager
def logging_to(path: str | Path | None = None, level: int = logging.INFO):
    """Send log records to stderr and, if given, to ``path``; log any exception before it propagates."""
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(path, mode="w"))
    logging.basicConfig(level=level, format=FORMAT, handlers=handlers, force=True)
    try:
        yield logging.getLogger("segfly")
    except Exception as err:
        logging.getLogger("segfly").error("%s%s", err, f" (log: {path})" if path else "")
        raise
    finally:
        for h in handlers:
            h.flush()
