"""Attitude laws: all-zero case, signs, quaternion sign, closed loop around the test plant."""

import math

import numpy as np
import pytest
from ctl_plant import Plant, attitude_loop, angle_to_deg, euler_deg, fly, settle_time

from mavhil.geometry import euler_to_quat, quat_normalize

from companion.control import (AttitudeSetpoint, BacksteppingController, BacksteppingGains,
                               LqrController, LqrGains, NonlinearController, NonlinearGains,
                               PidController, PidGains, TiltPdController, TiltPdGains, Wrench)
from companion.estimate import Estimate

LAWS = {
    "pid": lambda: PidController(PidGains()),
    "pid_back_calc": lambda: PidController(PidGains(anti_windup="back_calc")),
    "quaternion": lambda: TiltPdController(TiltPdGains()),
    "nonlinear": lambda: NonlinearController(NonlinearGains()),
    "nonlinear_tilt_priority": lambda: NonlinearController(NonlinearGains(yaw_weight=0.3)),
    "backstepping": lambda: BacksteppingController(BacksteppingGains()),
    "lqr": lambda: LqrController(LqrGains()),
}
LEVEL = (1.0, 0.0, 0.0, 0.0)


def est(q=LEVEL, w=(0.0, 0.0, 0.0)):
    return Estimate(0.0, tuple(q), tuple(w))


@pytest.mark.parametrize("name", LAWS)
def test_all_zero_gives_zero_moments_and_passes_thrust(name):
    law = LAWS[name]()
    w = law.update(est(), AttitudeSetpoint(LEVEL, 7.5), 0.02)
    assert isinstance(w, Wrench)
    np.testing.assert_allclose((w.mx, w.my, w.mz), 0.0, atol=1e-12)
    assert w.thrust == 7.5


@pytest.mark.parametrize("name", LAWS)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_moment_turns_toward_target(name, axis):
    """A target rotated +5° about a body axis asks for a positive moment about that axis."""
    angles = [0.0, 0.0, 0.0]
    angles[axis] = math.radians(5.0)
    q_d = euler_to_quat(*angles)
    m = LAWS[name]().update(est(), AttitudeSetpoint(q_d, 10.0), 0.02)
    ms = (m.mx, m.my, m.mz)
    assert ms[axis] > 0.0
    others = [ms[k] for k in range(3) if k != axis]
    np.testing.assert_allclose(others, 0.0, atol=1e-9)


@pytest.mark.parametrize("name", LAWS)
def test_rate_damping_opposes_rotation(name):
    m = LAWS[name]().update(est(w=(1.0, -1.0, 0.5)), AttitudeSetpoint(LEVEL, 10.0), 0.02)
    assert m.mx < 0.0 and m.my > 0.0 and m.mz < 0.0


@pytest.mark.parametrize("name", LAWS)
def test_quaternion_sign_does_not_matter(name):
    q = quat_normalize((0.9, 0.2, -0.3, 0.25))
    q_d = euler_to_quat(0.1, -0.2, 2.5)
    w_rate = (0.3, -0.2, 0.1)
    a = LAWS[name]().update(est(q, w_rate), AttitudeSetpoint(q_d, 5.0), 0.02)
    b = LAWS[name]().update(est(tuple(-v for v in q), w_rate),
                            AttitudeSetpoint(tuple(-v for v in q_d), 5.0), 0.02)
    np.testing.assert_allclose(a.virtual(), b.virtual(), atol=1e-12)


INITIAL = {
    "roll": euler_to_quat(math.pi / 4, 0.0, 0.0),
    "pitch_roll": quat_normalize((math.cos(math.pi / 8), 0.6 * math.sin(math.pi / 8),
                                  -0.8 * math.sin(math.pi / 8), 0.0)),
}


@pytest.mark.parametrize("start", INITIAL)
@pytest.mark.parametrize("name", LAWS)
def test_recovers_from_quarter_pi_tilt(quad, hover_thrust, name, start):
    """π/4 initial tilt → within 2° in ≤ 1.0 s: 50 Hz, 20 ms delay, motor lag, q sign flipping."""
    plant = Plant(quad)
    plant.s.q = list(INITIAL[start])
    t, q, _, _ = fly(plant, attitude_loop(quad, LAWS[name](), AttitudeSetpoint(LEVEL, hover_thrust)),
                     2.0)
    err = angle_to_deg(q, LEVEL)
    assert err[0] == pytest.approx(45.0)
    assert settle_time(t, err, 2.0) <= 1.0


@pytest.mark.parametrize("name", LAWS)
def test_roll_step_20_deg(quad, hover_thrust, name):
    """20° roll step: within 2 % (0.4°) in ≤ 1.5 s, overshoot ≤ 10 %."""
    plant = Plant(quad)
    q_d = euler_to_quat(math.radians(20.0), 0.0, 0.0)
    t, q, _, _ = fly(plant, attitude_loop(quad, LAWS[name](), AttitudeSetpoint(q_d, hover_thrust)),
                     2.5)
    roll = euler_deg(q)[:, 0]
    assert roll.max() <= 22.0
    assert settle_time(t, roll - 20.0, 0.4) <= 1.5


def test_published_pid_gains_as_moments_do_not_fly_with_delay(quad, hover_thrust):
    """The 1.25 kg quad's gains taken 1:1 as N·m/rad have ζ ≈ 0.08: with the 20 ms link and
    motor lag the loop diverges (documented in companion/control/pid.py)."""
    plant = Plant(quad)
    plant.s.q = list(euler_to_quat(math.radians(10.0), 0.0, 0.0))
    law = PidController(PidGains.published_1250())
    t, q, _, _ = fly(plant, attitude_loop(quad, law, AttitudeSetpoint(LEVEL, hover_thrust)), 2.0)
    assert angle_to_deg(q, LEVEL)[-500:].max() > 10.0


def test_lecture_pd_recovers_in_under_two_seconds(quad, hover_thrust):
    """The lecture: "the angles are stabilized in less than 2 seconds" from π/4."""
    plant = Plant(quad)
    plant.s.q = list(INITIAL["roll"])
    law = PidController(PidGains.lecture_pd())
    t, q, _, _ = fly(plant, attitude_loop(quad, law, AttitudeSetpoint(LEVEL, hover_thrust)), 2.5)
    assert settle_time(t, angle_to_deg(q, LEVEL), 2.0) < 2.0
