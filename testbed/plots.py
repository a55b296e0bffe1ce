"""What every mavhil plot does the same way (``mavhil fly``, ``latency`` and ``log --plot``):
legends beside the data, never over it; an axis that stays readable when its values are flat
(a lockstep latency of exactly 40 ms must not tick as 40.00000000004); the flight's segments
or mode changes marked on every time axis."""

from __future__ import annotations

import math
from typing import Iterable

__all__ = ["legend_outside", "readable_axis", "mark_times"]


def legend_outside(ax, fontsize: int = 7) -> None:
    """The axes' legend to the right of them, if it has anything to say."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0)


def readable_axis(ax, values: Iterable[float], min_span: float = 1.0) -> None:
    """y limits at least ``min_span`` wide around the finite ``values``, plain tick labels
    (no offset, no scientific notation)."""
    vs = [v for v in values if v is not None and math.isfinite(v)]
    if vs:
        lo, hi = min(vs), max(vs)
        pad = max(0.1 * (hi - lo), (min_span - (hi - lo)) / 2.0, 0.0)
        ax.set_ylim(lo - pad, hi + pad)
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")


def mark_times(ax, marks: Iterable[tuple[float, str]], label: bool = True,
               color: str = "#7f7f7f") -> None:
    """Vertical dashed lines at each (t, name), the name along the top of the axes."""
    for t, name in marks:
        ax.axvline(t, color=color, lw=0.8, ls="--", alpha=0.7)
        if label and name:
            ax.annotate(name, xy=(t, 1.0), xycoords=("data", "axes fraction"), rotation=90,
                        va="top", ha="right", fontsize=6, color="#444444")
