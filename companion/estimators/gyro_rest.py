"""The gyro's bias measured at rest: what a still, disarmed vehicle's gyro reads.

A still vehicle turns only with the Earth (7.3e-5 rad/s, below a MEMS gyro's noise), so each
gyro sample is its bias and noise, ``ω_k = b + n_k``, and the mean of N samples is b to
``σ_n / √N``. PX4 calibrates its gyros this way while disarmed
(src/modules/gyro_calibration: the mean of the raw rates, restarted when an accelerometer
sample moves more than 0.5 m/s² or reads more than 1.3 g, or the rates' variance exceeds
0.001 rad²/s²). In flight the same bias
is observable only through the tilt and heading errors it leaves, and on the ground an
estimator's integral learns a wrong one from its own attitude's convergence: the
complementary filter took off on quad-650 (campaigns/envelope tilt-steps, seed 1) with a bias
0.04, 0.07, 0.14°/s off the gyro's (−0.06, 0.05, −0.04°/s), and held 1.1° of tilt error in
hover; with the bias measured at rest, 0.01°/s off and 1.0°, and its 12° step settled. Over
24 tilt-step flights (quaternion and nonlinear laws × the three estimators × quad-650 and
quad-1250 × 2 seeds) the tilt error in the steps went 0.70 → 0.65° on average and its largest
1.03 → 0.84°; what is left is mostly the accelerometer's turn-on bias, which no measurement at
rest on level ground can tell from a tilt.

Here, frame by frame (the companion's 50 Hz frames, each the mean of the IMU's samples over
it): still means every specific force within ``accel_step`` (m/s²) of the window's first and
its norm within ``[0.7, 1.3] g`` (free fall and a throw are not rest), and the rates' spread
(1σ, each axis) below ``rate_spread`` (rad/s). Each frame of a window with ``min_s`` of
stillness gives the bias; the window restarts after ``max_s`` (the bias wanders, ≈ 4e-5
rad/s/√s), and a frame that is not still gives nothing. Its 1σ is the mean's, ``σ/√N``, but at
least ``sigma_floor`` (1e-4 rad/s): the mean says nothing of a turn slower than the spread
made while "still" (a bench that sways), and the estimators' bias random walk starts from it.
Body FRD axes, rad/s.
"""

from __future__ import annotations

import math

from companion.estimators.base import GRAVITY, finite

__all__ = ["GyroRestCalibration"]

Vec3 = tuple[float, float, float]


class GyroRestCalibration:
    """``update(gyro_b, accel_b, dt) -> (bias, sigma) | None``: the bias (rad/s, body) and
    the 1σ of its mean (rad/s, the largest axis) while the vehicle has been still ``min_s``;
    ``reset()`` starts a new window."""

    def __init__(self, min_s: float = 1.0, max_s: float = 20.0, accel_step: float = 0.5,
                 rate_spread: float = 0.01, sigma_floor: float = 1e-4,
                 gravity: float = GRAVITY):
        self.min_s = min_s
        self.max_s = max_s
        self.accel_step = accel_step
        self.rate_spread = rate_spread
        self.sigma_floor = sigma_floor
        self.gravity = gravity
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._s = 0.0
        self._mean = [0.0, 0.0, 0.0]
        self._m2 = [0.0, 0.0, 0.0]
        self._f0: Vec3 | None = None

    @property
    def collecting(self) -> bool:
        """A window has begun (``reset`` would forget something)."""
        return self._n > 0 or self._f0 is not None

    def update(self, gyro: Vec3, accel: Vec3, dt: float) -> tuple[Vec3, float] | None:
        if not (finite(gyro) and finite(accel) and math.isfinite(dt) and dt > 0.0):
            return None
        if self._s >= self.max_s:
            self.reset()
        if not self._still(accel):
            self.reset()
            return None
        self._add(gyro, dt)
        if self._n < 2:
            return None
        var = max(self._m2) / (self._n - 1)
        if var > self.rate_spread ** 2:
            self.reset()
            return None
        if self._s < self.min_s:
            return None
        m = self._mean
        return (m[0], m[1], m[2]), max(self.sigma_floor, math.sqrt(var / self._n))

    def _still(self, f: Vec3) -> bool:
        g = self.gravity
        fn = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        if not 0.7 * g < fn < 1.3 * g:
            return False
        f0 = self._f0
        if f0 is None:
            self._f0 = f
            return True
        d = (f[0] - f0[0], f[1] - f0[1], f[2] - f0[2])
        return d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= self.accel_step ** 2

    def _add(self, w: Vec3, dt: float) -> None:
        """Welford's running mean and sum of squared deviations, per axis."""
        self._n += 1
        self._s += dt
        n, mean, m2 = self._n, self._mean, self._m2
        for i in range(3):
            d = w[i] - mean[i]
            mean[i] += d / n
            m2[i] += d * (w[i] - mean[i])
