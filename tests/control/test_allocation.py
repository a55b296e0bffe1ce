"""Mixer round trip and desaturation priority; thrust→speed→command; motor gain learning."""

import math

import numpy as np
import pytest
from ctl_plant import Plant

from mavhil.airframe import G

from companion.allocation import Mixer, MotorGainConfig, MotorGainEstimator
from companion.control import Wrench


@pytest.fixture(scope="module")
def mixer(quad):
    return Mixer(quad)


def test_all_zero_wrench_idles(mixer, quad):
    out = mixer.mix(Wrench())
    t_idle = quad.k_T * quad.motor.omega_min ** 2
    np.testing.assert_allclose(out.thrusts, t_idle)
    np.testing.assert_allclose(out.commands, 0.0, atol=1e-12)


def test_matrix_inverse_matches_the_lecture(quad, mixer):
    """Exact inverse for the + quad: rotor 1 (front) gets T/4 − My/(2l) − Mz/(4c)."""
    l, c = 0.256, quad.k_Q / quad.k_T
    np.testing.assert_allclose(mixer.A @ mixer.A_pinv, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(mixer.A_pinv[0], (0.25, 0.0, 1 / (2 * l), 1 / (4 * c)), rtol=1e-9,
                               atol=1e-12)


@pytest.mark.parametrize("w", [Wrench(12.0, 0.3, -0.2, 0.05), Wrench(15.0, -0.5, 0.5, -0.03),
                               Wrench(8.0, 0.0, 0.0, 0.0)])
def test_round_trip_unsaturated(mixer, w):
    out = mixer.mix(w)
    assert not out.saturated
    np.testing.assert_allclose(out.achieved.virtual(), w.virtual(), atol=1e-9)
    # thrust → speed → command → speed reproduces the thrust
    m, af = mixer.airframe.motor, mixer.airframe
    v = af.battery.nominal_v
    for t, u in zip(out.thrusts, out.commands):
        assert af.k_T * m.speed(u, v, v) ** 2 == pytest.approx(t, rel=1e-9)


def test_roll_pitch_kept_thrust_given_up(mixer):
    lo, hi = mixer.bounds()
    w = Wrench(4 * hi[0] * 0.95, 0.9, 0.0, 0.0)  # near full thrust plus a big roll moment
    out = mixer.mix(w)
    assert out.saturated
    assert out.achieved.mx == pytest.approx(0.9, rel=1e-9)
    assert out.achieved.thrust < w.thrust
    assert max(out.thrusts) <= hi[0] + 1e-12 and min(out.thrusts) >= lo[0] - 1e-12


def test_roll_pitch_scaled_keeping_direction_when_impossible(mixer):
    lo, hi = mixer.bounds()
    w = Wrench(12.0, 3.0, 1.5, 0.0)  # more moment than the arms can give
    out = mixer.mix(w)
    a = out.achieved
    assert a.mx < 3.0 and a.mx / a.my == pytest.approx(2.0, rel=1e-9)
    assert min(out.thrusts) >= 0.0


def test_yaw_given_up_before_thrust(mixer):
    lo, hi = mixer.bounds()
    w = Wrench(4 * hi[0] * 0.9, 0.0, 0.0, 0.5)
    out = mixer.mix(w)
    assert out.saturated
    assert out.achieved.thrust == pytest.approx(w.thrust, rel=1e-9)
    assert 0.0 <= out.achieved.mz < 0.5


def test_never_negative_thrust(quad):
    m = Mixer(quad)
    for w in (Wrench(-5.0, 0, 0, 0), Wrench(0.0, -2.0, 1.0, -0.3), Wrench(1.0, 0, 0, 5.0)):
        out = m.mix(w)
        assert min(out.thrusts) >= 0.0 and min(out.commands) >= 0.0


def test_sagging_battery_raises_the_command_not_the_speed(mixer, quad):
    w = Wrench(quad.mass * G)
    full = mixer.mix(w, 12.6)
    sag = mixer.mix(w, 10.5)
    np.testing.assert_allclose(full.omegas, sag.omegas)
    assert all(b > a for a, b in zip(full.commands, sag.commands))
    m = quad.motor
    for u, om in zip(sag.commands, sag.omegas):
        assert m.speed(u, 10.5, quad.battery.nominal_v) == pytest.approx(om, rel=1e-9)


def test_motor_gain_compensated_in_command(mixer, quad):
    w = Wrench(quad.mass * G)
    gains = (0.7, 1.0, 1.0, 1.0)
    out = mixer.mix(w, None, gains)
    v = quad.battery.nominal_v
    assert 0.7 * quad.motor.speed(out.commands[0], v, v) == pytest.approx(out.omegas[0], rel=1e-9)


def _learn(quad, a_true, hover_fraction=1.0, t_end=8.0):
    """Hover-level commands to a plant motor with gain a_true; ESC reports every 20 ms."""
    est = MotorGainEstimator(quad, MotorGainConfig.for_airframe(quad))
    plant = Plant(quad, gains=a_true, omega0=quad.hover_omega() * math.sqrt(hover_fraction))
    mixer = Mixer(quad)
    frame, dt = 0.02, 0.001
    for k in range(int(t_end / frame)):
        out = mixer.mix(Wrench(quad.mass * G * hover_fraction), None, est.gains)
        plant.u = list(out.commands)
        for _ in range(20):
            plant.step(dt)
        est.update(out.commands, plant.omega, None, frame)
    return est.gains


def test_motor_gain_07_is_learned(quad):
    a = _learn(quad, (0.7, 1.0, 1.0, 1.0))
    np.testing.assert_allclose(a, (0.7, 1.0, 1.0, 1.0), atol=0.01)


def test_motor_gain_frozen_far_from_hover(quad):
    a = _learn(quad, (0.7, 1.0, 1.0, 1.0), hover_fraction=0.3, t_end=2.0)
    np.testing.assert_allclose(a, 1.0)
