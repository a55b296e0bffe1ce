"""Motor + ESC: first-order lag, per-motor gain, limits, arming, closed speed loop, current."""

from __future__ import annotations

import dataclasses
import math

import pytest

import mavhil  # noqa: F401
from mavhil.airframe import load_airframe
from sitl.motors import Motors

H = 1e-3


def run(motors: Motors, omega, v, seconds):
    for _ in range(int(round(seconds / H))):
        omega = motors.step(omega, v, H)
    return omega


def t63(motors: Motors, omega0, v, final):
    """Time (s) for the first rotor to cover 63.2 % of the way from omega0 to final."""
    omega, t = list(omega0), 0.0
    goal = omega0[0] + (1 - math.exp(-1)) * (final - omega0[0])
    up = final > omega0[0]
    while (omega[0] < goal) if up else (omega[0] > goal):
        omega = motors.step(omega, v, H)
        t += H
        assert t < 10.0
    return t


@pytest.fixture
def frame():
    return load_airframe("quad-1250")


def test_step_reaches_63_percent_after_tau(frame):
    m = Motors(frame)
    vn = frame.battery.nominal_v
    m.set_command((0.8,) * 4, armed=True)
    final = frame.motor.speed(0.8, vn, vn)
    omega = run(m, [0.0] * 4, vn, frame.motor.tau)
    assert omega[0] / final == pytest.approx(1 - math.exp(-1), rel=0.01)
    omega = run(m, omega, vn, 20 * frame.motor.tau)
    assert omega[0] == pytest.approx(final, rel=1e-6)


def test_disturbance_study_lag_and_gain():
    # 0.936 / (0.178 s + 1): gain and time constant from the preset
    af = load_airframe("quad-650")
    m = Motors(af)
    vn = af.battery.nominal_v
    m.set_command((0.6,) * 4, armed=True)
    omega = run(m, [0.0] * 4, vn, 0.178)
    final = 0.936 * af.motor.speed(0.6, vn, vn)
    assert omega[0] / final == pytest.approx(1 - math.exp(-1), rel=0.01)
    assert run(m, omega, vn, 5.0)[0] == pytest.approx(final, rel=1e-6)


def test_weak_motor_gain_and_voltage_scaling(frame):
    m = Motors(frame, gains=(1.0, 0.7, 1.0, 1.0))
    vn = frame.battery.nominal_v
    m.set_command((0.5,) * 4, armed=True)
    omega = run(m, [0.0] * 4, 0.9 * vn, 2.0)
    base = frame.motor.speed(0.5, vn, vn)
    assert omega[0] == pytest.approx(0.9 * base, rel=1e-6)
    assert omega[1] == pytest.approx(0.7 * 0.9 * base, rel=1e-6)


def test_speed_is_clamped_to_the_voltage_limit(frame):
    m = Motors(frame, gains=(1.5,) * 4)
    vn = frame.battery.nominal_v
    m.set_command((1.0,) * 4, armed=True)
    omega = run(m, [0.0] * 4, 0.95 * vn, 2.0)
    assert max(omega) == pytest.approx(frame.motor.omega_max * 0.95, rel=1e-6)


def test_disarmed_target_is_zero(frame):
    m = Motors(frame)
    m.set_command((0.9,) * 4, armed=False)
    assert m.targets(frame.battery.nominal_v) == [0.0] * 4
    omega = run(m, [500.0] * 4, frame.battery.nominal_v, 10 * frame.motor.tau)
    assert max(omega) < 500.0 * math.exp(-9)


def test_bad_gains_rejected(frame):
    with pytest.raises(ValueError):
        Motors(frame, gains=(1.0, 1.0))
    with pytest.raises(ValueError):
        Motors(frame, gains=(1.0, 0.0, 1.0, 1.0))


def looped(frame):
    return dataclasses.replace(frame, motor=dataclasses.replace(frame.motor, speed_loop=True))


def test_closed_speed_loop_widens_bandwidth(frame):
    vn = frame.battery.nominal_v
    results = {}
    for name, af in (("open", frame), ("closed", looped(frame))):
        m = Motors(af)
        m.set_command((0.5,) * 4, armed=True)
        omega = run(m, [0.0] * 4, vn, 3.0)  # settle
        m.set_command((0.55,) * 4, armed=True)  # a small step: the linear regime
        final = run(m, list(omega), vn, 3.0)[0]
        results[name] = t63(m, omega, vn, final)
    assert results["open"] == pytest.approx(frame.motor.tau, rel=0.02)
    assert results["closed"] < results["open"] / 3.0


def test_closed_speed_loop_compensates_weak_motor_and_sag(frame):
    vn = frame.battery.nominal_v
    want = frame.motor.speed(0.5, vn, vn)
    errors = {}
    for name, af in (("open", frame), ("closed", looped(frame))):
        m = Motors(af, gains=(0.7, 1.0, 1.0, 1.0))
        m.set_command((0.5,) * 4, armed=True)
        omega = run(m, [0.0] * 4, 0.9 * vn, 3.0)
        errors[name] = (abs(omega[0] - want) / want, abs(omega[1] - want) / want)
    assert errors["open"][0] == pytest.approx(1 - 0.7 * 0.9, rel=1e-6)
    assert errors["closed"][0] < errors["open"][0] / 3.0
    assert errors["closed"][1] < errors["open"][1] / 3.0


def test_closed_speed_loop_saturates(frame):
    # at full command the loop has nothing left: a weak motor stays weak
    vn = frame.battery.nominal_v
    m = Motors(looped(frame), gains=(0.7, 1.0, 1.0, 1.0))
    m.set_command((1.0,) * 4, armed=True)
    omega = run(m, [0.0] * 4, vn, 3.0)
    assert omega[0] == pytest.approx(0.7 * frame.motor.omega_max, rel=1e-6)


def test_current_from_mechanical_power(frame):
    m = Motors(frame)
    omega = [600.0, 610.0, 590.0, 605.0]
    p = frame.k_Q * sum(w**3 for w in omega) / frame.battery.efficiency
    assert m.power(omega) == pytest.approx(p)
    assert m.current(omega, 11.5) == pytest.approx(p / 11.5)
    # 10-20 A at hover for the 1.25 kg quad on 3S (≈ 170 W)
    assert 10.0 < m.current([frame.hover_omega()] * 4, 11.1) < 20.0


def test_plant_with_speed_loop_hovers_a_weak_motor_nearly_level():
    """Integrated in the plant's RK4 stages: the loop holds a 0.7-gain motor near its speed."""
    from sitl.plant import InitialState, Plant
    from sitl.state import ActuatorCommand

    af = looped(load_airframe("quad-1250"))
    results = {}
    for gains in ((1.0,) * 4, (0.7, 1.0, 1.0, 1.0)):
        plant = Plant(af, motor_gains=gains, initial=InitialState(p_w=(0.0, 0.0, -30.0)))
        u = af.motor.command(af.hover_omega(), af.battery.nominal_v, af.battery.nominal_v)
        plant.set_command(ActuatorCommand((u,) * 4))
        plant.advance(1.0)
        results[gains[0]] = plant.truth().rotor_speeds
    healthy, weak = results[1.0], results[0.7]
    assert weak[0] / healthy[0] > 0.9  # open loop it would be 0.7
    assert weak[1] == pytest.approx(healthy[1], rel=0.02)
