"""Pace a run to the wall clock so a person can watch it (``--realtime``)."""

from __future__ import annotations

import time

# --realtime: slower than 1/100 a run of minutes lasts days; faster than 1000 nothing is paced
REALTIME_RANGE = (0.01, 1000.0)


class Pacer:
    def __init__(self, factor: float):
        if factor <= 0:
            raise ValueError("the realtime factor must be positive")
        self.factor = factor
        self._start = None

    def wait_until(self, sim_time_s: float) -> None:
        now = time.perf_counter()
        if self._start is None:
            self._start = now - sim_time_s / self.factor
        delay = self._start + sim_time_s / self.factor - now
        if delay > 0:
            time.sleep(delay)
