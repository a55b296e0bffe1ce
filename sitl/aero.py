"""Aerodynamic drag in body axes (FRD), from the air-relative velocity.

With ``u = R(q)ᵀ (v_w − w_w)`` the body-frame velocity relative to the air (w_w the wind, NED),
the drag force on the body (N, FRD) is, per axis k,

    F_k = −D_k u_k − ½ ρ (C_d A)_k |u_k| u_k − k_d Ω_Σ u_k  (the last for k = x, y only)

linear drag D (the 1.25 kg quad's drag term), quadratic body drag, and the rotors' induced drag
(H-force, blade flapping): a spinning rotor moving edgewise through the air is pushed back in
proportion to its speed, so it grows with Ω_Σ = Σ Ω_i. The H-force is why a multirotor's
accelerometer reads drag along x/y in forward flight instead of zero.

``Dynamics`` inlines exactly this formula in its RK4 stages; ``Aero.force_b`` is the readable
reference, used by tests and analysis.
"""

from __future__ import annotations

from mavhil.airframe import DragSpec

__all__ = ["Aero"]

Vec3 = tuple[float, float, float]


class Aero:
    """Drag coefficients, pre-multiplied: ``linear`` D_k, ``quad`` ½ ρ (C_d A)_k, ``rotor`` k_d."""

    def __init__(self, drag: DragSpec):
        self.linear: Vec3 = tuple(float(d) for d in drag.linear)
        self.quad: Vec3 = tuple(0.5 * drag.rho * c for c in drag.cd_area)
        self.rotor: float = float(drag.rotor_drag)

    def force_b(self, u_b: Vec3, omega_sum: float) -> Vec3:
        """Drag force (N, FRD) at air-relative body velocity ``u_b`` (m/s) and Ω_Σ (rad/s)."""
        (lx, ly, lz), (cx, cy, cz), kd = self.linear, self.quad, self.rotor
        ux, uy, uz = u_b
        return (-(lx + cx * abs(ux) + kd * omega_sum) * ux,
                -(ly + cy * abs(uy) + kd * omega_sum) * uy,
                -(lz + cz * abs(uz)) * uz)
