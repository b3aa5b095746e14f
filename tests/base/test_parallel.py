"""segfly.base.parallel.map_frames: forked workers give what a loop gives, and start after OpenCV ran threads."""

import gc
import os
import signal
import subprocess
import sys

import pytest

from segfly.base.parallel import map_frames

AFTER_OPENCV_THREADS = """
import cv2, numpy as np
from segfly.base.parallel import map_frames
before = cv2.getNumThreads()
image = np.random.default_rng(0).random((3000, 4000), dtype=np.float32)
for _ in range(3):
    cv2.GaussianBlur(image, (31, 31), 5)  # OpenCV's pool threads now sleep in this process
blur = lambda k: float(cv2.GaussianBlur(image[: 100 + k, :100], (5, 5), 1).sum())
assert list(map_frames(blur, range(4), 2)) == [blur(k) for k in range(4)]
print("threads", before, cv2.getNumThreads())
"""


def test_results_come_in_order_as_a_loop_gives_them():
    items = list(range(7))
    assert list(map_frames(lambda k: k * k, items, 2)) == [k * k for k in items]
    assert list(map_frames(lambda k: k * k, items, 1)) == [k * k for k in items]


def test_a_worker_error_is_raised_with_its_message():
    def work(k):
        if k == 3:
            raise ValueError(f"frame {k}: broken")
        return k

    with pytest.raises(ValueError, match="^frame 3: broken$"):
        list(map_frames(work, range(5), 2))


def test_workers_start_after_opencv_ran_its_threads_in_the_parent():
    # A forked worker calling cv2.setNumThreads after the parent ran a parallel OpenCV call waited forever;
    # in a subprocess, so a regression fails here (guard timeout) instead of hanging the suite.
    run = subprocess.run([sys.executable, "-c", AFTER_OPENCV_THREADS], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    _, before, after = run.stdout.split()
    assert int(before) >= 1 and after == before  # the parent's OpenCV threads restored


def test_workers_exit_on_their_own_once_every_result_is_handed_out(tmp_path):
    """Terminated workers got SIGTERM, on which pycolmap's handler printed a stack trace as if the job had crashed;
    a caller zipping the results with its items never asks past the last, and that must count as done."""
    marker = tmp_path / "terminated"

    def work(k):
        signal.signal(signal.SIGTERM, lambda *_: (marker.write_text("x"), os._exit(1)))
        return k

    items = list(range(6))
    for _ in range(30):  # terminated, a worker may have left on the pool's own stop signal first: try often
        results = [k for _, k in zip(items, map_frames(work, items, 2))]
        gc.collect()  # the generator left at its last result is closed (and its pool with it)
        assert results == items and not marker.exists()
