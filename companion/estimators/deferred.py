"""Estimation split around the setpoint: the prior at once, the corrections after it.

Everything the companion computes before a frame's setpoint goes out is loop latency
(bench/closed_loop.py: the stack's added latency). An estimator's prediction through the
frame's IMU — ``x̂_{k|k−1} = f(x̂_{k−1|k−1}, u_k)``, the quaternion turned by the frame's gyro
— is a few floats and is what makes the attitude current. Its measurement update (the
accelerometer, magnetometer, GPS, barometer and drag blocks: gating, gain, covariance) is
most of its cost: the attitude EKF's prior takes about 15 µs, its whole update 110 µs, the
control law with the mixer about 40 µs (lockstep, this machine; in real time each is 2–4×).

So for an estimator with ``prior(frame, dt)`` (the state propagated through the frame's IMU,
nothing changed) the law flies on that prior, and ``update(frame, dt)`` — the estimator's whole
step, exactly as if it ran first — runs after the setpoint has gone (:meth:`finish`, which the
node calls), or at the latest before the next frame's prior. The filter sees the same calls in
the same order either way; only the law sees a frame's corrections one frame later. At 50 Hz,
once converged, a correction turns the attitude by under 0.01° typically (a few tenths at most
in hard manoeuvres: tests/estimators/test_deferred.py); the bundled scenarios' metrics moved
by under 3 % on the quads and by millimetres on the tri-rotor when this came in.

Estimators without ``prior`` (the complementary filter, the AHRS pass-through: cheap) are
updated at once.
"""

from __future__ import annotations

from companion.estimate import Estimate
from mavhil.measurements import SensorFrame

__all__ = ["DeferredCorrection"]


class DeferredCorrection:
    """``estimate(frame, dt)``: the prior now (or the update, for an estimator without a
    prior); ``finish()``: the update it left, if any."""

    def __init__(self, estimator):
        self.estimator = estimator
        self._pending: tuple[SensorFrame, float] | None = None

    def estimate(self, frame: SensorFrame, dt: float) -> Estimate:
        self.finish()
        prior = getattr(self.estimator, "prior", None)
        if prior is None:
            return self.estimator.update(frame, dt)
        self._pending = (frame, dt)
        return prior(frame, dt)

    def finish(self) -> None:
        if self._pending is not None:
            frame, dt = self._pending
            self._pending = None
            self.estimator.update(frame, dt)
