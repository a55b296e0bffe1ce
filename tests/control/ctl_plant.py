"""A small plant for closed-loop tests of the control laws (no I/O).

Rigid body in NED/FRD (Newton–Euler with ω × Jω), quaternion kinematics, rotor speeds with the
first-order lag ``τ Ω̇ + Ω = a_i f_mot(u_i, V)``, thrust ``k_T Ω²`` through the airframe's wrench
matrix, optional tilt servos; semi-implicit Euler at 1 kHz. The controller runs at 50 Hz and
its command reaches the motors 20 ms after the sample it was computed from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mavhil.airframe import G, Airframe, parse_airframe
from mavhil.geometry import quat_to_euler

from companion.allocation import Mixer
from companion.estimate import Estimate


@dataclass
class State:
    p: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    v: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    q: list = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    w: list = field(default_factory=lambda: [0.0, 0.0, 0.0])


class Plant:
    def __init__(self, airframe: Airframe, gains=None, v_batt: float | None = None,
                 omega0: float | None = None, tilt_lag: bool = True):
        self.af = airframe
        self.n = airframe.n_rotors
        self.gains = [1.0] * self.n if gains is None else list(gains)
        self.v_batt = airframe.battery.nominal_v if v_batt is None else v_batt
        self.s = State()
        wh = airframe.hover_omega() if omega0 is None else omega0
        self.omega = [wh] * self.n
        self.u = [airframe.motor.command(wh / g, self.v_batt, airframe.battery.nominal_v)
                  for g in self.gains]
        self.tilts = [0.0] * self.n
        self.tilt_cmd = [0.0] * self.n
        self.tilt_lag = tilt_lag
        self._w = airframe.wrench_matrix()
        self.t = 0.0

    def wrench(self):
        w = self._w if not self.af.tilting else self.af.wrench_matrix(np.array(self.tilts))
        kt = self.af.k_T
        th = np.array([kt * o * o for o in self.omega])
        return [float(x) for x in w @ th]

    def step(self, dt: float) -> None:
        af, s = self.af, self.s
        m = af.motor
        vn = af.battery.nominal_v
        k = dt / m.tau
        for i in range(self.n):
            target = self.gains[i] * m.speed(self.u[i], self.v_batt, vn)
            self.omega[i] += k * (target - self.omega[i])
        if af.tilting:
            kt = dt / af.tilt.tau if self.tilt_lag else 1.0
            for i in range(self.n):
                self.tilts[i] += min(1.0, kt) * (self.tilt_cmd[i] - self.tilts[i])
        fx, fy, fz, mx, my, mz = self.wrench()
        qw, qx, qy, qz = s.q
        # body force → world
        r = ((1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)),
             (2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)),
             (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)))
        mass = af.mass
        a = [(r[j][0] * fx + r[j][1] * fy + r[j][2] * fz) / mass for j in range(3)]
        a[2] += G
        for j in range(3):
            s.v[j] += a[j] * dt
            s.p[j] += s.v[j] * dt
        ix, iy, iz = af.inertia
        p, q, rr = s.w
        dp = (mx - (q * iz * rr - rr * iy * q)) / ix
        dq = (my - (rr * ix * p - p * iz * rr)) / iy
        dr = (mz - (p * iy * q - q * ix * p)) / iz
        s.w = [p + dp * dt, q + dq * dt, rr + dr * dt]
        p, q, rr = s.w
        # q ← q ⊗ exp(ω dt / 2)
        ang = math.sqrt(p * p + q * q + rr * rr) * dt
        if ang > 1e-12:
            c, sn = math.cos(ang / 2), math.sin(ang / 2) / (ang / dt)
            ex, ey, ez = p * sn, q * sn, rr * sn
        else:
            c, ex, ey, ez = 1.0, 0.5 * p * dt, 0.5 * q * dt, 0.5 * rr * dt
        nq = (qw * c - qx * ex - qy * ey - qz * ez, qw * ex + qx * c + qy * ez - qz * ey,
              qw * ey - qx * ez + qy * c + qz * ex, qw * ez + qx * ey - qy * ex + qz * c)
        nn = math.sqrt(sum(v * v for v in nq))
        s.q = [v / nn for v in nq]
        self.t += dt

    def estimate(self, flip: bool = False) -> Estimate:
        s = self.s
        q = tuple(-v for v in s.q) if flip else tuple(s.q)
        return Estimate(self.t, q, tuple(s.w), p_w=tuple(s.p), v_w=tuple(s.v),
                        altitude=-s.p[2], climb_rate=-s.v[2])


def fly(plant: Plant, control, t_end: float, frame: float = 0.02, delay: float = 0.02,
        dt: float = 0.001, flip: bool = True):
    """Run ``control(estimate, t, dt_frame) -> (commands, tilts or None)`` at 1/frame Hz.

    The command computed from the sample at t is applied at t + delay. Returns arrays
    ``t, q (n×4), p (n×3), v (n×3)`` sampled every physics step.
    """
    steps_frame = int(round(frame / dt))
    steps_delay = int(round(delay / dt))
    n_steps = int(round(t_end / dt))
    pending = []
    ts, qs, ps, vs = [], [], [], []
    for k in range(n_steps):
        if k % steps_frame == 0:
            cmd = control(plant.estimate(flip=flip and (k // steps_frame) % 2 == 0), plant.t, frame)
            pending.append((k + steps_delay, cmd))
        while pending and pending[0][0] <= k:
            u, tilts = pending.pop(0)[1]
            plant.u = list(u)
            if tilts is not None:
                plant.tilt_cmd = list(tilts)
        plant.step(dt)
        ts.append(plant.t)
        qs.append(tuple(plant.s.q))
        ps.append(tuple(plant.s.p))
        vs.append(tuple(plant.s.v))
    return np.array(ts), np.array(qs), np.array(ps), np.array(vs)


def tilt_deg(q) -> np.ndarray:
    """Angle (deg) between body z and world down, per row of q."""
    q = np.atleast_2d(q)
    r33 = 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    return np.degrees(np.arccos(np.clip(r33, -1, 1)))


def angle_to_deg(q, q_target) -> np.ndarray:
    q = np.atleast_2d(q)
    d = np.abs(q @ np.asarray(q_target))
    return np.degrees(2 * np.arccos(np.clip(d, -1, 1)))


def settle_time(t, err, band) -> float:
    """First time after which |err| stays ≤ band (inf if it never settles)."""
    bad = np.nonzero(np.abs(err) > band)[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(err) - 1:
        return math.inf
    return float(t[bad[-1] + 1])


def euler_deg(q):
    return np.degrees(np.array([quat_to_euler(row) for row in np.atleast_2d(q)]))


def trirotor_airframe(l: float = 0.41) -> Airframe:
    """The tri-rotor study's vehicle: arms at 0/120/240°, l = 0.41 m, coaxial, tilt ±π/2."""
    rotors = []
    for ang in (0.0, 120.0, 240.0):
        a = math.radians(ang)
        rotors.append({"position": [l * math.cos(a), l * math.sin(a), 0.0], "spin": "coaxial",
                       "tilt_axis": [math.cos(a), math.sin(a), 0.0]})
    data = {
        "name": "trirotor-test", "mav_type": "tricopter", "mass": 1.5,
        "inertia": [0.115, 0.115, 0.230],
        "rotor": {"k_T": 1.5e-5, "k_Q": 2.4e-7},
        "motor": {"tau": 0.05, "omega_max": 1000.0, "omega_min": 0.0, "thrust_curve": 0.5},
        "battery": {"cells": 4, "capacity_mah": 4000, "r_internal": 0.03},
        "tilt": {"min": -math.pi / 2, "max": math.pi / 2, "tau": 0.03},
        "rotors": rotors,
    }
    return parse_airframe(data, "<trirotor-test>")


def attitude_loop(airframe, law, setpoint, mixer=None):
    """control() for ctl_plant.fly: law → mixer → motor commands, with anti-windup tracking."""
    mixer = mixer or Mixer(airframe)

    def control(est, t, dt):
        sp = setpoint(t) if callable(setpoint) else setpoint
        w = law.update(est, sp, dt)
        out = mixer.mix(w, None)
        if hasattr(law, "track"):
            law.track(out.achieved)
        return out.commands, None
    return control
