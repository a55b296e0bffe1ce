"""What control laws consume and produce: setpoints in, virtual controls (a body wrench) out.

Frames (../shared/DESIGN.md): body FRD, world NED, ``q_wb``/``q_d`` rotate body vectors into the
world, scalar first. SI units: N, N·m, rad, rad/s, m, m/s, m/s².

A quadrotor's virtual controls are ``[T, Mx, My, Mz]``: total thrust T (N) acting along body
−z (so the body force is ``(0, 0, −T)``) and the body moments. A fully actuated airframe (the
tilting tri-rotor) also takes the body forces ``fx``, ``fy``; then ``Fz = −thrust`` still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mavhil.geometry import IDENTITY
from mavhil.records import record

__all__ = [
    "Wrench",
    "AttitudeSetpoint",
    "AltitudeSetpoint",
    "PositionSetpoint",
    "PoseSetpoint",
    "LawBase",
    "clamp",
    "wrap_pi",
    "ranged",
    "GAIN",
    "BOUND",
    "TILT",
    "TAU_FAST",
    "TAU_SLOW",
    "by_rotor_lag",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)

# Parameter ranges (companion/params.py): ``rel`` multiplies the airframe's tuned default.
#: a loop gain: from a 20th of its default (0 would open the loop) to 20 times it
GAIN = {"rel": (0.05, 20.0)}
#: a bound on an integrator or output: from 0 (none) to 20 times its default
BOUND = {"rel": (0.0, 20.0)}
#: rad, a tilt limit: from 3° to 69°
TILT = {"lo": 0.05, "hi": 1.2}


#: s, the rotor lags the bundled laws are tuned for at either end: quad-1250's motors, and the
#: 0.08 s the slower ones are led to (FLT_MOTOR_LAG) or have (quad-offboard)
TAU_FAST, TAU_SLOW = 0.05, 0.08


def by_rotor_lag(motor_tau: float, fast: float, slow: float) -> float:
    """A bundled gain for rotors of lag ``motor_tau`` (s): ``fast`` up to TAU_FAST, ``slow``
    from TAU_SLOW, linear between (a law's loop must stay inside the rotors' bandwidth)."""
    f = min(1.0, max(0.0, (motor_tau - TAU_FAST) / (TAU_SLOW - TAU_FAST)))
    return fast + f * (slow - fast)


def ranged(default, rng=None, **more):
    """A dataclass field whose parameter range is ``rng`` and/or ``more``
    (companion/params.py): ``k_p: float = ranged(0.58, GAIN)``, ``v_up = ranged(3.0, lo=0.1,
    hi=10.0)``."""
    return field(default=default, metadata={**(rng or {}), **more})


@record
class Wrench:
    """Virtual controls in body FRD: thrust T along −z (N), moments (N·m), optional fx, fy (N)."""

    thrust: float = 0.0
    mx: float = 0.0
    my: float = 0.0
    mz: float = 0.0
    fx: float = 0.0
    fy: float = 0.0

    def virtual(self) -> tuple[float, float, float, float]:
        """``(T, Mx, My, Mz)``, the rows of ``Airframe.allocation_matrix()``."""
        return (self.thrust, self.mx, self.my, self.mz)

    def force_moment(self) -> tuple[float, float, float, float, float, float]:
        """``(Fx, Fy, Fz, Mx, My, Mz)`` with ``Fz = −T``, the rows of ``Airframe.wrench_matrix()``."""
        return (self.fx, self.fy, -self.thrust, self.mx, self.my, self.mz)

    @staticmethod
    def from_force_moment(w) -> "Wrench":
        """Inverse of :meth:`force_moment` (any 6-sequence)."""
        return Wrench(-float(w[2]), float(w[3]), float(w[4]), float(w[5]), float(w[0]), float(w[1]))


@record
class AttitudeSetpoint:
    """Attitude target ``q_d`` (body→world), thrust T (N, along −z body) passed through to the
    wrench, and an optional body-rate feed-forward ``omega_ff_b`` (rad/s)."""

    q_d: Quat = IDENTITY
    thrust: float = 0.0
    omega_ff_b: Vec3 = ZERO3


@record
class AltitudeSetpoint:
    """Height above the start point (m, up positive) and climb-rate feed-forward (m/s, up).

    ``altitude=None`` is climb-rate mode: the controller integrates ``climb_rate`` (within its
    limits) into its own target, starting from the height where the mode began.
    """

    altitude: float | None = None
    climb_rate: float = 0.0


@dataclass(frozen=True, slots=True)
class PositionSetpoint:
    """Position ``p_w`` (m, NED), velocity ``v_w`` (m/s, NED, a feed-forward in position mode, the
    target in velocity mode ``p_w=None``), acceleration feed-forward ``a_w`` (m/s²) and yaw (rad)."""

    p_w: Vec3 | None = None
    v_w: Vec3 = ZERO3
    a_w: Vec3 = ZERO3
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class PoseSetpoint:
    """Full pose for a fully actuated airframe: position/velocity/acceleration (NED) and an
    independent attitude ``q_d`` with ZYX Euler-rate and Euler-acceleration feed-forward
    (``(φ̇, θ̇, ψ̇)``, ``(φ̈, θ̈, ψ̈)``, rad/s and rad/s²)."""

    p_w: Vec3 = ZERO3
    v_w: Vec3 = ZERO3
    a_w: Vec3 = ZERO3
    q_d: Quat = IDENTITY
    euler_rate_d: Vec3 = ZERO3
    euler_acc_d: Vec3 = ZERO3


class LawBase:
    """A control law's plumbing (companion/api.py): ``__init__(gains)`` calls
    :meth:`set_gains`, then :meth:`reset`; ``set_gains`` stores the gains and calls
    :meth:`configure`, where a law computes what follows from its gains, so that new gains in
    flight keep the state (integrators, filters) that :meth:`reset` starts afresh. A law
    declares its own ``param_prefix`` (companion/api.py); there is no default."""

    def __init__(self, gains):
        self.set_gains(gains)
        self.reset()

    def set_gains(self, gains) -> None:
        self.gains = gains
        self.configure(gains)

    def configure(self, gains) -> None:
        pass

    def reset(self) -> None:
        pass


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def wrap_pi(a: float) -> float:
    """Angle wrapped into [−π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
