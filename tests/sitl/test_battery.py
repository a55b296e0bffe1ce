"""Battery: open-circuit curve, sag under load, state of charge, and in the plant."""

from __future__ import annotations

import numpy as np
import pytest

import mavhil  # noqa: F401
from mavhil.airframe import load_airframe
from sitl.battery import Battery, open_circuit_fraction
from sitl.plant import InitialState, Plant
from sitl.state import ActuatorCommand


@pytest.fixture
def spec():
    return load_airframe("quad-1250").battery


def test_open_circuit_voltage_between_empty_and_full(spec):
    assert Battery(spec, soc=1.0).ocv() == pytest.approx(spec.cells * spec.cell_full_v)
    assert Battery(spec, soc=0.0).ocv() == pytest.approx(spec.cells * spec.cell_empty_v)
    socs = np.linspace(0.0, 1.0, 101)
    g = [open_circuit_fraction(s) for s in socs]
    assert all(b > a for a, b in zip(g, g[1:]))  # strictly rising with charge
    v = [Battery(spec, soc=s).ocv() for s in socs]
    np.testing.assert_allclose(v, spec.cells * (spec.cell_empty_v + (
        spec.cell_full_v - spec.cell_empty_v) * np.array(g)))


def test_voltage_sags_under_load(spec):
    b = Battery(spec, soc=0.8)
    ocv = b.ocv()
    b.update(150.0, 1e-3)
    assert b.voltage < ocv
    assert b.voltage == pytest.approx(ocv - b.current * spec.r_internal, rel=1e-12)
    assert b.voltage * b.current == pytest.approx(150.0, rel=1e-12)
    b.update(0.0, 1e-3)
    assert b.voltage == pytest.approx(b.ocv()) and b.current == 0.0


def test_more_load_more_sag(spec):
    volts = []
    for p in (50.0, 150.0, 300.0):
        b = Battery(spec, soc=0.8)
        b.update(p, 1e-3)
        volts.append(b.voltage)
    assert volts[0] > volts[1] > volts[2]


def test_beyond_max_power_the_voltage_collapses_to_half(spec):
    b = Battery(spec, soc=0.5)
    ocv = b.ocv()
    b.update(ocv**2 / (4 * spec.r_internal) * 2.0, 1e-3)
    assert b.voltage == pytest.approx(ocv / 2)


def test_state_of_charge_integrates_current(spec):
    b = Battery(spec, soc=0.9)
    for _ in range(60_000):  # 60 s at 1 kHz
        b.update(150.0, 1e-3)
    # about 13 A for 60 s out of 2200 mAh
    used = b.current * 60.0 / (3.6 * spec.capacity_mah)
    assert 0.9 - b.soc == pytest.approx(used, rel=0.01)
    assert b.soc < 0.9


def test_plant_battery_sags_in_hover_and_drains():
    af = load_airframe("quad-1250")
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -20.0)))
    v_rest = plant.battery.voltage
    u = af.motor.command(af.hover_omega(), 12.2, af.battery.nominal_v)
    plant.set_command(ActuatorCommand((u,) * 4))
    plant.advance(1.0)
    t1 = plant.truth()
    assert t1.battery_current > 5.0
    assert t1.battery_voltage < v_rest - 0.2
    assert t1.battery_voltage == pytest.approx(
        # (ocv() is now one step's discharge later than the voltage)
        plant.battery.ocv() - t1.battery_current * af.battery.r_internal, rel=1e-5)
    plant.advance(10.0)
    t2 = plant.truth()
    assert t2.battery_soc < t1.battery_soc < 1.0
    assert t2.battery_voltage < t1.battery_voltage  # falls with state of charge


def test_bad_soc_rejected(spec):
    with pytest.raises(ValueError):
        Battery(spec, soc=1.5)
