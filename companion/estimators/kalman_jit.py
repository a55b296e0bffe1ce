"""The compiled EKF kernels (kalman_kernels.py), loaded when an EKF is built, or None.

:func:`kernels` imports numba and the kernels the first time an EKF is built (compiled on a
machine's first run, then loaded from numba's cache) and calls each once, so a companion's
first frame does not wait for them; numba is imported here and nowhere else in the companion
(``mavhil companion --help`` and ``import companion.node`` never load it). ``MAVHIL_JIT=0``,
no numba, or any failure to compile gives None, and the EKFs keep their numpy arithmetic
(ekf_attitude.py): the same equations, different rounding.
"""

from __future__ import annotations

import numpy as np

from mavhil.jit import load_once

__all__ = ["kernels"]


def kernels() -> dict | None:
    """``{"fuse", "attitude_fuse", "propagate_attitude", "project_unit"}`` compiled and
    warmed up (loaded from numba's cache after the first time), or None: no numba,
    ``MAVHIL_JIT=0``, or a failure."""
    return load_once("kalman", _compile)


def _compile() -> dict:
    from companion.estimators import kalman_kernels as k  # imports numba
    out = {"fuse": k.fuse, "attitude_fuse": k.attitude_fuse,
           "propagate_attitude": k.propagate_attitude, "project_unit": k.project_unit}
    P = np.eye(7)
    out["fuse"](np.zeros(7), P.copy(), np.eye(3, 7), np.eye(3), np.zeros(3),
                np.array([3], dtype=np.int64), np.array([1.0]), np.array([False]),
                np.zeros(1, dtype=np.bool_))
    out["attitude_fuse"](np.array([1.0, 0, 0, 0, 0, 0, 0]), P.copy(), True, 0.0, 0.0, -1.0,
                         0.0, 0.0, -1.0, 1e-4, 11.3, True, 0.0, 1e-2, 3.8,
                         np.zeros(2, dtype=np.bool_))
    out["propagate_attitude"](P, np.eye(7), 1e-6, 1e-8)
    out["project_unit"](P, 1.0, 0.0, 0.0, 0.0, 1.0)
    return out
