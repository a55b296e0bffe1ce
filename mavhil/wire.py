"""MAVLink ↔ SI: every message the programs exchange, converted in one place each way.

Inside the code everything is SI (mavhil.measurements); MAVLink units live only here:
HIGHRES_IMU magnetic field in gauss (1 G = 1e-4 T), pressure in hPa; DISTANCE_SENSOR in cm;
GPS_RAW_INT position in degE7 and mm, speed in cm/s, course in cdeg; BATTERY_STATUS in mV and
cA; RAW_RPM in rpm; HIL_STATE_QUATERNION speeds in cm/s and accelerations in mG.
``time_usec`` is plant time since start in µs; ``time_boot_ms`` the same in ms.

Positions cross the wire as geodetic coordinates about a home point with a flat-earth
(equirectangular) approximation, good to millimetres over the few hundred metres a test flight
covers: ``lat = lat0 + north / R``, ``lon = lon0 + east / (R cos lat0)``, ``alt = alt0 − down``.

Motor speeds go as RAW_RPM, one per motor (``index`` = motor number): ESC_STATUS, which
DESIGN.md names, is not in pymavlink's common dialect (nor in development).

Setpoints (mavhil/contract.py): HIL_ACTUATOR_CONTROLS carries motor commands 0..1 then tilt
servos −1..1 and the armed flag; SET_ATTITUDE_TARGET the attitude, body-rate feed-forward
(rad/s) and thrust as a fraction 0..1 of full thrust, with ``time_boot_ms`` the answered
sample's time; MANUAL_CONTROL the pilot's axes, ±1000 on the wire, −1..1 here.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from mavhil.atmosphere import altitude_from_pressure
from mavhil.contract import (ACTUATOR_CHANNELS, IGNORE_ATTITUDE, IGNORE_PITCH_RATE, IGNORE_RATES,
                             IGNORE_ROLL_RATE, IGNORE_THRUST, IGNORE_YAW_RATE, STICK_SCALE)
from mavhil.dialect import mavlink2
from mavhil.measurements import (AttitudeSample, BaroSample, BatterySample, GpsSample,
                                 ImuSample, RangeSample)
from mavhil.records import record

__all__ = [
    "Home", "usec", "imu_fields", "highres_imu", "decode_highres_imu", "IMU_GYRO_MAX",
    "IMU_ACCEL_MAX", "IMU_MAG_MAX_GAUSS", "attitude_quaternion",
    "decode_attitude_quaternion", "distance_sensor", "decode_distance_sensor", "gps_raw_int",
    "decode_gps_raw_int", "battery_status", "decode_battery_status", "raw_rpm", "decode_raw_rpm",
    "ActuatorSetpoint", "actuator_controls", "decode_actuator_controls", "AttitudeCommand",
    "set_attitude_target", "decode_set_attitude_target", "manual_control",
    "decode_manual_control", "msec", "heading_cdeg", "global_position_int", "home_position",
    "altitude", "vfr_hud", "sys_status", "message_interval", "firmware_version",
    "autopilot_version", "statustext", "StatustextAssembler",
    "Refused", "usec32", "millivolts", "finite", "ARMED_FLAG", "HIGHRES_ACCEL", "HIGHRES_GYRO",
    "HIGHRES_MAG", "HIGHRES_BARO", "STATUSTEXT_LEN",
]

M = mavlink2
EARTH_RADIUS = 6_378_137.0  # m, WGS-84 equatorial
GAUSS = 1e-4  # T
HPA = 100.0  # Pa
ARMED_FLAG = M.MAV_MODE_FLAG_SAFETY_ARMED

# HIGHRES_IMU fields_updated bits
HIGHRES_ACCEL = 0b111
HIGHRES_GYRO = 0b111 << 3
HIGHRES_MAG = 0b111 << 6
HIGHRES_BARO = (1 << 9) | (1 << 11) | (1 << 12)  # abs pressure, pressure altitude, temperature


@dataclass(frozen=True)
class Home:
    lat_deg: float = 47.397742  # a field near Zürich, as PX4's SITL
    lon_deg: float = 8.545594
    alt_m: float = 488.0  # AMSL

    def to_geodetic(self, p_w) -> tuple[int, int, int]:
        """NED metres → (lat degE7, lon degE7, alt mm AMSL)."""
        lat0 = math.radians(self.lat_deg)
        lat = self.lat_deg + math.degrees(p_w[0] / EARTH_RADIUS)
        lon = self.lon_deg + math.degrees(p_w[1] / (EARTH_RADIUS * math.cos(lat0)))
        return round(lat * 1e7), round(lon * 1e7), round((self.alt_m - p_w[2]) * 1000.0)

    def to_ned(self, lat_e7: int, lon_e7: int, alt_mm: int) -> tuple[float, float, float]:
        lat0 = math.radians(self.lat_deg)
        north = math.radians(lat_e7 * 1e-7 - self.lat_deg) * EARTH_RADIUS
        east = math.radians(lon_e7 * 1e-7 - self.lon_deg) * EARTH_RADIUS * math.cos(lat0)
        return north, east, self.alt_m - alt_mm * 1e-3


class Refused(ValueError):
    """A decoded message whose values may not be used; its text says why (the receiver counts
    it, keeps its last good value, and reports: mavhil/refusals.py)."""


UINT32 = 1 << 32
UINT64 = 1 << 64


def usec(t: float) -> int:
    """µs for a uint64 ``time_usec`` (times before 0 or beyond 2⁶⁴ µs clamp; not a number: 0)."""
    return min(max(_whole(t * 1e6), 0), UINT64 - 1)


def usec32(t: float) -> int:
    """µs for a uint32 ``time_usec`` (SERVO_OUTPUT_RAW): it wraps after 71.58 min."""
    return _whole(t * 1e6) % UINT32


def msec(t: float) -> int:
    """ms for a uint32 ``time_boot_ms``: it wraps after 49.7 days (a vehicle stamping UNIX
    time, as many do, is past that)."""
    return _whole(t * 1e3) % UINT32


def millivolts(v: float | None) -> int:
    """mV for a uint16 voltage (SYS_STATUS ``voltage_battery``): UINT16_MAX (unknown) for
    None or not a number, a pack above 65.534 V clamped (the rest goes in BATTERY_STATUS)."""
    if v is None or not math.isfinite(v):
        return 65535
    return min(max(round(v * 1e3), 0), 65534)


def _whole(x: float) -> int:
    return int(round(x)) if math.isfinite(x) else 0


def finite(values, what: str) -> None:
    """Refused unless every value is a finite number."""
    for v in values:
        if not math.isfinite(v):
            raise Refused(f"{what} not finite")


# ------------------------------------------------------------------ sensors, plant → companion

def imu_fields(imu: ImuSample, baro: BaroSample | None = None) -> tuple:
    """The fields HIGHRES_IMU and HIL_SENSOR share, in their order: time_usec, accel (m/s²),
    gyro (rad/s), mag (gauss), abs_pressure (hPa), diff_pressure (0), pressure_alt (m, ISA),
    temperature (°C), fields_updated (the two messages' flags have the same bits: accel, gyro
    and mag always; the three baro bits only with a barometer reading)."""
    g, a, m = imu.gyro_b, imu.accel_b, imu.mag_b
    fields = HIGHRES_ACCEL | HIGHRES_GYRO | HIGHRES_MAG
    pressure = altitude = 0.0
    temperature = imu.temperature
    if baro is not None:
        fields |= HIGHRES_BARO
        pressure, temperature = baro.pressure / HPA, baro.temperature
        altitude = altitude_from_pressure(baro.pressure)
    return (usec(imu.t), a[0], a[1], a[2], g[0], g[1], g[2],
            m[0] / GAUSS, m[1] / GAUSS, m[2] / GAUSS, pressure, 0.0, altitude, temperature, fields)


def highres_imu(mav: M.MAVLink, imu: ImuSample, baro: BaroSample | None = None):
    return mav.highres_imu_encode(*imu_fields(imu, baro))


BARO_RANGE_PA = (1e3, 1.2e5)  # a static pressure a vehicle can read: 10 hPa (31 km) .. 1200 hPa


#: what an IMU can read, each axis: twice the 2000 °/s and 16 g of the widest MEMS ranges
#: (a plant's saturation, sitl/sensors/config.py, is within them), and 16 gauss of field
IMU_GYRO_MAX, IMU_ACCEL_MAX, IMU_MAG_MAX_GAUSS = 70.0, 320.0, 16.0  # rad/s, m/s², gauss


def decode_highres_imu(msg) -> tuple[ImuSample, BaroSample | None]:
    """The IMU and the barometer when its bit is set and its pressure is one a vehicle can read
    (BARO_RANGE_PA, finite). Refused unless gyro, accelerometer and magnetometer are finite and
    within what an IMU can read (IMU_*_MAX): a frame that could not be a sensor's must not be
    flown, nor have its time taken as the vehicle's clock."""
    gyro = _imu_axes(msg.xgyro, msg.ygyro, msg.zgyro, IMU_GYRO_MAX, "gyro")
    accel = _imu_axes(msg.xacc, msg.yacc, msg.zacc, IMU_ACCEL_MAX, "accel")
    mx, my, mz = _imu_axes(msg.xmag, msg.ymag, msg.zmag, IMU_MAG_MAX_GAUSS, "magnetometer")
    t = msg.time_usec * 1e-6
    imu = ImuSample(t, gyro, accel, (mx * GAUSS, my * GAUSS, mz * GAUSS), msg.temperature)
    baro = None
    pa = msg.abs_pressure * HPA
    if msg.fields_updated & (1 << 9) and BARO_RANGE_PA[0] <= pa <= BARO_RANGE_PA[1]:
        baro = BaroSample(t, pa, msg.temperature)
    return imu, baro


def _imu_axes(x: float, y: float, z: float, limit: float,
              what: str) -> tuple[float, float, float]:
    """``(x, y, z)``, refused unless each is finite and within ±``limit`` (one test per axis:
    this runs before every frame's setpoint)."""
    if not (abs(x) <= limit and abs(y) <= limit and abs(z) <= limit):  # NaN fails it too
        finite((x, y, z), what)
        raise Refused(f"{what} beyond an IMU's range")
    return (x, y, z)


def attitude_quaternion(mav: M.MAVLink, att: AttitudeSample):
    q, w = att.q_wb, att.omega_b
    return mav.attitude_quaternion_encode(msec(att.t), q[0], q[1], q[2], q[3], w[0], w[1], w[2])


def decode_attitude_quaternion(msg) -> AttitudeSample:
    """Refused unless the quaternion is finite and of unit norm (±5 %) and the rates finite."""
    q, w = (msg.q1, msg.q2, msg.q3, msg.q4), (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    finite(q + w, "attitude")
    if abs(math.sqrt(sum(c * c for c in q)) - 1.0) > 0.05:
        raise Refused("attitude quaternion not unit")
    return AttitudeSample(msg.time_boot_ms * 1e-3, q, w)


def distance_sensor(mav: M.MAVLink, rng: RangeSample):
    lo, hi = round(rng.min_range * 100), round(rng.max_range * 100)
    # Out of range is reported as max + 1 cm, as ArduPilot and PX4 drivers do.
    cm = round(rng.distance * 100) if rng.valid else hi + 1
    return mav.distance_sensor_encode(
        msec(rng.t), lo, hi, max(0, min(cm, 65535)), M.MAV_DISTANCE_SENSOR_ULTRASOUND, 0,
        M.MAV_SENSOR_ROTATION_PITCH_270, 0)


def decode_distance_sensor(msg) -> RangeSample:
    lo, hi, d = msg.min_distance * 0.01, msg.max_distance * 0.01, msg.current_distance * 0.01
    return RangeSample(msg.time_boot_ms * 1e-3, d, lo <= d <= hi, lo, hi)


def gps_raw_int(mav: M.MAVLink, gps: GpsSample, home: Home):
    lat, lon, alt = home.to_geodetic(gps.p_w)
    vn, ve = gps.v_w[0], gps.v_w[1]
    speed = math.hypot(vn, ve)
    # cdeg in 0..35999: a course a hair west of north rounds to 36000, which is 0
    cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000 if speed > 0.05 \
        else 65535
    fix = M.GPS_FIX_TYPE_3D_FIX if gps.fix else M.GPS_FIX_TYPE_NO_FIX
    # eph, epv in cm, at most UINT16_MAX (which reads "unknown": a receiver with no fix says
    # 9999 m); h_acc, v_acc in mm
    eph, epv = (min(65535, round(a * 100)) for a in (gps.h_acc, gps.v_acc))
    return mav.gps_raw_int_encode(
        usec(gps.t), fix, lat, lon, alt, eph, epv,
        round(speed * 100), cog, 12 if gps.fix else 0,
        alt, round(gps.h_acc * 1000), round(gps.v_acc * 1000), 300, 0, 0)


def decode_gps_raw_int(msg, home: Home) -> GpsSample:
    """GPS_RAW_INT carries ground speed and course, not vertical speed: v_w[2] is NaN."""
    fix = msg.fix_type >= M.GPS_FIX_TYPE_3D_FIX
    p = home.to_ned(msg.lat, msg.lon, msg.alt)
    speed = msg.vel * 0.01
    cog = math.radians(msg.cog * 0.01) if msg.cog != 65535 else 0.0
    h_acc = msg.h_acc * 1e-3 if getattr(msg, "h_acc", 0) else msg.eph * 0.01
    v_acc = msg.v_acc * 1e-3 if getattr(msg, "v_acc", 0) else msg.epv * 0.01
    return GpsSample(msg.time_usec * 1e-6, p,
                     (speed * math.cos(cog), speed * math.sin(cog), math.nan),
                     fix, h_acc, v_acc)


def battery_status(mav: M.MAVLink, bat: BatterySample, cells: int,
                   time_remaining: float | None = None, charge_state: int = 0):
    """BATTERY_STATUS: the pack voltage spread evenly over ``cells`` (mV each), current cA,
    remaining % (NaN: −1, unknown), temperature unknown; ``time_remaining`` s (None: 0, not
    known) and ``charge_state`` (MAV_BATTERY_CHARGE_STATE; 0 undefined) for the ground
    station."""
    per_cell = round(bat.voltage / cells * 1000)
    voltages = [per_cell] * cells + [65535] * (10 - cells)
    seconds = 0 if time_remaining is None else max(1, min(2**31 - 1, round(time_remaining)))
    return mav.battery_status_encode(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        round(bat.current * 100), -1, -1, _percent(bat.remaining), seconds, charge_state)


def _percent(fraction: float) -> int:
    """0..1 as a MAVLink battery_remaining, 0..100 %; NaN (not known): −1."""
    return max(0, min(100, round(fraction * 100))) if math.isfinite(fraction) else -1


def decode_battery_status(msg, t: float) -> BatterySample:
    """The pack's voltage is the sum of the cells given (65535: not given; the MAVLink rule
    for a pack over 65.534 V puts the rest in the next cells); refused with no voltage or a
    zero one. Current −1 (unknown) is 0; remaining −1 (unknown) is NaN."""
    volts = sum(v for v in msg.voltages if v != 65535) * 1e-3
    if volts <= 0.0:
        raise Refused("battery voltage unknown" if all(v == 65535 for v in msg.voltages)
                      else "battery voltage 0")
    current = msg.current_battery * 0.01 if msg.current_battery >= 0 else 0.0
    remaining = msg.battery_remaining * 0.01 if msg.battery_remaining >= 0 else math.nan
    return BatterySample(t, volts, current, remaining)


def raw_rpm(mav: M.MAVLink, index: int, omega: float):
    return mav.raw_rpm_encode(index, omega * 60.0 / (2.0 * math.pi))


MAX_RPM = 1e6  # rpm: above this a report is not a rotor's


def decode_raw_rpm(msg) -> tuple[int, float]:
    """(motor index, speed rad/s); refused unless finite and within [0, MAX_RPM]."""
    f = msg.frequency
    if not (math.isfinite(f) and 0.0 <= f <= MAX_RPM):
        raise Refused(f"RAW_RPM {f:g} not a rotor speed")
    return msg.index, f * 2.0 * math.pi / 60.0


# ------------------------------------------------------------------ setpoints, companion → vehicle


@record
class ActuatorSetpoint:
    usec: int  # the sample answered
    motors: tuple[float, ...]  # 0..1 (not yet checked: the receiver refuses what it must)
    tilts: tuple[float, ...]  # −1..1, a tilting airframe's servos; () otherwise
    armed: bool


def actuator_controls(mav: M.MAVLink, usec: int, commands, armed: bool):
    """HIL_ACTUATOR_CONTROLS: ``commands`` (motors, then tilt servos) in the first channels."""
    controls = list(commands[:ACTUATOR_CHANNELS])
    controls += [0.0] * (ACTUATOR_CHANNELS - len(controls))
    return mav.hil_actuator_controls_encode(usec, controls, ARMED_FLAG if armed else 0, 0)


def decode_actuator_controls(msg, n_motors: int, tilting: bool) -> ActuatorSetpoint:
    c = msg.controls
    tilts = tuple(c[n_motors:2 * n_motors]) if tilting else ()
    return ActuatorSetpoint(msg.time_usec, tuple(c[:n_motors]), tilts,
                            bool(msg.mode & ARMED_FLAG))


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    """SET_ATTITUDE_TARGET in SI; a part its type_mask ignores is None (a rate: 0.0)."""

    usec: int  # time_boot_ms × 1000: the sample answered
    q: tuple[float, float, float, float] | None  # scalar first, body → world
    rates: tuple[float, float, float]  # rad/s body feed-forward
    thrust: float | None  # 0..1 of full thrust
    mask: int


def set_attitude_target(mav: M.MAVLink, usec: int, q, rates=(0.0, 0.0, 0.0),
                        thrust: float | None = None, target=(1, 1)):
    """SET_ATTITUDE_TARGET for ``target`` (system, component); ``rates`` or ``thrust`` None:
    ignored (type_mask)."""
    mask = (IGNORE_RATES if rates is None else 0) | (IGNORE_THRUST if thrust is None else 0)
    w = (0.0, 0.0, 0.0) if rates is None else rates
    return mav.set_attitude_target_encode(usec // 1000, target[0], target[1], mask, list(q),
                                          w[0], w[1], w[2], 0.0 if thrust is None else thrust)


def decode_set_attitude_target(msg) -> AttitudeCommand:
    mask = msg.type_mask
    rates = tuple(0.0 if mask & bit else float(r) for bit, r in
                  ((IGNORE_ROLL_RATE, msg.body_roll_rate), (IGNORE_PITCH_RATE,
                                                            msg.body_pitch_rate),
                   (IGNORE_YAW_RATE, msg.body_yaw_rate)))
    q = None if mask & IGNORE_ATTITUDE else tuple(float(c) for c in msg.q)
    thrust = None if mask & IGNORE_THRUST else float(msg.thrust)
    return AttitudeCommand(msg.time_boot_ms * 1000, q, rates, thrust, mask)


def manual_control(mav: M.MAVLink, x: float, y: float, z: float, r: float, target: int = 1):
    """MANUAL_CONTROL from axes in −1..1 (z 0..1 as the companion reads it)."""
    return mav.manual_control_encode(target, *(round(STICK_SCALE * v) for v in (x, y, z, r)), 0)


def decode_manual_control(msg) -> tuple[float, float, float, float] | None:
    """(x, y, z, r) in −1..1, or None when an axis is not a number within ±1000."""
    axes = (msg.x, msg.y, msg.z, msg.r)
    for v in axes:
        if not (isinstance(v, int) or math.isfinite(v)) or not -STICK_SCALE <= v <= STICK_SCALE:
            return None
    return tuple(v / STICK_SCALE for v in axes)



# ------------------------------------------------------------------ GCS link, companion → GCS

STATUSTEXT_LEN = 50  # bytes of text in one STATUSTEXT
UINT16_MAX = 65535


def heading_cdeg(yaw: float) -> int:
    """A heading in cdeg, 0..35999, from a yaw (rad, NED: 0 north, π/2 east)."""
    return round(math.degrees(yaw) % 360.0 * 100) % 36000


def _cm_s(v: float) -> int:
    return max(-32768, min(32767, round(v * 100)))


def global_position_int(mav: M.MAVLink, t: float, p_w, v_w, yaw: float | None, home: Home,
                        up: float | None = None):
    """GLOBAL_POSITION_INT of a position ``p_w`` (m NED about ``home``): lat, lon degE7, alt mm
    AMSL; relative_alt mm above home (``up`` m, or −p_w.z); velocity ``v_w`` (m/s NED) in
    cm/s; hdg cdeg from ``yaw`` (rad; None: UINT16_MAX, not known)."""
    lat, lon, alt = home.to_geodetic(p_w)
    up = -p_w[2] if up is None else up
    hdg = UINT16_MAX if yaw is None else heading_cdeg(yaw)
    return mav.global_position_int_encode(msec(t), lat, lon, alt, round(up * 1000.0),
                                          _cm_s(v_w[0]), _cm_s(v_w[1]), _cm_s(v_w[2]), hdg)


def home_position(mav: M.MAVLink, home: Home):
    """HOME_POSITION: ``home`` (degE7, mm AMSL), the origin of the local NED frame (0, 0, 0);
    no surface quaternion (NaN: heading and slope unknown); approach at home (a multirotor
    takes off and lands vertically)."""
    lat, lon, alt = home.to_geodetic((0.0, 0.0, 0.0))
    nan = math.nan
    return mav.home_position_encode(lat, lon, alt, 0.0, 0.0, 0.0, [nan, nan, nan, nan],
                                    0.0, 0.0, 0.0)


def altitude(mav: M.MAVLink, t: float, up: float, home: Home, *, baro_altitude: float | None = None,
             terrain: float | None = None, clearance: float | None = None):
    """ALTITUDE of a vehicle ``up`` m above home: AMSL (home + up), local and relative (up);
    monotonic: the barometer's uncorrected ISA altitude (``baro_altitude`` m; None: the AMSL
    one); above terrain (``terrain`` m; None: NaN, not known) and bottom clearance (m; None:
    −1, no measurement)."""
    amsl = home.alt_m + up
    return mav.altitude_encode(usec(t), amsl if baro_altitude is None else baro_altitude, amsl,
                               up, up, math.nan if terrain is None else terrain,
                               -1.0 if clearance is None else clearance)


def vfr_hud(mav: M.MAVLink, v_w, yaw: float, thrust: float, amsl: float, climb: float):
    """VFR_HUD: ground speed (m/s, horizontal ``v_w``), which is also the speed a multirotor
    with no air-data sensor reports as its airspeed; heading deg 0..359 from ``yaw`` (rad);
    throttle % of ``thrust`` (0..1 of full thrust); alt m AMSL; climb m/s up."""
    speed = math.hypot(v_w[0], v_w[1])
    heading = round(math.degrees(yaw)) % 360
    return mav.vfr_hud_encode(speed, speed, heading, round(100 * max(0.0, min(1.0, thrust))),
                              amsl, climb)


def sys_status(mav: M.MAVLink, present: int, enabled: int, health: int, load: float,
               bat: BatterySample | None):
    """SYS_STATUS: the MAV_SYS_STATUS_SENSOR bits; ``load`` the fraction of a frame's time
    (in ‰); battery V → mV, A → cA, 0..1 → % (no battery report: UINT16_MAX, −1, −1; the
    remaining charge not known: −1)."""
    if bat is None:
        mv, ca, pct = UINT16_MAX, -1, -1
    else:
        mv = millivolts(bat.voltage)
        ca, pct = min(max(_whole(bat.current * 100), -1), 32767), _percent(bat.remaining)
    return mav.sys_status_encode(present, enabled, health, round(1000 * max(0.0, min(1.0, load))),
                                 mv, ca, pct, 0, 0, 0, 0, 0, 0)


def message_interval(mav: M.MAVLink, message_id: int, interval: float | None,
                     available: bool = True):
    """MESSAGE_INTERVAL: ``interval`` s in µs; None: −1 (the stream is off); not
    ``available``: 0 (the vehicle cannot send that message)."""
    us = 0 if not available else -1 if interval is None else round(interval * 1e6)
    return mav.message_interval_encode(message_id, us)


_VERSION = re.compile(r"(\d+)(?:\.(\d+))?(?:\.(\d+))?(.*)")
_PRE_RELEASE = (("dev", M.FIRMWARE_VERSION_TYPE_DEV), ("rc", M.FIRMWARE_VERSION_TYPE_RC),
                ("b", M.FIRMWARE_VERSION_TYPE_BETA), ("a", M.FIRMWARE_VERSION_TYPE_ALPHA))


def firmware_version(text: str) -> int:
    """AUTOPILOT_VERSION's ``flight_sw_version`` of a PEP 440 version string: major, minor and
    patch in bytes 3, 2, 1 (each at most 255), the release type in byte 0 (FIRMWARE_VERSION_TYPE:
    OFFICIAL for a final release, DEV, RC, BETA, ALPHA for ``.devN``, ``rcN``, ``bN``, ``aN``)."""
    m = _VERSION.match(text.strip())
    if m is None:
        return M.FIRMWARE_VERSION_TYPE_DEV
    major, minor, patch = (min(255, int(g or 0)) for g in m.group(1, 2, 3))
    rest = m.group(4).split("+")[0].lower()
    kind = next((k for tag, k in _PRE_RELEASE if tag in rest), M.FIRMWARE_VERSION_TYPE_OFFICIAL)
    return (major << 24) | (minor << 16) | (patch << 8) | kind


def autopilot_version(mav: M.MAVLink, capabilities: int, version: str):
    """AUTOPILOT_VERSION: the MAV_PROTOCOL_CAPABILITY bits and the software's ``version``
    (:func:`firmware_version`); no middleware, OS, board, vendor, product or hardware id
    (zeros: not known)."""
    return mav.autopilot_version_encode(capabilities, firmware_version(version), 0, 0, 0,
                                        [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18)


def statustext(mav: M.MAVLink, severity: int, text: str, chunk_id: int = 0) -> list:
    """STATUSTEXT for ``text``: one message (id 0) when it fits :data:`STATUSTEXT_LEN` bytes;
    else chunks of 50 bytes, all with ``chunk_id`` (1..65535) and chunk_seq 0, 1, …, the last
    one shorter (an empty one when the text fills the last chunk exactly: a chunk ends a text
    by a NUL). MAVLink's char arrays are read as ASCII (pymavlink, ground stations): a
    character outside it goes as ``?``."""
    raw = text.encode("ascii", "replace")
    n = STATUSTEXT_LEN
    if len(raw) <= n:
        return [mav.statustext_encode(severity, raw, 0, 0)]
    if not 0 < chunk_id <= UINT16_MAX:
        raise ValueError(f"a chunked STATUSTEXT needs an id in 1..65535, got {chunk_id}")
    chunks = [raw[i:i + n] for i in range(0, len(raw), n)]
    if len(chunks[-1]) == n:
        chunks.append(b"")
    if len(chunks) > 256:
        raise ValueError(f"STATUSTEXT of {len(raw)} bytes: more than 256 chunks")
    return [mav.statustext_encode(severity, c, chunk_id, seq) for seq, c in enumerate(chunks)]


class StatustextAssembler:
    """Long STATUSTEXTs put back together (the receiving side of :func:`statustext`).

    ``feed(msg)`` returns the text a STATUSTEXT completes, or None while chunks are still
    missing. A message with id 0 is a whole text. A chunked one is complete at its last chunk
    (shorter than 50 characters); a chunk that never arrived reads ``…``. At most
    ``max_pending`` texts wait for their last chunk (the oldest is dropped) and a text has at
    most 256 chunks.
    """

    def __init__(self, max_pending: int = 8):
        self.max_pending = max_pending
        self._pending: dict[tuple, dict[int, str]] = {}

    def feed(self, msg) -> str | None:
        text = msg.text.rstrip("\0") if isinstance(msg.text, str) else str(msg.text)
        chunk_id = getattr(msg, "id", 0)
        if not chunk_id:
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), chunk_id)
        chunks = self._pending.pop(key, {})
        chunks[msg.chunk_seq] = text
        if len(text) < STATUSTEXT_LEN:
            return "".join(chunks.get(i, "…") for i in range(max(chunks) + 1))
        if len(self._pending) >= self.max_pending:
            del self._pending[next(iter(self._pending))]
        self._pending[key] = chunks
        return None
