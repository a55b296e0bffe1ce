"""What the links refused, reported: rate-limited texts for a STATUSTEXT, and a summary.

The codec counts each packet it refuses under its reason (``LinkStats.refused``: "unsigned
COMMAND_LONG", "bad signature", "replay", "stale stream", "future timestamp", "MAVLink 1";
`mavhil.link.codec`, `mavhil.link.signing`). `Rejections` watches the statistics of a program's
links, each by name ("vehicle", "gcs", "gcs2" …): :meth:`poll` turns what was refused since the
last poll into texts — "gcs: unsigned COMMAND_LONG refused", the first of a reason at once,
more of it within ``period_s`` summed into the next ("… (12 more)", `mavhil.refusals`) — for
the program to send as a STATUSTEXT; :meth:`summary` is the line its exit summary prints.
Pure: no I/O, the time handed in.
"""

from __future__ import annotations

from typing import Sequence

from mavhil.link.stats import LinkStats
from mavhil.refusals import Refusals

__all__ = ["Rejections", "REPORT_PERIOD_S"]

#: s, a reason of one link is reported at most once per this (a ground station without the
#: key sends its HEARTBEAT every second: one line per 10 s says so without flooding the log)
REPORT_PERIOD_S = 10.0


class Rejections:
    """The refusals of ``links`` ((name, LinkStats) pairs), reported (module docstring)."""

    def __init__(self, links: Sequence[tuple[str, LinkStats]], period_s: float = REPORT_PERIOD_S):
        self.links = tuple(links)
        self.refusals = Refusals(period_s=period_s)
        self._seen = [dict(stats.refused) for _, stats in self.links]
        self._totals = [stats.refusals for _, stats in self.links]

    def poll(self, now: float) -> list[str]:
        """The texts to report now for what was refused since the last poll."""
        out = []
        for i, (name, stats) in enumerate(self.links):
            if stats.refusals == self._totals[i]:
                continue
            self._totals[i] = stats.refusals
            seen = self._seen[i]
            for reason, count in stats.refused.items():
                new = count - seen.get(reason, 0)
                if new > 0:
                    seen[reason] = count
                    text = self.refusals.refuse(f"{name}: {reason} refused", now, new)
                    if text is not None:
                        out.append(text)
        return out

    @property
    def total(self) -> int:
        """Packets refused on all the links so far."""
        return sum(stats.refusals for _, stats in self.links)

    def summary(self) -> str:
        """One line for an exit summary ("" when nothing was refused): per link, each reason
        with its count, e.g. "gcs: unsigned COMMAND_LONG 1, replay 1; vehicle: MAVLink 1 3"."""
        parts = []
        for name, stats in self.links:
            if stats.refused:
                parts.append(f"{name}: " + ", ".join(f"{why} {n}"
                                                     for why, n in stats.refused.items()))
        return "; ".join(parts)
