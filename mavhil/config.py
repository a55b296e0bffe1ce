"""Reading configuration: TOML files into typed objects, every error naming the file and field.

One reader for every table the programs read: airframes, scenarios, sensor and radio tables,
and the ``--config`` files and flags of ``mavhil sitl`` and ``mavhil companion``. A wrong
value raises ``ConfigError(source, field, problem)``, whose text is ``SOURCE: FIELD: PROBLEM``:
the file (or the flag, ``--spin-ms``) and the dotted field (``link.up.loss``,
``timeline[2].action``).

Two ways in, with the same checks and the same messages:

- :func:`read_dataclass` reads a table into a dataclass, driven by its type hints (``float``,
  ``int``, ``bool``, ``str``, ``Literal[...]``, fixed-length ``tuple[float, float, float]`` and
  ``tuple[float, ...]``, ``X | None``, nested dataclasses) and by the constraints in each
  field's ``dataclasses.field(metadata=...)`` (:data:`RULE_KEYS`; :func:`rule` makes such a
  field: ``rate: float = rule(50.0, gt=0.0, unit="Hz")``).
- :class:`Table` reads an irregular table key by key (a scenario's timeline events, an
  airframe's rotor list): ``number``, ``integer``, ``boolean``, ``text``, ``vector``, nested
  tables with ``sub``/``tables``/``array``, and ``done()`` to refuse the keys nobody read.

The rules (keyword arguments of the :class:`Table` methods, or metadata keys):

=========  ==================================================================================
gt, ge     the number (each element of a vector) must be > gt, ≥ ge
lo, hi     the number must be within [lo, hi]; ``hi`` alone: ≤ hi
choices    the string must be one of these
unit       text after the bound in messages ("Hz", "ms")
inf        ±∞ allowed (a time constant of ``inf``: a pure random walk); NaN never is
empty      the empty string allowed (free text)
scalar     a vector may be given as one number, repeated (``sigma = 0.5``)
check      a predicate that replaces the type check, with ``problem`` its message
=========  ==================================================================================

Numbers are finite unless ``inf``; a boolean is never a number; integers are TOML integers
(``3``, not ``3.0``); strings are non-empty unless ``empty``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Callable, Iterable, Literal, Mapping

from mavhil.errors import ConfigError

__all__ = ["REQUIRED", "RULE_KEYS", "Table", "flag_type", "load_toml", "parse_toml",
           "read_dataclass", "read_settings", "rule", "validate"]

RULE_KEYS = frozenset({"gt", "ge", "lo", "hi", "choices", "unit", "inf", "empty", "scalar",
                       "check", "problem"})


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: the default of a :class:`Table` getter whose key must be present ("missing" otherwise)
REQUIRED: Any = _Required()


def rule(default: Any = REQUIRED, **constraints: Any) -> Any:
    """A dataclass field with the rules it is read and checked by (:data:`RULE_KEYS`):
    ``tau: float = rule(gt=0.0, unit="s")`` (required), ``loss: float = rule(0.0, lo=0.0,
    hi=1.0)``."""
    unknown = set(constraints) - RULE_KEYS
    if unknown:
        raise TypeError(f"unknown config rule {', '.join(sorted(unknown))}")
    if default is REQUIRED:
        return dataclasses.field(metadata=constraints)
    return dataclasses.field(default=default, metadata=constraints)


class _Invalid(Exception):
    """A value broke its rule; the caller names the source and field."""

    def __init__(self, problem: str):
        super().__init__(problem)
        self.problem = problem


# ---------------------------------------------------------------- files


def parse_toml(raw: bytes, source: str) -> dict[str, Any]:
    """The table in ``raw`` (the bytes of a TOML file called ``source``); ConfigError with
    field ``toml`` for bytes that are not UTF-8 text or not TOML."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(source, "toml", f"not a text file (byte {exc.object[exc.start]:#04x} "
                                          f"at offset {exc.start} is not UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "toml", str(exc)) from None


def load_toml(path: str | Path, what: str = "config") -> tuple[dict[str, Any], str]:
    """The table in the TOML file at ``path``, and its name for errors (``str(path)``).

    ConfigError naming the file, with field ``what`` (the file's role: ``config``,
    ``airframe``, ``scenario``) for a file that is missing, a directory or unreadable, and
    field ``toml`` for one that is binary or not TOML."""
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError(source, what, "file not found") from None
    except IsADirectoryError:
        raise ConfigError(source, what, "is a directory, not a file") from None
    except OSError as exc:
        raise ConfigError(source, what, (exc.strerror or str(exc)).lower()) from None
    return parse_toml(raw, source), source


# ---------------------------------------------------------------- one value


def _got(value: Any) -> str:
    return f"got {value!r}"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _bound_problem(x: float, rules: Mapping[str, Any]) -> str | None:
    """What ``x`` breaks of the rules' bounds ("must be > 0 Hz"), None when it keeps them."""
    unit = f" {rules['unit']}" if rules.get("unit") else ""
    gt, ge, lo, hi = (rules.get(k) for k in ("gt", "ge", "lo", "hi"))
    if gt is not None and not x > gt:
        return f"must be > {gt:g}{unit}"
    if lo is not None and hi is not None:
        return None if lo <= x <= hi else f"must be within [{lo:g}, {hi:g}]{unit}"
    ge = lo if ge is None else ge
    if ge is not None and not x >= ge:
        return f"must be ≥ {ge:g}{unit}"
    if hi is not None and not x <= hi:
        return f"must be ≤ {hi:g}{unit}"
    return None


def _number(value: Any, rules: Mapping[str, Any]) -> float:
    """A finite float (±∞ too with ``inf``) within the rules' bounds."""
    if not _is_number(value) or math.isnan(value) or (math.isinf(value) and not rules.get("inf")):
        raise _Invalid(f"must be a finite number, {_got(value)}")
    problem = _bound_problem(value, rules)
    if problem:
        raise _Invalid(f"{problem}, {_got(value)}")
    return float(value)


def _integer(value: Any, rules: Mapping[str, Any]) -> int:
    """A TOML integer (not a bool, not 3.0) within the rules' bounds."""
    if not isinstance(value, int) or isinstance(value, bool):
        raise _Invalid(f"must be an integer, {_got(value)}")
    problem = _bound_problem(value, rules)
    if problem:
        raise _Invalid(f"{problem}, {_got(value)}")
    return value


def _boolean(value: Any, rules: Mapping[str, Any]) -> bool:
    if not isinstance(value, bool):
        raise _Invalid(f"must be true or false, {_got(value)}")
    return value


def _text(value: Any, rules: Mapping[str, Any]) -> str:
    """A string, non-empty unless ``empty``, one of ``choices`` when given."""
    choices = rules.get("choices")
    if choices is not None and value not in choices:
        raise _Invalid(f"must be one of {', '.join(choices)}, {_got(value)}")
    if not isinstance(value, str):
        raise _Invalid(f"must be a string, {_got(value)}")
    if not value and not rules.get("empty"):
        raise _Invalid(f"must be a non-empty string, {_got(value)}")
    return value


def _vector(value: Any, n: int | None, rules: Mapping[str, Any]) -> tuple[float, ...]:
    """A list of ``n`` finite numbers (any length when ``n`` is None; one number repeated
    with ``scalar``), each within the rules' bounds."""
    if rules.get("scalar") and _is_number(value):
        value = [value] * (n or 1)
    if not isinstance(value, (list, tuple)) or (n is not None and len(value) != n) or not all(
            _is_number(x) and math.isfinite(x) for x in value):
        count = "" if n is None else f"{n} "
        raise _Invalid(f"must be a list of {count}finite numbers, {_got(value)}")
    for x in value:
        problem = _bound_problem(x, rules)
        if problem:
            raise _Invalid(f"{problem} in every element, {_got(value)}")
    return tuple(float(x) for x in value)


_SCALARS: dict[Any, Callable[[Any, Mapping[str, Any]], Any]] = {
    float: _number, int: _integer, bool: _boolean, str: _text}


def _optional(hint: Any) -> Any:
    """``X`` for a hint ``X | None`` (or ``Optional[X]``), else None."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0]
    return None


def _convert(hint: Any, value: Any, rules: Mapping[str, Any]) -> Any:
    """``value`` checked against the type ``hint`` and ``rules``, converted (int → float for a
    float, list → tuple); _Invalid naming the problem."""
    unknown = set(rules) - RULE_KEYS
    if unknown:  # a typo in a dataclass's metadata: a programming error
        raise TypeError(f"unknown config rule {', '.join(sorted(unknown))}")
    if "check" in rules:
        if not rules["check"](value):
            raise _Invalid(f"{rules['problem']}, {_got(value)}")
        return value
    inner = _optional(hint)
    if inner is not None:
        return None if value is None else _convert(inner, value, rules)
    if typing.get_origin(hint) is Literal:
        return _text(value, {**rules, "choices": typing.get_args(hint)})
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        variable = len(args) == 2 and args[1] is Ellipsis
        if not all(a is float for a in args[:1 if variable else None]):
            raise TypeError(f"no config reader for {hint!r}")
        return _vector(value, None if variable else len(args), rules)
    if hint in _SCALARS:
        return _SCALARS[hint](value, rules)
    raise TypeError(f"no config reader for {hint!r}")  # a programming error, not a config one


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _dataclass_hint(hint: Any) -> type | None:
    """The dataclass of a hint ``D`` or ``D | None``, else None."""
    hint = _optional(hint) or hint
    return hint if isinstance(hint, type) and dataclasses.is_dataclass(hint) else None


def _unknown_key(known: Iterable[str]) -> str:
    return f"unknown key (known: {', '.join(sorted(known)) or 'none'})"


# ---------------------------------------------------------------- tables


class Table:
    """One table of a configuration being read: typed getters that name the file and the
    dotted field on every error, and :meth:`done` to refuse the keys nobody asked for.

    ``path`` is the table's dotted field (``""`` at the top, ``link.up``, ``timeline[2]``);
    a trailing dot is ignored. Every getter takes a ``default``: :data:`REQUIRED` (the
    default) makes an absent key an error ("missing"), anything else is returned as it is
    when the key is absent (None: optional).
    """

    def __init__(self, data: Any, source: str, path: str = ""):
        self.source, self.path = source, path.rstrip(".")
        if not isinstance(data, Mapping):
            raise ConfigError(source, self.path or "<root>", f"must be a table, {_got(data)}")
        self.data = data
        self.known: set[str] = set()  # keys asked about: named by "unknown key (known: …)"
        self.used: set[str] = set()  # keys read: the only ones done() accepts

    # -- names and errors
    def field(self, key: str) -> str:
        """The dotted field of ``key`` in this table (``link.up.loss``, ``timeline[2]``)."""
        if not self.path:
            return key
        return f"{self.path}{key}" if key.startswith("[") else f"{self.path}.{key}"

    def error(self, key: str, problem: str) -> ConfigError:
        return ConfigError(self.source, self.field(key), problem)

    # -- raw access
    def has(self, key: str) -> bool:
        self.known.add(key)
        return key in self.data

    def keys(self) -> list[str]:
        return list(self.data)

    def raw(self, key: str, default: Any = REQUIRED) -> Any:
        """The value as written, unchecked (``default`` when absent)."""
        if not self.has(key):
            if default is REQUIRED:
                raise self.error(key, "missing")
            return default
        self.used.add(key)
        return self.data[key]

    def value(self, key: str, hint: Any, default: Any = REQUIRED,
              rules: Mapping[str, Any] | None = None) -> Any:
        """The value of ``key`` checked against the type ``hint`` and the ``rules``."""
        if not self.has(key):
            return self.raw(key, default)
        try:
            return _convert(hint, self.raw(key), rules or {})
        except _Invalid as exc:
            raise self.error(key, exc.problem) from None

    # -- typed getters
    def number(self, key: str, default: Any = REQUIRED, **rules: Any) -> float:
        """A finite number (float), within ``gt``/``ge``/``lo``/``hi`` when given."""
        return self.value(key, float, default, rules)

    def integer(self, key: str, default: Any = REQUIRED, **rules: Any) -> int:
        """A TOML integer, within ``gt``/``ge``/``lo``/``hi`` when given."""
        return self.value(key, int, default, rules)

    def boolean(self, key: str, default: Any = REQUIRED) -> bool:
        return self.value(key, bool, default)

    def text(self, key: str, default: Any = REQUIRED, choices: Iterable[str] | None = None,
             **rules: Any) -> str:
        """A non-empty string (``empty=True``: may be empty), one of ``choices`` when given."""
        if choices is not None:
            rules["choices"] = tuple(choices)
        return self.value(key, str, default, rules)

    def vector(self, key: str, default: Any = REQUIRED, n: int | None = 3, **rules: Any
               ) -> tuple[float, ...]:
        """A list of ``n`` finite numbers (any length for None) as a tuple of floats; the
        bounds apply to every element; ``scalar=True``: one number stands for all ``n``."""
        hint = tuple[float, ...] if n is None else tuple[(float,) * n]
        return self.value(key, hint, default, rules)

    # -- nested tables
    def sub(self, key: str, required: bool = False) -> Table:
        """The table at ``key`` (an empty one when absent and not ``required``)."""
        return Table(self.raw(key, REQUIRED if required else {}), self.source, self.field(key))

    def array(self, key: str, default: Any = REQUIRED, *, kind: str = "an array") -> Table:
        """The array at ``key`` as a table whose keys are ``[0]``, ``[1]``…, so that its
        elements are named ``points[1]``."""
        items = self.raw(key, default)
        if not isinstance(items, list):
            raise self.error(key, f"must be {kind}, {_got(items)}")
        return Table({f"[{i}]": v for i, v in enumerate(items)}, self.source, self.field(key))

    def tables(self, key: str) -> list[Table]:
        """The array of tables ``[[key]]`` (none when absent), each named ``key[i]``."""
        array = self.array(key, [], kind=f"an array of tables ([[{key}]])")
        return [array.sub(k, required=True) for k in array.keys()]

    # -- dataclasses
    def fields(self, cls: type, *, require: bool = True) -> dict[str, Any]:
        """The fields of the dataclass ``cls`` present in this table, checked by their type
        hints and metadata rules (nested dataclasses from nested tables); with ``require``, a
        field without a default that is absent is "missing"."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            hint = _hints(cls)[f.name]
            nested = _dataclass_hint(hint)
            if not self.has(f.name):
                no_default = f.default is f.default_factory is dataclasses.MISSING
                if require and no_default:
                    raise self.error(f.name, "missing")
            elif nested is not None:
                out[f.name] = self.sub(f.name).read(nested)
            else:
                out[f.name] = self.value(f.name, hint, REQUIRED, f.metadata)
        return out

    def read(self, cls: type) -> Any:
        """This whole table as the dataclass ``cls``: unknown keys first, then every field."""
        self.only(*(f.name for f in dataclasses.fields(cls) if f.init))
        obj = cls(**self.fields(cls))
        self.done()
        return obj

    def only(self, *keys: str) -> None:
        """Refuse now, before reading, any key of this table not among ``keys`` (so that a
        misspelt key is named as unknown rather than its correct spelling as missing)."""
        self.known.update(keys)
        for key in self.data:
            if key not in self.known:
                raise self.error(key, _unknown_key(self.known))

    def done(self) -> None:
        """Refuse any key of this table that was not read."""
        for key in self.data:
            if key not in self.used:
                raise self.error(key, _unknown_key(self.known))


def read_dataclass(cls: type, table: Mapping[str, Any], source: str, prefix: str = "") -> Any:
    """``table`` read as the dataclass ``cls`` (see :meth:`Table.read`); errors name
    ``source`` and the field under the dotted ``prefix``."""
    return Table(table, source, prefix).read(cls)


def validate(obj: Any, source: str) -> None:
    """Check an already-built dataclass's field values by the same hints and rules (for a
    ``__post_init__``); ConfigError(source, field, problem) for the first bad one."""
    cls = type(obj)
    for f in dataclasses.fields(cls):
        value, hint = getattr(obj, f.name), _hints(cls)[f.name]
        nested = _dataclass_hint(hint)
        if nested is not None:
            if not (isinstance(value, nested) or value is None and _optional(hint)):
                raise ConfigError(source, f.name, f"must be a {nested.__name__}, {_got(value)}")
            continue
        try:
            _convert(hint, value, f.metadata)
        except _Invalid as exc:
            raise ConfigError(source, f.name, exc.problem) from None


def flag_type(kind: type = float, **rules: Any) -> Callable[[str], Any]:
    """An argparse ``type=`` for a numeric flag checked by the same rules as a file's values
    (:data:`RULE_KEYS`: finite, ``gt``/``ge``/``lo``/``hi``, ``unit``): ``--loss`` with
    ``flag_type(lo=0.0, hi=1.0)``. A refused value is argparse's one-line error naming the
    flag ("argument --loss: must be within [0, 1], got 2.0")."""
    import argparse

    def convert(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        try:
            return _convert(kind, value, rules)
        except _Invalid as exc:
            raise argparse.ArgumentTypeError(exc.problem) from None

    convert.__name__ = kind.__name__  # argparse names the type in its messages
    return convert


def read_settings(cls: type, config: str | Path | None, flags: Mapping[str, Any]
                  ) -> tuple[Any, dict[str, str]]:
    """A program's settings, the dataclass ``cls``: its defaults, then the TOML file
    ``config`` (keys = field names; None: no file), then ``flags`` (field name → value given
    on the command line). Every value is checked where it enters, by the same rules; an error
    names the file, or the flag (``--spin-ms``), and the field.

    Returns the settings and, for every field the file or a flag set, where it came from
    (for checks across fields)."""
    values: dict[str, Any] = {}
    origin: dict[str, str] = {}
    sources: list[tuple[dict[str, Any], str]] = []
    if config is not None:
        sources.append(load_toml(config))
    sources += [({key: value}, "--" + key.replace("_", "-")) for key, value in flags.items()]
    for data, source in sources:
        table = Table(data, source)
        read = table.fields(cls, require=False)
        table.done()
        values.update(read)
        origin.update(dict.fromkeys(read, source))
    return cls(**values), origin
