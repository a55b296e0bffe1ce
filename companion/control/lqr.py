"""LQR attitude control on the hover linearisation, for comparison with the other laws.

Near hover the rotational dynamics (rotorcraft-control-lecture.txt, "Simplified model for
attitude control"; matlab-quadcopter-pid.txt, "Linearization") decouple into three double
integrators. With the state ``x = [−e, ω]``, ``e`` the body-axis rotation vector from the
current attitude to the target (``quat_log(q* ⊗ q_d)``, rad) and ``ω`` the body rate:

    ẋ = A x + B M,   A = [[0, I₃], [0, 0]],   B = [[0], [J⁻¹]]

The gain minimises ``∫ (xᵀ Q x + Mᵀ R M) dt`` with ``Q = diag(q_angle, q_rate)``,
``R = diag(r)``: ``K = R⁻¹ Bᵀ P`` where P solves the continuous algebraic Riccati equation
``Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q = 0`` (``scipy.linalg.solve_continuous_are``), computed once in
``__init__``. The law is then ``M = −K x = K_e e − K_ω ω`` (N·m, body FRD); thrust is passed
through. For a double integrator ``ẍ = u/I`` with weights q₁, q₂, r the gains have the closed
form ``k₁ = √(q₁/r)``, ``k₂ = √(q₂/r + 2 I k₁)`` (tested against :func:`lqr_gain`).
Units: q_angle 1/rad², q_rate s²/rad², r 1/(N·m)².

The same weights on another inertia give another bandwidth (``ωn = √(k₁/I)``, so fixed ``r`` on
an inertia 11× smaller is √11 × faster). Written in the angular acceleration ``α = J⁻¹ M`` the
cost's input term is ``αᵀ (J R J) α`` and the model ``ẋ = A x + [0; I₃] α`` has no inertia in
it: the weights ``r_i = r_ref,i (J_ref,i / J_i)²`` keep ``J R J`` and so the gain on α, the
closed-loop poles and every step-response figure the same on every airframe, with
``K = J K_α`` (:meth:`LqrGains.for_inertia`; J_ref: the inertia the weights were tuned on).

Integral action (LQI, the servo form of the same design): with a weight ``q_int`` > 0 on an
axis its state gains ``ξ = ∫(−e) dt`` (``ξ̇ = −e``), the model becomes a triple integrator
``[ξ, −e, ω]`` and the one Riccati solution gives ``M = −K_ξ ξ − K x``. A steady moment the
model does not know (a motor whose learned gain is a few tenths of a percent off, a centre of
mass off the middle) then leaves no steady error; without it the error is ``M / K_e``. Small
``q_int`` leaves the other two poles where they were and adds a slow real one (the bundled
``Q_INT`` on quad-1250: poles −3.68 ± 3.36j and −0.32 rad/s, against −3.69 ± 3.36j without).
ξ runs only while ``|e| < i_range`` (integral separation, as the PID's), and ``K_ξ ξ`` is held
within the moment of an ``I_ANGLE`` error, ``K_e I_ANGLE``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from companion.control.base import AttitudeSetpoint, LawBase, Wrench, ranged
from companion.estimate import Estimate
from mavhil.geometry import quat_error, quat_log

__all__ = ["LqrGains", "LqrController", "lqr_gain", "axis_gains", "for_airframe",
           "TUNED_INERTIA", "Q_INT"]

Vec3 = tuple[float, float, float]
WEIGHT = {"rel": (0.01, 100.0)}  # a weight of the cost: a 100th to 100 times its default

#: kg·m², the inertia (quad-1250's) the bundled weights were tuned on
TUNED_INERTIA: Vec3 = (0.0232, 0.0232, 0.0468)
#: 1/(rad²·s²), the bundled law's weight on ∫e: a tenth of q_angle, an integral pole at
#: −0.32 rad/s on roll and pitch (K_e / K_ξ = 3.5 s). It also stiffens K_e: at 0.5 (pole
#: −0.71) quad-650's 10° roll step overshot 21 % against 15 % without (tests/testbed/
#: test_envelope.py); at 0.1 18 %, and the weak-motor flights still all pass
Q_INT: Vec3 = (0.1, 0.1, 0.05)
#: rad, the integral's moment is held within K_e times this error
I_ANGLE = 0.2


@dataclass(frozen=True)
class LqrGains:
    inertia: Vec3 = (0.0232, 0.0232, 0.0468)  # kg·m²
    # ranges (companion/params.py): a weight a 100th to 100 times its default — the gain goes
    # as √(q/r), so 10 times either way; positive, so the Riccati equation has its solution
    q_angle: Vec3 = ranged((1.0, 1.0, 0.5), WEIGHT)  # 1/rad²
    q_rate: Vec3 = ranged((0.04, 0.04, 0.1), WEIGHT)  # s²/rad²
    r: Vec3 = ranged((3.0, 3.0, 2.0), WEIGHT)  # 1/(N·m)²
    q_int: Vec3 = ranged((0.0, 0.0, 0.0), lo=0.0, hi=100.0)  # 1/(rad²·s²), 0: no integral
    i_range: float = ranged(0.1, lo=0.0, hi=math.pi)  # rad, ∫e runs only under this error

    @staticmethod
    def for_inertia(inertia: Vec3, q_angle: Vec3 = (1.0, 1.0, 0.5),
                    q_rate: Vec3 = (0.04, 0.04, 0.1), r_ref: Vec3 = (3.0, 3.0, 2.0),
                    inertia_ref: Vec3 = TUNED_INERTIA,
                    q_int: Vec3 = (0.0, 0.0, 0.0)) -> "LqrGains":
        """Weights with the closed loop that ``(q_angle, q_rate, r_ref)`` give on ``inertia_ref``
        (kg·m²), for a body of ``inertia``: ``r_i = r_ref,i (J_ref,i / J_i)²`` (module
        docstring)."""
        r = tuple(rr * (jr / j) ** 2 for rr, jr, j in zip(r_ref, inertia_ref, inertia))
        return LqrGains(inertia=tuple(inertia), q_angle=q_angle, q_rate=q_rate, r=r,
                        q_int=q_int)


def lqr_gain(a, b, q, r) -> np.ndarray:
    """``K = R⁻¹ Bᵀ P`` with P the stabilising solution of the continuous-time ARE."""
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    q, r = np.atleast_2d(np.asarray(q, float)), np.atleast_2d(np.asarray(r, float))
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


def axis_gains(inertia: float, q_angle: float, q_rate: float, r: float,
               q_int: float = 0.0) -> tuple[float, float, float]:
    """``(K_ξ, K_e, K_ω)`` of one axis: the LQR of ``[ξ, −e, ω]`` (a triple integrator, ``ξ̇ =
    −e``) when ``q_int`` > 0, else of ``[−e, ω]`` with ``K_ξ = 0``."""
    n = 3 if q_int > 0.0 else 2
    a = np.eye(n, k=1)
    b = np.zeros((n, 1))
    b[-1, 0] = 1.0 / inertia
    q = [q_int, q_angle, q_rate][3 - n:]
    k = lqr_gain(a, b, np.diag(q), [[r]])[0]
    return (float(k[0]), float(k[1]), float(k[2])) if n == 3 else (0.0, float(k[0]), float(k[1]))


class LqrController(LawBase):
    """LQR on the hover linearisation; ``update(estimate, setpoint, dt) -> Wrench``."""

    param_prefix = "LQR"

    def configure(self, gains: LqrGains) -> None:
        g = gains
        axes = [axis_gains(*w) for w in zip(g.inertia, g.q_angle, g.q_rate, g.r, g.q_int)]
        # the axes are decoupled (the model is): K is [−e, ω] → M as the 3 × 6 of the
        # module's equation, K_int the gain on ξ per axis
        self.K = np.zeros((3, 6))
        for i, (_, k_e, k_w) in enumerate(axes):
            self.K[i, i], self.K[i, 3 + i] = k_e, k_w
        self.K_int = tuple(k_xi for k_xi, _, _ in axes)
        self._k = tuple(tuple(float(v) for v in row) for row in self.K)
        self._i_max = tuple(k_e * I_ANGLE for _, k_e, _ in axes)

    def reset(self) -> None:
        self.xi = [0.0, 0.0, 0.0]  # rad·s, ∫(−e) dt per body axis

    def update(self, estimate: Estimate, setpoint: AttitudeSetpoint, dt: float) -> Wrench:
        ex, ey, ez = quat_log(quat_error(setpoint.q_d, estimate.q_wb))  # body-axis error
        ff = setpoint.omega_ff_b
        om = estimate.omega_b
        # x = [−e, ω − ω_ff]
        xs = (-ex, -ey, -ez, om[0] - ff[0], om[1] - ff[1], om[2] - ff[2])
        k = self._k
        m = [-sum(k[i][j] * xs[j] for j in range(6)) for i in range(3)]
        for i, e in enumerate((ex, ey, ez)):
            k_xi = self.K_int[i]
            if k_xi == 0.0:
                continue
            if abs(e) < self.gains.i_range:
                held = self._i_max[i] / k_xi
                self.xi[i] = max(-held, min(held, self.xi[i] - e * dt))
            m[i] -= k_xi * self.xi[i]
        return Wrench(setpoint.thrust, m[0], m[1], m[2])


def for_airframe(airframe) -> LqrController:
    """The bundled ``lqr`` law: q_angle = 1, q_rate = 0.0075 with r = 3 on quad-1250's inertia
    (tuned as companion/registry.py says; grid q_angle 0.25–2 × q_rate 0.0025–0.03, 0.66 s),
    ``r`` scaled to the airframe's inertia so every airframe has that closed loop (ωn ≈ 5 rad/s,
    ζ ≈ 0.74 on roll and pitch)."""
    return LqrController(LqrGains.for_inertia(airframe.inertia, q_rate=(0.0075, 0.0075, 0.1),
                                              q_int=Q_INT))
