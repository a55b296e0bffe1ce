"""Helpers for the sensor tests: Truth snapshots built by hand, no plant needed."""

from __future__ import annotations

import dataclasses

from mavhil.airframe import G
from mavhil.geometry import quat_rotate_inv
from sitl.state import Truth


def make_truth(t: float = 0.0, *, p_w=(0.0, 0.0, -1.0), v_w=(0.0, 0.0, 0.0),
               a_w=(0.0, 0.0, 0.0), q_wb=(1.0, 0.0, 0.0, 0.0), omega_b=(0.0, 0.0, 0.0),
               rotor_speeds=(600.0,) * 4, **kw) -> Truth:
    """A Truth whose specific force is consistent with its acceleration: f_b = R(q)ᵀ(a_w − g)."""
    f_b = quat_rotate_inv(q_wb, (a_w[0], a_w[1], a_w[2] - G))
    fields = dict(t=t, p_w=p_w, v_w=v_w, a_w=a_w, q_wb=q_wb, omega_b=omega_b, f_b=f_b,
                  rotor_speeds=tuple(rotor_speeds), tilts=(0.0,) * len(rotor_speeds),
                  battery_voltage=11.5, battery_current=12.0, battery_soc=0.8, on_ground=False)
    fields.update(kw)
    return Truth(**fields)


def run_frames(suite, truth: Truth, frames: int, steps: int = 20, dt: float = 0.001,
               t0: float = 0.0, update=None):
    """Feed ``steps`` physics steps of ``truth`` per frame and collect ``frames`` SensorFrames.
    ``update(truth, t)`` may return a new Truth for frame time t."""
    out = []
    for k in range(frames):
        t = t0 + (k + 1) * steps * dt
        tr = update(truth, t) if update else dataclasses.replace(truth, t=t)
        for _ in range(steps):
            suite.accumulate(tr.omega_b, tr.f_b, tr.rotor_speeds)
        out.append(suite.sample(tr))
    return out
