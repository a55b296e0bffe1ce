"""The console's parameter work, apart from the screen: metadata, fetching the list until the
vehicle has sent all of it, checking a value before it is sent, and parameter files.

**Metadata** (``ParamMeta``: unit, range, default, description) does not travel in MAVLink's
PARAM_VALUE; the console reads it from a JSON file ``{"NAME": {"unit": "s", "min": 0,
"max": 10, "default": 5, "description": "…"}, …}`` (any key may be left out), which ``mavhil
up`` writes for the companion it starts (testbed/param_meta.py). Without it a parameter has no
unit, range or default, and any finite value of its type may be sent.

**Fetching** (``ParamSync.step(model, now)`` → the requests to send now): a
PARAM_REQUEST_LIST at once and again every ``retry_s`` (2 s) while nothing answers (the
vehicle may not be up yet); once the list is known (``param_count``) and stalls for
``retry_s`` with entries missing, PARAM_REQUEST_READ of up to ``reads_per_retry`` missing
indices each ``retry_s``, until the list is whole. ``progress`` gives (have, of).

**Checking** (``check_value(text, entry, meta)`` → the float to send, or ``ValueError`` with
the reason): the text stripped must be a finite number; of an integer ``param_type`` a whole
one within the type's range; within the metadata's ``[min, max]``. A value that fails is
never sent.

**Files** are TOML ``NAME = value`` lines, the companion's own ``--params`` format
(companion/params.py): ``save_params(path, values)`` writes one atomically (a temporary file,
fsync, rename); ``read_params(path)`` reads one back as ``{name: float}``, ``ConfigError``
naming the file and the entry that is not a number.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from mavhil.errors import ConfigError

__all__ = ["ParamMeta", "load_meta", "meta_from_dict", "ParamSync", "check_value",
           "save_params", "read_params", "INT_RANGES"]

#: MAV_PARAM_TYPE of the integer types → (lo, hi)
INT_RANGES = {1: (0, 255), 2: (-128, 127), 3: (0, 65535), 4: (-32768, 32767),
              5: (0, 2 ** 32 - 1), 6: (-2 ** 31, 2 ** 31 - 1), 7: (0, 2 ** 64 - 1),
              8: (-2 ** 63, 2 ** 63 - 1)}


@dataclass(frozen=True)
class ParamMeta:
    """What PARAM_VALUE does not say about a parameter."""

    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    default: float | None = None
    description: str = ""

    def range_text(self, spec: str = "g") -> str:
        """``lo…hi``, each bound formatted by ``spec`` (the screen's column: ``.3g``)."""
        if self.lo is None and self.hi is None:
            return ""
        lo = "−∞" if self.lo is None else format(self.lo, spec)
        hi = "∞" if self.hi is None else format(self.hi, spec)
        return f"{lo}…{hi}"


def _number(v: Any, where: str, key: str) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(where, key, f"must be a finite number, got {v!r}")
    return float(v)


def meta_from_dict(data: Mapping[str, Any], where: str = "parameter metadata") -> dict[str, ParamMeta]:
    """``{name: ParamMeta}`` from the JSON object of the module docstring."""
    if not isinstance(data, Mapping):
        raise ConfigError(where, "", "must be an object of parameter names")
    out = {}
    for name, m in data.items():
        if not isinstance(m, Mapping):
            raise ConfigError(where, str(name), "must be an object")
        out[str(name)] = ParamMeta(
            unit=str(m.get("unit", "")), lo=_number(m.get("min"), where, f"{name}.min"),
            hi=_number(m.get("max"), where, f"{name}.max"),
            default=_number(m.get("default"), where, f"{name}.default"),
            description=str(m.get("description", "")))
    return out


def load_meta(path: str | os.PathLike) -> dict[str, ParamMeta]:
    """The metadata file at ``path``; ConfigError naming it when it cannot be read."""
    where = str(path)
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(where, "", f"cannot read parameter metadata: {exc}") from None
    return meta_from_dict(data, where)


class ParamSync:
    """When to ask for the parameter list, or for what is missing of it (module docstring)."""

    def __init__(self, retry_s: float = 2.0, reads_per_retry: int = 10):
        self.retry_s, self.reads_per_retry = retry_s, reads_per_retry
        self._asked: float | None = None
        self.retries = 0

    def restart(self) -> None:
        """Ask for the whole list again at the next step (the pilot pressed reload)."""
        self._asked = None
        self.retries = 0

    @staticmethod
    def progress(model) -> tuple[int, int | None]:
        """(parameters known, of how many; None before the vehicle said)."""
        return len(model.params), model.param_count

    @staticmethod
    def missing(model) -> list[int]:
        n = model.param_count
        if n is None:
            return []
        have = {p.index for p in model.params.values()}
        return [i for i in range(n) if i not in have]

    def complete(self, model) -> bool:
        return model.param_count is not None and not self.missing(model)

    def step(self, model, now: float) -> list[tuple]:
        """``("list",)`` and ``("read", index)`` requests due now."""
        if self.complete(model):
            return []
        newest = max((p.t for p in model.params.values()), default=None)
        quiet_since = max(x for x in (newest, self._asked) if x is not None) \
            if newest is not None or self._asked is not None else None
        if quiet_since is not None and now - quiet_since < self.retry_s:
            return []
        first = self._asked is None
        self._asked = now
        if not first:
            self.retries += 1
        if model.param_count is None or first:
            return [("list",)]
        return [("read", i) for i in self.missing(model)[:self.reads_per_retry]]


def check_value(text: str, param_type: int = 9, meta: ParamMeta | None = None) -> float:
    """The value ``text`` asks for, or ValueError saying why it may not be sent."""
    t = text.strip()
    if not t:
        raise ValueError("no value")
    try:
        v = float(t)
    except ValueError:
        raise ValueError(f"not a number: {t!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{t} is not a finite number")
    ints = INT_RANGES.get(param_type)
    if ints is not None:
        if v != int(v):
            raise ValueError(f"{t}: this parameter takes whole numbers")
        if not ints[0] <= v <= ints[1]:
            raise ValueError(f"{t} outside its type's {ints[0]}…{ints[1]}")
    if meta is not None:
        if meta.lo is not None and v < meta.lo or meta.hi is not None and v > meta.hi:
            raise ValueError(f"{t} outside {meta.range_text()}"
                             + (f" {meta.unit}" if meta.unit else ""))
    return v


def save_params(path: str | os.PathLike, values: Iterable[tuple[str, float]]) -> None:
    """Write ``NAME = value`` lines to ``path`` atomically; OSError when it cannot."""
    path = Path(path)
    body = "# mavhil parameters, saved by the pilot console\n" + "".join(
        f"{name} = {value!r}\n" for name, value in values)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(body)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def read_params(path: str | os.PathLike) -> dict[str, float]:
    """``{name: value}`` from a parameter file; ConfigError naming the file and entry."""
    where = str(path)
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(where, "", f"cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(where, "toml", str(exc)) from None
    out = {}
    for name, value in data.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ConfigError(where, name, f"must be a finite number, got {value!r}")
        out[name] = float(value)
    return out
