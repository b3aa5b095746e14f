"""The prefetch hint compiles to the CPU's prefetch instruction and changes no value."""

import platform

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError

from segfly.geometry.prefetch import prefetch_for_write


@njit
def _scatter_with_prefetch(pixels, values, out):
    for q in range(pixels.shape[0]):
        if q + 4 < pixels.shape[0]:
            prefetch_for_write(out, pixels[q + 4])
        out[pixels[q]] += values[q]
    return out


def test_prefetch_changes_no_value_and_compiles_to_a_prefetch_instruction():
    rng = np.random.default_rng(0)
    pixels, values = rng.integers(0, 1000, 5000), rng.uniform(size=5000)
    got = _scatter_with_prefetch(pixels, values, np.zeros(1000))
    np.testing.assert_allclose(got, np.bincount(pixels, values, minlength=1000))
    asm = "\n".join(_scatter_with_prefetch.inspect_asm().values())
    instructions = {line.split()[0] for line in asm.splitlines() if line.split()}
    expected = {"x86_64": {"prefetchw", "prefetcht0"}, "aarch64": {"prfm"}, "arm64": {"prfm"}}.get(platform.machine())
    if expected is None:
        pytest.skip(f"no known prefetch instruction for {platform.machine()}")
    assert instructions & expected, sorted(i for i in instructions if "pre" in i or "prf" in i)


def test_prefetch_takes_a_one_dimensional_array_and_an_integer_index():
    @njit
    def on_a_frame(frame):
        prefetch_for_write(frame, 0)

    with pytest.raises(TypingError):
        on_a_frame(np.zeros((4, 4)))
