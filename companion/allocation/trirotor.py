"""Nonlinear allocation for the tilting tri-rotor (backstepping-tilting-trirotor.txt, §3.2,
eq. 13–17): six virtual controls → three thrusts F_i and three tilt angles δ_i.

The wrench is linear in ``F_i sin δ_i`` and ``F_i cos δ_i`` (eq. 14,
``f0 = F1 sδ1, b0 = F2 sδ2, d0 = F3 sδ3, g0 = F1 cδ1, h0 = F2 cδ2, m0 = F3 cδ3``):

    [X_F Y_F Z_F L M N]ᵀ = C [b0 d0 f0 g0 h0 m0]ᵀ            (15)

and the allocator inverts that 6 × 6 matrix (eq. 16), then

    F_i = √(s_i² + c_i²),   δ_i = arcsin(s_i / F_i)            (17)

C is not typed in: its columns are the airframe's wrench columns at δ = π/2 (the sin part) and
δ = 0 (the cos part), ``Airframe.wrench_matrix()``; for arms at 0°, 120°, 240°, tilt axes along
the arms and coaxial rotors it equals the paper's eq. 15 and its inverse eq. 16 (checked in
tests/control/test_trirotor_allocation.py). For c_i ≥ 0 the arcsin of eq. 17 is
``atan2(s_i, c_i)``; a c_i < 0 (a rotor asked to push up, i.e. along body +z) cannot be made
with |δ| ≤ π/2, so δ_i = atan2(s_i, c_i) is clamped to the airframe's tilt limits and F_i is the
projection of (s_i, c_i) on the achievable direction (≥ 0). Forces N, moments N·m, angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavhil.airframe import Airframe

from companion.control.base import Wrench

__all__ = ["TriRotorAllocation", "TriRotorOutput"]


@dataclass(frozen=True, slots=True)
class TriRotorOutput:
    thrusts: tuple[float, float, float]  # F_i, N
    tilts: tuple[float, float, float]  # δ_i, rad
    saturated: bool  # a tilt limit or a thrust limit was hit


class TriRotorAllocation:
    """``allocate(wrench) -> TriRotorOutput``; ``C``/``C_inv`` are eq. (15)/(16)."""

    def __init__(self, airframe: Airframe, thrust_max: float | None = None):
        if airframe.n_rotors != 3 or not all(r.tilt_axis is not None for r in airframe.rotors):
            raise ValueError(f"airframe {airframe.name}: needs three tilting rotors")
        self.airframe = airframe
        w_sin = airframe.wrench_matrix(np.full(3, math.pi / 2))
        w_cos = airframe.wrench_matrix(np.zeros(3))
        self.C = np.hstack([w_sin, w_cos])  # columns: s1 s2 s3 c1 c2 c3
        self.C_inv = np.linalg.inv(self.C)
        self._ci = tuple(tuple(float(v) for v in row) for row in self.C_inv)
        t = airframe.tilt
        self.tilt_min = -math.pi / 2 if t is None else t.min
        self.tilt_max = math.pi / 2 if t is None else t.max
        self.thrust_max = (airframe.k_T * airframe.motor.omega_max**2 if thrust_max is None
                           else thrust_max)

    def allocate(self, wrench: Wrench) -> TriRotorOutput:
        w = wrench.force_moment()
        ci = self._ci
        sc = [sum(ci[k][j] * w[j] for j in range(6)) for k in range(6)]
        fs, ds, sat = [], [], False
        for i in range(3):
            s, c = sc[i], sc[3 + i]
            d = math.atan2(s, c)
            if d > self.tilt_max:
                d, sat = self.tilt_max, True
            elif d < self.tilt_min:
                d, sat = self.tilt_min, True
            f = s * math.sin(d) + c * math.cos(d)  # = √(s² + c²) when unclamped
            if f < 0.0:
                f, sat = 0.0, True
            if f > self.thrust_max:
                f, sat = self.thrust_max, True
            fs.append(f)
            ds.append(d)
        return TriRotorOutput((fs[0], fs[1], fs[2]), (ds[0], ds[1], ds[2]), sat)

    def wrench(self, thrusts, tilts) -> Wrench:
        """Forward model ``W(δ) F`` as a Wrench (for checks and anti-windup)."""
        w = self.airframe.wrench_matrix(np.asarray(tilts, float)) @ np.asarray(thrusts, float)
        return Wrench.from_force_moment(w)
