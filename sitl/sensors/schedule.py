"""When a slower sensor has a new value: a fixed-rate schedule checked once per frame."""

from __future__ import annotations

import math

__all__ = ["Schedule"]

_EPS = 1e-9  # s, so that 0.2 s after ten 20 ms frames counts as due despite rounding


class Schedule:
    """Due at t = t0, t0 + 1/rate, t0 + 2/rate, … (s), with t0 = ``start`` or, by default, the
    time of the first call. ``due(t)`` is True at most once per slot and skips slots that fell
    between two calls (a sensor slower than the frame rate reports in the first frame at or
    after each slot)."""

    def __init__(self, rate: float, start: float | None = None):
        if not rate > 0.0:
            raise ValueError(f"rate must be > 0, got {rate!r}")
        self.period = 1.0 / rate
        self.next: float | None = start

    def due(self, t: float) -> bool:
        if self.next is None:
            self.next = t + self.period
            return True
        if t + _EPS < self.next:
            return False
        k = math.floor((t + _EPS - self.next) / self.period) + 1
        self.next += k * self.period
        return True
