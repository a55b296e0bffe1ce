"""The fused flight loop compiled to machine code (numba), cached on disk: the same numbers.

``sitl/dynamics.py`` generates the plant's fused flight loop (``make_flight``) as straight-line
Python; at 1 kHz it was a fifth of a closed-loop frame (bench/frame.py: ~150 µs of 20 steps).
:func:`compile_flight` compiles that same source with numba (``nopython``, no fastmath:
IEEE double arithmetic in the source's order, no contraction into FMAs, no reassociation), so
the compiled loop gives the Python loop's results bit for bit
(tests/sitl/test_flight_paths.py flies both). Two names the source calls are given to it as
compiled functions with the same results as the Python ones:

- ``hypot(w, x, y, z)``: CPython's ``math.hypot`` (``vector_norm`` in Modules/mathmodule.c
  since 3.10: scaling to [0.5, 1) by a power of two, error-free squares (Dekker's product,
  exact as an FMA's), compensated sums, one differential correction of the square root);
- ``segment(soc)``: the battery's piecewise-linear open-circuit curve (sitl/battery.py), its
  pieces read from ``Battery.segment`` and written as literals; checked against it at every
  breakpoint and between, or nothing is compiled.

The source's numbers (the airframe's coefficients, the step, the wind: ``make_flight`` writes
them as literals) become a tuple argument ``K`` (``K[i]`` holds the literal's exact double), so
one compiled loop serves every airframe of the same shape: a sweep over mass, inertia, motor
lag or wind speed compiles once, not once per point. The generated module is written once to a
cache folder named by the hash of its source (``$MAVHIL_CACHE_DIR``, else
``$XDG_CACHE_HOME/mavhil``, else ``~/.cache/mavhil``), and numba caches its machine code
beside it (``cache=True``), so only the first plant of a shape ever compiles (seconds); later
ones load it (a fraction of a second). Without numba, with
``MAVHIL_JIT=0``, or if anything here fails (no writable cache, a compile error), the caller
keeps the Python loop: the flight is the same, only slower. numba is imported only here, when
a plant builds its loop, never by ``mavhil sitl --help`` or the companion.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Callable

from mavhil.jit import jit_enabled

__all__ = ["compile_flight", "jit_enabled", "cache_dir", "HYPOT_SOURCE"]

#: CPython's math.hypot for four finite or infinite arguments, as numba compiles it
HYPOT_SOURCE = '''
DBL_MIN = 2.2250738585072014e-308
SPLIT = 134217729.0  # 2**27 + 1: Veltkamp's split for Dekker's exact product


@njit(cache=True)
def two_prod(x, y):
    p = x * y
    t = SPLIT * x
    xh = t - (t - x)
    xl = x - xh
    t = SPLIT * y
    yh = t - (t - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


@njit(cache=True)
def hypot(a, b, c, d):
    a = abs(a)
    b = abs(b)
    c = abs(c)
    d = abs(d)
    mx = 0.0
    if a > mx:
        mx = a
    if b > mx:
        mx = b
    if c > mx:
        mx = c
    if d > mx:
        mx = d
    if mx == inf:
        return mx
    if a != a or b != b or c != c or d != d:
        return nan
    if mx == 0.0:
        return mx
    factor = 1.0
    e = frexp(mx)[1]
    if e < -1023:
        a /= DBL_MIN
        b /= DBL_MIN
        c /= DBL_MIN
        d /= DBL_MIN
        mx /= DBL_MIN
        factor = DBL_MIN
        e = frexp(mx)[1]
    scale = ldexp(1.0, -e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for x in (a, b, c, d):
        x *= scale
        hi, lo = two_prod(x, x)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = two_prod(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return factor * (h / scale)
'''


#: a float literal as repr writes one (never part of a name: r00, av1x, q0S)
_FLOAT = re.compile(r"(?<![\w.])(?:\d+\.\d*(?:e[-+]?\d+)?|\d+e[-+]?\d+)")


def templated(source: str) -> tuple[str, tuple[float, ...]]:
    """``source`` with each float literal replaced by ``K[i]`` and ``K`` appended to the
    parameters of its function ``run``, and the literals' values (exact: repr round-trips)."""
    values: list[float] = []

    def constant(m: re.Match) -> str:
        values.append(float(m.group(0)))
        return f"K[{len(values) - 1}]"

    head, sep, body = source.partition("):\n")
    return head + ", K" + sep + _FLOAT.sub(constant, body), tuple(values)


def cache_dir() -> Path:
    """Where the compiled loops are kept (see the module docstring)."""
    explicit = os.environ.get("MAVHIL_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mavhil"


def segment_source(segment: Callable[[float], tuple]) -> str | None:
    """``segment(soc)`` as numba source: its pieces over [0, 1) walked from 0, the flat ends
    below 0 and from 1; None when the table does not reproduce ``segment`` exactly."""
    pieces = []
    soc = 0.0
    for _ in range(1000):
        piece = tuple(float(v) for v in segment(soc))
        lo, hi = piece[0], piece[1]
        if not lo <= soc < hi:
            return None
        pieces.append(piece)
        if hi >= 1.0:
            break
        soc = hi
    else:
        return None
    below, top = tuple(map(float, segment(-1.0))), tuple(map(float, segment(1.0)))
    lines = ["@njit(cache=True)", "def segment(soc):",
             f"    if soc >= 1.0:\n        return {top!r}",
             f"    if soc < 0.0:\n        return {below!r}"]
    for piece in pieces[:-1]:
        lines.append(f"    if soc < {piece[1]!r}:\n        return {piece!r}")
    lines.append(f"    return {pieces[-1]!r}")
    source = "\n".join(lines) + "\n"
    # the table must give what segment gives: at every breakpoint, just below it, between
    probes = [-1.0, 1.0, 2.0]
    for lo, hi, _, _ in pieces:
        probes += [lo, hi, math.nextafter(hi, -math.inf), 0.5 * (lo + min(hi, 1.0))]
    namespace = {"inf": math.inf, "njit": lambda **kw: (lambda f: f)}
    exec(compile(source, "<segment table>", "exec"), namespace)
    table = namespace["segment"]
    for p in probes:
        if tuple(map(float, segment(p))) != table(p):
            return None
    return source


def compile_flight(source: str, segment: Callable | None, n_rotors: int) -> Callable | None:
    """The fused loop ``source`` (its function ``run``) compiled, or None (see the module
    docstring: then the caller keeps the Python loop). The compiled function takes the
    Python loop's arguments (``omega`` and ``base`` sequences of floats). It is
    compiled (or loaded from the cache) here, by one step of a hovering vehicle, so that the
    first frame of a flight does not wait for it."""
    if not jit_enabled() or segment is None:
        return None
    try:
        compiled, constants = _compiled(source, segment, n_rotors)
    except Exception:  # no numba, no cache folder, a numba that cannot compile it, a battery
        return None    # curve the table cannot hold: the Python loop

    def run(n, y, omega, base, soc, v, lo, hi, oa, ob):
        # tuples, not the plant's lists (numba would reflect a list back, each call)
        return compiled(n, y, tuple(omega), tuple(base), soc, v, lo, hi, oa, ob, constants)

    run.source = source
    run.compiled = compiled
    return run


def _compiled(source: str, segment: Callable, n_rotors: int):
    """(the compiled ``run``, its constants ``K``), compiled or loaded and called once;
    raises where it cannot be (compile_flight then keeps the Python loop)."""
    import numba  # noqa: F401  (here only: a plant that compiles)
    table = segment_source(segment)
    if table is None:
        raise ValueError("the battery curve is not a table of pieces")
    shape, constants = templated(source)
    module_source = ('"""mavhil: a fused flight loop, compiled (sitl/jit.py). Generated: do not'
                     ' edit."""\n'
                     "from math import frexp, inf, ldexp, nan, sqrt\n\n"
                     "from numba import njit\n" + HYPOT_SOURCE + "\n\n" + table + "\n\n"
                     + "@njit(cache=True)\n" + shape)
    digest = hashlib.sha256(module_source.encode()).hexdigest()[:20]
    path = _written(cache_dir(), f"flight_{digest}.py", module_source)
    spec = importlib.util.spec_from_file_location(f"mavhil_flight_{digest}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    compiled = module.run
    lo, hi, oa, ob = segment(1.0)
    rotors = (0.0,) * n_rotors
    compiled(1, (0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), rotors,
             rotors, 1.0, float(oa), float(lo), float(hi), float(oa), float(ob), constants)
    return compiled, constants


def _written(folder: Path, name: str, text: str) -> Path:
    """``folder/name`` holding ``text``: written once (atomically: a concurrent writer of the
    same content leaves the same file), never rewritten, so numba's cache, stamped with the
    file's time, stays valid."""
    path = folder / name
    if path.exists() and path.read_text() == text:
        return path
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".flight-", suffix=".py")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)  # as any other module (mkstemp makes it private)
        if path.exists() and path.read_text() == text:
            os.unlink(tmp)
        else:
            os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
