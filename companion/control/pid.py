"""Euler-angle PID attitude control, one loop per axis (the 1.25 kg quad; the lecture's PD).

For each ZYX Euler axis k ∈ {φ, θ, ψ} (matlab-quadcopter-pid.txt, "PID Controller Design"):

    M_k = K_p e_k + K_i ∫ e_k dt + K_d ė_k,     e_k = k_des − k   (ψ error wrapped to ±π)

with the derivative taken on the *measured* body rate, ``ė_k = ω_ff,k − ω_f,k``, where ``ω_f`` is
the gyro rate through a first-order low-pass (cut-off ``d_cutoff_hz``; 0 = no filter) and
``ω_ff`` the setpoint's rate feed-forward. Near hover ``(φ̇, θ̇, ψ̇) ≈ (p, q, r)``, the
lecture's simplification (rotorcraft-control-lecture.txt, "Simplified model for attitude
control"), so each axis outputs the body moment about that axis. Outputs ``Mx, My, Mz`` (N·m);
the setpoint's thrust is passed through.

Anti-windup, chosen by ``anti_windup``:
- ``"clamp"``: the integral term ``I_k = K_i ∫ e_k`` is bounded by ``i_max`` and does not grow
  while the output is saturated in the direction the error pushes (conditional integration);
- ``"back_calc"``: ``İ_k = K_i e_k + k_t (u_sat,k − u_k)``, so the integrator unwinds at rate
  ``k_t`` (1/s) whenever the output limit (or, through :meth:`track`, the mixer) cuts it.
In both modes the integral also only runs while ``|e_k| < i_range`` (integral separation), so a
large initial error — the π/4 recovery — does not wind it up.
Output limits ``out_max`` (N·m) per axis.

Units of the presets (say how they map, since the papers do not give units):
- :meth:`PidGains.published_1250` — the 1.25 kg quad's "initial values" (roll Kp 4.0 Ki 0.1
  Kd 0.05; pitch 4.2/0.15/0.06; yaw 3.5/0.08/0.03). The paper states that ``u`` *is* the
  moment M_φ ("u is the control input (moment)") and e is in rad, so they are taken 1:1 as
  N·m/rad, N·m/(rad·s), N·m·s/rad. Other readings were checked, none flies better: any
  common scale s on the output (u a thrust difference, M = d u with the arm d = 0.256 m; u a
  fraction of the maximum moment; u an angular acceleration, M = I u) leaves the damping
  ``ζ = K_d ωn / (2 K_p) = 0.00625 ωn`` (roll), so ζ ≥ 0.5 would need ωn ≥ 80 rad/s; reading
  K_d as a derivative time (K_d = K_p T_d, the lecture's convention) gives ζ ≈ 0.33 at
  ωn = 13 rad/s. The paper's MATLAB model applies the moments directly (no motor dynamics,
  no link, a fast fixed step) and reports only that the attitude is "controlled and
  stabilized"; there (1 kHz, no delay, 1 ms actuator lag) the 1:1 gains do level a 10° tilt
  in ≈ 1.7 s, lightly damped (ζ ≈ 0.08, ωn ≈ 13 rad/s). With a motor lag τ the roll loop
  is ``I τ s³ + I s² + K_d s + K_p``, stable (Routh) only while ``τ < K_d / K_p = 12.5 ms``:
  with the quad's 50 ms motor lag they diverge even without link delay, and the 50 Hz radio's
  20 ms hold alone is too much, so with the 50 Hz, 40 ms loop no honest mapping flies. The
  bundled scenario ``quad-1250-published-pid`` flies them through the whole stack at the
  paper's conditions (1 ms motors, 1 kHz loop, no latency); tests/companion/test_flight_loop.py
  and tests/flights/test_flights.py check both sides of that line.
- :meth:`PidGains.lecture_pd` — the lecture's ``U2 = K_p(φ_d − φ) − K_p T_d φ̇`` with
  "P = 0.8, D = 0.4; yaw D = 0.5": P is K_p in N·m/rad and D is the derivative *time* T_d (s),
  so K_d = K_p T_d (0.32 and 0.40 N·m·s/rad). On the 1.25 kg quad that is overdamped
  (ζ ≈ 1.2), as the lecture asks ("choose T_d to get an overdamped system").
- :meth:`PidGains.for_inertia` — the defaults used here: per axis ``K_p = I ωn²``,
  ``K_d = 2 ζ ωn I``, ``K_i = K_p / T_i``, sized for the 50 Hz, 20 ms loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion.control.base import BOUND, GAIN, AttitudeSetpoint, LawBase, Wrench, ranged
from companion.estimate import Estimate
from mavhil.geometry import quat_to_euler

__all__ = ["PidAxis", "PidGains", "PidController", "for_airframe"]

INF = math.inf


@dataclass(frozen=True)
class PidAxis:
    # ranges (companion/params.py): K_p, K_d and the output limit a 20th to 20 times the
    # airframe's default; K_i 0 to 10 K_p (integral time ≥ 0.1 s); i_max 0 to 20 times its
    # default; an infinite limit is no parameter
    kp: float = field(metadata=GAIN)  # N·m/rad
    ki: float = ranged(0.0, rel=(0.0, 10.0), of="kp")  # N·m/(rad·s)
    kd: float = ranged(0.0, GAIN)  # N·m·s/rad
    i_max: float = ranged(INF, BOUND)  # N·m, bound on |K_i ∫e|
    out_max: float = ranged(INF, GAIN)  # N·m, output limit
    # rad, integrate only while |e| < i_range (integral separation)
    i_range: float = ranged(INF, lo=0.0, hi=math.pi)


@dataclass(frozen=True)
class PidGains:
    # defaults: for_inertia() of the 1.25 kg quad (Ixx = Iyy = 0.0232, Izz = 0.0468 kg·m²)
    roll: PidAxis = field(default_factory=lambda: PidAxis(0.58, 0.58 / 3, 0.1856, 0.05, INF, 0.1))
    pitch: PidAxis = field(default_factory=lambda: PidAxis(0.58, 0.58 / 3, 0.1856, 0.05, INF, 0.1))
    yaw: PidAxis = field(default_factory=lambda: PidAxis(0.4212, 0.4212 / 3, 0.25272, 0.05, INF, 0.1))
    # Hz, low-pass on the measured rate in the D term; 0 = off
    d_cutoff_hz: float = ranged(0.0, lo=0.0, hi=500.0)
    anti_windup: str = "clamp"  # "clamp" | "back_calc"
    k_t: float = ranged(10.0, GAIN)  # 1/s, back-calculation tracking gain

    def __post_init__(self):
        if self.anti_windup not in ("clamp", "back_calc"):
            raise ValueError(f"anti_windup must be 'clamp' or 'back_calc', got {self.anti_windup!r}")

    @staticmethod
    def published_1250() -> "PidGains":
        """The 1.25 kg quad's published initial gains, taken as N·m/rad (see module doc)."""
        return PidGains(PidAxis(4.0, 0.1, 0.05), PidAxis(4.2, 0.15, 0.06), PidAxis(3.5, 0.08, 0.03))

    @staticmethod
    def lecture_pd() -> "PidGains":
        """The lecture's PD: K_p 0.8 N·m/rad, T_d 0.4 s (yaw 0.5 s), so K_d = K_p T_d."""
        return PidGains(PidAxis(0.8, 0.0, 0.8 * 0.4), PidAxis(0.8, 0.0, 0.8 * 0.4),
                        PidAxis(0.8, 0.0, 0.8 * 0.5))

    @staticmethod
    def for_inertia(inertia, wn: float = 5.0, zeta: float = 0.8, t_i: float = 3.0,
                    i_max: float = 0.05, i_range: float = 0.1, wn_yaw: float = 3.0,
                    zeta_yaw: float = 0.9) -> "PidGains":
        """Per-axis ``K_p = I ωn²``, ``K_d = 2 ζ ωn I``, ``K_i = K_p / T_i`` (inertia kg·m²)."""
        def axis(i, w, z):
            kp = i * w * w
            return PidAxis(kp, kp / t_i, 2.0 * z * w * i, i_max, INF, i_range)
        return PidGains(axis(inertia[0], wn, zeta), axis(inertia[1], wn, zeta),
                        axis(inertia[2], wn_yaw, zeta_yaw))


class PidController(LawBase):
    """Euler PID per axis; ``update(estimate, setpoint, dt) -> Wrench``. See the module doc."""

    param_prefix = "PID"

    def configure(self, gains: PidGains) -> None:
        self._axes = (gains.roll, gains.pitch, gains.yaw)
        self._tc = 0.0 if gains.d_cutoff_hz <= 0.0 else 1.0 / (2.0 * math.pi * gains.d_cutoff_hz)
        self._back = gains.anti_windup == "back_calc"

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]  # N·m, the integral terms K_i ∫e
        self._rate_f: list[float] | None = None
        self._last_cmd = (0.0, 0.0, 0.0)
        self._last_dt = 0.0
        self._frozen = [False, False, False]

    def update(self, estimate: Estimate, setpoint: AttitudeSetpoint, dt: float) -> Wrench:
        q = estimate.q_wb
        qd = setpoint.q_d
        # ZYX Euler angles of the estimate and the target (sign of q does not matter)
        roll, pitch, yaw = quat_to_euler(q)
        roll_d, pitch_d, yaw_d = quat_to_euler(qd)
        e_yaw = (yaw_d - yaw + math.pi) % (2.0 * math.pi) - math.pi
        errors = (roll_d - roll, pitch_d - pitch, e_yaw)

        om = estimate.omega_b
        if self._rate_f is None or self._tc == 0.0:
            self._rate_f = [om[0], om[1], om[2]]
        else:
            a = dt / (dt + self._tc)
            rf = self._rate_f
            rf[0] += a * (om[0] - rf[0])
            rf[1] += a * (om[1] - rf[1])
            rf[2] += a * (om[2] - rf[2])
        rf = self._rate_f
        ff = setpoint.omega_ff_b

        out = [0.0, 0.0, 0.0]
        integral = self.integral
        k_t = self.gains.k_t
        for k in range(3):
            g = self._axes[k]
            e = errors[k]
            u = g.kp * e + integral[k] + g.kd * (ff[k] - rf[k])
            lim = g.out_max
            u_sat = lim if u > lim else -lim if u < -lim else u
            out[k] = u_sat
            # integrate for the next step
            if g.ki != 0.0 or self._back:
                if self._back:
                    ki_e = g.ki * e if abs(e) < g.i_range else 0.0
                    i_new = integral[k] + (ki_e + k_t * (u_sat - u)) * dt
                elif (u_sat != u or self._frozen[k]) and e * u > 0.0 or abs(e) >= g.i_range:
                    i_new = integral[k]  # saturated and the error pushes further: hold
                else:
                    i_new = integral[k] + g.ki * e * dt
                im = g.i_max
                integral[k] = im if i_new > im else -im if i_new < -im else i_new
        self._frozen = [False, False, False]
        self._last_cmd = (out[0], out[1], out[2])
        self._last_dt = dt
        return Wrench(setpoint.thrust, out[0], out[1], out[2])

    def track(self, achieved: Wrench) -> None:
        """Tell the law what the actuators really produced (the mixer's ``achieved`` wrench).

        back_calc: ``I_k += k_t (M_achieved,k − M_cmd,k) dt``; clamp: an axis the mixer cut is
        not integrated further in that direction on the next update.
        """
        got = (achieved.mx, achieved.my, achieved.mz)
        for k in range(3):
            d = got[k] - self._last_cmd[k]
            if abs(d) < 1e-9:
                continue
            if self._back:
                im = self._axes[k].i_max
                i_new = self.integral[k] + self.gains.k_t * d * self._last_dt
                self.integral[k] = im if i_new > im else -im if i_new < -im else i_new
            else:
                self._frozen[k] = True


def for_airframe(airframe) -> PidController:
    """The bundled ``pid`` law: ωn = 5 rad/s, ζ = 0.8 on the airframe's inertia (tuned as
    companion/registry.py says; grid ωn 3.5–7 rad/s × ζ 0.5–1.1, worst recovery 0.78 s)."""
    return PidController(PidGains.for_inertia(airframe.inertia, wn=5.0, zeta=0.8))
