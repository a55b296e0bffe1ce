"""The companion's state estimate: what estimators produce and control laws consume.

Frames in the names: ``q_wb`` rotates body FRD into world NED (scalar first); ``omega_b`` body
rates, rad/s; ``p_w``/``v_w`` position and velocity NED, m and m/s. Fields an estimator does not
provide are None (an attitude-only filter has no position).
"""

from __future__ import annotations

from dataclasses import field

from mavhil.records import record

__all__ = ["Estimate", "EstimatorHealth", "with_height"]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@record
class EstimatorHealth:
    converged: bool = False
    rejected: int = 0  # samples refused: NaN, out of range, or gated out
    innovation_ratio: float = 0.0  # largest normalised innovation of the last update (χ² / gate)


@record
class Estimate:
    t: float  # plant time of the newest sample used, s
    q_wb: Quat
    omega_b: Vec3
    gyro_bias_b: Vec3 = (0.0, 0.0, 0.0)
    p_w: Vec3 | None = None
    v_w: Vec3 | None = None
    altitude: float | None = None  # m above the start point (= −p_w.z when p_w is known)
    climb_rate: float | None = None  # m/s, up positive
    health: EstimatorHealth = field(default_factory=EstimatorHealth)


def with_height(est: Estimate, altitude: float | None, climb_rate: float | None) -> Estimate:
    """``est`` with its altitude and climb rate replaced: ``dataclasses.replace`` without its
    per-field introspection (a few µs, several times a frame before the setpoint)."""
    return Estimate(est.t, est.q_wb, est.omega_b, est.gyro_bias_b, est.p_w, est.v_w, altitude,
                    climb_rate, est.health)
