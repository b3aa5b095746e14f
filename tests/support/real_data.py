"""The real flights the tests read when they are present: $SEGFLY_BRIGHTON, else ../shared beside the checkout,
else the workplace's copy. Tests that need one are skipped without it."""

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
_BRIGHTON = [os.environ.get("SEGFLY_BRIGHTON", ""), SHARED / "brighton_beach", "/work/shared/data/brighton_beach"]
BRIGHTON = next((Path(c) for c in _BRIGHTON if c and (Path(c) / "images").is_dir()), Path(_BRIGHTON[1]))
needs_brighton = pytest.mark.skipif(not (BRIGHTON / "images").is_dir(), reason="Brighton Beach data not present")

M3T = next(
    (Path(c) for c in ("/work/shared/data/thermal_m3t", SHARED / "thermal_m3t") if (Path(c) / "images").is_dir()),
    None,
)
needs_m3t = pytest.mark.skipif(M3T is None, reason="the Mavic 3 Thermal fixture is not present")
