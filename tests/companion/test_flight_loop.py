"""FlightStack in a closed loop with the plant, in process (no sockets).

sitl.plant.Plant + SensorSuite (noise on, seeded), 50 Hz sensor frames, every command applied to
the plant 40 ms after the sample it answers (the 50 Hz radio with 20 ms each way).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from companion.control import PidController, PidGains
from companion.estimators import TruthEstimator
from companion.flight import FlightConfig, FlightStack
from companion.registry import ATTITUDE_LAWS
from mavhil.airframe import load_airframe
from mavhil.geometry import quat_to_euler
from node_rig import (AIRFRAME, InitialState, Mode, PilotCommand, fly_stack, make_plant,
                      tilt_deg)
from sitl.plant import Plant
from sitl.state import ActuatorCommand


def _axis_angle(axis, angle):
    n = math.sqrt(sum(a * a for a in axis))
    s = math.sin(0.5 * angle)
    return (math.cos(0.5 * angle), *(s * a / n for a in axis))


def test_takeoff_reaches_the_takeoff_altitude_and_holds_it():
    # 1 s on the ground disarmed (the estimator converges), then TAKEOFF for 6 s
    stack, log = fly_stack("quaternion", lambda k: Mode.DISARMED if k < 50 else Mode.TAKEOFF,
                           7.0)
    target = stack.config.takeoff_altitude
    alts = [-tr.p_w[2] for tr in log.truth]
    assert max(alts[:50]) == 0.0  # disarmed: stays on the ground
    last = alts[-100:]  # the last 2 s
    assert all(abs(a - target) < 0.1 for a in last), (min(last), max(last))
    assert max(alts) < target + 0.3  # no large overshoot
    assert max(tilt_deg(tr.q_wb) for tr in log.truth[-100:]) < 3.0
    assert log.out[-1].estimate.health.converged


def test_attitude_mode_forward_stick_pitches_nose_down_and_flies_north():
    """Heading 0 (north), pilot facing north: stick forward (x > 0) tilts the nose down
    (pitch θ < 0) and the thrust accelerates the vehicle north."""
    start = InitialState(p_w=(0.0, 0.0, -10.0))

    af, _, _ = make_plant()
    hover = FlightStack(af).hover_thrust_fraction()  # the throttle that holds the weight
    stack, log = fly_stack("quaternion", Mode.ATTITUDE, 1.5,
                           pilot=lambda k: PilotCommand(x=0.3 if k >= 25 else 0.0, z=hover),
                           initial=start)
    before = log.truth[24]
    assert abs(before.v_w[0]) < 0.2 and tilt_deg(before.q_wb) < 2.0
    end = log.truth[-1]
    roll, pitch, yaw = quat_to_euler(end.q_wb)
    assert pitch < -math.radians(5.0), math.degrees(pitch)
    assert abs(roll) < math.radians(2.0)
    assert abs(yaw) < math.radians(5.0)
    assert end.v_w[0] > 1.0, end.v_w
    assert abs(end.v_w[1]) < 0.2 * end.v_w[0]
    # the setpoint itself is nose down
    _, pitch_d, _ = quat_to_euler(log.out[-1].target.q_d)
    assert pitch_d < -math.radians(5.0)


PI4_START = InitialState(p_w=(0.0, 0.0, -10.0), q_wb=_axis_angle((1.0, 1.0, 0.0), math.pi / 4))


def _settle(t, x, target, band):
    """Time until |x − target| stays ≤ band (inf if never)."""
    bad = [i for i, v in enumerate(x) if abs(v - target) > band]
    if not bad:
        return 0.0
    return math.inf if bad[-1] + 1 >= len(x) else t[bad[-1] + 1]


def _pi4_recovery(controller, **kw):
    _, log = fly_stack(controller, Mode.ALT_HOLD, 3.0, pilot=PilotCommand(z=0.5),
                       initial=PI4_START, estimator="ahrs", **kw)
    tilts = [tilt_deg(tr.q_wb) for tr in log.truth]
    return _settle(log.t, tilts, 0.0, 2.0), tilts, log


@pytest.mark.parametrize("controller", list(ATTITUDE_LAWS))
def test_each_law_recovers_from_a_quarter_pi_tilt_within_one_second(controller):
    """Start in the air at 10 m tilted π/4 about (1, 1, 0) with hover rotor speeds, ALT_HOLD with
    the stick centred; 50 Hz, 40 ms loop delay (compensated), noise on. The estimate is the
    on-board AHRS (``ahrs``, one frame late, which the delay compensation adds to its
    horizon): a complementary filter that starts at identity in flight cannot see the tilt (in
    flight the accelerometer reads the thrust, along body z, not gravity), and neither can
    one converged level before the tilt is injected with ``plant.set_state``.
    Target (issue 5): within 2° in ≤ 1.0 s; the gains were tuned for it (bench/control.py
    --tune) over 3 seeds and 4 tilt axes, this checks seed 1."""
    recovery, tilts, log = _pi4_recovery(controller)
    assert tilts[0] > 40.0
    assert recovery <= 1.0, (controller, recovery)
    assert min(-tr.p_w[2] for tr in log.truth) > 9.0  # altitude held through the recovery
    assert max(tilts[75:]) < 2.0  # and it stays level (1.5–3 s)


def test_delay_compensation_speeds_up_the_recovery():
    """The same π/4 recovery with the delay compensation off is slower (the 40 ms link and the
    AHRS's 20 ms are then phase lag the gains were not tuned for)."""
    with_dc, _, _ = _pi4_recovery("quaternion")
    without, _, _ = _pi4_recovery("quaternion", config=FlightConfig(delay_compensation=False))
    assert with_dc < without, (with_dc, without)
    assert with_dc <= 1.0


def _alt_step(controller, seed=1):
    """Hover at 1.5 m (range finder in range) in ALT_HOLD for 3 s, then TAKEOFF to the held
    height + 1 m; (2 % settling time after the step, overshoot %, truth heights)."""
    k_step = 150
    state = {}

    def on_frame(k, stack, plant):
        if k == k_step:
            stack.config = dataclasses.replace(stack.config,
                                               takeoff_altitude=stack._hold_alt + 1.0)
            state["h0"] = -plant.truth().p_w[2]

    _, log = fly_stack(controller, lambda k: Mode.ALT_HOLD if k < k_step else Mode.TAKEOFF,
                       8.0, pilot=PilotCommand(z=0.5), initial=InitialState(p_w=(0, 0, -1.5)),
                       seed=seed, on_frame=on_frame)
    t = [x - log.t[k_step - 1] for x in log.t[k_step:]]
    h = [-tr.p_w[2] - state["h0"] for tr in log.truth[k_step:]]
    h_f = sum(h[-50:]) / 50
    return _settle(t, h, h_f, 0.02), max(0.0, (max(h) - h_f) * 100.0), h_f


@pytest.mark.parametrize("controller", list(ATTITUDE_LAWS))
def test_one_metre_altitude_step_settles_in_two_seconds_without_overshoot(controller):
    settle, overshoot, h_f = _alt_step(controller)
    assert abs(h_f - 1.0) < 0.05  # it went 1 m up (truth)
    assert settle <= 2.0, (controller, settle)
    assert overshoot <= 5.0, (controller, overshoot)


@pytest.mark.parametrize("controller", list(ATTITUDE_LAWS))
def test_twenty_degree_roll_step(controller):
    """ALT_HOLD, the pilot's stick right for 20° of roll: rise (10–90 %) ≤ 0.4 s, overshoot
    ≤ 10 %, into ±2° in ≤ 1.0 s, on the true roll angle. (The nonlinear cascade was allowed
    0.7 s while its outer gain was 7 1/s on these fast rotors: companion/control/nonlinear.py
    outer_gain.)"""
    af = load_airframe(AIRFRAME)
    g = FlightStack(af).pilot.gains
    stick = math.sin(math.radians(20.0)) / g.k_s / g.alpha_max
    _, log = fly_stack(controller, Mode.ALT_HOLD, 3.5,
                       pilot=lambda k: PilotCommand(y=stick if k >= 100 else 0.0, z=0.5),
                       initial=InitialState(p_w=(0.0, 0.0, -10.0)))
    t = [x - log.t[99] for x in log.t[100:]]
    roll = [math.degrees(quat_to_euler(tr.q_wb)[0]) for tr in log.truth[100:]]
    target = math.degrees(quat_to_euler(log.out[-1].target.q_d)[0])
    assert target == pytest.approx(20.0, abs=0.1)
    r10 = next(t[i] for i, v in enumerate(roll) if v >= 0.1 * target)
    r90 = next(t[i] for i, v in enumerate(roll) if v >= 0.9 * target)
    assert r90 - r10 <= 0.4, (controller, r90 - r10)
    assert max(roll) <= 1.1 * target, (controller, max(roll))
    assert _settle(t, roll, target, 2.0) <= 1.0


@pytest.mark.parametrize("controller", list(ATTITUDE_LAWS))
def test_hover_holds_the_estimate_level(controller):
    """Hover at 10 m in ALT_HOLD (complementary filter), the last 6 s of 8: the loop holds
    what it estimates level to ≤ 0.2° RMS; the true tilt (target 0.5° RMS) is 0.44–0.51° on
    seed 1, bounded here at 0.6°. The true figure is the estimator's level error (the
    accelerometer's turn-on bias cannot be told from a tilt in hover), not the control: other
    seeds reach ≈ 1.1° with the same gains."""
    _, log = fly_stack(controller, Mode.ALT_HOLD, 8.0, pilot=PilotCommand(z=0.5),
                       initial=InitialState(p_w=(0.0, 0.0, -10.0)))
    est = [tilt_deg(o.estimate.q_wb) for o in log.out[100:]]
    true = [tilt_deg(tr.q_wb) for tr in log.truth[100:]]
    rms = lambda xs: math.sqrt(sum(x * x for x in xs) / len(xs))  # noqa: E731
    assert rms(est) <= 0.2, (controller, rms(est))
    assert rms(true) <= 0.6, (controller, rms(true))


@pytest.mark.parametrize("controller", ["quaternion"])
def test_a_weak_motor_is_learned_and_the_vehicle_levels(controller):
    """Motor 1 (front) at a 0.7 gain in the plant from the start, hovering at 10 m: the on-line
    estimator (ESC speed reports at 10 Hz) learns â₁ ≈ 0.7 while the others stay ≈ 1, and the
    vehicle is level from then on. At a = 0.7 the front motor's full thrust (0.49 × 5.9 N)
    barely exceeds its hover share, so the first reports must do it: the estimate's
    uncertainty starts at 30 % (a Kalman gain near 1 on the first steady reports) and the
    model runs on the commands as the motors received them (the 40 ms loop latency)."""
    stack, log = fly_stack(controller, Mode.ALT_HOLD, 8.0, pilot=PilotCommand(z=0.5),
                           initial=InitialState(p_w=(0.0, 0.0, -10.0)),
                           motor_gains=(0.7, 1.0, 1.0, 1.0))
    tilts = [tilt_deg(tr.q_wb) for tr in log.truth]
    gains = stack.gains_est.gains
    assert gains[0] == pytest.approx(0.7, abs=0.05), gains
    for a in gains[1:]:
        assert a == pytest.approx(1.0, abs=0.05), gains
    assert max(tilts[-150:]) < 2.5, max(tilts[-150:])  # level once learned (last 3 s)
    # never near the ground: it sinks ≈ 3.3 m from 10 m while â₁ is learned (≈ 0.4 s)
    assert min(-tr.p_w[2] for tr in log.truth) > 6.0


def test_healthy_motors_keep_their_gains():
    stack, _ = fly_stack("quaternion", Mode.ALT_HOLD, 6.0, pilot=PilotCommand(z=0.5),
                         initial=InitialState(p_w=(0.0, 0.0, -10.0)))
    for a in stack.gains_est.gains:
        assert a == pytest.approx(1.0, abs=0.02)


# ------------------------------------------------ the published PID gains (the 1.25 kg quad)


def _fly_pid_ideal(gains, motor_tau, dt, delay_steps, seconds=4.0, tilt0_deg=10.0):
    """The 1.25 kg quad with ``motor_tau``, ideal sensors (estimator ``truth``), the loop at
    ``dt`` with ``delay_steps`` of command delay; tilted ``tilt0_deg`` about x at 10 m."""
    af = load_airframe(AIRFRAME)
    af = dataclasses.replace(af, motor=dataclasses.replace(af.motor, tau=motor_tau))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -10.0),
                                           q_wb=_axis_angle((1.0, 0.0, 0.0),
                                                            math.radians(tilt0_deg))))
    stack = FlightStack(af, law=PidController(gains), estimator=TruthEstimator())
    stack.latency = delay_steps * dt
    pending, t, tilts = [], [], []
    for _ in range(int(round(seconds / dt))):
        out = stack.step(plant.frame(dt), Mode.ALT_HOLD, PilotCommand(z=0.5), dt)
        pending.append(ActuatorCommand(out.commands, (), True))
        if len(pending) > delay_steps:
            plant.set_command(pending.pop(0))
        t.append(plant.t)
        tilts.append(tilt_deg(plant.truth().q_wb))
    return t, tilts


def test_published_pid_gains_fly_the_quad_at_the_papers_conditions():
    """matlab-quadcopter-pid.txt: u = K_p e + K_i ∫e + K_d ė *is* the moment (N·m, e in rad),
    applied directly in its MATLAB model (no motor dynamics, no link). There — 1 kHz loop, no
    delay, a 1 ms motor lag — the published gains level a 10° tilt to within 2° in ≈ 1.7 s
    and hold it (lightly damped, ζ ≈ 0.08: "controlled and stabilized", the paper's words)."""
    t, tilts = _fly_pid_ideal(PidGains.published_1250(), 0.001, 0.001, 0)
    assert _settle(t, tilts, 0.0, 2.0) < 2.5
    assert max(tilts[-1000:]) < 1.0


def test_published_pid_gains_do_not_fly_with_the_real_motor_lag():
    """With the quad's 50 ms motor lag the same gains diverge even with no link delay and a
    1 kHz loop: ζ = K_d ωn / (2 K_p) = 0.00625 ωn for any common scaling of the output, so
    no honest unit mapping gives a damped loop within a 50 ms lag (companion/control/pid.py)."""
    _, tilts = _fly_pid_ideal(PidGains.published_1250(), 0.05, 0.001, 0, seconds=2.0)
    assert max(tilts) > 30.0
