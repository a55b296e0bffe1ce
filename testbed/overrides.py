"""Overrides of a scenario's TOML: ``PATH=VALUE`` set into the table before it is read.

A PATH is the dotted field of the scenario file as the config reader names it
(``vehicle.mass_scale``, ``link.up.latency_ms``, ``companion.params.PID_ROLL_KP``,
``disturbance[0].axis``, ``seed``); a VALUE is a TOML value (``1.2``, ``[0, 1, 0]``,
``true``, ``"lqr"``), or, when it is not one, the text as a string (``lqr``). Tables on the
way are made when absent; an element of an array of tables (``timeline[1]``) must exist.
The scenario is then read as any other (testbed/scenario.py): a wrong key or value is named
there, as in the file. ``mavhil fly --override`` and the campaigns (testbed/campaign/) set
their flights this way, so a campaign's flight is flown again alone by the same overrides.
"""

from __future__ import annotations

import copy
import re
import tomllib
from typing import Any, Iterable

from mavhil.errors import ConfigError

__all__ = ["parse_override", "parse_value", "parse_steps", "apply_overrides", "format_value",
           "override_arg"]

_STEP = re.compile(r"^([A-Za-z0-9_-]+)((?:\[\d+\])*)$")


def parse_override(text: str, source: str = "--override") -> tuple[str, Any]:
    """``PATH=VALUE`` → (PATH, value); ConfigError naming ``source`` on anything else."""
    path, eq, raw = text.partition("=")
    path = path.strip()
    if not eq or not path:
        raise ConfigError(source, "override", f"want PATH=VALUE (vehicle.mass_scale=1.2), "
                                              f"got {text!r}")
    parse_steps(path, source)
    return path, parse_value(raw.strip())


def parse_value(raw: str) -> Any:
    """A TOML value, or the text itself when it is not one (a bare word: a string)."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def parse_steps(path: str, source: str) -> list[str | int]:
    """``disturbance[0].axis`` → ["disturbance", 0, "axis"]; ConfigError for a malformed
    path."""
    steps: list[str | int] = []
    for part in path.split("."):
        m = _STEP.match(part)
        if m is None:
            raise ConfigError(source, path, "a path is KEY.KEY… with [N] after an array's key")
        steps.append(m.group(1))
        steps += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return steps


def apply_overrides(data: dict, overrides: Iterable[tuple[str, Any]],
                    source: str = "--override") -> dict:
    """A deep copy of the TOML table ``data`` with each (PATH, value) set in order."""
    out = copy.deepcopy(data)
    for path, value in overrides:
        steps = parse_steps(path, source)
        node: Any = out
        for k, step in enumerate(steps[:-1]):
            node = _child(node, step, steps[k + 1], path, source)
        last = steps[-1]
        if isinstance(last, int):
            _check_index(node, last, path, source)
        elif not isinstance(node, dict):
            raise ConfigError(source, path, f"{_prefix(steps, len(steps) - 1)} is not a table")
        node[last] = copy.deepcopy(value)
    return out


def _child(node: Any, step: str | int, following: str | int, path: str, source: str) -> Any:
    if isinstance(step, int):
        _check_index(node, step, path, source)
        return node[step]
    if not isinstance(node, dict):
        raise ConfigError(source, path, f"cannot set {step!r} inside a {type(node).__name__}")
    if step not in node:
        if isinstance(following, int):
            raise ConfigError(source, path, f"the scenario has no array {step!r}")
        node[step] = {}
    return node[step]


def _check_index(node: Any, i: int, path: str, source: str) -> None:
    if not isinstance(node, list):
        raise ConfigError(source, path, "an index [N] needs an array")
    if i >= len(node):
        raise ConfigError(source, path, f"index {i} out of range (the array has {len(node)})")


def _prefix(steps: list, n: int) -> str:
    return ".".join(str(s) for s in steps[:n]) or "the scenario"


def format_value(value: Any) -> str:
    """A value as the TOML ``parse_value`` reads back to the same value (floats by repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if parse_value(value) == value and value.strip() == value else \
            '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {format_value(v)}" for k, v in value.items()) + "}"
    return repr(value)


def override_arg(path: str, value: Any) -> str:
    """``PATH=VALUE``, read back by :func:`parse_override` to the same (PATH, value)."""
    return f"{path}={format_value(value)}"
