"""The companion's parameters: every gain and limit, by a MAVLink name of at most 16 characters.

A parameter is a float field of one of the gains/config dataclasses the flight stack holds; it
is named ``PREFIX_FIELD`` (upper case, the words of :data:`ABBREVIATIONS` shortened, so
``FS_VEHICLE_TIMEOUT_S`` is ``FS_VEH_TMO_S``; a name still over 16 characters is an error,
never cut) and set by rebuilding that dataclass with
``dataclasses.replace`` and handing it back to its owner, so a law never sees a half-updated
gain set.

Types: every parameter is a float on the wire, MAVLink ``MAV_PARAM_TYPE_REAL32`` (its declared
type, :attr:`Param.type`); a field annotated other than ``float`` (or a tuple of floats) is not
a parameter. A PARAM_SET of another type is refused (companion/ground/parameters.py).

Ranges, from each field's ``dataclasses.field(metadata=...)`` (:data:`RANGE_KEYS`):

========  =========================================================================================
lo, hi    the value must be within [lo, hi]
rel       ``(a, b)``: within [a·d, b·d], d the field's value when the table is built (the
          airframe's tuned default: most gains scale with its inertia or mass, so a range of
          multiples holds for every airframe); d must be > 0
of        with ``rel``: d is the default of this other field of the same dataclass (an optional
          integral gain, 0 by default, bounded by a multiple of its loop's proportional gain);
          for a tuple field, element by element
========  =========================================================================================

Both kinds may be given; the range is then where they overlap. Ranges are inclusive, so a gain
that must be > 0 says so with a positive lower bound (``rel=(0.05, 20.0)``: 0 is refused, and
so is a 20th of the default, where the loop has all but stopped). The range is finite, or the
table refuses the field (a programming error, at start-up); a value the code set outside it
(a test's short timeout) widens it to hold that value. A field with no range at all (a
plug-in law that declares none) gets the legacy [0, 1e4], widened to hold its default;
:attr:`Param.range` says which. Values outside the range, or not finite,
are refused and nothing changes; a value within float32 rounding of a bound (a value that went
out in a PARAM_VALUE and comes back) is taken as the bound.

The file the parameters are saved in is companion/param_file.py's.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass
from typing import Any, Callable

from mavhil import wire

__all__ = ["Param", "ParamTable", "ParamError", "ABBREVIATIONS", "RANGE_KEYS", "REAL32",
           "param_name", "stack_params"]

#: words shortened in every parameter name (MAVLink allows 16 characters)
ABBREVIATIONS = {"AFTER": "AFT", "ALTITUDE": "ALT", "BATTERY": "BAT", "CLIMB": "CLB",
                 "HEADING": "HDG", "LAND": "LND", "MARGIN": "MRG", "RANGE": "RNG",
                 "THRUST": "THR", "TIMEOUT": "TMO", "VEHICLE": "VEH"}
#: the metadata keys that give a parameter's range (the module docstring)
RANGE_KEYS = frozenset({"lo", "hi", "rel", "of"})
REAL32 = wire.M.MAV_PARAM_TYPE_REAL32
#: the range of a field that declares none (a plug-in's), widened to hold its default
LEGACY_RANGE = (0.0, 1e4)
_F32_EPS = 2.0 ** -23  # float32's relative rounding step


def param_name(prefix: str, field: str) -> str:
    """``PREFIX_FIELD`` in upper case with :data:`ABBREVIATIONS` applied word by word."""
    words = f"{prefix}_{field}".upper().split("_")
    return "_".join(ABBREVIATIONS.get(w, w) for w in words)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class ParamError(ValueError):
    """A value refused for a parameter (nothing changed): ``name`` and ``problem``."""

    def __init__(self, name: str, problem: str, value: float | None = None):
        self.name, self.problem = name, problem
        said = name if value is None else f"{name}={value:g}"
        super().__init__(f"{said} {problem}")
        self._value = value

    def __reduce__(self):  # pickled whole, as mavhil.errors.ConfigError
        return type(self), (self.name, self.problem, self._value)


@dataclass
class Param:
    name: str
    get: Callable[[], float]
    set: Callable[[float], None]
    lo: float
    hi: float
    type: int = REAL32  # MAV_PARAM_TYPE
    #: "declared": from the field's metadata; "widened": that, stretched to hold a value the
    #: code set outside it; "legacy": the field declares none (LEGACY_RANGE, widened)
    range: str = "declared"

    def check(self, value: float) -> float:
        """``value`` as it would be set (a bound for a value within float32 rounding of it);
        ParamError when refused."""
        if not _is_number(value) or not math.isfinite(value):
            raise ParamError(self.name, "not finite")
        lo, hi = self.lo, self.hi
        if lo <= value <= hi:
            return float(value)
        if lo - abs(lo) * _F32_EPS <= value <= hi + abs(hi) * _F32_EPS:
            return float(min(hi, max(lo, value)))
        raise ParamError(self.name, f"outside [{lo:.4g}, {hi:.4g}]", value)


def _hints(cls) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # a plug-in's unresolvable annotations: judged by value instead
        return {}


def _is_float_hint(hint) -> bool:
    if hint is float:
        return True
    if typing.get_origin(hint) is tuple:
        return all(a is float or a is Ellipsis for a in typing.get_args(hint))
    return False


def _range(meta, default: float, ref: float, where: str) -> tuple[float, float, str]:
    """``(lo, hi, how)`` of a field from its metadata (the module docstring; ``how`` as
    :attr:`Param.range`); ``ref`` the default ``rel`` multiplies."""
    if not set(meta) & {"lo", "hi", "rel"}:
        lo, hi = LEGACY_RANGE
        return min(lo, default), max(hi, default), "legacy"
    lo, hi = meta.get("lo", -math.inf), meta.get("hi", math.inf)
    if "rel" in meta:
        a, b = meta["rel"]
        if not ref > 0.0:
            raise ValueError(f"{where}: a range relative to its default needs a default > 0, "
                             f"got {ref!r}")
        lo, hi = max(lo, a * ref), min(hi, b * ref)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"{where}: range [{lo:g}, {hi:g}] is not a finite interval")
    if not lo <= default <= hi:  # set so in code (a test's short timeout): trusted
        return float(min(lo, default)), float(max(hi, default)), "widened"
    return float(lo), float(hi), "declared"


class ParamTable:
    def __init__(self) -> None:
        self.params: dict[str, Param] = {}

    def add(self, name: str, get, set_, lo: float, hi: float, how: str = "declared") -> None:
        if len(name) > 16:
            raise ValueError(f"parameter name {name!r} is longer than 16 characters")
        if name in self.params:
            raise ValueError(f"parameter {name!r} defined twice")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"parameter {name!r}: range [{lo}, {hi}] is not a finite interval")
        self.params[name] = Param(name, get, set_, lo, hi, REAL32, how)

    def add_dataclass(self, prefix: str, get_obj, set_obj, skip: tuple[str, ...] = ()) -> None:
        """One parameter per float field of the dataclass ``get_obj()`` returns, and per
        element of a tuple of floats (``_X``/``_Y``/``_Z`` for three, else ``_1``…``_n``:
        BacksteppingGains.c_att gives BS_C_ATT_1…6); a nested dataclass adds its own.
        Fields in ``skip`` or with ``metadata={"param": False}`` (the model, not gains) are
        left out, and so are fields whose value is not finite (an unbounded limit). Each
        range comes from the field's metadata (the module docstring)."""
        obj = get_obj()
        hints = _hints(type(obj))
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if f.name in skip or f.metadata.get("param") is False:
                continue
            hint = hints.get(f.name)
            if dataclasses.is_dataclass(value):  # nested gains, e.g. PidGains.roll: PID_ROLL_KP

                def get_inner(n=f.name):
                    return getattr(get_obj(), n)

                def set_inner(v, n=f.name):
                    set_obj(dataclasses.replace(get_obj(), **{n: v}))

                self.add_dataclass(f"{prefix}_{f.name}", get_inner, set_inner, skip)
            elif hint is not None and not _is_float_hint(hint):
                continue  # an int, bool or string setting: not a REAL32 parameter
            elif _is_number(value):
                self._add_field(prefix, f, obj, get_obj, set_obj)
            elif isinstance(value, tuple) and value and all(map(_is_number, value)):
                self._add_elements(prefix, f, obj, get_obj, set_obj)

    def _add_field(self, prefix, f, obj, get_obj, set_obj) -> None:
        value = getattr(obj, f.name)
        if not math.isfinite(value):
            return
        ref = getattr(obj, f.metadata["of"]) if "of" in f.metadata else value
        name = param_name(prefix, f.name)
        lo, hi, how = _range(f.metadata, value, ref, name)

        def setter(v):
            set_obj(dataclasses.replace(get_obj(), **{f.name: v}))

        self.add(name, lambda: float(getattr(get_obj(), f.name)), setter, lo, hi, how)

    def _add_elements(self, prefix, f, obj, get_obj, set_obj) -> None:
        values = getattr(obj, f.name)
        refs = getattr(obj, f.metadata["of"]) if "of" in f.metadata else values
        suffixes = "XYZ" if len(values) == 3 else [str(i + 1) for i in range(len(values))]
        for i, (suffix, value) in enumerate(zip(suffixes, values)):
            if not math.isfinite(value):
                continue
            name = param_name(prefix, f"{f.name}_{suffix}")
            lo, hi, how = _range(f.metadata, value, refs[i], name)

            def getter(i=i):
                return float(getattr(get_obj(), f.name)[i])

            def setter(v, i=i):
                old = getattr(get_obj(), f.name)
                set_obj(dataclasses.replace(get_obj(), **{f.name: old[:i] + (v,) + old[i + 1:]}))

            self.add(name, getter, setter, lo, hi, how)

    def names(self) -> list[str]:
        return list(self.params)

    def index(self, name: str) -> int:
        return self.names().index(name)

    def get(self, name: str) -> float:
        return self.params[name].get()

    def check(self, name: str, value: float) -> float:
        """The value ``set`` would put in force; ParamError when it would refuse it."""
        p = self.params.get(name)
        if p is None:
            raise ParamError(name, "is no parameter")
        return p.check(value)

    def set(self, name: str, value: float) -> float:
        """Set and return the value now in force; ParamError (nothing changed) when refused,
        or when its owner refuses the new gains (a law whose ``set_gains`` raises)."""
        value = self.check(name, value)
        p = self.params[name]
        old = p.get()
        try:
            p.set(value)
        except Exception as exc:  # a plug-in's set_gains: never raises into the flight loop
            try:
                p.set(old)
            except Exception:
                pass
            raise ParamError(name, f"refused by its owner ({type(exc).__name__})", value) \
                from None
        return p.get()

    def dump(self) -> dict[str, float]:
        """Every parameter's value now, in table order."""
        return {n: self.get(n) for n in self.names()}


def stack_params(stack, supervisor) -> ParamTable:
    """Every gain and limit of a flight stack and its supervisor: the attitude law's (under the
    prefix it declares, companion/api.py), altitude ``ALT``, pilot ``PLT``, position ``POS``,
    failsafes ``FS``, the stack's config ``FLT`` (the tri-rotor's stack has only the law and
    its config). New gains go to their owner's ``set_gains``, which keeps its state: a
    PARAM_SET in flight does not reset an integrator."""
    table = ParamTable()

    def owned(name):  # the gains of stack.<name>, set through its set_gains
        return (lambda: getattr(stack, name).gains,
                lambda gains: getattr(stack, name).set_gains(gains))

    def assigned(owner, attr):  # a config the owner reads afresh each frame
        return (lambda: getattr(owner, attr), lambda value: setattr(owner, attr, value))

    # the law's model (mass, inertia) is the airframe's, not a gain
    table.add_dataclass(stack.law.param_prefix, *owned("law"), skip=("mass", "inertia"))
    if hasattr(stack, "alt_ctl"):  # the multirotor stack's outer loops
        table.add_dataclass("ALT", *owned("alt_ctl"), skip=("mass",))
        table.add_dataclass("PLT", *assigned(stack.pilot, "gains"))
        table.add_dataclass("POS", *owned("position"), skip=("mass",))
    table.add_dataclass("FS", *assigned(supervisor, "config"))
    # the multirotor stack builds parts from its config (the motor lead): set through set_config
    flt = (lambda: stack.config, stack.set_config) if hasattr(stack, "set_config") else \
        assigned(stack, "config")
    table.add_dataclass("FLT", *flt)
    return table
