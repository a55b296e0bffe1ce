"""Altitude and climb rate from barometer, range finder and accelerometer: a small Kalman filter.

State ``x = [h, v, b_a, b_p]``: altitude above the start point (m, up), climb rate (m/s, up),
accelerometer bias along world up (m/s²) and barometer offset (m). Plain floats.

- predict with the vertical acceleration from the accelerometer and the attitude,
  ``a_up = −((R(q) f_b)_z + g)``: ``h += v dt + ½ (a_up − b_a) dt²``, ``v += (a_up − b_a) dt``;
  b_a and b_p random walks.
- barometer: ``h_b = (T0 / 0.0065) (1 − (p / p_ref)^(1/5.2561)) = h + b_p`` (the DESIGN model
  ``p = p0 (1 − 0.0065 h / T0)^5.2561`` inverted; ``p_ref`` = the first pressure, taken at altitude
  ``h0``, by default the start point on the ground).
- range finder, only inside ``[min_range, max_range]`` and for tilts under ``max_tilt``, tilt
  corrected over flat ground: ``d cos θ = d R₂₂ = h``.
Because the barometer offset ``b_p`` is a state that the range finder observes, the estimate does
not step when the range finder drops out or comes back: the barometer carries on from where the
range finder left it. Each measurement is χ²-gated (1 dof); NaN or out-of-range samples are
refused and counted. A barometer refused by the gate for ``reset_after_s`` on end means the
state has lost track (a link outage with the vehicle falling, a model far off): the altitude is
re-initialised from the barometer and the climb rate made uncertain, as PX4's EKF2 resets to a
height source whose innovations keep failing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.estimate import Estimate, EstimatorHealth
from companion.estimators.base import GRAVITY, finite
from mavhil.geometry import IDENTITY
from mavhil.measurements import SensorFrame

__all__ = ["AltitudeConfig", "AltitudeEstimator", "BaroAltitude", "pressure_altitude"]


def pressure_altitude(p: float, p_ref: float, t0: float = 288.15) -> float:
    """Height (m) above the level where the pressure is ``p_ref`` (Pa), standard atmosphere."""
    return (t0 / 0.0065) * (1.0 - (p / p_ref) ** (1.0 / 5.2561))


class BaroAltitude:
    """The barometer's height above its first plausible reading (``pressure_altitude``); a
    reading that is not finite or outside 30–120 kPa (no atmosphere the vehicle flies in
    gives it: a broken sensor or a corrupted sample) is refused, ``None``."""

    def __init__(self) -> None:
        self.reference: float | None = None  # Pa, the first plausible pressure

    def height(self, pressure: float) -> float | None:
        if not (math.isfinite(pressure) and 30000.0 < pressure < 120000.0):
            return None
        if self.reference is None:
            self.reference = pressure
        return pressure_altitude(pressure, self.reference)


@dataclass(frozen=True)
class AltitudeConfig:
    accel_noise: float = 0.3  # m/s², vertical acceleration 1σ (incl. vibration)
    accel_bias_walk: float = 0.01  # m/s²/√s
    baro_walk: float = 0.05  # m/√s, barometer offset drift
    baro_noise: float = 0.15  # m
    range_noise: float = 0.03  # m
    max_tilt: float = math.radians(40.0)
    gate: float = 16.0  # χ²(1) threshold (4σ)
    gravity: float = GRAVITY
    h0: float = 0.0  # m, altitude at the first sample (0: on the ground at the start point)
    reset_after_s: float = 0.5  # s of the barometer gated out on end before a reset to it


class AltitudeEstimator:
    """``update(frame, dt, q_wb=None) -> Estimate`` with altitude and climb rate filled in.

    The attitude comes from ``q_wb`` (the attitude estimator's output), else ``frame.attitude``,
    else level.
    """

    def __init__(self, config: AltitudeConfig = AltitudeConfig()):
        self.config = config
        self.reset()

    def reset(self) -> None:
        self._x = [self.config.h0, 0.0, 0.0, 0.0]
        self._P = [[1.0, 0, 0, 0], [0, 0.25, 0, 0], [0, 0, 0.04, 0], [0, 0, 0, 1.0]]
        self._baro = BaroAltitude()
        self._rejected = 0
        self._ratio = 0.0
        self._t = 0.0
        self._source = "none"
        self._q = IDENTITY
        self._baro_refused_since: float | None = None
        self.resets = 0

    @property
    def source(self) -> str:
        """Which sensor last corrected the altitude: "range", "baro" or "none"."""
        return self._source

    def update(self, frame: SensorFrame, dt: float, q_wb=None) -> Estimate:
        self.height(frame, dt, q_wb)
        return self.estimate(frame)

    def height(self, frame: SensorFrame, dt: float, q_wb=None) -> tuple[float, float]:
        """:meth:`update` without building its Estimate: ``(altitude, climb_rate)`` (m, m/s
        up), what the flight stack takes before each setpoint."""
        c = self.config
        if q_wb is None:
            q_wb = frame.attitude.q_wb if frame.attitude is not None else self._q
        if finite(q_wb):
            self._q = q_wb
        q = self._q
        f = frame.imu.accel_b
        if dt > 0.0 and math.isfinite(dt):
            if finite(f) and max(abs(f[0]), abs(f[1]), abs(f[2])) < 160.0:
                # (R(q) f)_z as quat_rotate computes it
                w, x, y, z = q
                tx = 2.0 * (y * f[2] - z * f[1])
                ty = 2.0 * (z * f[0] - x * f[2])
                tz = 2.0 * (x * f[1] - y * f[0])
                a_up = -((f[2] + w * tz + (x * ty - y * tx)) + c.gravity)
            else:
                self._rejected += 1
                a_up = self._x[2]  # no information: coast on the bias (zero net acceleration)
            self._predict(a_up, dt)
            self._t = frame.t
        r22 = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
        used_range = False
        rs = frame.range
        if rs is not None and rs.valid and math.isfinite(rs.distance) and \
                rs.min_range <= rs.distance <= rs.max_range and r22 > math.cos(c.max_tilt):
            used_range = self._scalar(rs.distance * r22, (1.0, 0.0, 0.0, 0.0), c.range_noise)
        elif rs is not None and rs.valid:
            self._rejected += 1
        b = frame.baro
        if b is not None:
            hb = self._baro.height(b.pressure)
            if hb is not None:
                hb += c.h0
                ok = self._scalar(hb, (1.0, 0.0, 0.0, 1.0), c.baro_noise)
                if ok and not used_range:
                    self._source = "baro"
                self._watch_baro(ok, hb, b.t)
            else:
                self._rejected += 1
        if used_range:
            self._source = "range"
        return self._x[0], self._x[1]

    def _watch_baro(self, accepted: bool, hb: float, t: float) -> None:
        if accepted:
            self._baro_refused_since = None
            return
        if self._baro_refused_since is None:
            self._baro_refused_since = t
        elif t - self._baro_refused_since >= self.config.reset_after_s:
            self._reset_to_baro(hb)

    def _reset_to_baro(self, hb: float) -> None:
        """Altitude from the barometer (offset kept), climb rate unknown (σ 3 m/s)."""
        c = self.config
        _, _, ba, bp = self._x
        self._x = [hb - bp, 0.0, ba, bp]
        P = self._P
        self._P = [[c.baro_noise ** 2, 0.0, 0.0, 0.0], [0.0, 9.0, 0.0, 0.0],
                   [0.0, 0.0, P[2][2], 0.0], [0.0, 0.0, 0.0, P[3][3]]]
        self._baro_refused_since = None
        self.resets += 1

    def _predict(self, a_up: float, dt: float) -> None:
        c = self.config
        h, v, ba, bp = self._x
        a = a_up - ba
        self._x = [h + v * dt + 0.5 * a * dt * dt, v + a * dt, ba, bp]
        # P' = F P Fᵀ + Q with F = [[1, dt, e, 0], [0, 1, −dt, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
        # e = −dt²/2, unrolled (F's zeros and ones skipped, the sums kept in the same order)
        e, m = -0.5 * dt * dt, -dt
        (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), \
            (p30, p31, p32, p33) = self._P
        # A = F P (rows 2 and 3 of P unchanged)
        a00, a01, a02, a03 = p00 + dt * p10 + e * p20, p01 + dt * p11 + e * p21, \
            p02 + dt * p12 + e * p22, p03 + dt * p13 + e * p23
        a10, a11, a12, a13 = p10 + m * p20, p11 + m * p21, p12 + m * p22, p13 + m * p23
        # P' = A Fᵀ: column 0 = A₀ + dt A₁ + e A₂, column 1 = A₁ − dt A₂, columns 2, 3 = A's
        qa = (c.accel_noise * dt) ** 2
        self._P = [
            [a00 + dt * a01 + e * a02 + 0.25 * qa * dt * dt, a01 + m * a02 + 0.5 * qa * dt,
             a02, a03],
            [a10 + dt * a11 + e * a12 + 0.5 * qa * dt, a11 + m * a12 + qa, a12, a13],
            [p20 + dt * p21 + e * p22, p21 + m * p22, p22 + c.accel_bias_walk ** 2 * dt, p23],
            [p30 + dt * p31 + e * p32, p31 + m * p32, p32, p33 + c.baro_walk ** 2 * dt]]

    def _scalar(self, z: float, H, sigma: float) -> bool:
        """One χ²-gated scalar update with ``H = (1, 0, 0, h3)``, ``h3`` 0 (range: h) or
        1 (barometer: h + b_p): ``S = H P Hᵀ + σ²``, ``K = P Hᵀ / S``, ``P −= K (P Hᵀ)ᵀ``."""
        P = self._P
        x0, x1, x2, x3 = self._x
        if H[3]:
            PH = [P[0][0] + P[0][3], P[1][0] + P[1][3], P[2][0] + P[2][3], P[3][0] + P[3][3]]
            S = PH[0] + PH[3] + sigma * sigma
            y = z - (x0 + x3)
        else:
            PH = [P[0][0], P[1][0], P[2][0], P[3][0]]
            S = PH[0] + sigma * sigma
            y = z - x0
        d2 = y * y / S
        self._ratio = d2 / self.config.gate
        if d2 > self.config.gate:
            self._rejected += 1
            return False
        k0, k1, k2, k3 = PH[0] / S, PH[1] / S, PH[2] / S, PH[3] / S
        self._x = [x0 + k0 * y, x1 + k1 * y, x2 + k2 * y, x3 + k3 * y]
        h0, h1, h2, h3 = PH
        (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), \
            (p30, p31, p32, p33) = P
        self._P = [[p00 - k0 * h0, p01 - k0 * h1, p02 - k0 * h2, p03 - k0 * h3],
                   [p10 - k1 * h0, p11 - k1 * h1, p12 - k1 * h2, p13 - k1 * h3],
                   [p20 - k2 * h0, p21 - k2 * h1, p22 - k2 * h2, p23 - k2 * h3],
                   [p30 - k3 * h0, p31 - k3 * h1, p32 - k3 * h2, p33 - k3 * h3]]
        return True

    @property
    def altitude(self) -> float:
        return self._x[0]

    @property
    def climb_rate(self) -> float:
        return self._x[1]

    def estimate(self, frame: SensorFrame | None = None) -> Estimate:
        omega = frame.imu.gyro_b if frame is not None and finite(frame.imu.gyro_b) else \
            (0.0, 0.0, 0.0)
        return Estimate(t=self._t, q_wb=self._q, omega_b=omega, altitude=self._x[0],
                        climb_rate=self._x[1],
                        health=EstimatorHealth(converged=self._P[0][0] < 0.25,
                                               rejected=self._rejected,
                                               innovation_ratio=self._ratio))
