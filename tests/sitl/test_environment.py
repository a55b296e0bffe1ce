"""Wind models, disturbance pulses, and aerodynamic drag."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mavhil  # noqa: F401
from mavhil.airframe import DragSpec, load_airframe
from sitl.aero import Aero
from sitl.environment import (ConstantWind, Disturbance, Disturbances, DrydenWind, GustWind,
                              NoWind)
from sitl.plant import InitialState, Plant
from sitl.state import ActuatorCommand


def series(wind, dt, n):
    out = np.empty((n, 3))
    for k in range(n):
        wind.step(dt)
        out[k] = wind.velocity_w(k * dt)
    return out


def autocorr(x, lag):
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_no_wind_and_constant_wind():
    assert NoWind().velocity_w(3.0) == (0.0, 0.0, 0.0)
    w = ConstantWind((1.0, -2.0, 0.5))
    w.step(0.001)
    assert w.velocity_w(10.0) == (1.0, -2.0, 0.5)
    with pytest.raises(ValueError):
        ConstantWind((1.0, float("nan"), 0.0))


def test_gust_statistics_match_configuration():
    sigma, tau, dt = (1.0, 2.0, 0.5), 0.5, 0.01
    w = GustWind((3.0, 0.0, 0.0), sigma, tau, np.random.default_rng(11))
    x = series(w, dt, 200_000)
    np.testing.assert_allclose(x.mean(axis=0), (3.0, 0.0, 0.0), atol=0.1)
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.05)
    lag = int(round(tau / dt))
    assert autocorr(x[:, 1], lag) == pytest.approx(math.exp(-1), abs=0.05)


def test_gusts_reproducible_under_seed():
    a = series(GustWind((0, 0, 0), 1.0, 1.0, np.random.default_rng(5)), 0.01, 100)
    b = series(GustWind((0, 0, 0), 1.0, 1.0, np.random.default_rng(5)), 0.01, 100)
    np.testing.assert_array_equal(a, b)


def test_dryden_statistics_match_configuration():
    sigma, length, speed, dt = (1.5, 1.0, 0.5), (10.0, 10.0, 5.0), 10.0, 0.02
    w = DrydenWind((0.0, 2.0, 0.0), sigma, length, speed, np.random.default_rng(3))
    x = series(w, dt, 200_000)
    np.testing.assert_allclose(x.mean(axis=0), (0.0, 2.0, 0.0), atol=0.1)
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.1)
    # longitudinal component: first-order, autocorrelation exp(−V τ / L)
    lag = int(round(length[0] / speed / dt))
    assert autocorr(x[:, 0], lag) == pytest.approx(math.exp(-1), abs=0.06)
    # transverse: (1 + √3 T s)/(1 + T s)² → R(τ) ∝ (1 − τ/2T) e^{−τ/T}: zero crossing at 2T
    lag2 = int(round(2 * length[1] / speed / dt))
    assert abs(autocorr(x[:, 1], lag2)) < 0.06


def test_disturbance_pulses_sum_over_their_windows():
    d = Disturbances([Disturbance(1.0, 0.5, torque_b=(0.2, 0.0, 0.0)),
                      Disturbance(1.2, 1.0, force_b=(0.0, 0.0, -3.0), torque_b=(0.1, 0.0, 0.0))])
    assert d.at(0.99) is None
    assert d.at(1.0) == (0.0, 0.0, 0.0, 0.2, 0.0, 0.0)
    assert d.at(1.3) == pytest.approx((0.0, 0.0, -3.0, 0.3, 0.0, 0.0))
    assert d.at(1.5) == (0.0, 0.0, -3.0, 0.1, 0.0, 0.0)  # the first ended at 1.5 (exclusive)
    assert d.at(2.2) is None
    with pytest.raises(ValueError):
        Disturbance(0.0, 0.0)
    with pytest.raises(ValueError):
        Disturbance(0.0, 1.0, force_b=(1.0, 2.0))


def stiff_quad():
    import dataclasses
    af = load_airframe("quad-1250")
    return dataclasses.replace(af, J_R=0.0, drag=DragSpec(), battery=dataclasses.replace(
        af.battery, r_internal=0.0, capacity_mah=math.inf))


def hover(af, plant):
    u = af.motor.command(af.hover_omega(), plant.battery.voltage, af.battery.nominal_v)
    return ActuatorCommand((u,) * 4)


def test_torque_pulse_kicks_the_roll_rate_by_impulse_over_inertia():
    af = stiff_quad()
    pulse = Disturbance(0.1, 0.1, torque_b=(0.1, 0.0, 0.0))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -20.0)), disturbances=[pulse])
    plant.set_command(hover(af, plant))
    plant.advance(0.3)
    p, q, r = plant.truth().omega_b
    assert p == pytest.approx(0.1 * 0.1 / af.inertia[0], rel=1e-6)
    assert abs(q) < 1e-9 and abs(r) < 1e-9


def test_force_pulse_on_altitude():
    af = stiff_quad()
    pulse = Disturbance(0.05, 0.2, force_b=(0.0, 0.0, 2.0))  # pushes down (FRD +z)
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -20.0)), disturbances=[pulse])
    plant.set_command(hover(af, plant))
    plant.advance(0.5)
    assert plant.truth().v_w[2] == pytest.approx(2.0 * 0.2 / af.mass, rel=1e-6)


def test_aero_drag_signs_and_magnitudes():
    drag = DragSpec(linear=(0.1, 0.2, 0.3), cd_area=(0.02, 0.02, 0.04), rotor_drag=1e-4)
    a = Aero(drag)
    f = a.force_b((2.0, -1.0, 0.5), 2000.0)
    assert f[0] == pytest.approx(-(0.1 + 0.5 * 1.225 * 0.02 * 2.0 + 0.2) * 2.0)
    assert f[1] == pytest.approx(+(0.2 + 0.5 * 1.225 * 0.02 * 1.0 + 0.2) * 1.0)
    assert f[2] == pytest.approx(-(0.3 + 0.5 * 1.225 * 0.04 * 0.5) * 0.5)  # no H-force on z
    assert a.force_b((0.0, 0.0, 0.0), 2000.0) == (0.0, 0.0, 0.0)


def test_plant_drag_matches_aero_in_the_body_frame():
    import dataclasses
    af = load_airframe("quad-1250")
    af = dataclasses.replace(af, battery=dataclasses.replace(af.battery, r_internal=0.0,
                                                              capacity_mah=math.inf))
    v0 = (4.0, -3.0, 0.0)
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -30.0), v_w=v0))
    plant.set_command(hover(af, plant))
    plant.step()
    tr = plant.truth()
    f_drag = Aero(af.drag).force_b(v0, sum(tr.rotor_speeds))
    # level attitude: the specific force's x/y are drag / m
    assert tr.f_b[0] == pytest.approx(f_drag[0] / af.mass, rel=1e-3)
    assert tr.f_b[1] == pytest.approx(f_drag[1] / af.mass, rel=1e-3)


@pytest.mark.parametrize("make", [
    lambda rng: GustWind((2.0, 0.0, 0.0), 1.0, 0.5, rng),
    lambda rng: DrydenWind((2.0, 0.0, 0.0), 1.0, 20.0, 5.0, rng),
])
def test_plant_in_turbulence_is_reproducible_under_seed(make):
    import dataclasses
    af = dataclasses.replace(stiff_quad(), drag=load_airframe("quad-1250").drag)
    runs = []
    for _ in range(2):
        plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -20.0)),
                      wind=make(np.random.default_rng(9)))
        plant.set_command(hover(af, plant))
        plant.advance(1.0)
        runs.append(plant.truth())
    assert runs[0] == runs[1]
    assert runs[0].v_w[0] > 0.0  # blown downwind
