"""Motor + ESC: a first-order lag from command to rotor speed, with an optional speed loop.

Open loop (the off-board testbed's motor model, τ = 0.08 s; the disturbance study's
0.936 / (0.178 s + 1)):

    τ Ω̇_i + Ω_i = a_i f_mot(u_i, V_batt),      Ω_i ∈ [0, Ω_max V_batt / V_nom]

with ``f_mot = MotorSpec.speed`` (speed ∝ battery voltage, thrust curve κ), per-motor gain a_i
(a weak motor has a_i < 1) and the target 0 when disarmed. The command and the battery voltage
are held over a physics step, so the lag is integrated exactly:
``Ω(t + s) = Ω* + (Ω(t) − Ω*) e^{−s/τ}``.

Closed speed loop (the lecture: closing the loop on rotor speed widens the actuator's
bandwidth and rejects gain and voltage errors): the ESC commands the speed it believes
``u`` means, ``Ω_cmd = f_mot(u, V_nom)``, and drives the motor with

    u_eff = clamp(u + K (Ω_cmd − Ω) / Ω_max, 0, 1),    τ Ω̇ + Ω = a_i f_mot(u_eff, V_batt)

(K = ``motor.speed_loop_gain``); linearised, the pole moves from 1/τ to (1 + a K f′/Ω_max)/τ,
and a weak motor or a sagging battery is compensated until u_eff saturates. That loop is
nonlinear in Ω, so it is integrated with RK4 stages that the rigid body's RK4 shares.

Electrical power: the rotors absorb ``P_mech = Σ k_Q Ω_i³`` (drag torque × speed), the pack
delivers ``P = P_mech / efficiency`` and the current is ``I = P / V``.
"""

from __future__ import annotations

import math
from typing import Sequence

from mavhil.airframe import Airframe

__all__ = ["Motors"]


class Motors:
    """The rotors' speed dynamics for one airframe.

    ``set_command(u, armed)`` holds commands u_i ∈ [0, 1]; ``stages(omega, v_batt, h)`` returns
    the rotor speeds (rad/s) at the four RK4 stage points of one step of ``h`` seconds and the
    speeds at its end.
    """

    def __init__(self, airframe: Airframe, gains: Sequence[float] | None = None):
        spec = airframe.motor
        n = airframe.n_rotors
        if gains is None:
            gains = (spec.gain,) * n
        gains = tuple(float(a) for a in gains)
        if len(gains) != n:
            raise ValueError(f"motor gains: need {n}, got {len(gains)}")
        if not all(math.isfinite(a) and a > 0.0 for a in gains):
            raise ValueError(f"motor gains must be finite and > 0, got {gains!r}")
        self.spec = spec
        self.n = n
        self.gains = gains
        self.tau = spec.tau
        self.v_nominal = airframe.battery.nominal_v
        self.omega_max = spec.omega_max
        self.speed_loop = spec.speed_loop
        self._k_loop = spec.speed_loop_gain / spec.omega_max
        self._k_q = airframe.k_Q
        self._inv_eff = 1.0 / airframe.battery.efficiency
        self._h = -1.0
        self._e_half = self._e_full = 0.0
        self._lag = _make_lag(n)
        self.set_command((0.0,) * n, armed=False)

    # ------------------------------------------------------------------ command

    def set_command(self, u: Sequence[float], armed: bool) -> None:
        """Hold commands u_i (clamped to [0, 1]); disarmed, every target speed is 0."""
        spec, vn = self.spec, self.v_nominal
        self.u = tuple(0.0 if x < 0.0 else 1.0 if x > 1.0 else float(x) for x in u)
        if len(self.u) != self.n:
            raise ValueError(f"motor commands: need {self.n}, got {len(self.u)}")
        self.armed = bool(armed)
        self._open = not (self.speed_loop and self.armed)
        # Open loop: target = (V / V_nom) · min(a_i f_mot(u_i, V_nom), Ω_max): both the speed
        # and its limit scale with V, so the voltage factor is applied per step.
        if armed:
            self._omega_cmd = cmd = [spec.speed(x, vn, vn) for x in self.u]
            w_max = spec.omega_max
            self._base = [min(a * w, w_max) for a, w in zip(self.gains, cmd)]
        else:
            self._base = [0.0] * self.n
            self._omega_cmd = [0.0] * self.n

    def targets(self, v_batt: float) -> list[float]:
        """Open-loop steady speeds a_i f_mot(u_i, V) (rad/s), clamped, at battery voltage V."""
        r = v_batt / self.v_nominal
        return [b * r for b in self._base]

    # ------------------------------------------------------------------ dynamics

    def derivative(self, omega: Sequence[float], v_batt: float) -> list[float]:
        """Ω̇ (rad/s²) at speeds ``omega`` with the held command (open or closed loop)."""
        if self._open:
            return [(t - w) / self.tau for t, w in zip(self.targets(v_batt), omega)]
        spec, vn, k, tau = self.spec, self.v_nominal, self._k_loop, self.tau
        w_top = spec.omega_max * v_batt / vn
        out = []
        for a, u, wc, w in zip(self.gains, self.u, self._omega_cmd, omega):
            ue = u + k * (wc - w)
            t = a * spec.speed(ue, v_batt, vn)  # speed() clamps u_eff to [0, 1]
            out.append(((t if t < w_top else w_top) - w) / tau)
        return out

    def stages(self, omega: Sequence[float], v_batt: float, h: float):
        """Rotor speeds at the RK4 stage points t, t+h/2, t+h/2, t+h and at the step's end.

        Returns ``(s1, s2, s3, s4, end)``; open loop, s2 is s3 and s4 is end (exact solution).
        """
        if self._open:
            if h != self._h:
                self._h = h
                self._e_half = math.exp(-0.5 * h / self.tau)
                self._e_full = math.exp(-h / self.tau)
            # Ω(t+s) = e(s) Ω + (1 − e(s)) (V/V_nom) base
            r = v_batt / self.v_nominal
            eh, ef = self._e_half, self._e_full
            mid, end = self._lag(omega, self._base, eh, r - r * eh, ef, r - r * ef)
            return omega, mid, mid, end, end
        f = self.derivative
        h2 = 0.5 * h
        k1 = f(omega, v_batt)
        s2 = [w + h2 * d for w, d in zip(omega, k1)]
        k2 = f(s2, v_batt)
        s3 = [w + h2 * d for w, d in zip(omega, k2)]
        k3 = f(s3, v_batt)
        s4 = [w + h * d for w, d in zip(omega, k3)]
        k4 = f(s4, v_batt)
        h6 = h / 6.0
        end = [max(0.0, w + h6 * (a + 2.0 * b + 2.0 * c + d))
               for w, a, b, c, d in zip(omega, k1, k2, k3, k4)]
        return omega, s2, s3, s4, end

    def step(self, omega: Sequence[float], v_batt: float, h: float) -> list[float]:
        """Rotor speeds after ``h`` seconds."""
        return self.stages(omega, v_batt, h)[4]

    # ------------------------------------------------------------------ power

    def power(self, omega: Sequence[float]) -> float:
        """Electrical power (W) the pack delivers: Σ k_Q Ω_i³ / efficiency."""
        return self._k_q * self._inv_eff * sum([w * w * w for w in omega])

    def current(self, omega: Sequence[float], v_batt: float) -> float:
        """Electrical current (A) at battery voltage ``v_batt``: P / V."""
        return self.power(omega) / v_batt


def _make_lag(n: int):
    """``lag(omega, base, eh, ch, ef, cf) -> (mid, end)``: ``Ω e + base c`` per rotor, for the
    half and the full step, generated straight-line for n rotors (the 1 kHz hot path)."""
    o = ", ".join(f"o{i}" for i in range(n)) + ("," if n == 1 else "")
    b = ", ".join(f"b{i}" for i in range(n)) + ("," if n == 1 else "")
    mid = ", ".join(f"o{i} * eh + b{i} * ch" for i in range(n))
    end = ", ".join(f"o{i} * ef + b{i} * cf" for i in range(n))
    source = (f"def lag(omega, base, eh, ch, ef, cf):\n    {o} = omega\n    {b} = base\n"
              f"    return [{mid}], [{end}]\n")
    namespace: dict = {}
    exec(compile(source, f"<motor lag {n}>", "exec"), namespace)
    return namespace["lag"]
