"""Whether the compiled paths are on: ``MAVHIL_JIT`` (default on; 0, off, false or no: off).

The plant's fused flight loop (sitl/jit.py) and the EKFs' covariance kernels
(companion/estimators/kalman_jit.py) are compiled by numba when this is on and numba is there;
off, each keeps its Python path (the same equations; only slower).
"""

from __future__ import annotations

import os

__all__ = ["jit_enabled"]


def jit_enabled() -> bool:
    """False when ``MAVHIL_JIT`` is 0 (or off/false/no): the Python paths are kept."""
    return os.environ.get("MAVHIL_JIT", "1").strip().lower() not in ("0", "off", "false", "no")
