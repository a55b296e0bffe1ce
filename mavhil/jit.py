"""Whether the compiled paths are on: ``MAVHIL_JIT`` (default on; 0, off, false or no: off).

The plant's fused flight loop (sitl/jit.py), the EKFs' covariance kernels and the attitude
EKF's blocks (companion/estimators/kalman_jit.py), the delay compensators' loops
(companion/estimators/delay_kernels.py) and the mixer's desaturation
(companion/allocation/mixer_kernels.py) are compiled by numba when this is on and numba is
there; off, each keeps its Python path (the same equations; only slower).
"""

from __future__ import annotations

import os
from typing import Callable, TypeVar

__all__ = ["jit_enabled", "load_once"]

T = TypeVar("T")
_LOADED: dict[str, object] = {}


def jit_enabled() -> bool:
    """False when ``MAVHIL_JIT`` is 0 (or off/false/no): the Python paths are kept."""
    return os.environ.get("MAVHIL_JIT", "1").strip().lower() not in ("0", "off", "false", "no")


def load_once(name: str, load: Callable[[], T]) -> T | None:
    """``load()`` (which imports numba and the kernels, and warms them up), run once per
    process under ``name``; its result, or None for good: the JIT off, no numba, or any
    failure (no writable cache, a numba that cannot compile them). The callers keep their
    Python paths on None."""
    if name not in _LOADED:
        result = None
        if jit_enabled():
            try:
                result = load()
            except Exception:  # no numba, no cache, a numba that cannot compile these
                result = None
        _LOADED[name] = result
    return _LOADED[name]  # type: ignore[return-value]
