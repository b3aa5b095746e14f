"""Line-based progress for long steps: readable in a terminal and in a Snakemake log file alike."""

from __future__ import annotations

import logging
import time


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


class Progress:
    """Logs 'what: done/total (pct), rate, eta' every ``every_s`` seconds or ``every_frac`` of the work."""

    def __init__(self, what: str, total: int, logger: logging.Logger, every_s: float = 10.0, every_frac: float = 0.1):
        self.what, self.total, self.log = what, total, logger
        self.every_s, self.every_n = every_s, max(1, int(total * every_frac))
        self.done, self.start = 0, time.monotonic()
        self._last_time, self._last_done = self.start, 0

    def step(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if (
            self.done == self.total
            or now - self._last_time >= self.every_s
            or self.done - self._last_done >= self.every_n
        ):
            elapsed = now - self.start
            rate = self.done / elapsed if elapsed > 0 else float("inf")
            eta = (self.total - self.done) / rate if rate > 0 else 0.0
            self.log.info(
                "%s: %d/%d (%.0f%%), %.1f/s, %s elapsed, eta %s",
                self.what,
                self.done,
                self.total,
                100.0 * self.done / max(1, self.total),
                rate,
                _duration(elapsed),
                _duration(eta),
            )
            self._last_time, self._last_done = now, self.done
