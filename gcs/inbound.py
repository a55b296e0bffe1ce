"""What the console accepts from outside, checked once where it enters the telemetry model.

**Values.** :func:`refusal` looks at a received message before ``TelemetryModel`` folds it in:
every ``float`` field must be finite (except those where MAVLink uses NaN for "unknown",
:data:`NAN_MEANS_UNKNOWN`; ±inf is refused there too), and the fields the console draws must
lie in :data:`LIMITS` (an attitude beyond ±2π rad, a rate beyond 100 rad/s, a position beyond
10 000 km, a quaternion whose norm is not near 1 …). A refused message changes nothing: the
model keeps the last good value and counts the refusal by reason (``mavhil.refusals``).

**Text.** :func:`safe_text` makes received text (STATUSTEXT, parameter ids, named-value names)
harmless to put on a terminal: every C0 control (ESC, BEL, CR, tab …) and DEL is replaced by
its Unicode control picture (U+2400 + code: ESC shows as ␛, BEL as ␇; DEL U+2421), every C1
control (U+0080–U+009F, the 8-bit CSI among them) and every bidirectional override by U+FFFD.
With no ESC or CSI left, no escape sequence (a CSI colour, an OSC window title) can start: its
remaining characters are plain text, shown. Nothing of it is Textual or Rich markup: the widgets draw it
as segments or ``rich.text.Text``, never parse it.
"""

from __future__ import annotations

import math
import re
from typing import Any

__all__ = ["refusal", "safe_text", "LIMITS", "NAN_MEANS_UNKNOWN"]

TWO_PI = 2.0 * math.pi
ANGLE = (-TWO_PI, TWO_PI)  # rad
RATE = (-100.0, 100.0)  # rad/s
POSITION = (-1e7, 1e7)  # m
VELOCITY = (-1e3, 1e3)  # m/s

#: (message, field) → (lo, hi): the drawn fields' plausible ranges (SI or the field's unit)
LIMITS: dict[tuple[str, str], tuple[float, float]] = {
    **{("ATTITUDE", f): ANGLE for f in ("roll", "pitch", "yaw")},
    **{("ATTITUDE", f): RATE for f in ("rollspeed", "pitchspeed", "yawspeed")},
    **{("ATTITUDE_QUATERNION", f): (-1.01, 1.01) for f in ("q1", "q2", "q3", "q4")},
    **{("ATTITUDE_QUATERNION", f): RATE for f in ("rollspeed", "pitchspeed", "yawspeed")},
    ("ATTITUDE_TARGET", "q"): (-1.01, 1.01),
    ("ATTITUDE_TARGET", "thrust"): (-1.0, 1.0),
    **{("ATTITUDE_TARGET", f): RATE for f in ("body_roll_rate", "body_pitch_rate",
                                              "body_yaw_rate")},
    **{("LOCAL_POSITION_NED", f): POSITION for f in ("x", "y", "z")},
    **{("LOCAL_POSITION_NED", f): VELOCITY for f in ("vx", "vy", "vz")},
    **{("POSITION_TARGET_LOCAL_NED", f): POSITION for f in ("x", "y", "z")},
    **{("POSITION_TARGET_LOCAL_NED", f): VELOCITY for f in ("vx", "vy", "vz")},
    ("GLOBAL_POSITION_INT", "lat"): (-90e7, 90e7),  # degE7
    ("GLOBAL_POSITION_INT", "lon"): (-180e7, 180e7),
    ("HOME_POSITION", "latitude"): (-90e7, 90e7),
    ("HOME_POSITION", "longitude"): (-180e7, 180e7),
    ("VFR_HUD", "groundspeed"): (0.0, 1e3),  # m/s
    ("VFR_HUD", "alt"): POSITION,
    ("VFR_HUD", "climb"): VELOCITY,
    ("ALTITUDE", "altitude_relative"): POSITION,
    ("ALTITUDE", "altitude_local"): POSITION,
    ("SYS_STATUS", "battery_remaining"): (-1, 100),  # %
    ("BATTERY_STATUS", "battery_remaining"): (-1, 100),
    ("BATTERY_STATUS", "time_remaining"): (0, 10 * 86400),  # s
    ("ACTUATOR_OUTPUT_STATUS", "active"): (0, 32),
    ("ACTUATOR_OUTPUT_STATUS", "actuator"): (-1.5, 1.5),
    ("EXTENDED_SYS_STATE", "landed_state"): (0, 4),
    ("NAMED_VALUE_FLOAT", "value"): (-1e9, 1e9),
    ("PARAM_VALUE", "param_value"): (-3.4e38, 3.4e38),
}

#: float fields where MAVLink says NaN means "unknown" (or "not set"): NaN passes, ±inf not
NAN_MEANS_UNKNOWN: frozenset[tuple[str, str]] = frozenset({
    *(("POSITION_TARGET_LOCAL_NED", f) for f in ("x", "y", "z", "vx", "vy", "vz", "afx",
                                                  "afy", "afz", "yaw", "yaw_rate")),
    *(("HOME_POSITION", f) for f in ("q", "approach_x", "approach_y", "approach_z")),
    *(("ALTITUDE", f) for f in ("altitude_monotonic", "altitude_amsl", "altitude_local",
                                "altitude_relative", "altitude_terrain", "bottom_clearance")),
    ("VFR_HUD", "airspeed"),
    ("PARAM_VALUE", "param_value"),
})

_FLOATS = ("float", "double")
_fields_cache: dict[type, list[tuple[str, bool]]] = {}


def _fields(msg: Any) -> list[tuple[str, bool]]:
    """(name, is_float) of each field of the message's class (cached per class)."""
    cls = type(msg)
    got = _fields_cache.get(cls)
    if got is None:
        names = getattr(msg, "fieldnames", None) or []
        types = getattr(msg, "fieldtypes", None) or ["?"] * len(names)
        got = _fields_cache[cls] = [(n, t in _FLOATS) for n, t in zip(names, types)]
    return got


def _values(v: Any) -> list:
    return list(v) if isinstance(v, (list, tuple)) else [v]


def refusal(msg: Any) -> str:
    """Why the console must not use this message ("" when it may): the field and what is
    wrong with it (module docstring)."""
    mtype = msg.get_type()
    for name, is_float in _fields(msg):
        key = (mtype, name)
        limits = LIMITS.get(key)
        if not is_float and limits is None:
            continue
        for v in _values(getattr(msg, name, 0)):
            if not isinstance(v, (int, float)):
                continue
            if is_float and not math.isfinite(v):
                if math.isnan(v) and key in NAN_MEANS_UNKNOWN:
                    continue
                return f"{name} not finite"
            if limits is not None and not limits[0] <= v <= limits[1]:
                return f"{name} {v:g} outside [{limits[0]:g}, {limits[1]:g}]"
    if mtype == "ATTITUDE_QUATERNION":
        n = math.sqrt(msg.q1 ** 2 + msg.q2 ** 2 + msg.q3 ** 2 + msg.q4 ** 2)
        if abs(n - 1.0) > 0.01:
            return f"quaternion norm {n:.3g}, not 1"
    if mtype == "ATTITUDE_TARGET":
        n = math.sqrt(sum(c * c for c in msg.q))
        if n != 0.0 and abs(n - 1.0) > 0.01:  # all zero: no attitude target (drawn as none)
            return f"quaternion norm {n:.3g}, not 1"
    return ""


_UNSAFE = re.compile(r"[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def _picture(ch: str) -> str:
    code = ord(ch)
    if code < 0x20:
        return chr(0x2400 + code)
    if code == 0x7F:
        return "\u2421"
    return "\ufffd"


def safe_text(raw: Any) -> str:
    """Received text as plain printable text (module docstring); trailing NULs dropped. Bytes
    are decoded as UTF-8 with undecodable bytes replaced."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("utf-8", errors="replace")
    return _UNSAFE.sub(lambda m: _picture(m.group(0)), str(raw).rstrip("\x00"))
