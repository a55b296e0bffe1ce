"""Is this sensor frame's time plausible? The vehicle's clock, judged frame by frame.

Each sensor frame carries its sample time ``t`` (HIGHRES_IMU ``time_usec``, the vehicle's
clock). The companion orders frames by it and answers each with it, so one bad stamp must not
become the clock: a single frame stamped an hour ahead, adopted, would make every real frame
after it look old (the plant would then cut the motors for want of a setpoint). Against the
last frame accepted, at ``t₀`` and companion wall time ``w₀``, a frame at ``t``, ``w`` is

- **next** when ``0 < t − t₀ ≤ (w − w₀)(1 + rate_slack) + ahead_s``: the vehicle's clock did not
  run ahead of the companion's by more than a frame's jitter (``ahead_s``) — a radio outage
  moves both clocks alike;
- **stale** when ``t ≤ t₀`` by less than ``reboot_back_s`` (a duplicate, a late copy): dropped;
- **ahead** when ``t`` is further ahead: refused, counted, not adopted;
- **back** when ``t`` went back by ``reboot_back_s`` or more: the vehicle restarted, or one
  frame is corrupt. Dropped, and remembered as a candidate clock;
- **new** (a new vehicle: the companion disarms and starts afresh, companion/node.py) when
  ``confirm_frames`` frames in a row have gone on from the candidate as *next* frames would
  (a restarted vehicle's clock runs on; a lone bad stamp among the old clock's frames does
  not disarm a flying vehicle), or when the vehicle was silent for ``gone_s`` of wall time:
  whatever it says, it may have been restarted, and an airborne flight is never resumed on a
  vehicle that may be on the ground;
- **first** for the first frame.

Times in s. Pure: no clock of its own; the node hands in its wall time.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["VehicleTime", "FIRST", "NEXT", "STALE", "AHEAD", "BACK", "NEW"]

FIRST, NEXT, STALE, AHEAD, BACK, NEW = "first", "next", "stale", "ahead", "back", "new"


@dataclass
class VehicleTime:
    reboot_back_s: float = 1.0  # a clock this far back: the vehicle restarted
    gone_s: float = 3.0  # silent this long (wall): whoever comes back is a new vehicle
    ahead_s: float = 0.5  # how far the vehicle's clock may run ahead of the wall between frames
    rate_slack: float = 0.05  # the two clocks' rates may differ by this fraction
    confirm_frames: int = 3  # frames in a row on a clock gone back: a restarted vehicle

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.t: float | None = None  # s, the last frame accepted (vehicle clock)
        self.wall: float | None = None  # s, when it was accepted (companion wall clock)
        self._candidate: tuple[float, float, int] | None = None  # (t, wall, frames) gone back

    def judge(self, t: float, wall: float) -> str:
        """The verdict on a frame sampled at ``t`` read at ``wall``; an accepted one (first,
        next, new) becomes the reference."""
        if self.t is None:
            verdict = FIRST
        elif wall - self.wall > self.gone_s:
            verdict = NEW
        elif t <= self.t - self.reboot_back_s:
            if not self._confirms(t, wall):
                return BACK
            verdict = NEW
        elif t <= self.t:
            return STALE
        elif not self._follows(t, wall, self.t, self.wall):
            return AHEAD
        else:
            verdict = NEXT
        self.t, self.wall, self._candidate = t, wall, None
        return verdict

    def _follows(self, t: float, wall: float, t0: float, wall0: float) -> bool:
        return 0.0 < t - t0 <= (wall - wall0) * (1.0 + self.rate_slack) + self.ahead_s

    def _confirms(self, t: float, wall: float) -> bool:
        """Count ``t`` on the candidate clock gone back (or start one); True once it has run
        on for ``confirm_frames`` frames."""
        c = self._candidate
        frames = c[2] + 1 if c is not None and self._follows(t, wall, c[0], c[1]) else 1
        self._candidate = (t, wall, frames)
        return frames >= self.confirm_frames
