"""Hostile MAVLink: the packets a fuzzer sends one endpoint, from a seeded ``random.Random``.

Two kinds, mixed by :meth:`Fuzzer.packet`:

- **hostile messages**: well-formed MAVLink 2 frames (pymavlink packs them; the CRC is right)
  of a type the endpoint handles, or now and then of any type in the common dialect, with
  every field drawn from its extremes: floats NaN, ±inf, ±0, ±FLT_MAX, the smallest
  subnormal, ±1e9, or an ordinary value; integers 0, 1, −1, their type's min and max;
  quaternions of zero or not unit; text with terminal control sequences and markup; times 0,
  the type's max, near the endpoint's clock, ±1 h, ±10 years, Unix-epoch µs. The sender's ids
  are the peer's (``Profile.source``) most of the time and the target ids the endpoint's.
- **mangled frames**: random bytes; a frame truncated, lengthened with junk, bit-flipped, with
  a lying length byte; the same message as a MAVLink 1 frame; several frames in one datagram.

A fuzzer must not send what a real peer may legitimately send to change the flight (a valid
LAND, a unit attitude target, sticks in range, a setpoint in range stamped now): those are
flights, not faults. Each profile's ``tame`` predicate names them, and they are drawn again.

The endpoints (:data:`PROFILES`): ``companion_vehicle`` (the companion's vehicle link, from
the plant), ``companion_gcs`` (its GCS link, from a ground station), ``plant`` (the plant's
link, from the companion), ``console`` (the console, from the companion). Hypothesis hands
in its own ``Random`` (``st.randoms()``), so the tests and ``bench/fuzz.py`` share one
generator.
"""

from __future__ import annotations

import math
import random
import struct
from dataclasses import dataclass, field
from typing import Callable

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from mavhil import contract, wire

__all__ = ["Profile", "Fuzzer", "PROFILES", "FLOATS", "CONTROL_TEXT"]

M = mavlink2
FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
FLOATS = (math.nan, -math.nan, math.inf, -math.inf, 0.0, -0.0, FLT_MAX, -FLT_MAX, 1e-45,
          1e9, -1e9, 1e5, -1.0, 1.0)
CONTROL_TEXT = (b"\x1b]0;PWNED\x07", b"\x1b[2J\x1b[H", b"[b]bold[/b] [red]x", b"\x9b31m",
                b"\xff\xfe\x00\x01", b"\r\n\t\x08\x7f", b"\x00" * 50, b"A" * 50)
_INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1),
               "int16_t": (-2**15, 2**15 - 1), "uint16_t": (0, 2**16 - 1),
               "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1),
               "uint8_t_mavlink_version": (0, 2**8 - 1)}
_TIME_FIELDS = {"time_usec": 1e6, "time_boot_ms": 1e3, "time_unix_usec": 1e6}
_HOUR, _DECADE = 3600.0, 10 * 365.25 * 86400.0
_UNIX_NOW_S = 1.8e9  # 2027: an autopilot stamping with Unix time
_CLASSES = {cls.msgname: cls for cls in mavlink2.mavlink_map.values()}


@dataclass(frozen=True)
class Profile:
    """One endpoint as a fuzzer sees it: who its peer is (``source``), its own ids
    (``target``), the messages it handles (``focus``), and what is a flight, not a fault."""

    name: str
    source: tuple[int, int]
    target: tuple[int, int]
    focus: tuple[str, ...]
    tame: Callable[[object, float], bool] = field(default=lambda msg, now: False)
    names: tuple[bytes, ...] = ()  # names it knows (a parameter, a value): drawn half the time


def _finite(*values) -> bool:
    return all(isinstance(v, int) or math.isfinite(v) for v in values)


#: commands that change a flight when valid (a valid one is a flight, not fuzz)
FLIGHT_COMMANDS = frozenset({M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF,
                             M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                             M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_DO_FLIGHTTERMINATION,
                             M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
                             getattr(M, "MAV_CMD_DO_SET_STANDARD_MODE", 262),
                             M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_NAV_LOITER_UNLIM})


def _ground_station_tame(msg, now: float) -> bool:
    """What a ground station may send to fly the vehicle: a valid stick, attitude target,
    mode, or flight command (every such command, whatever its params: which params it uses
    is the command's own business), or a parameter set to an ordinary value."""
    kind = msg.get_type()
    if kind == "MANUAL_CONTROL":
        return wire.decode_manual_control(msg) is not None
    if kind == "SET_ATTITUDE_TARGET":
        cmd = wire.decode_set_attitude_target(msg)
        return cmd.q is not None and _finite(*cmd.q)
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        return msg.command in FLIGHT_COMMANDS
    if kind == "SET_MODE":
        return contract.requested_mode(float(msg.custom_mode), 0.0)[0] is not None
    if kind == "PARAM_SET":  # an ordinary value may be a legitimate gain
        return _finite(msg.param_value) and abs(msg.param_value) < 1e9
    if kind.startswith("SET_POSITION_TARGET"):  # a finite target is a flight
        return _finite(msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz) and (
            kind.endswith("GLOBAL_INT") or _finite(msg.x, msg.y, msg.z))
    return False


def _companion_tame(msg, now: float) -> bool:
    """What a companion may send to fly the vehicle: an in-range setpoint for a frame of the
    last second (one stamped far off is fuzz: it must not become the clock)."""
    kind = msg.get_type()
    if kind == "HIL_ACTUATOR_CONTROLS":
        t, valid = msg.time_usec * 1e-6, (_finite(*msg.controls)
                                          and all(-1.0 <= c <= 1.0 for c in msg.controls))
    elif kind == "SET_ATTITUDE_TARGET":
        t, valid = msg.time_boot_ms * 1e-3, (_finite(*msg.q, msg.thrust)
                                             and 0.0 <= msg.thrust <= 1.0)
    else:
        return False
    return valid and now - 1.0 <= t <= now + 1.0


_SENSOR_TIME = {"HIGHRES_IMU": ("time_usec", 1e-6), "ATTITUDE_QUATERNION": ("time_boot_ms", 1e-3),
                "DISTANCE_SENSOR": ("time_boot_ms", 1e-3), "GPS_RAW_INT": ("time_usec", 1e-6)}


def _within(limit: float, *values) -> bool:
    return _finite(*values) and all(abs(v) <= limit for v in values)


def _vehicle_reading_plausible(msg) -> bool | None:
    """Whether a sensor message reads what a working sensor could (None: not a sensor's)."""
    kind = msg.get_type()
    if kind == "HIGHRES_IMU":
        try:
            wire.decode_highres_imu(msg)
        except wire.Refused:
            return False
        return True
    if kind == "ATTITUDE_QUATERNION":
        try:
            wire.decode_attitude_quaternion(msg)
        except wire.Refused:
            return False
        return _within(wire.IMU_GYRO_MAX, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if kind == "DISTANCE_SENSOR":
        return wire.decode_distance_sensor(msg).valid
    if kind == "GPS_RAW_INT":  # a fix within a kilometre of home: a flight, not a fault
        p = wire.decode_gps_raw_int(msg, wire.Home()).p_w
        return msg.fix_type >= M.GPS_FIX_TYPE_3D_FIX and _within(1000.0, *p)
    return None


def _vehicle_tame(msg, now: float) -> bool:
    """What a plant may send to fly the vehicle: a sensor reading a working sensor could give,
    stamped within a second of now (the estimators take those as the truth: a lying sensor
    is a flight, which estimation must ride out, not a fault a decoder can refuse); a pack
    voltage, a rotor speed or a loop latency a vehicle could report."""
    kind = msg.get_type()
    if kind in _SENSOR_TIME:
        name, scale = _SENSOR_TIME[kind]
        return (bool(_vehicle_reading_plausible(msg))
                and now - 1.0 <= getattr(msg, name) * scale <= now + 1.0)
    if kind == "BATTERY_STATUS":
        try:
            return 1.0 <= wire.decode_battery_status(msg, now).voltage <= 60.0
        except wire.Refused:
            return False
    if kind == "RAW_RPM":
        return _finite(msg.frequency) and 0.0 <= msg.frequency <= 30_000.0
    if kind == "NAMED_VALUE_FLOAT":
        return _finite(msg.value) and 0.0 <= msg.value <= 1000.0
    return False


PROFILES: dict[str, Profile] = {
    "companion_vehicle": Profile(
        "companion_vehicle", (1, 1), (1, 191),
        ("HIGHRES_IMU", "ATTITUDE_QUATERNION", "DISTANCE_SENSOR", "GPS_RAW_INT",
         "BATTERY_STATUS", "RAW_RPM", "NAMED_VALUE_FLOAT", "STATUSTEXT", "RADIO_STATUS",
         "HEARTBEAT", "TIMESYNC", "HIL_SENSOR", "HIL_STATE_QUATERNION", "SYSTEM_TIME"),
        _vehicle_tame, names=(b"loop_ms",)),
    "companion_gcs": Profile(
        "companion_gcs", (255, 190), (1, 1),
        ("HEARTBEAT", "MANUAL_CONTROL", "COMMAND_LONG", "COMMAND_INT", "PARAM_REQUEST_LIST",
         "PARAM_REQUEST_READ", "PARAM_SET", "SET_ATTITUDE_TARGET", "SET_MODE",
         "MISSION_REQUEST_LIST", "MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_ITEM_INT",
         "FILE_TRANSFER_PROTOCOL", "REQUEST_DATA_STREAM", "TIMESYNC", "SYSTEM_TIME",
         "SET_POSITION_TARGET_LOCAL_NED", "PARAM_EXT_REQUEST_LIST"),
        _ground_station_tame,
        names=(b"TPD_K_PH", b"FS_GCS_TMO_S", b"FS_STICK_TMO_S", b"ALT_V_UP", b"FLT_TKOF_ALT")),
    "plant": Profile(
        "plant", (1, 191), (1, 1),
        ("HIL_ACTUATOR_CONTROLS", "SET_ATTITUDE_TARGET", "TIMESYNC", "HEARTBEAT",
         "COMMAND_LONG", "STATUSTEXT"),
        _companion_tame),
    "console": Profile(
        "console", (1, 1), (255, 190),
        ("HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET",
         "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED", "SYS_STATUS", "BATTERY_STATUS",
         "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "NAMED_VALUE_FLOAT",
         "NAMED_VALUE_INT", "STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE", "RADIO_STATUS",
         "GLOBAL_POSITION_INT", "VFR_HUD", "EXTENDED_SYS_STATE", "HOME_POSITION",
         "GPS_RAW_INT", "ALTITUDE")),
}


class Fuzzer:
    """``packet() -> bytes``: one hostile datagram for ``profile``'s endpoint.

    ``clock()`` is the endpoint's time in s (the plant's, as its frames say), so that times
    can be drawn near it; ``seq`` goes on across packets as a real sender's would.
    """

    def __init__(self, profile: Profile, rng: random.Random,
                 clock: Callable[[], float] = lambda: 0.0):
        self.profile, self.rng, self.clock = profile, rng, clock
        self._v2 = mavlink2.MAVLink(None, *profile.source)
        self._v1 = mavlink1.MAVLink(None, *profile.source)
        self.sent: dict[str, int] = {}  # packets by kind (for the report)

    def packet(self) -> bytes:
        r = self.rng.random()
        kind = ("message" if r < 0.55 else "mangled" if r < 0.8 else "mavlink1" if r < 0.87
                else "several" if r < 0.94 else "random")
        self.sent[kind] = self.sent.get(kind, 0) + 1
        if kind == "message":
            return self.message_bytes()
        if kind == "mangled":
            return self._mangle(self.message_bytes())
        if kind == "mavlink1":
            return self._mavlink1()
        if kind == "several":
            return b"".join(self.message_bytes() for _ in range(self.rng.randint(2, 6)))
        return self.rng.randbytes(self.rng.randint(0, 300))

    # ------------------------------------------------------------ messages

    def message(self, name: str | None = None):
        """A hostile message of type ``name`` (else drawn: the profile's focus nine times in
        ten); drawn again while it is tame."""
        for _ in range(100):  # bounded: most draws are not tame
            msg = self._draw(name or self._type())
            if not self.profile.tame(msg, self.clock()):
                return msg
        return self._draw("HEARTBEAT")

    def message_bytes(self, name: str | None = None) -> bytes:
        msg = self.message(name)
        self._header(msg)
        return self._pack(self._v2, msg)

    def _type(self) -> str:
        if self.rng.random() < 0.9:
            return self.rng.choice(self.profile.focus)
        return self.rng.choice(sorted(_CLASSES))

    def _draw(self, name: str):
        cls = _CLASSES[name]
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        values = [self._field(f, t, lengths.get(f, 0), cls)
                  for f, t in zip(cls.fieldnames, cls.fieldtypes)]
        return cls(*values)

    def _field(self, name: str, ftype: str, length: int, cls):
        if ftype == "char":
            if self.profile.names and name in ("name", "param_id") and self.rng.random() < 0.5:
                return self.rng.choice(self.profile.names)
            return self._text(length or 1)
        if length:
            if name == "q" and self.rng.random() < 0.3:
                return self.rng.choice(([0.0] * 4, [2.0, 0, 0, 0], [math.nan] * 4))
            return [self._scalar(name, ftype, cls) for _ in range(length)]
        return self._scalar(name, ftype, cls)

    def _scalar(self, name: str, ftype: str, cls):
        rng = self.rng
        if name in ("target_system", "target_component"):
            own = self.profile.target[0 if name == "target_system" else 1]
            return own if rng.random() < 0.85 else rng.choice((0, 42, 255))
        if name in _TIME_FIELDS and rng.random() < 0.8:
            return self._time(_TIME_FIELDS[name], _INT_RANGES[ftype][1])
        if ftype in ("float", "double"):
            return rng.choice(FLOATS) if rng.random() < 0.7 else rng.uniform(-1e3, 1e3)
        lo, hi = _INT_RANGES[ftype]
        if name == "command" and rng.random() < 0.7:
            return rng.choice(sorted(FLIGHT_COMMANDS | {511, 512, 519, 520, 246, 0, 65535}))
        pool = (lo, hi, 0, 1, max(lo, -1), hi // 2)
        return rng.choice(pool) if rng.random() < 0.8 else rng.randint(lo, hi)

    def _time(self, per_s: float, hi: int) -> int:
        """A time near the endpoint's clock or far from it, in the field's units (wrapped
        into the type's range, as a uint32 time of a long flight would be)."""
        now = self.clock()
        t = self.rng.choice((0.0, hi / per_s, now + self.rng.uniform(-0.05, 0.05),
                             now - 2.0, now + _HOUR, now - _HOUR, now + _DECADE,
                             _UNIX_NOW_S, now + 1e-3))
        return int(max(0.0, t) * per_s) % (hi + 1)

    def _text(self, length: int) -> bytes:
        if self.rng.random() < 0.5:
            text = self.rng.choice(CONTROL_TEXT)
        else:
            text = self.rng.randbytes(self.rng.randint(0, length))
        return text[:length]

    def _header(self, msg) -> None:
        if self.rng.random() < 0.1:  # now and then from someone else
            self._v2.srcSystem = self.rng.choice((0, 42, 255))
            self._v2.srcComponent = self.rng.choice((0, 1, 190, 191))
        else:
            self._v2.srcSystem, self._v2.srcComponent = self.profile.source

    @staticmethod
    def _pack(mav, msg) -> bytes:
        try:
            return msg.pack(mav)
        except (struct.error, OverflowError, TypeError, ValueError):
            return b""  # a value the type cannot hold: nothing to send (a mangled one goes)

    # ------------------------------------------------------------ frames

    def _mangle(self, frame: bytes) -> bytes:
        rng = self.rng
        if not frame:
            return rng.randbytes(rng.randint(1, 64))
        how = rng.randrange(4)
        if how == 0:  # truncated
            return frame[:rng.randrange(len(frame))]
        if how == 1:  # lengthened
            return frame + rng.randbytes(rng.randint(1, 300))
        data = bytearray(frame)
        if how == 2:  # bits flipped
            for _ in range(rng.randint(1, 3)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        else:  # a length byte that lies
            data[1] = rng.randrange(256)
        return bytes(data)

    def _mavlink1(self) -> bytes:
        """A MAVLink 1 frame of a focus message (ids below 256 only exist in MAVLink 1)."""
        names = [n for n in self.profile.focus if getattr(mavlink1, f"MAVLINK_MSG_ID_{n}", 256)
                 < 256]
        msg2 = self.message(self.rng.choice(names))
        cls1 = getattr(mavlink1, type(msg2).__name__, None)
        if cls1 is None:
            return b""
        values = [v.encode("utf-8", "replace") if isinstance(v, str) else v
                  for v in (getattr(msg2, f) for f in cls1.fieldnames)]
        return self._pack(self._v1, cls1(*values))
