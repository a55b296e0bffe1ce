"""The companion's parameter metadata for a ground station: unit, range, default, per name.

MAVLink's PARAM_VALUE carries a name and a value only; the console shows more (gcs/params.py
reads this as JSON, ``{"NAME": {"unit": …, "min": …, "max": …, "default": …}}``). The range
and the default are the companion's own (companion/params.py: the range PARAM_SET is checked
against, the value a fresh companion for this airframe, controller and estimator starts
with); the unit is read from the name by the conventions of its dataclass fields
(:data:`UNITS`: ``…_TMO_S`` seconds, ``FS_BAT_…_V`` volts, ``…_V_UP`` m/s, …), "" for a
gain or a fraction.
"""

from __future__ import annotations

import math
import re

from companion.assembly import CompanionSpec, build_node

__all__ = ["param_meta", "unit_of", "UNITS"]

#: (pattern of the name, unit), the first match wins
UNITS: tuple[tuple[str, str], ...] = (
    (r"^FS_BAT_.*_V$", "V"),
    (r"_S$|_LAG$|^FLT_SPIN_UP_MAX$|^LAT_FIXED$", "s"),
    (r"YAW_RATE_MAX$", "rad/s"),
    (r"_V_UP$|_V_DOWN$|_V_MAX_XY$|_V_MAX_Z$|_CLB_RATE_MAX$|_LND_RATE$", "m/s"),
    (r"_A_UP_MAX$|_A_DOWN_MRG$", "m/s²"),
    (r"_THR_MAX$|_THR_MIN$|^ALT_I_MAX$", "N"),
    (r"_TAKEOFF_ALT$|^ALT_I_RNG$", "m"),
    (r"_TILT_MAX$|_ALPHA_MAX$|_HDG$", "rad"),
    (r"^ALT_KP$", "N/m"),
    (r"^ALT_KI$", "N/(m·s)"),
    (r"^ALT_KD$", "N·s/m"),
)


def unit_of(name: str) -> str:
    for pattern, unit in UNITS:
        if re.search(pattern, name):
            return unit
    return ""


def param_meta(airframe: str = "quad-1250", controller: str | None = None,
               estimator: str | None = None) -> dict[str, dict]:
    """The metadata of every parameter of the companion these name (JSON-ready)."""
    node = build_node(CompanionSpec(airframe=airframe, controller=controller,
                                    estimator=estimator), None, None)
    out = {}
    for name, p in node.params.params.items():
        entry = {"unit": unit_of(name), "default": p.get()}
        if math.isfinite(p.lo):
            entry["min"] = p.lo
        if math.isfinite(p.hi):
            entry["max"] = p.hi
        out[name] = entry
    return out
