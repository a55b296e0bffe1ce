"""The mixer's desaturation (mixer.py) as numba compiles it: the same numbers, ~4× cheaper.

Imported only through :func:`companion.allocation.mixer.compiled_mixer` (it imports numba),
when a mixer is built. The mixer runs before every frame's setpoint, so its time is loop
latency (bench/closed_loop.py, ``companion_answer_us_p50``); its desaturation in plain floats
was about 6 µs of the mixer's 12, most of it list building and ``max``/``min`` over them.

:func:`thrusts` is :meth:`Mixer.thrusts`' arithmetic with :func:`mixer.desaturate`'s: the
roll/pitch and yaw parts ``rp_i = Mx a_x,i + My a_y,i``, ``yaw_i = Mz a_z,i``; the feasible
collective interval at roll/pitch scale k, ``[max_i (lo_i − k rp_i)/a_T,i, min_i (hi_i − k
rp_i)/a_T,i]``; the largest k ≤ 1 that makes it non-empty; the collective clamped into it;
the yaw scaled to fit; each rotor clamped to its box and never negative. ``max`` and ``min``
are written as CPython's builtins compute them (the first extreme wins; a comparison with NaN
is false), so with IEEE double arithmetic in the source's order (no fastmath, no FMA
contraction) the results are the Python path's bit for bit (tests/allocation/
test_mixer_kernels.py), which stays as the path without numba. ``cache=True``: compiled once
per machine.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["thrusts"]


@njit(cache=True)
def _max(a, b):
    """CPython's ``max(a, b)``: b only if it is greater (a tie or a NaN keeps a)."""
    return b if b > a else a


@njit(cache=True)
def _min(a, b):
    """CPython's ``min(a, b)``: b only if it is less."""
    return b if b < a else a


@njit(cache=True)
def _interval(k, rp, lo, hi, a_t, n):
    low = (lo[0] - k * rp[0]) / a_t[0]
    high = (hi[0] - k * rp[0]) / a_t[0]
    for i in range(1, n):
        v = (lo[i] - k * rp[i]) / a_t[i]
        if v > low:
            low = v
        v = (hi[i] - k * rp[i]) / a_t[i]
        if v < high:
            high = v
    return low, high


@njit(cache=True)
def thrusts(t_cmd, mx, my, mz, a_t, a_x, a_y, a_z, lo, hi):
    """``(thrusts, k_rp, T_used, k_yaw)``: the rotor thrusts (an array) and the scales and
    collective :func:`mixer.desaturate` returns."""
    n = len(a_t)
    rp = np.empty(n)
    yaw = np.empty(n)
    for i in range(n):
        rp[i] = mx * a_x[i] + my * a_y[i]
        yaw[i] = mz * a_z[i]
    k_rp = 1.0
    low, high = _interval(1.0, rp, lo, hi, a_t, n)
    if low > high:
        for i in range(n):
            for j in range(n):
                d = rp[i] / a_t[i] - rp[j] / a_t[j]
                if d > 0.0:
                    k = (hi[i] / a_t[i] - lo[j] / a_t[j]) / d
                    if k < k_rp:
                        k_rp = k
        k_rp = _max(0.0, k_rp)
        low, high = _interval(k_rp, rp, lo, hi, a_t, n)
    t_used = low if t_cmd < low else high if t_cmd > high else t_cmd
    base = np.empty(n)
    for i in range(n):
        base[i] = t_used * a_t[i] + k_rp * rp[i]
    k_y = 1.0
    for i in range(n):
        y = yaw[i]
        if y > 0.0 and base[i] + y > hi[i]:
            k_y = _min(k_y, _max(0.0, (hi[i] - base[i]) / y))
        elif y < 0.0 and base[i] + y < lo[i]:
            k_y = _min(k_y, _max(0.0, (lo[i] - base[i]) / y))
    out = np.empty(n)
    for i in range(n):
        t = base[i] + k_y * yaw[i]
        t = hi[i] if t > hi[i] else lo[i] if t < lo[i] else t
        out[i] = t if t > 0.0 else 0.0
    return out, k_rp, t_used, k_y
