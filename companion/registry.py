"""Control laws and estimators by name: bundled, a ``module:factory`` path, or an entry point.

Every place that takes ``--controller`` / ``--estimator`` (``mavhil companion``, ``up``, ``fly``,
``latency``, a scenario's ``[companion]``) resolves the name here, in this order:

1. a bundled name (the tables below; a tilting airframe has its own pose laws);
2. an installed entry point of that name in the group ``mavhil.controllers`` /
   ``mavhil.estimators``;
3. ``package.module:factory`` (``factory`` may be a dotted attribute path).

A controller factory is ``factory(airframe) -> law``, an estimator factory
``factory(airframe, mag_w) -> estimator`` (companion/api.py says what each must provide). The
law is checked for what the host needs (``update``, ``reset``, ``set_gains``, ``gains``, a
``param_prefix``) and for its kind: a tilting airframe flies a pose law (``kind = "pose"``),
any other an attitude law. Anything wrong is a :class:`~mavhil.errors.ConfigError` naming the
source (a file, a flag) and the field, never a traceback.

The bundled laws' gains were found offline by a grid search (``scipy.optimize.brute``, ``python
bench/control.py --tune LAW``) on the π/4 recovery of quad-1250 with the plant, noise on, the
50 Hz link and 40 ms delay (compensated, plus the AHRS's 20 ms): cost = the worst time to stay
within 2° over 3 seeds × 4 tilt axes, plus the 20° roll step's overshoot above 5 %. They are
per-inertia forms, so other airframes get the same bandwidths (each factory's docstring gives
its grid and result).
"""

from __future__ import annotations

import importlib
import os
import re
import sys
from typing import TYPE_CHECKING, Any, Callable

from mavhil.errors import ConfigError

if TYPE_CHECKING:  # annotations only: the registry's names need no numpy (``--help``)
    from mavhil.airframe import Airframe

__all__ = ["ATTITUDE_LAWS", "POSE_LAWS", "ESTIMATORS", "CONTROLLER_GROUP", "ESTIMATOR_GROUP",
           "make_controller", "make_estimator", "controller_names", "estimator_names",
           "default_controller", "default_estimator", "law_kinds", "RESERVED_PREFIXES"]

CONTROLLER_GROUP = "mavhil.controllers"
ESTIMATOR_GROUP = "mavhil.estimators"

#: a multirotor's bundled attitude laws: name → factory path
ATTITUDE_LAWS = {
    "quaternion": "companion.control.tilt_pd:for_airframe",  # the testbed's tilt/yaw PD
    "pid": "companion.control.pid:for_airframe",
    "nonlinear": "companion.control.nonlinear:for_airframe",
    "backstepping": "companion.control.backstepping:attitude_for_airframe",
    "lqr": "companion.control.lqr:for_airframe",
}
#: the tilting tri-rotor's bundled pose laws
POSE_LAWS = {
    "backstepping": "companion.control.backstepping:pose_for_airframe",
    "pid": "companion.control.pid_pose:for_airframe",
}
#: bundled estimators (the tri-rotor's pose laws need the position ``nav`` gives)
ESTIMATORS = {
    "complementary": "companion.estimators.complementary:for_airframe",
    "ekf": "companion.estimators.ekf_attitude:for_airframe",
    "nav": "companion.estimators.ekf_nav:for_airframe",
    "ahrs": "companion.estimators.ahrs:for_airframe",
    "truth": "companion.estimators.base:truth_for_airframe",
}
_PREFIX = re.compile(r"[A-Z][A-Z0-9]{0,4}")
#: the prefixes the stack's own parameters use (companion/params.py, companion/latency.py)
RESERVED_PREFIXES = ("ALT", "PLT", "POS", "FS", "FLT", "LAT")


def default_controller(airframe: Airframe) -> str:
    return "backstepping" if airframe.tilting else "quaternion"


def default_estimator(airframe: Airframe) -> str:
    return "nav" if airframe.tilting else "complementary"


def controller_names(airframe: Airframe | None = None) -> list[str]:
    """Bundled names (a tilting airframe's pose laws, else the attitude laws) and installed
    entry points (of either kind: which one an entry point builds is known once it is built)."""
    bundled = POSE_LAWS if airframe is not None and airframe.tilting else ATTITUDE_LAWS
    return list(bundled) + _installed(CONTROLLER_GROUP, bundled)


def estimator_names() -> list[str]:
    return list(ESTIMATORS) + _installed(ESTIMATOR_GROUP, ESTIMATORS)


def _installed(group: str, bundled) -> list[str]:
    return sorted(set(_entry_points(group)) - set(bundled))


def _known(group: str, bundled) -> str:
    """"bundled: a, b; installed: c" for a message."""
    installed = _installed(group, bundled)
    return f"bundled: {', '.join(bundled)}" + (f"; installed: {', '.join(installed)}"
                                               if installed else "")


def make_controller(name: str, airframe: Airframe, source: str = "companion",
                    field: str = "controller"):
    """The law ``name`` stands for, built for ``airframe`` and checked (module docstring)."""
    bundled = POSE_LAWS if airframe.tilting else ATTITUDE_LAWS
    if airframe.tilting and name in ATTITUDE_LAWS and name not in POSE_LAWS:
        raise ConfigError(source, field, f"{name!r} is a multirotor's attitude law; the tilting "
                                         f"{airframe.name} flies a pose law (bundled: "
                                         f"{', '.join(POSE_LAWS)})")
    factory = _resolve(name, bundled, CONTROLLER_GROUP, source, field)
    law = _call(factory, name, source, field, airframe)
    _check_law(law, name, airframe, source, field)
    return law


def make_estimator(name: str, airframe: Airframe, mag_w=None, source: str = "companion",
                   field: str = "estimator"):
    """The estimator ``name`` stands for, built for ``airframe`` (``mag_w``: the Earth field,
    T NED; None: the estimator's default) and checked."""
    factory = _resolve(name, ESTIMATORS, ESTIMATOR_GROUP, source, field)
    est = _call(factory, name, source, field, airframe, mag_w)
    missing = [m for m in ("update", "reset") if not callable(getattr(est, m, None))]
    if missing:
        raise ConfigError(source, field, f"{name!r} built a {type(est).__name__} without "
                                         f"{', '.join(missing)}() (companion/api.py)")
    if airframe.tilting and not getattr(est, "provides_position", False):
        raise ConfigError(source, field, f"the tilting {airframe.name} flies pose control, which "
                                         f"needs a position estimate: {name!r} gives none "
                                         f"(provides_position; bundled: nav)")
    return est


def law_kinds(law) -> tuple[str, ...]:
    """What a law can fly: ``("attitude",)`` unless it declares ``kind`` (a name or names)."""
    kind = getattr(law, "kind", "attitude")
    return (kind,) if isinstance(kind, str) else tuple(kind)


# ---------------------------------------------------------------- resolving


def _resolve(name: str, bundled: dict[str, str], group: str, source: str,
             field: str) -> Callable:
    if not isinstance(name, str) or not name:
        raise ConfigError(source, field, f"must be a name or module:factory, got {name!r}")
    if name in bundled:
        return _import(bundled[name], source, field)
    eps = _entry_points(group)
    if name in eps:
        try:
            return eps[name].load()
        except Exception as exc:  # a broken plug-in names itself, it does not crash us
            raise ConfigError(source, field, f"entry point {name!r} ({eps[name].value}) "
                                             f"failed to load: {exc}") from None
    if ":" in name:
        return _import(name, source, field)
    raise ConfigError(source, field, f"unknown {field} {name!r} ({_known(group, bundled)}; or "
                                     f"a {group} entry point, or module:factory)")


def _import(path: str, source: str, field: str) -> Callable:
    """``module:attr``; the module as ``python -m`` would find it, from the working folder too
    (the ``mavhil`` console script alone would not look there)."""
    module_name, _, attr = path.partition(":")
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as exc:
        raise ConfigError(source, field, f"cannot import {module_name!r}: {exc}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(source, field, f"{module_name!r} has no {attr!r}") from None
    if not callable(obj):
        raise ConfigError(source, field, f"{path!r} is not callable")
    return obj


def _call(factory: Callable, name: str, source: str, field: str, *args):
    try:
        return factory(*args)
    except ConfigError:
        raise
    except Exception as exc:
        raise ConfigError(source, field, f"{name!r} failed to build: "
                                         f"{type(exc).__name__}: {exc}") from None


def _check_law(law, name: str, airframe: Airframe, source: str, field: str) -> None:
    missing = [m for m in ("update", "reset", "set_gains") if not callable(getattr(law, m, None))]
    if missing or not hasattr(law, "gains"):
        raise ConfigError(source, field, f"{name!r} built a {type(law).__name__} without "
                          f"{', '.join(missing or ['gains'])} (companion/api.py)")
    prefix = getattr(law, "param_prefix", None)
    if not isinstance(prefix, str) or not _PREFIX.fullmatch(prefix):
        raise ConfigError(source, field, f"{type(law).__name__}.param_prefix must be 1–5 upper "
                                         f"case letters or digits, got {prefix!r}")
    if prefix in RESERVED_PREFIXES:
        raise ConfigError(source, field, f"{type(law).__name__}.param_prefix {prefix!r} is the "
                                         f"stack's own (reserved: {', '.join(RESERVED_PREFIXES)})")
    kind = "pose" if airframe.tilting else "attitude"
    if kind not in law_kinds(law):
        what = ("a pose law (kind = 'pose': the whole wrench for a pose)" if airframe.tilting
                else "an attitude law")
        bundled = POSE_LAWS if airframe.tilting else ATTITUDE_LAWS
        raise ConfigError(source, field, f"the {airframe.name} flies {what}; {name!r} is "
                                         f"{'/'.join(law_kinds(law))} (bundled: "
                                         f"{', '.join(bundled)})")


def _entry_points(group: str) -> dict:
    from importlib import metadata  # 25 ms: imported when the installed names are asked for
    return {ep.name: ep for ep in metadata.entry_points(group=group)}
