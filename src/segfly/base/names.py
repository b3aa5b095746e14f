"""Names that become file names: frame ids, camera ids, scene names. One safe pattern, checked where a name is
read (the survey, the scene sheet, the command line), so that no name can lead a write outside its folder."""

from __future__ import annotations

import re

SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,199}")
SAFE_NAME_RULE = "letters, digits and _ . + - (no / or space), starting with a letter or digit, at most 200"


def name_problem(name, what: str) -> str | None:
    """Why ``name`` cannot be a ``what`` (frame_id, camera id, ...), or None when it is safe."""
    if isinstance(name, str) and SAFE_NAME.fullmatch(name):
        return None
    return f"{what} {name!r} is not a safe name ({SAFE_NAME_RULE})"


def safe_name(text: str) -> str:
    """``text`` made safe: each run of other characters becomes ``_`` (a DJI file name with a space or a bracket,
    a camera model); a leading ``_`` or ``.`` goes, and what is left is cut to the pattern's length."""
    name = re.sub(r"[^A-Za-z0-9_.+-]+", "_", text).lstrip("_.+-")[:200]
    return name or "unnamed"
