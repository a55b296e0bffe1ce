"""``@record`` (mavhil/records.py) against the dataclass it stands for: every ``@record`` class
of the project builds, from the same arguments, the object ``dataclasses``' own ``__init__``
builds, with the same signature; defaults and factories work; the object stays frozen; and a
class the quicker ``__init__`` cannot serve is refused."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pickle
import pkgutil

import pytest

import companion
import mavhil
import sitl
from mavhil.records import RECORDS, record


def record_classes() -> list[type]:
    """Every @record class of the three packages (each module imported)."""
    for package in (mavhil, companion, sitl):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            try:
                importlib.import_module(info.name)
            except Exception:  # an optional part that does not import here
                continue
    return sorted((c for c in RECORDS if c.__module__.startswith(("mavhil.", "companion.",
                                                                     "sitl."))),
                  key=lambda c: f"{c.__module__}.{c.__qualname__}")


CLASSES = record_classes()


def reference(cls):
    """The frozen dataclass of ``cls``'s fields, with the ``__init__`` dataclasses makes."""
    spec = []
    for f in dataclasses.fields(cls):
        kw = {}
        if f.default is not dataclasses.MISSING:
            kw["default"] = f.default
        if f.default_factory is not dataclasses.MISSING:
            kw["default_factory"] = f.default_factory
        spec.append((f.name, f.type, dataclasses.field(**kw)))
    return dataclasses.make_dataclass(cls.__name__, spec, frozen=True, slots=True)


def required(cls) -> int:
    return sum(f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
               for f in dataclasses.fields(cls))


def test_the_hot_classes_are_records():
    names = {c.__qualname__ for c in CLASSES}
    assert {"Estimate", "ImuSample", "SensorFrame", "Wrench", "VehicleStatus",
            "Truth"} <= names


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__qualname__)
def test_record_builds_what_the_dataclass_builds(cls):
    ref = reference(cls)
    assert str(inspect.signature(cls.__init__)) == str(inspect.signature(ref.__init__))
    names = [f.name for f in dataclasses.fields(cls)]
    for given in range(required(cls), len(names) + 1):  # the defaults in turn
        args = [object() for _ in range(given)]
        obj, want = cls(*args), ref(*args)
        for name in names:
            got, expected = getattr(obj, name), getattr(want, name)
            assert got is expected or (type(got) is type(expected) and got == expected)
    values = {name: object() for name in names}  # by keyword
    obj = cls(**values)
    assert all(getattr(obj, k) is v for k, v in values.items())
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, names[0], 1)
    with pytest.raises(TypeError):
        cls(*(object() for _ in range(len(names) + 1)))


def test_defaults_factories_replace_and_pickle():
    @record
    class Health:
        ok: bool = True

    @record
    class Sample:
        t: float
        q: tuple = (1.0, 0.0, 0.0, 0.0)
        health: Health = dataclasses.field(default_factory=Health)

    s = Sample(2.0)
    assert s == Sample(2.0, (1.0, 0.0, 0.0, 0.0), Health())
    assert s.health is not Sample(2.0).health  # a new one each time, as the factory says
    assert dataclasses.replace(s, t=3.0) == Sample(3.0)
    assert hash(s) == hash(Sample(2.0))
    assert Sample(t=1.0, health=Health(False)).health == Health(False)
    with pytest.raises(TypeError):
        Sample()


def test_classes_it_cannot_serve_are_refused():
    with pytest.raises(TypeError, match="only plain fields"):
        @record
        class Checked:
            x: float

            def __post_init__(self):
                pass

    with pytest.raises(TypeError, match="only plain fields"):
        @record
        class Hidden:
            x: float = dataclasses.field(default=0.0, init=False)

    with pytest.raises(TypeError, match="only plain fields"):
        @record
        class Passed:
            x: float
            scale: dataclasses.InitVar[float] = 1.0


def test_records_pickle():
    from companion.estimate import Estimate
    e = Estimate(1.0, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), altitude=2.0)
    assert pickle.loads(pickle.dumps(e)) == e
