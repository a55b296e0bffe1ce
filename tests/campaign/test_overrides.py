"""Overrides of a scenario's TOML (testbed/overrides.py) and ``mavhil fly --override``: how a
campaign's flight is flown again alone."""

from __future__ import annotations

import json
import math

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from mavhil.errors import ConfigError
from testbed.cli import main
from testbed.overrides import apply_overrides, format_value, override_arg, parse_override
from testbed.scenario import load_scenario

BASE = {"duration_s": 1.0, "vehicle": {"airframe": "quad-1250"},
        "disturbance": [{"start": 0.5, "duration": 0.1, "torque_b": [0.1, 0.0, 0.0]}]}


@pytest.mark.parametrize("value", [1.2, 0.1, 3, -0.0, True, False, "lqr", "true", "1.5",
                                   'a "quoted" word', [1.0, 1.0, 1.0, 0.7], [[1, 0], [0, 1]],
                                   math.inf, 1e-300, 0.30000000000000004])
def test_a_value_is_read_back_as_it_was_written(value):
    path, back = parse_override(override_arg("vehicle.x", value))
    assert path == "vehicle.x"
    assert back == value and type(back) is type(value), format_value(value)


def test_overrides_set_nested_fields_and_array_elements_on_a_copy():
    out = apply_overrides(BASE, [("vehicle.mass_scale", 1.2), ("link.up.latency_ms", 60.0),
                                 ("disturbance[0].torque_b", [0.0, 0.2, 0.0]), ("seed", 3)])
    assert out["vehicle"] == {"airframe": "quad-1250", "mass_scale": 1.2}
    assert out["link"] == {"up": {"latency_ms": 60.0}}
    assert out["disturbance"][0]["torque_b"] == [0.0, 0.2, 0.0] and out["seed"] == 3
    assert BASE["disturbance"][0]["torque_b"] == [0.1, 0.0, 0.0] and "link" not in BASE


@pytest.mark.parametrize("text, field", [
    ("mass_scale", "override"),
    ("=1", "override"),
    ("vehicle..x=1", "vehicle..x"),
    ("disturbance[1].start=1", "disturbance[1].start"),
    ("timeline[0].t=1", "timeline[0].t"),
    ("duration_s.x=1", "duration_s.x"),
])
def test_a_wrong_override_names_the_flag_and_path(text, field):
    with pytest.raises(ConfigError) as err:
        apply_overrides(BASE, [parse_override(text)])
    assert err.value.source == "--override" and err.value.field == field, str(err.value)


def test_a_wrong_key_or_value_set_by_an_override_is_named_as_in_the_file():
    with pytest.raises(ConfigError) as err:
        load_scenario("pi4-recovery", [("vehicle.mas_scale", 1.2)])
    assert err.value.source.endswith("pi4-recovery.toml")
    assert err.value.field == "vehicle.mas_scale" and "unknown key" in err.value.problem
    with pytest.raises(ConfigError) as err:
        load_scenario("pi4-recovery", [("link.up.loss", 2.0)])
    assert err.value.field == "link.up.loss"
    for sigma in (-1.0, [0.1, -1.0, 0.0]):  # a standard deviation is never negative
        with pytest.raises(ConfigError) as err:
            load_scenario("pi4-recovery", [("wind.sigma", sigma)])
        assert err.value.field == "wind.sigma" and "≥ 0" in err.value.problem


def test_fly_override_flies_the_scenario_with_the_field_set(capsys):
    args = ["fly", "pi4-recovery", "--in-process", "--json", "--override", "duration_s=0.6",
            "--override", "seed=5", "--override", "companion.controller=pid"]
    main(args)
    report = json.loads(capsys.readouterr().out)
    assert report["controller"] == "pid"
    assert report["flight"]["duration_s"] == 0.6
    assert main(["fly", "pi4-recovery", "--override", "nonsense"]) == 2
    assert "--override: override: want PATH=VALUE" in capsys.readouterr().err
