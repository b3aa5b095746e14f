"""Logging set-up shared by the CLI and the workflow scripts (one log file per Snakemake job)."""

from __future__ import annotations

import contextlib
import logging
import sys
from pathlib import Path

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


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
        logging.getLogger("segfly").error("%s", err)
        raise
    finally:
        for h in handlers:
            h.flush()
