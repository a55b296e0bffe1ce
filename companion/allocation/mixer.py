"""Mixer: virtual controls ``[T, Mx, My, Mz]`` → rotor thrusts → rotor speeds → motor commands.

Allocation (rotorcraft-control-lecture.txt, "Control design"; quaternion-offboard-controller.txt
eq. 13): ``[T, Mx, My, Mz] = A [T_1 … T_n]`` with A = ``Airframe.allocation_matrix()`` derived
from the rotor geometry; the mixer uses its (pseudo-)inverse ``A⁺`` (the exact inverse for a
quadrotor), ``t = T a_T + Mx a_x + My a_y + Mz a_z`` with ``a_*`` the columns of A⁺.

Desaturation, in priority order, every rotor within ``[t_min,i, t_max,i]`` (never negative):
1. roll and pitch: if the roll/pitch part ``t_rp = Mx a_x + My a_y`` cannot fit into the box at
   any collective thrust, it is scaled down by the largest k ≤ 1 that fits (direction kept);
2. thrust: the collective is moved (along a_T) to the nearest value that fits roll/pitch;
3. yaw: ``Mz a_z`` is scaled by the largest k_y ≤ 1 that keeps every rotor in the box.
The wrench actually produced, ``A t``, is returned as ``achieved`` (for the laws' anti-windup).
With numba the desaturation runs compiled (mixer_kernels.py: the same numbers, bit for bit);
:func:`desaturate` is the path without it.

Thrust → speed → command (quaternion-offboard-controller.txt eq. 15–16):
``Ω_d,i = √(T_d,i / k_T)``, ``u_i = f_mot⁻¹(Ω_d,i / a_i, V_batt)`` =
``Airframe.motor.command(Ω/a_i, V_batt, V_nom)``, with the measured battery voltage, so a
sagging battery does not sink the vehicle, and the per-motor gains a_i (see motor_gain.py).
The box is ``t_min,i = k_T (a_i f_mot(0, V))²``, ``t_max,i = k_T (a_i f_mot(1, V))²``.
Units: N, N·m, rad/s; commands 0..1.
"""

from __future__ import annotations

import math
from operator import mul

import numpy as np

from mavhil.airframe import Airframe
from mavhil.jit import load_once
from mavhil.records import record

from companion.control.base import Wrench

__all__ = ["Mixer", "MixOutput", "desaturate", "compiled_mixer"]


def compiled_mixer():
    """mixer_kernels.py compiled and warmed up, or None (no numba, ``MAVHIL_JIT=0``, a
    failure): the mixer then runs :func:`desaturate` in plain floats."""
    return load_once("mixer", _compile)


def _compile():
    from companion.allocation import mixer_kernels as k  # imports numba
    ones = (1.0, 1.0, 1.0, 1.0)
    k.thrusts(4.0, 0.0, 0.0, 0.0, ones, ones, ones, ones, (0.0,) * 4, (2.0,) * 4)
    return k


@record
class MixOutput:
    thrusts: tuple[float, ...]  # N per rotor, after desaturation
    omegas: tuple[float, ...]  # rad/s, Ω_d
    commands: tuple[float, ...]  # 0..1, u
    achieved: Wrench  # the [T, Mx, My, Mz] that those thrusts produce
    saturated: bool  # any of roll/pitch, thrust or yaw was cut


def desaturate(t_cmd: float, rp, yaw, a_t, lo, hi):
    """Rotor thrusts from the parts ``T a_T``, ``rp``, ``yaw`` within ``[lo_i, hi_i]``.

    Returns ``(thrusts, k_rp, T_used, k_yaw)``. Requires every ``a_T,i > 0``.
    """
    n = len(a_t)
    # feasible collective interval at roll/pitch scale k: T ∈ [max (lo_i − k rp_i)/a_i, min (hi_i − k rp_i)/a_i]
    def interval(k):
        low = max([(lo[i] - k * rp[i]) / a_t[i] for i in range(n)])
        high = min([(hi[i] - k * rp[i]) / a_t[i] for i in range(n)])
        return low, high

    k_rp = 1.0
    low, high = interval(1.0)
    if low > high:
        # largest k with (hi_i − k rp_i)/a_i ≥ (lo_j − k rp_j)/a_j for all i, j
        k_rp = 1.0
        for i in range(n):
            for j in range(n):
                d = rp[i] / a_t[i] - rp[j] / a_t[j]
                if d > 0.0:
                    k = (hi[i] / a_t[i] - lo[j] / a_t[j]) / d
                    if k < k_rp:
                        k_rp = k
        k_rp = max(0.0, k_rp)
        low, high = interval(k_rp)
    t_used = low if t_cmd < low else high if t_cmd > high else t_cmd
    base = [t_used * a_t[i] + k_rp * rp[i] for i in range(n)]
    k_y = 1.0
    for i in range(n):
        y = yaw[i]
        if y > 0.0 and base[i] + y > hi[i]:
            k_y = min(k_y, max(0.0, (hi[i] - base[i]) / y))
        elif y < 0.0 and base[i] + y < lo[i]:
            k_y = min(k_y, max(0.0, (lo[i] - base[i]) / y))
    out = []
    for i in range(n):
        t = base[i] + k_y * yaw[i]
        t = hi[i] if t > hi[i] else lo[i] if t < lo[i] else t
        out.append(t if t > 0.0 else 0.0)
    return tuple(out), k_rp, t_used, k_y


class Mixer:
    """``mix(wrench, v_batt, gains) -> MixOutput``; see the module doc."""

    def __init__(self, airframe: Airframe):
        self.airframe = airframe
        a = airframe.allocation_matrix()
        self.A = a
        self.A_pinv = np.linalg.pinv(a)
        n = airframe.n_rotors
        self.n = n
        cols = self.A_pinv
        self._a_t = tuple(float(v) for v in cols[:, 0])
        self._a_x = tuple(float(v) for v in cols[:, 1])
        self._a_y = tuple(float(v) for v in cols[:, 2])
        self._a_z = tuple(float(v) for v in cols[:, 3])
        if min(self._a_t) <= 0.0:
            raise ValueError(f"airframe {airframe.name}: collective thrust column not positive")
        self._rows = tuple(tuple(float(v) for v in row) for row in a)
        self._v_nom = airframe.battery.nominal_v
        self._box_cache: tuple | None = None
        self._compiled = k = compiled_mixer()
        if k is not None:  # compiled (or loaded) for this rotor count now, not at the first mix
            k.thrusts(0.0, 0.0, 0.0, 0.0, self._a_t, self._a_x, self._a_y, self._a_z,
                      *self.bounds())

    def bounds(self, v_batt: float | None = None, gains=None) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Per-rotor thrust limits (N) at battery voltage v_batt with motor gains a_i."""
        v = self._v_nom if v_batt is None else v_batt
        key = (v, None if gains is None else tuple(gains))
        if self._box_cache is not None and self._box_cache[0] == key:
            return self._box_cache[1]
        m, k_t = self.airframe.motor, self.airframe.k_T
        w0, w1 = m.speed(0.0, v, self._v_nom), m.speed(1.0, v, self._v_nom)
        gs = (1.0,) * self.n if gains is None else gains
        lo = tuple(k_t * (g * w0) ** 2 for g in gs)
        hi = tuple(k_t * (g * w1) ** 2 for g in gs)
        self._box_cache = (key, (lo, hi))
        return lo, hi

    def thrusts(self, wrench: Wrench, v_batt: float | None = None, gains=None):
        """Desaturated rotor thrusts (N) and whether anything was cut."""
        lo, hi = self.bounds(v_batt, gains)
        mx, my, mz = wrench.mx, wrench.my, wrench.mz
        ax, ay, az = self._a_x, self._a_y, self._a_z
        k = self._compiled
        if k is not None:
            t, k_rp, t_used, k_y = k.thrusts(wrench.thrust, mx, my, mz, self._a_t, ax, ay, az,
                                             lo, hi)
            t = tuple(t.tolist())
        else:
            n = self.n
            rp = [mx * ax[i] + my * ay[i] for i in range(n)]
            yaw = [mz * az[i] for i in range(n)]
            t, k_rp, t_used, k_y = desaturate(wrench.thrust, rp, yaw, self._a_t, lo, hi)
        sat = k_rp < 1.0 - 1e-9 or k_y < 1.0 - 1e-9 or abs(t_used - wrench.thrust) > 1e-9
        return t, sat

    def achieved(self, thrusts) -> Wrench:
        """``A t`` as a Wrench."""
        # sum(map(mul, ...)): the same products summed in the same order as a generator over
        # i, without the generator's per-item frame switches (this runs twice a frame)
        rt, rx, ry, rz = self._rows
        return Wrench(sum(map(mul, rt, thrusts)), sum(map(mul, rx, thrusts)),
                      sum(map(mul, ry, thrusts)), sum(map(mul, rz, thrusts)))

    def commands(self, thrusts, v_batt: float | None = None, gains=None):
        """``(Ω_d, u)``: ``Ω_d = √(T/k_T)``, ``u = f_mot⁻¹(Ω_d/a_i, V_batt)``."""
        v = self._v_nom if v_batt is None else v_batt
        m, k_t, vn = self.airframe.motor, self.airframe.k_T, self._v_nom
        omegas, cmds = [], []
        for i, t in enumerate(thrusts):
            w = math.sqrt(t / k_t) if t > 0.0 else 0.0
            a = 1.0 if gains is None else gains[i]
            omegas.append(w)
            cmds.append(m.command(w / a, v, vn))
        return tuple(omegas), tuple(cmds)

    def mix(self, wrench: Wrench, v_batt: float | None = None, gains=None) -> MixOutput:
        t, sat = self.thrusts(wrench, v_batt, gains)
        omegas, cmds = self.commands(t, v_batt, gains)
        return MixOutput(t, omegas, cmds, self.achieved(t), sat)
