"""What a vehicle's sensors report, once per radio frame: the vocabulary the plant produces, the
MAVLink edge encodes and decodes, and the companion's estimators consume.

All SI, frames in the names (../shared/DESIGN.md): body FRD, world NED.
- gyro_b: rad/s; accel_b: specific force f_b = R(q)ᵀ(a_w − g_w), m/s² (≈ [0, 0, −9.81] at rest);
  mag_b: tesla (MAVLink carries gauss: 1 G = 1e-4 T); pressure: Pa; temperature: °C.
- Times ``t`` are plant time in seconds since the plant started (MAVLink time_usec / 1e6).
A field is None when that sensor has no new value in this frame.
"""

from __future__ import annotations

from mavhil.records import record

__all__ = [
    "ImuSample",
    "BaroSample",
    "RangeSample",
    "GpsSample",
    "AttitudeSample",
    "BatterySample",
    "SensorFrame",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@record
class ImuSample:
    t: float
    gyro_b: Vec3
    accel_b: Vec3
    mag_b: Vec3
    temperature: float = 25.0


@record
class BaroSample:
    t: float
    pressure: float  # Pa, absolute
    temperature: float  # °C


@record
class RangeSample:
    t: float
    distance: float  # m along body +z (down); meaningless unless valid
    valid: bool  # False when the ground is out of [min_range, max_range]
    min_range: float
    max_range: float


@record
class GpsSample:
    t: float  # time of the measurement (the report arrives later by the GPS delay)
    p_w: Vec3  # m NED relative to the start point (the MAVLink edge converts lat/lon/alt)
    v_w: Vec3  # m/s NED; v_w[2] is NaN when the report has no vertical speed (GPS_RAW_INT)
    fix: bool
    h_acc: float = 1.0  # m, 1σ horizontal
    v_acc: float = 1.5  # m, 1σ vertical


@record
class AttitudeSample:
    """The vehicle's on-board AHRS output (MAVLink ATTITUDE_QUATERNION)."""

    t: float
    q_wb: Quat
    omega_b: Vec3


@record
class BatterySample:
    t: float
    voltage: float  # V
    current: float  # A
    remaining: float  # 0..1 state of charge; NaN: unknown


@record
class SensorFrame:
    """Everything one 20 ms radio frame can carry from the vehicle."""

    t: float
    imu: ImuSample
    attitude: AttitudeSample | None = None
    baro: BaroSample | None = None
    range: RangeSample | None = None
    gps: GpsSample | None = None
    battery: BatterySample | None = None
    rotor_speeds: tuple[float, ...] | None = None  # rad/s, as the ESCs report
