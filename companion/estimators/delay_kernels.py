"""The delay compensators' prediction loops as numba compiles them: the same numbers, ~8× cheaper.

Imported only through :func:`companion.estimators.delay.compiled_delay` (it imports numba),
when a flight stack first predicts. Each runs before the frame's setpoint goes out, so its
time is loop latency (bench/closed_loop.py, ``companion_answer_us_p50``): the attitude's loop
(delay.py) took about 17 µs and the vertical one (vertical_delay.py) 7 µs in plain floats,
nearly all of it the interpreter's.

- :func:`attitude` is :meth:`DelayCompensator.predict`'s substep loop: the moment through the
  motors' lag ``M ← M + a (M_cmd − M)``, Euler's equations ``J ω̇ = M − ω × Jω``, the attitude
  turned by the midpoint rate ``q ← q ⊗ exp(ω_mid h)``, ``ω ← ω + h ω̇``;
- :func:`vertical` is :meth:`VerticalPredictor.predict`'s: ``T ← T + a (T_cmd − T)``,
  ``ḧ = a_up + (T − T₀) K_tilt/m``, ``h ← h + (ḣ + ḧ h/2) h``, ``ḣ ← ḣ + ḧ h``.

The command in effect at ``τ`` is the newest whose answered time ``t_i`` has ``t_i + L ≤ τ``
(``bisect_right`` on the answered times, then walked forward as τ grows), as in the Python
loops. Compiled in ``nopython`` mode without fastmath: IEEE double arithmetic in the source's
order, no contraction into FMAs; ``math.sin``, ``cos`` and ``sqrt`` are the C library's, as
CPython's are. So each gives its Python loop's results bit for bit
(tests/estimators/test_delay_kernels.py holds them to equality on random histories), and a
flight is the same with or without numba. ``cache=True``: compiled once per machine.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["attitude", "vertical"]


@njit(cache=True)
def _bisect_right(times, lo, hi, x):
    """The first index ``i`` of ``lo ≤ i < hi`` with ``times[i] > x`` (``hi`` if none)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if x < times[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def attitude(times, moments, lo, hi, t, latency, n, h, a, given, mx, my, mz, wx, wy, wz,
             qw, qx, qy, qz, ixx, iyy, izz):
    """``(qw, qx, qy, qz, wx, wy, wz)`` after ``n`` substeps of ``h`` from ``t``, with the
    commands ``lo ≤ i < hi`` of the history; the quaternion not yet normalised. ``given``:
    ``(mx, my, mz)`` is the moment acting at ``t``; else it is the command in effect at
    ``t − L``."""
    last = hi - 1
    if not given:
        j = _bisect_right(times, lo, hi, t - latency) - 1
        if j >= lo:
            mx, my, mz = moments[j, 0], moments[j, 1], moments[j, 2]
        else:
            mx, my, mz = 0.0, 0.0, 0.0
    i = _bisect_right(times, lo, hi, t + 0.5 * h - latency) - 1
    if i >= lo:
        cx, cy, cz = moments[i, 0], moments[i, 1], moments[i, 2]
    else:
        cx, cy, cz = 0.0, 0.0, 0.0
    half_h = 0.5 * h
    for _ in range(n):
        tau = t + 0.5 * h - latency
        if i < last and times[i + 1] <= tau:
            while i < last and times[i + 1] <= tau:
                i += 1
            cx, cy, cz = moments[i, 0], moments[i, 1], moments[i, 2]
        mx += a * (cx - mx)
        my += a * (cy - my)
        mz += a * (cz - mz)
        dwx = (mx - (iyy - izz) * wy * wz) / ixx
        dwy = (my - (izz - ixx) * wz * wx) / iyy
        dwz = (mz - (ixx - iyy) * wx * wy) / izz
        rx = (wx + half_h * dwx) * h
        ry = (wy + half_h * dwy) * h
        rz = (wz + half_h * dwz) * h
        angle = math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle < 1e-8:  # geometry.quat_exp's series, normalised as quat_normalize does
            k = 0.5 - angle * angle / 48.0
            ew, ex, ey, ez = 1.0 - angle * angle / 8.0, k * rx, k * ry, k * rz
            ne = math.sqrt(ew * ew + ex * ex + ey * ey + ez * ez)
            ew, ex, ey, ez = ew / ne, ex / ne, ey / ne, ez / ne
        else:
            k = math.sin(0.5 * angle) / angle
            ew, ex, ey, ez = math.cos(0.5 * angle), k * rx, k * ry, k * rz
        qw, qx, qy, qz = (qw * ew - qx * ex - qy * ey - qz * ez,
                          qw * ex + qx * ew + qy * ez - qz * ey,
                          qw * ey - qx * ez + qy * ew + qz * ex,
                          qw * ez + qx * ey - qy * ex + qz * ew)
        wx, wy, wz = wx + h * dwx, wy + h * dwy, wz + h * dwz
        t += h
    return qw, qx, qy, qz, wx, wy, wz


@njit(cache=True)
def vertical(times, thrusts, lo, hi, t, latency, n, h, a, given, thrust_now, gain, a_up, alt,
             climb):
    """``(altitude, climb_rate)`` after ``n`` substeps of ``h`` from ``t``, with the
    commands ``lo ≤ i < hi`` (``thrusts[i, 0]`` is command i's thrust). ``given``:
    ``thrust_now`` is the thrust acting at ``t``; else the command in effect at ``t − L``
    (the oldest, before any)."""
    last = hi - 1
    if given:
        t0 = thrust_now
    else:
        j = _bisect_right(times, lo, hi, t - latency) - 1
        t0 = thrusts[j, 0] if j >= lo else thrusts[lo, 0]
    thrust = t0
    i = _bisect_right(times, lo, hi, t + 0.5 * h - latency) - 1
    cmd = thrusts[i, 0] if i >= lo else t0
    tau = t + 0.5 * h - latency
    for _ in range(n):
        if i < last and times[i + 1] <= tau:
            while i < last and times[i + 1] <= tau:
                i += 1
            cmd = thrusts[i, 0]
        thrust += a * (cmd - thrust)
        acc = a_up + (thrust - t0) * gain
        alt += (climb + 0.5 * h * acc) * h
        climb += acc * h
        tau += h
    return alt, climb
