"""Pilot tilt: the testbed's tilt remote turned into an attitude (or velocity) target.

The off-board testbed (quaternion-offboard-controller.txt, §VI.E, eq. 45–46): the pilot tilts
the remote by α in a direction γ, measured in NED by the remote's own compass, and

    q_d = [cos(θ/2), sin(θ/2) r_de],   r_de = [sin γ, −cos γ, 0],   θ = arcsin(K_s α)

with r_de a *world* (NED) axis. Sign resolved against our conventions (q_wb body FRD → world
NED): rotating body z = (0, 0, 1) by θ about r_de gives ``(−cos γ sin θ, −sin γ sin θ, cos θ)``,
so the thrust (body −z) points along ``(cos γ sin θ, sin γ sin θ, −cos θ)``: the vehicle
accelerates horizontally toward ``(cos γ, sin γ)`` in (north, east). **γ is therefore the
bearing of the tilt, measured from north toward east** (γ = 0 north, γ = π/2 east), whatever
the vehicle's heading. The commanded yaw ψ_d is applied first, about world down:
``q_d = q_tilt ⊗ q_z(ψ_d)``, so the tilt stays in world axes.

The remote reports its tilt in the pilot's frame (MANUAL_CONTROL x forward, y right of the
pilot); :func:`stick_to_tilt` turns that into (α, γ) given the pilot's heading ψ_p:
``α = |(x, y)| α_max``, ``γ = ψ_p + atan2(y, x)``.

In velocity mode the same tilt is a velocity: ``v_d = v_max (K_s α / sin θ_max)(cos γ, sin γ)``,
i.e. full tilt of the remote is ``v_max`` (m/s) toward γ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.control.base import TILT, AttitudeSetpoint, PositionSetpoint, ranged
from companion.estimate import Estimate
from mavhil.records import record

__all__ = ["PilotGains", "PilotInput", "PilotTilt", "pilot_attitude", "stick_to_tilt",
           "attitude_to_stick"]

Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class PilotGains:
    # ranges (companion/params.py); thrust_max a 10th of the airframe's full thrust to all of it
    k_s: float = ranged(1.0, lo=0.1, hi=10.0)  # K_s, sensitivity: θ = arcsin(K_s α)
    tilt_max: float = ranged(0.6, TILT)  # rad, ceiling on θ
    # rad, remote tilt at full stick (stick_to_tilt)
    alpha_max: float = ranged(0.7, lo=0.05, hi=1.5)
    thrust_max: float = ranged(23.7, rel=(0.1, 1.0))  # N at full throttle
    yaw_rate_max: float = ranged(2.0, lo=0.1, hi=10.0)  # rad/s at full yaw stick
    v_max_xy: float = ranged(3.0, lo=0.1, hi=20.0)  # m/s at full tilt (velocity mode)
    v_max_z: float = ranged(1.5, lo=0.1, hi=10.0)  # m/s at full climb stick (velocity mode)


@record
class PilotInput:
    alpha: float = 0.0  # rad, tilt amount of the remote, ≥ 0
    gamma: float = 0.0  # rad, bearing of the tilt from north toward east
    throttle: float = 0.0  # 0..1 thrust (attitude mode) or −1..1 climb (velocity/alt modes)
    yaw_rate: float = 0.0  # −1..1 of yaw_rate_max, positive clockwise seen from above


def pilot_attitude(alpha: float, gamma: float, yaw: float, k_s: float = 1.0,
                   tilt_max: float = math.pi / 2) -> Quat:
    """``q_d = [cos(θ/2), sin(θ/2) r] ⊗ q_z(ψ_d)``, ``r = [sin γ, −cos γ, 0]``, θ = arcsin(K_s α)."""
    s = k_s * alpha
    s = 1.0 if s > 1.0 else 0.0 if s < 0.0 else s
    th = min(math.asin(s), tilt_max)
    ch, sh = math.cos(0.5 * th), math.sin(0.5 * th)
    rx, ry = sh * math.sin(gamma), -sh * math.cos(gamma)
    cz, sz = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    # [ch, rx, ry, 0] ⊗ [cz, 0, 0, sz]
    return (ch * cz, rx * cz + ry * sz, ry * cz - rx * sz, ch * sz)


def stick_to_tilt(x: float, y: float, pilot_heading: float = 0.0,
                  alpha_max: float = 0.7) -> tuple[float, float]:
    """Stick (x forward, y right, each −1..1, in the pilot's frame) → (α, γ) in NED."""
    r = min(1.0, math.hypot(x, y))
    gamma = pilot_heading + math.atan2(y, x) if r > 0.0 else 0.0
    return r * alpha_max, gamma


def attitude_to_stick(q_d: Quat, k_s: float, alpha_max: float,
                      pilot_heading: float = 0.0) -> tuple[float, float, float]:
    """The stick (x, y in the pilot's frame, −1..1) and yaw ψ_d (rad) whose tilt is ``q_d``:
    :func:`pilot_attitude` ∘ :func:`stick_to_tilt` inverted.

    ``q_d = q_tilt ⊗ q_z(ψ)`` split: ``ψ/2 = atan2(q_z, q_w)``, ``q_tilt = [a, b, c, 0]`` with
    ``a = √(q_w² + q_z²)``, ``(b, c)`` the x, y parts rotated back by ψ; tilt
    ``θ = 2 atan2(√(b² + c²), a)`` toward the bearing ``γ = atan2(b, −c)``; the stick is
    ``ρ (cos(γ − ψ_p), sin(γ − ψ_p))`` with ``ρ = sin θ / (K_s α_max)`` (θ = arcsin(K_s α)
    inverted), at most 1."""
    w, x, y, z = q_d
    half = math.atan2(z, w)
    cz, sz = math.cos(half), math.sin(half)
    a = math.hypot(w, z)
    b, c = cz * x - sz * y, sz * x + cz * y
    theta = 2.0 * math.atan2(math.hypot(b, c), a)
    gamma = math.atan2(b, -c)
    rho = min(1.0, math.sin(theta) / (k_s * alpha_max)) if theta > 0.0 else 0.0
    bearing = gamma - pilot_heading
    yaw = (2.0 * half + math.pi) % (2.0 * math.pi) - math.pi
    return rho * math.cos(bearing), rho * math.sin(bearing), yaw


class PilotTilt:
    """Turns :class:`PilotInput` into setpoints and holds the commanded yaw ψ_d."""

    def __init__(self, gains: PilotGains):
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self.yaw: float | None = None  # rad, commanded heading; starts at the vehicle's

    def _yaw(self, estimate: Estimate, pilot: PilotInput, dt: float) -> float:
        if self.yaw is None:
            w, x, y, z = estimate.q_wb
            self.yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        r = max(-1.0, min(1.0, pilot.yaw_rate)) * self.gains.yaw_rate_max
        self.yaw = (self.yaw + r * dt + math.pi) % (2.0 * math.pi) - math.pi
        return self.yaw

    def update(self, estimate: Estimate, pilot: PilotInput, dt: float) -> AttitudeSetpoint:
        """Attitude mode: q_d from the tilt, thrust = throttle · thrust_max."""
        g = self.gains
        yaw = self._yaw(estimate, pilot, dt)
        q_d = pilot_attitude(pilot.alpha, pilot.gamma, yaw, g.k_s, g.tilt_max)
        thr = max(0.0, min(1.0, pilot.throttle)) * g.thrust_max
        return AttitudeSetpoint(q_d, thr)

    def velocity(self, estimate: Estimate, pilot: PilotInput, dt: float) -> PositionSetpoint:
        """Velocity mode: the tilt is a horizontal velocity toward γ, throttle a climb rate."""
        g = self.gains
        yaw = self._yaw(estimate, pilot, dt)
        s = max(0.0, min(1.0, g.k_s * pilot.alpha))
        speed = g.v_max_xy * min(1.0, s / math.sin(g.tilt_max))
        climb = max(-1.0, min(1.0, pilot.throttle)) * g.v_max_z
        return PositionSetpoint(None, (speed * math.cos(pilot.gamma), speed * math.sin(pilot.gamma),
                                       -climb), (0.0, 0.0, 0.0), yaw)
