"""The frames of one job over its threads: forked worker processes that inherit the job's cloud and index.

Fork, not threads: the per-frame kernels are serial numba and numpy code, and forked workers share the
parent's (read-only) cloud and tile index page by page instead of pickling it. Each worker holds one
frame's buffers at a time, so a job's memory is its cloud plus ``threads`` frames.

OpenCV runs sequentially (0 threads) in this process while the workers fork, and they inherit that and
never reconfigure it: a child inherits OpenCV's thread pool without its threads, and once the parent had
run a parallel OpenCV call (a blur, a remap), a child's ``cv2.setNumThreads`` waited for good on the
condition variable the parent's idle pool threads sleep on.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from typing import Callable, Iterable, Iterator

import cv2

_work: Callable | None = None  # set in each worker by fork (the pool's initializer), never pickled


def _start(work: Callable) -> None:
    global _work
    _work = work  # OpenCV runs sequentially here (0 threads, inherited): one thread a worker


def _call(item):
    return _work(item)


def map_frames(work: Callable, items: Iterable, threads: int) -> Iterator:
    """``work(item)`` for each item, results in order, on ``threads`` forked processes (here for one).

    ``work`` may be a closure over large arrays: the workers inherit it. An error of one item is raised
    here as it was raised there (so it names its frame where ``work`` does).
    """
    items = list(items)
    if threads <= 1 or len(items) <= 1:
        yield from map(work, items)
        return
    with _opencv_threads_stopped():
        pool = mp.get_context("fork").Pool(min(threads, len(items)), _start, (work,))
        handed_out = False  # every result (a caller zipping may never ask past the last)
        try:
            for count, result in enumerate(pool.imap(_call, items, chunksize=1), 1):
                handed_out = count == len(items)
                yield result
        finally:
            # Done: the workers finish and exit (terminating them made pycolmap's signal handler print a stack
            # trace for each, "*** SIGTERM received", as if the job had crashed); after an error, terminated.
            if handed_out:
                pool.close()
            else:
                pool.terminate()
            pool.join()


@contextlib.contextmanager
def _opencv_threads_stopped():
    """OpenCV sequential in this process while workers fork (they inherit it); its thread count restored after."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(0)
    try:
        yield
    finally:
        cv2.setNumThreads(threads)
