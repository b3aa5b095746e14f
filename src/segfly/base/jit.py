"""numba's ``njit`` with the cache where the user can write it.

numba caches compiled kernels beside the source (``__pycache__``), else in the user's cache folder
(``~/.cache/numba``, or ``NUMBA_CACHE_DIR``). Where neither is writable (a shared cluster install, a home
without quota) numba refuses every ``cache=True`` function at import: segfly then compiles without a cache
instead, slower to start but working. Every kernel imports ``njit`` from here.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numba
from numba.misc.appdirs import AppDirs


def _writable(folder: Path) -> bool:
    """Whether a file can be made in ``folder`` (made if missing), as numba itself tests it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def cache_writable(package: Path = Path(__file__).parents[1]) -> bool:
    """Whether numba finds a cache folder for the kernels of ``package``: the user's NUMBA_CACHE_DIR, the
    source tree's ``__pycache__`` or the user's cache folder."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user and _writable(Path(user)):
        return True
    return _writable(package / "__pycache__") or _writable(
        Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)
    )


CACHE = cache_writable()


def njit(*args, **kwargs):
    """``numba.njit``; ``cache=True`` only where a cache folder is writable (module docstring)."""
    kwargs["cache"] = kwargs.get("cache", False) and CACHE
    return numba.njit(*args, **kwargs)
