"""``@record``: a frozen, slotted dataclass whose ``__init__`` is quicker to call.

The values a frame passes along (an IMU sample, an estimate, a wrench, a setpoint) are frozen
dataclasses: nothing downstream can change what a stage handed on. A closed-loop frame builds
about forty of them (bench/frame.py, issue 17), and a frozen dataclass's generated ``__init__``
sets each field with ``object.__setattr__`` looked up anew per field (the class's own
``__setattr__`` refuses): 1.35 µs for nine fields where a plain dataclass takes 0.22 µs (best
of seven repeats, this machine).

``@record`` is ``@dataclass(frozen=True, slots=True)`` with the generated ``__init__`` replaced
by one that sets each slot through its member descriptor's ``__set__``, fetched once when the
class is made: the same signature, defaults and default factories, the same object (equality,
hash, repr, ``dataclasses.replace``, pickling and the refusal to assign are the dataclass's
own), 0.72 µs for the nine fields. tests/test_records.py checks each ``@record`` class of the project
against the ``__init__`` that dataclasses generates.

Only fields set by ``__init__`` positionally or by keyword are supported: a class with a
``__post_init__``, an ``InitVar``, ``init=False`` or ``kw_only`` fields is refused with a
TypeError when it is defined.
"""

from __future__ import annotations

import dataclasses

__all__ = ["record", "RECORDS"]


class _Factory:
    """The default of a field with a default factory: "not given" (shown as dataclasses
    shows it)."""

    def __repr__(self) -> str:
        return "<factory>"


_NO_ARG = _Factory()
RECORDS: list[type] = []  # every @record class made, for the tests


def record(cls: type) -> type:
    """``@dataclass(frozen=True, slots=True)``, with a quicker ``__init__`` (module doc)."""
    cls = dataclasses.dataclass(frozen=True, slots=True)(cls)
    cls.__init__ = _quick_init(cls)
    RECORDS.append(cls)
    return cls


def _quick_init(cls: type):
    fields = dataclasses.fields(cls)  # not the ClassVar and InitVar pseudo-fields
    init_vars = any(f._field_type is dataclasses._FIELD_INITVAR  # dataclasses' own mark
                    for f in cls.__dataclass_fields__.values())
    if hasattr(cls, "__post_init__") or init_vars or any(not f.init or f.kw_only for f in fields):
        raise TypeError(f"@record {cls.__qualname__}: only plain fields (no __post_init__, "
                        "InitVar, init=False or kw_only)")
    env: dict[str, object] = {"__no_arg": _NO_ARG}
    params, body = [], []
    for i, f in enumerate(fields):
        setter = f"__set{i}"
        env[setter] = cls.__dict__[f.name].__set__
        value = f.name
        if f.default is not dataclasses.MISSING:
            env[f"__default{i}"] = f.default
            params.append(f"{f.name}=__default{i}")
        elif f.default_factory is not dataclasses.MISSING:
            env[f"__factory{i}"] = f.default_factory
            params.append(f"{f.name}=__no_arg")
            value = f"__factory{i}() if {f.name} is __no_arg else {f.name}"
        else:
            params.append(f.name)
        body.append(f"    {setter}(self, {value})")
    source = f"def __init__(self, {', '.join(params)}):\n" + ("\n".join(body) or "    pass")
    exec(source, env)  # as dataclasses itself makes __init__: from generated source
    init = env["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__module__ = cls.__module__
    init.__doc__ = cls.__init__.__doc__
    init.__annotations__ = {**{f.name: f.type for f in fields}, "return": None}
    return init
