"""Take-off, landing and crash, told from the telemetry: a pure detector fed altitude and climb.

``FlightEvents.update(t, altitude, climb)`` with the altitude (m, up, over the start point) and
the climb rate (m/s, up) of each position report returns the event that report completes, or
None:

The first report only says where the vehicle is (a console that joins a flight sees no
take-off).

- **take-off**: the altitude rises above ``airborne_m`` (0.5 m) from the ground;
- **touchdown**: an airborne vehicle's altitude falls below ``ground_m`` (0.2 m). Its speed is
  the fastest descent reported in the ``window_s`` (1 s) up to it (a 10 Hz report may come
  after the impact has stopped the vehicle). Above ``crash_mps`` it is a **crash**, else a
  **landing**. 3 m/s is the bundled airframes' crash speed (mavhil/airframes/*.toml), where the
  plant records a crash.

It sees what the reports say (an estimate, at their rate), so it is the console's reading of a
flight, not the plant's truth.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

__all__ = ["FlightEvent", "FlightEvents", "CRASH_MPS"]

CRASH_MPS = 3.0  # m/s, touchdown speed above which it is a crash


@dataclass(frozen=True)
class FlightEvent:
    t: float  # s, the report that completed it
    kind: str  # "takeoff" | "landing" | "crash"
    speed: float  # m/s: the touchdown descent rate (0 for a take-off)

    @property
    def text(self) -> str:
        if self.kind == "takeoff":
            return "take-off"
        if self.kind == "crash":
            return f"CRASH: touchdown at {self.speed:.1f} m/s"
        return f"landed at {self.speed:.1f} m/s"


class FlightEvents:
    """The detector of the module docstring; ``airborne`` says where it thinks the vehicle is."""

    def __init__(self, airborne_m: float = 0.5, ground_m: float = 0.2,
                 crash_mps: float = CRASH_MPS, window_s: float = 1.0):
        self.airborne_m, self.ground_m = airborne_m, ground_m
        self.crash_mps, self.window_s = crash_mps, window_s
        self.airborne: bool | None = None  # None before the first report
        self._descent: deque[tuple[float, float]] = deque(maxlen=256)  # (t, m/s down)

    def update(self, t: float, altitude: float, climb: float | None) -> FlightEvent | None:
        if not math.isfinite(altitude):
            return None
        down = -climb if climb is not None and math.isfinite(climb) else 0.0
        window = self._descent
        window.append((t, down))
        while window and window[0][0] < t - self.window_s:
            window.popleft()
        if self.airborne is None:  # the first report: where the vehicle is, no event
            self.airborne = altitude > self.airborne_m
            return None
        if not self.airborne and altitude > self.airborne_m:
            self.airborne = True
            return FlightEvent(t, "takeoff", 0.0)
        if self.airborne and altitude < self.ground_m:
            self.airborne = False
            speed = max(0.0, max(d for _, d in window))
            return FlightEvent(t, "crash" if speed > self.crash_mps else "landing", speed)
        return None
