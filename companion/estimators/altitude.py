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
refused and counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.estimate import Estimate, EstimatorHealth
from companion.estimators.base import GRAVITY, finite
from mavhil.geometry import IDENTITY, quat_rotate
from mavhil.measurements import SensorFrame

__all__ = ["AltitudeConfig", "AltitudeEstimator", "pressure_altitude"]


def pressure_altitude(p: float, p_ref: float, t0: float = 288.15) -> float:
    """Height (m) above the level where the pressure is ``p_ref`` (Pa), standard atmosphere."""
    return (t0 / 0.0065) * (1.0 - (p / p_ref) ** (1.0 / 5.2561))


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
        self._p_ref = None
        self._rejected = 0
        self._ratio = 0.0
        self._t = 0.0
        self._source = "none"
        self._q = IDENTITY

    @property
    def source(self) -> str:
        """Which sensor last corrected the altitude: "range", "baro" or "none"."""
        return self._source

    def update(self, frame: SensorFrame, dt: float, q_wb=None) -> Estimate:
        c = self.config
        if q_wb is None:
            q_wb = frame.attitude.q_wb if frame.attitude is not None else self._q
        if finite(q_wb):
            self._q = q_wb
        q = self._q
        f = frame.imu.accel_b
        if dt > 0.0 and math.isfinite(dt):
            if finite(f) and max(abs(f[0]), abs(f[1]), abs(f[2])) < 160.0:
                a_up = -(quat_rotate(q, f)[2] + c.gravity)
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
            if math.isfinite(b.pressure) and 30000.0 < b.pressure < 120000.0:
                if self._p_ref is None:
                    self._p_ref = b.pressure
                hb = pressure_altitude(b.pressure, self._p_ref) + c.h0
                ok = self._scalar(hb, (1.0, 0.0, 0.0, 1.0), c.baro_noise)
                if ok and not used_range:
                    self._source = "baro"
            else:
                self._rejected += 1
        if used_range:
            self._source = "range"
        return self.estimate(frame)

    def _predict(self, a_up: float, dt: float) -> None:
        c = self.config
        h, v, ba, bp = self._x
        a = a_up - ba
        self._x = [h + v * dt + 0.5 * a * dt * dt, v + a * dt, ba, bp]
        # F = [[1, dt, −dt²/2, 0], [0, 1, −dt, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
        F = [[1.0, dt, -0.5 * dt * dt, 0.0], [0.0, 1.0, -dt, 0.0],
             [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
        P = self._P
        FP = [[sum(F[i][k] * P[k][j] for k in range(4)) for j in range(4)] for i in range(4)]
        P = [[sum(FP[i][k] * F[j][k] for k in range(4)) for j in range(4)] for i in range(4)]
        qa = (c.accel_noise * dt) ** 2
        P[0][0] += 0.25 * qa * dt * dt
        P[0][1] += 0.5 * qa * dt
        P[1][0] += 0.5 * qa * dt
        P[1][1] += qa
        P[2][2] += c.accel_bias_walk ** 2 * dt
        P[3][3] += c.baro_walk ** 2 * dt
        self._P = P

    def _scalar(self, z: float, H, sigma: float) -> bool:
        P = self._P
        PH = [sum(P[i][k] * H[k] for k in range(4)) for i in range(4)]
        S = sum(H[i] * PH[i] for i in range(4)) + sigma * sigma
        y = z - sum(H[i] * self._x[i] for i in range(4))
        d2 = y * y / S
        self._ratio = d2 / self.config.gate
        if d2 > self.config.gate:
            self._rejected += 1
            return False
        K = [PH[i] / S for i in range(4)]
        self._x = [self._x[i] + K[i] * y for i in range(4)]
        self._P = [[P[i][j] - K[i] * PH[j] for j in range(4)] for i in range(4)]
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
