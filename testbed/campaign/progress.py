"""The campaign's progress line: flights done of all, pass/fail/crash/error counts, the rate
and the time left.

Pure: :class:`Progress` counts verdicts and says the line for a given time; the runner
prints it (on a terminal redrawn in place with ``\\r``, elsewhere a line every
``every_s`` seconds or 10 % of the flights, and at the end). The rate is this run's flights
over the wall time since its first flight finished (the cluster's start-up excluded);
the time left is the flights left at that rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["Progress", "format_duration"]


def format_duration(s: float) -> str:
    """``1:02:03``, ``4:05``, or ``--:--`` when unknown."""
    if not math.isfinite(s) or s < 0:
        return "--:--"
    s = int(round(s))
    h, rest = divmod(s, 3600)
    m, sec = divmod(rest, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


@dataclass
class Progress:
    name: str
    total: int  # flights in this run (those already recorded excluded)
    recorded: int = 0  # flights already in the table when the run began
    width: int = 28
    counts: dict = field(default_factory=lambda: {"pass": 0, "fail": 0, "crash": 0,
                                                  "error": 0, "lost": 0})
    first_at: float | None = None  # when the first flight of this run finished
    done: int = 0

    def add(self, verdict: str, now: float) -> None:
        self.counts[verdict] = self.counts.get(verdict, 0) + 1
        self.done += 1
        if self.first_at is None:
            self.first_at = now

    def rate_per_min(self, now: float) -> float:
        """Flights per minute since the first finished (NaN before two)."""
        if self.first_at is None or self.done < 2 or now <= self.first_at:
            return math.nan
        return (self.done - 1) / (now - self.first_at) * 60.0

    def left_s(self, now: float) -> float:
        rate = self.rate_per_min(now)
        return (self.total - self.done) / rate * 60.0 if rate > 0 else math.nan

    def line(self, now: float) -> str:
        frac = self.done / self.total if self.total else 1.0
        n = int(self.width * frac)
        c = self.counts
        extra = "".join(f" {k} {c[k]}" for k in ("crash", "error", "lost") if c.get(k))
        rate = self.rate_per_min(now)
        rate_text = f"{rate:.1f}/min" if math.isfinite(rate) else "—/min"
        return (f"campaign {self.name} [{'#' * n}{'.' * (self.width - n)}] "
                f"{self.done}/{self.total}  pass {c['pass']} fail {c['fail']}{extra}  "
                f"{rate_text}  {format_duration(self.left_s(now))} left")
