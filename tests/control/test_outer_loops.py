"""Altitude, position/velocity and pilot-tilt laws: closed forms, signs, closed loops."""

import math

import numpy as np
import pytest
from ctl_plant import Plant, fly, settle_time

from mavhil.airframe import G
from mavhil.geometry import euler_to_quat, quat_rotate, quat_to_euler

from companion.allocation import Mixer
from companion.control import (AltitudeController, AltitudeGains, AltitudeSetpoint,
                               AttitudeSetpoint, NonlinearController, NonlinearGains,
                               PilotGains, PilotInput, PilotTilt, PositionController,
                               PositionGains, PositionSetpoint, TiltPdController, TiltPdGains,
                               pilot_attitude, stick_to_tilt, thrust_to_attitude)
from companion.estimate import Estimate

LEVEL = (1.0, 0.0, 0.0, 0.0)


def est(q=LEVEL, h=0.0, hd=0.0, p=None, v=None):
    return Estimate(0.0, tuple(q), (0.0, 0.0, 0.0), p_w=p, v_w=v, altitude=h, climb_rate=hd)


# ---------------------------------------------------------------- altitude

def test_altitude_feed_forward_level_and_tilted(quad):
    c = AltitudeController(AltitudeGains.for_airframe(quad, ki=0.0))
    assert c.update(est(h=2.0), AltitudeSetpoint(2.0), 0.02) == pytest.approx(quad.mass * G)
    q = euler_to_quat(0.3, 0.2, 1.0)
    t = c.update(est(q, h=2.0), AltitudeSetpoint(2.0), 0.02)
    assert t == pytest.approx(quad.mass * G / (math.cos(0.3) * math.cos(0.2)))


def test_altitude_pid_closed_form_inside_limits():
    g = AltitudeGains(mass=1.0, kp=10.0, kd=5.0, ki=0.0, v_up=100, v_down=100, thrust_max=100)
    t = AltitudeController(g).update(est(h=1.0, hd=0.2), AltitudeSetpoint(1.1, 0.5), 0.02)
    assert t == pytest.approx(G + 10.0 * 0.1 + 5.0 * (0.5 - 0.2))


def test_altitude_climb_rate_limit():
    g = AltitudeGains(mass=1.0, kp=10.0, kd=5.0, ki=0.0, v_up=1.0, v_down=0.5, thrust_max=100)
    c = AltitudeController(g)
    assert c.update(est(h=0.0, hd=1.0), AltitudeSetpoint(10.0), 0.02) == pytest.approx(G)
    assert c.update(est(h=10.0, hd=-0.5), AltitudeSetpoint(0.0), 0.02) == pytest.approx(G)


def test_altitude_integrator_held_at_thrust_limit():
    g = AltitudeGains(mass=1.0, ki=5.0, thrust_max=12.0, i_max=100.0)
    c = AltitudeController(g)
    for _ in range(100):
        assert c.update(est(h=0.0), AltitudeSetpoint(0.5), 0.02) <= 12.0
    assert c.integral == 0.0


def test_climb_rate_mode_moves_the_target():
    c = AltitudeController(AltitudeGains(v_up=1.0))
    c.update(est(h=3.0), AltitudeSetpoint(None, 5.0), 0.02)
    for _ in range(49):
        c.update(est(h=3.0), AltitudeSetpoint(None, 5.0), 0.02)
    assert c.target == pytest.approx(4.0)


def test_altitude_step_1m(quad):
    """1 m step: settles to 2 % in ≤ 2.0 s, overshoot ≤ 5 %, through the attitude law + mixer."""
    alt = AltitudeController(AltitudeGains.for_airframe(quad))
    att = TiltPdController(TiltPdGains())
    mixer = Mixer(quad)

    def control(e, t, dt):
        thrust = alt.update(e, AltitudeSetpoint(1.0), dt)
        out = mixer.mix(att.update(e, AttitudeSetpoint(LEVEL, thrust), dt))
        return out.commands, None

    t, _, p, _ = fly(Plant(quad), control, 4.0)
    h = -p[:, 2]
    assert h.max() <= 1.05
    assert settle_time(t, h - 1.0, 0.02) <= 2.0


# ---------------------------------------------------------------- position

def test_thrust_to_attitude_hover_and_yaw():
    tn, q = thrust_to_attitude((0.0, 0.0, -10.0), 0.7)
    assert tn == pytest.approx(10.0)
    np.testing.assert_allclose(quat_to_euler(q), (0.0, 0.0, 0.7), atol=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_thrust_vector_is_along_body_minus_z(yaw):
    t_w = (3.0, -2.0, -9.0)
    tn, q = thrust_to_attitude(t_w, yaw)
    np.testing.assert_allclose(np.array(quat_rotate(q, (0, 0, -1))) * tn, t_w, atol=1e-9)
    x_b = quat_rotate(q, (1, 0, 0))
    assert math.atan2(x_b[1], x_b[0]) == pytest.approx(yaw, abs=1e-9)


def test_position_zero_error_hovers():
    c = PositionController(PositionGains(mass=2.0))
    sp = c.update(est(p=(1, 2, -3), v=(0, 0, 0)), PositionSetpoint((1, 2, -3), yaw=0.4), 0.02)
    assert sp.thrust == pytest.approx(2.0 * G)
    np.testing.assert_allclose(quat_to_euler(sp.q_d), (0, 0, 0.4), atol=1e-12)


def test_position_error_east_tilts_east_and_is_limited():
    g = PositionGains(tilt_max=0.3)
    c = PositionController(g)
    sp = c.update(est(p=(0, 0, -3), v=(0, 0, 0)), PositionSetpoint((0, 100.0, -3)), 0.02)
    thrust_dir = quat_rotate(sp.q_d, (0, 0, -1))
    assert thrust_dir[1] > 0 and abs(thrust_dir[0]) < 1e-12
    assert math.acos(-thrust_dir[2]) == pytest.approx(0.3)


def test_velocity_mode():
    g = PositionGains(kd_xy=2.0)
    c = PositionController(g)
    c.update(est(p=None, v=(0, 0, 0)), PositionSetpoint(None, (1.0, 0.0, 0.0)), 0.02)
    assert c.a_d == pytest.approx((2.0, 0.0, 0.0))


def test_position_hold_closed_loop(quad):
    pos = PositionController(PositionGains(mass=quad.mass, thrust_max=quad.max_thrust()))
    att = NonlinearController(NonlinearGains())
    mixer = Mixer(quad)

    def control(e, t, dt):
        sp = pos.update(e, PositionSetpoint((1.0, -1.0, -2.0), yaw=0.5), dt)
        return mixer.mix(att.update(e, sp, dt)).commands, None

    plant = Plant(quad)
    plant.s.p = [0.0, 0.0, -2.0]
    t, q, p, _ = fly(plant, control, 8.0)
    np.testing.assert_allclose(p[-1], (1.0, -1.0, -2.0), atol=0.03)
    assert quat_to_euler(q[-1])[2] == pytest.approx(0.5, abs=0.02)


# ---------------------------------------------------------------- pilot tilt

def test_pilot_zero_tilt_is_level_with_yaw():
    np.testing.assert_allclose(quat_to_euler(pilot_attitude(0.0, 1.0, 0.8)), (0, 0, 0.8), atol=1e-12)


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, 2.0, -2.8])
def test_remote_tilted_east_pushes_east_whatever_the_heading(heading):
    """γ = π/2 (east): thrust (body −z) gets a +east, zero-north component; θ = arcsin(K_s α)."""
    q = pilot_attitude(0.2, math.pi / 2, heading, k_s=1.5)
    thrust_dir = quat_rotate(q, (0, 0, -1))
    assert thrust_dir[1] == pytest.approx(math.sin(math.asin(0.3)))
    assert thrust_dir[0] == pytest.approx(0.0, abs=1e-12)
    x_b = quat_rotate(q, (1, 0, 0))  # the heading is kept
    assert math.atan2(x_b[1], x_b[0]) == pytest.approx(math.atan2(math.sin(heading), math.cos(heading)),
                                                       abs=0.12)


def test_pilot_quaternion_is_the_papers_form_at_zero_yaw():
    g, a, ks = 0.7, 0.3, 1.2
    th = math.asin(ks * a)
    np.testing.assert_allclose(pilot_attitude(a, g, 0.0, ks),
                               (math.cos(th / 2), math.sin(th / 2) * math.sin(g),
                                -math.sin(th / 2) * math.cos(g), 0.0), atol=1e-12)


def test_stick_in_pilot_frame():
    # pilot facing east pushes the stick forward: the tilt points east
    alpha, gamma = stick_to_tilt(1.0, 0.0, pilot_heading=math.pi / 2, alpha_max=0.5)
    assert (alpha, gamma) == pytest.approx((0.5, math.pi / 2))
    assert stick_to_tilt(0.0, 0.0) == (0.0, 0.0)


@pytest.mark.parametrize("heading", [0.0, 2.2])
def test_vehicle_accelerates_east_in_closed_loop(quad, hover_thrust, heading):
    pilot = PilotTilt(PilotGains(thrust_max=hover_thrust / 0.95))
    att = TiltPdController(TiltPdGains())
    mixer = Mixer(quad)
    cmd = PilotInput(alpha=0.15, gamma=math.pi / 2, throttle=1.0)

    def control(e, t, dt):
        return mixer.mix(att.update(e, pilot.update(e, cmd, dt), dt)).commands, None

    plant = Plant(quad)
    plant.s.q = list(euler_to_quat(0.0, 0.0, heading))
    _, _, p, v = fly(plant, control, 1.5)
    assert v[-1][1] > 1.0
    assert abs(v[-1][0]) < 0.1 * v[-1][1]


def test_velocity_mode_tilt_is_a_velocity():
    pilot = PilotTilt(PilotGains(v_max_xy=4.0, tilt_max=0.5, k_s=1.0))
    sp = pilot.velocity(est(), PilotInput(alpha=math.sin(0.5), gamma=math.pi, throttle=0.5), 0.02)
    np.testing.assert_allclose(sp.v_w, (-4.0, 0.0, -0.75), atol=1e-12)
    assert sp.p_w is None
