"""Battery charge and time left when the vehicle reports only a voltage.

**Charge from the voltage.** A LiPo cell's charge against its resting voltage, from a full
4.20 V to an empty 3.30 V, is the piecewise-linear table :data:`LIPO_CURVE` (the common
hobby figures: 3.85 V ≈ 55 %, 3.73 V ≈ 20 %). The cell count is the one the report gives, else
the fewest cells that can hold the voltage, ``⌈V / 4.25⌉`` (right for any pack above 3.19 V a
cell; the telemetry model takes it from the first reading, while the pack is fullest). A
loaded pack reads low, so the figure is an estimate and drawn as one (``≈``).

**Time left.** ``TimeLeft.update(t, pct)`` keeps the charge readings of the last
``window_s`` (60 s); once they span at least ``min_span_s`` (20 s) and the charge falls, the
time left is ``pct / rate`` with the rate the least-squares slope of charge against time
(%/s). None before that, or while the charge does not fall.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["LIPO_CURVE", "cells_of", "lipo_percent", "TimeLeft"]

#: (cell voltage V, charge %), rising
LIPO_CURVE = ((3.30, 0.0), (3.61, 5.0), (3.69, 10.0), (3.71, 15.0), (3.73, 20.0),
              (3.75, 25.0), (3.77, 30.0), (3.79, 35.0), (3.80, 40.0), (3.82, 45.0),
              (3.84, 50.0), (3.85, 55.0), (3.87, 60.0), (3.91, 65.0), (3.95, 70.0),
              (3.98, 75.0), (4.02, 80.0), (4.08, 85.0), (4.11, 90.0), (4.15, 95.0),
              (4.20, 100.0))


def cells_of(voltage: float) -> int:
    """The cell count of a LiPo pack at ``voltage`` (V), at least 1."""
    return max(1, math.ceil(voltage / 4.25))


def lipo_percent(voltage: float, cells: int | None = None) -> float:
    """The charge (%) of a pack at ``voltage`` (V) of ``cells`` cells (None: guessed)."""
    n = cells or cells_of(voltage)
    v = voltage / n
    curve = LIPO_CURVE
    if v <= curve[0][0]:
        return 0.0
    for (v0, p0), (v1, p1) in zip(curve, curve[1:]):
        if v <= v1:
            return p0 + (p1 - p0) * (v - v0) / (v1 - v0)
    return 100.0


class TimeLeft:
    """The time (s) until the charge reaches 0 at the rate it has been falling."""

    def __init__(self, window_s: float = 60.0, min_span_s: float = 20.0):
        self.window_s, self.min_span_s = window_s, min_span_s
        self._readings: deque[tuple[float, float]] = deque(maxlen=512)

    def update(self, t: float, pct: float) -> float | None:
        r = self._readings
        r.append((t, pct))
        while r and r[0][0] < t - self.window_s:
            r.popleft()
        if r[-1][0] - r[0][0] < self.min_span_s:
            return None
        n = len(r)
        mt = sum(x for x, _ in r) / n
        mp = sum(p for _, p in r) / n
        sxx = sum((x - mt) ** 2 for x, _ in r)
        slope = sum((x - mt) * (p - mp) for x, p in r) / sxx if sxx > 0 else 0.0
        if not slope < 0.0 or not math.isfinite(slope):
            return None
        return max(0.0, pct / -slope)

    def reset(self) -> None:
        self._readings.clear()
