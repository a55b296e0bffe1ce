"""Refused inputs, counted by reason and reported without flooding.

Every program refuses what it may not use (a NaN setpoint, a battery report with no voltage,
a sensor frame stamped an hour ahead): the input is dropped, the last good value kept, and the
refusal counted here under its reason. The first refusal of a reason is reported at once;
more of the same within ``period_s`` are summed into the next report ("… (12 more)"), so a
flood of bad packets costs one STATUSTEXT a period, not one each. The reasons kept are
bounded (``max_reasons``; beyond that they are counted under "other").
"""

from __future__ import annotations

import math
from collections import Counter

__all__ = ["Refusals"]


class Refusals:
    """``refuse(reason, now) -> text or None``: the text to report now, if any."""

    def __init__(self, period_s: float = 1.0, max_reasons: int = 64):
        self.period_s, self.max_reasons = period_s, max_reasons
        self.counts: Counter[str] = Counter()  # every refusal, by reason
        self._said_at: dict[str, float] = {}
        self._unsaid: Counter[str] = Counter()

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def refuse(self, reason: str, now: float, n: int = 1) -> str | None:
        """Count ``n`` refusals of ``reason`` at ``now`` (s); the text to report now, or None
        (said within the last ``period_s``: summed into the next report)."""
        if reason not in self.counts and len(self.counts) >= self.max_reasons:
            reason = "other"
        self.counts[reason] += n
        if now - self._said_at.get(reason, -math.inf) < self.period_s:
            self._unsaid[reason] += n
            return None
        self._said_at[reason] = now
        more = self._unsaid.pop(reason, 0) + n - 1
        return reason + (f" ({more} more)" if more else "")
