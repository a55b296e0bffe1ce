"""On-line estimation of the per-motor gains a_i (quaternion-offboard-controller.txt, §VI.A).

Motor model (eq. 12): ``τ Ω̇_i + Ω_i = a_i f_mot(u_i, V_batt)``. The estimator runs the same
model on the commands it sent, ``τ dΩ̂_i/dt + Ω̂_i = a_i f_mot(u_i, V_batt)`` (integrated
exactly over each step, ``Ω̂ ← Ω̂ + (1 − e^{−dt/τ}) (a f − Ω̂)``), and adapts (eq. 26)

    ȧ_i = K_g w(Ω_i,meas) (Ω_i,meas − Ω̂_i)

from the ESC's speed reports. The paper forces K_g to zero far from the hover speed; here the
weight ``w = max(0, 1 − ((Ω_meas − Ω_hover)/(band · Ω_hover))²)`` does that smoothly (w = 0 for
``|Ω_meas − Ω_hover| ≥ band · Ω_hover``). The gains are kept in ``[a_min, a_max]``. The mixer
then commands ``f_mot⁻¹(Ω_d / a_i)``, so a weak motor is compensated.

Units: K_g in 1/rad (s⁻¹ per rad/s of speed error); with the loop ``ȧ ≈ K_g f (a_true − a)``
the adaptation rate is about ``K_g Ω_hover`` s⁻¹ (``rate`` in :meth:`MotorGainConfig.for_airframe`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavhil.airframe import Airframe

__all__ = ["MotorGainConfig", "MotorGainEstimator"]


@dataclass(frozen=True)
class MotorGainConfig:
    k_g: float  # 1/rad
    omega_hover: float  # rad/s
    band: float = 0.35  # fraction of hover speed beyond which adaptation stops
    a_min: float = 0.4
    a_max: float = 1.6
    initial: float = 1.0

    @staticmethod
    def for_airframe(airframe: Airframe, rate: float = 1.0, **kw) -> "MotorGainConfig":
        """K_g = rate / Ω_hover (rate in 1/s)."""
        wh = airframe.hover_omega()
        return MotorGainConfig(k_g=rate / wh, omega_hover=wh, **kw)


class MotorGainEstimator:
    """``update(commands, omega_meas, v_batt, dt) -> gains``; ``gains`` a tuple of a_i."""

    def __init__(self, airframe: Airframe, config: MotorGainConfig):
        self.airframe = airframe
        self.config = config
        self._motor = airframe.motor
        self._v_nom = airframe.battery.nominal_v
        self.n = airframe.n_rotors
        self.reset()

    def reset(self) -> None:
        c = self.config
        self.a = [c.initial] * self.n
        self.omega_hat: list[float] | None = None

    @property
    def gains(self) -> tuple[float, ...]:
        return tuple(self.a)

    def update(self, commands, omega_meas, v_batt: float | None, dt: float) -> tuple[float, ...]:
        """Advance Ω̂ with the commands that were applied over the last ``dt`` and adapt.

        ``omega_meas`` (rad/s per motor) may be None when no ESC report arrived: then Ω̂
        still advances and a_i is left alone.
        """
        c, m = self.config, self._motor
        v = self._v_nom if v_batt is None else v_batt
        k = 1.0 - math.exp(-dt / m.tau)
        if self.omega_hat is None:
            self.omega_hat = (list(omega_meas) if omega_meas is not None else
                              [self.a[i] * m.speed(commands[i], v, self._v_nom) for i in range(self.n)])
            return self.gains
        wh, band = c.omega_hover, c.band * c.omega_hover
        for i in range(self.n):
            target = self.a[i] * m.speed(commands[i], v, self._v_nom)
            self.omega_hat[i] += k * (target - self.omega_hat[i])
            if omega_meas is None:
                continue
            wm = omega_meas[i]
            d = (wm - wh) / band
            weight = 1.0 - d * d
            if weight <= 0.0:
                continue
            a = self.a[i] + c.k_g * weight * (wm - self.omega_hat[i]) * dt
            self.a[i] = c.a_min if a < c.a_min else c.a_max if a > c.a_max else a
        return self.gains
