"""Emulated on-board AHRS output (the ATTITUDE_QUATERNION stream): truth, corrupted by a small
rotation that holds a slowly wandering bias and white noise, and delayed by whole frames.

    q̃_wb(t) = q_wb(t − d) ⊗ exp(b(t − d) + σ_q z),    ω̃_b(t) = ω_b(t − d) + σ_ω z
    b_{k+1} = a b_k + σ_b √(1 − a²) z,  a = e^(−Δt/τ_b)      (Gauss–Markov, stationary σ_b)

exp is the rotation-vector exponential (mavhil.geometry.quat_exp), so the error is a body-
frame rotation of |b + σ_q z| radians; d = ``delay_frames`` radio frames. The sample is
stamped with the time it is output (t), not the time of the attitude it holds: an AHRS's lag
is hidden in its output, as a real filter's is. Until d frames have passed there is no output
(None).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from mavhil.geometry import quat_exp, quat_mul
from mavhil.measurements import AttitudeSample
from sitl.sensors.config import AhrsConfig

__all__ = ["Ahrs"]


class Ahrs:
    """AHRS emulator; ``update`` once per frame needs 9 standard normals (3 noise, 3 bias
    drive, 3 rate noise)."""

    draws = 9

    def __init__(self, config: AhrsConfig, rng: np.random.Generator):
        self.config = config
        s = config.bias_sigma
        z0 = rng.standard_normal(3).tolist()  # drawn whatever σ (sitl/sensors/suite.py)
        self.bias = [s * z0[0], s * z0[1], s * z0[2]]  # rad, rotation vector, body
        self._buffer: deque[tuple[tuple[float, ...], tuple[float, ...]]] = deque(maxlen=config.delay_frames + 1)
        self._t_last: float | None = None

    def update(self, t: float, q_wb: Sequence[float], omega_b: Sequence[float],
               z: Sequence[float]) -> AttitudeSample | None:
        c = self.config
        dt = t - self._t_last if self._t_last is not None else 0.0
        self._t_last = t
        b = self.bias
        if dt > 0.0 and c.bias_sigma > 0.0:
            a = math.exp(-dt / c.bias_tau)
            g = c.bias_sigma * math.sqrt(1.0 - a * a)
            b[0] = a * b[0] + g * z[3]
            b[1] = a * b[1] + g * z[4]
            b[2] = a * b[2] + g * z[5]
        s, so = c.noise, c.omega_noise
        err = quat_exp((b[0] + s * z[0], b[1] + s * z[1], b[2] + s * z[2]))
        buf = self._buffer
        buf.append((quat_mul(q_wb, err),
                    (omega_b[0] + so * z[6], omega_b[1] + so * z[7], omega_b[2] + so * z[8])))
        if len(buf) < buf.maxlen:
            return None
        q, w = buf[0]
        return AttitudeSample(t=t, q_wb=q, omega_b=w)
