"""The tilting tri-rotor's bundled scenarios (the tri-rotor study, backstepping-tilting-trirotor.txt,
§4): the ellipse, the zigzag and the hover with changing attitude, flown in-process through the
scenario runner (plant, companion with its TriRotorStack, scripted ground station), scored from
truth against the reference trajectory; backstepping against the study's comparison PID; the
``[trajectory]`` schema and its errors; the reference trajectories and the tracking metrics."""

import dataclasses
import pickle
import math
from collections import deque

import numpy as np
import pytest

from companion.control import BacksteppingController, BacksteppingGains, PoseSetpoint
from companion.control.pid_pose import PidPoseController, PidPoseGains
from companion.estimate import Estimate
from companion.modes import Mode
from companion.assembly import build_stack
from companion.trirotor import TriRotorStack
from mavhil.airframe import G, load_airframe
from mavhil.errors import ConfigError
from testbed import run as run_mod
from testbed.run import FlightLog, FlightResult, run_scenario
from testbed.scenario import load_scenario, parse_scenario, with_companion
from testbed.score import score
from companion.trajectory import TrajectorySpec, pose_function
from mavhil.geometry import euler_to_quat
from sitl.plant import InitialState, Plant
from sitl.sensors import SensorConfig, SensorSuite
from sitl.state import ActuatorCommand

SCENARIOS = ("trirotor-ellipse", "trirotor-zigzag", "trirotor-attitude-hover")
_flights: dict = {}


def flown(name: str, controller: str | None = None) -> dict:
    """The scored in-process flight, once per (scenario, law) for the whole module."""
    key = (name, controller)
    if key not in _flights:
        sc = load_scenario(name)
        if controller is not None:
            sc = with_companion(sc, "controller", controller)
        _flights[key] = score(run_scenario(sc, in_process=True))
    return _flights[key]


# ---------------------------------------------------------------- the bundled scenarios


@pytest.mark.parametrize("name", SCENARIOS)
def test_each_trirotor_scenario_passes_its_criteria(name):
    report = flown(name)
    failed = [c for c in report["criteria"] if not c["passed"]]
    assert report["passed"], failed
    assert report["controller"] == "backstepping"
    assert not report["flight"]["crashed"]
    track = report["segments"]["track"]
    assert track["t0_s"] == pytest.approx(2.0)
    assert {"position", "attitude"} <= set(track)


def test_the_ellipse_is_tracked_with_a_level_attitude():
    track = flown("trirotor-ellipse")["segments"]["track"]
    # the reference climbs 4 m and comes back down: the altitude signal follows it frame by frame
    assert track["altitude"]["rms_error_m"] < 0.1
    assert track["attitude"]["tilt_max_deg"] < 2.0
    assert track["position"]["rms_error_m"] < 0.15


def test_backstepping_beats_pid_on_the_ellipse():
    """With matched gains (PidPoseGains.matching: the PD backstepping reduces to near hover),
    the difference is the structure: backstepping's acceleration feed-forward. The error of
    both is mostly the navigation estimate's (GPS white noise 0.3 m at 5 Hz), so the margin is
    small: measured 0.0935 m against 0.0964 m RMS. The largest error, one frame's, is the
    estimate's noise: 0.168 m against 0.166 m (0.172 against 0.176 before the nav EKF's height
    was led by the barometer, issue 16), so it is held only to the same few per cent."""
    bs, pid = flown("trirotor-ellipse"), flown("trirotor-ellipse", "pid")
    assert pid["controller"] == "pid" and not pid["flight"]["crashed"]
    b, p = bs["segments"]["track"]["position"], pid["segments"]["track"]["position"]
    assert b["rms_error_m"] < p["rms_error_m"]
    assert b["max_error_m"] < 1.05 * p["max_error_m"]


def test_backstepping_follows_the_changing_attitude_closer_than_pid():
    bs, pid = flown("trirotor-attitude-hover"), flown("trirotor-attitude-hover", "pid")
    b, p = bs["segments"]["track"]["attitude"], pid["segments"]["track"]["attitude"]
    assert b["rms_deg"] < p["rms_deg"]
    assert b["roll_max_deg"] < p["roll_max_deg"]
    assert b["max_deg"] < p["max_deg"]


# ---------------------------------------------------------------- the schema


def tri(**tables) -> dict:
    data = {"duration_s": 10.0, "vehicle": {"airframe": "trirotor"},
            "trajectory": {"kind": "ellipse"}, "initial": {"mode": "POSITION"}}
    data.update(tables)
    return data


def error_field(data: dict) -> str:
    with pytest.raises(ConfigError) as exc:
        parse_scenario(data, "test.toml")
    assert exc.value.source == "test.toml"
    return exc.value.field


def test_trajectory_defaults_are_the_study_and_the_plant_starts_at_its_start():
    sc = parse_scenario(tri(), "test.toml")
    tr = sc.trajectory
    assert (tr.kind, tr.period_s, tr.semi_axes, tr.altitude, tr.altitude_amplitude) == \
        ("ellipse", 40.0, (0.5, 0.5), 3.0, 2.0)
    assert tr.omega == pytest.approx(0.05 * math.pi)
    assert sc.initial.position == pytest.approx((0.5, 0.0, -1.0))  # up = 3 − 2 cos 0
    assert (sc.companion.controller, sc.companion.estimator) == ("backstepping", "nav")


@pytest.mark.parametrize("change, field", [
    ({"vehicle": {"airframe": "quad-1250"}}, "trajectory"),
    ({"trajectory": {}}, "trajectory.kind"),
    ({"trajectory": {"kind": "circle"}}, "trajectory.kind"),
    ({"trajectory": {"kind": "ellipse", "points": [[0, 0, 1], [1, 0, 1]]}}, "trajectory.points"),
    ({"trajectory": {"kind": "ellipse", "altitude": 2.0}}, "trajectory.altitude"),
    ({"trajectory": {"kind": "ellipse", "period_s": 0}}, "trajectory.period_s"),
    ({"trajectory": {"kind": "ellipse", "start_s": -1.0}}, "trajectory.start_s"),
    ({"trajectory": {"kind": "zigzag", "points": [[0, 0, 1]]}}, "trajectory.points"),
    ({"trajectory": {"kind": "zigzag", "points": [[0, 0, 1], [1, 1]]}}, "trajectory.points[1]"),
    ({"trajectory": {"kind": "zigzag", "points": [[0, 0, 1], [1, 1, 0.1]]}},
     "trajectory.points[1]"),
    ({"trajectory": {"kind": "zigzag", "speed": -0.1}}, "trajectory.speed"),
    ({"trajectory": {"kind": "attitude-hover", "amplitude": 1.0}}, "trajectory.amplitude"),
    ({"trajectory": {"kind": "attitude-hover", "position": [0, 0, 0]}}, "trajectory.position"),
    ({"trajectory": {"kind": "attitude-hover", "semi_axes": [1, 1]}}, "trajectory.semi_axes"),
    ({"companion": {"controller": "quaternion"}}, "companion.controller"),
    ({"companion": {"estimator": "complementary"}}, "companion.estimator"),
    ({"companion": {"output": "attitude"}}, "companion.output"),
    ({"vehicle": {"airframe": "trirotor", "gps_walk": "no"}}, "vehicle.gps_walk"),
])
def test_schema_errors_name_the_field(change, field):
    assert error_field(tri(**change)) == field


def test_the_controller_override_is_checked_like_the_file():
    sc = load_scenario("trirotor-ellipse")
    assert with_companion(sc, "controller", "pid").companion.controller == "pid"
    with pytest.raises(ConfigError) as exc:
        with_companion(sc, "controller", "lqr")
    assert exc.value.source == "--controller" and "pose law" in exc.value.problem
    # a quadrotor keeps its own laws
    assert with_companion(load_scenario("pi4-recovery"), "controller", "lqr").companion.controller == "lqr"


# ---------------------------------------------------------------- the references


@pytest.mark.parametrize("spec", [
    TrajectorySpec("ellipse", start_s=1.0),
    TrajectorySpec("zigzag", start_s=1.0),
    TrajectorySpec("attitude-hover", start_s=1.0),
])
def test_references_are_consistent_and_hold_their_start(spec):
    h = 1e-4
    before, at = spec.reference(0.0), spec.reference(1.0)
    assert before.p_w == pytest.approx(at.p_w) and before.euler == pytest.approx(at.euler)
    assert before.v_w == (0.0, 0.0, 0.0) and before.euler_rate == (0.0, 0.0, 0.0)
    for t in (3.3, 7.9, 12.5):  # away from the zigzag's corners
        r0, r1, r = spec.reference(t - h), spec.reference(t + h), spec.reference(t)
        np.testing.assert_allclose(np.subtract(r1.p_w, r0.p_w) / (2 * h), r.v_w, atol=1e-6)
        np.testing.assert_allclose(np.subtract(r1.v_w, r0.v_w) / (2 * h), r.a_w, atol=1e-6)
        np.testing.assert_allclose(np.subtract(r1.euler, r0.euler) / (2 * h), r.euler_rate,
                                   atol=1e-6)
        np.testing.assert_allclose(np.subtract(r1.euler_rate, r0.euler_rate) / (2 * h),
                                   r.euler_acc, atol=1e-6)


def test_the_study_ellipse_and_wobble_in_ned():
    e = TrajectorySpec("ellipse")
    r = e.reference(10.0)  # ωt = π/2: x = 0, y = 0.5, up = 3
    np.testing.assert_allclose(r.p_w, (0.0, 0.5, -3.0), atol=1e-12)
    assert e.reference(20.0).p_w == pytest.approx((-0.5, 0.0, -5.0))
    w = TrajectorySpec("attitude-hover").reference(10.0)
    assert w.euler == pytest.approx((0.0, 0.08, 0.08), abs=1e-12)
    assert w.p_w == (0.0, 0.0, -1.0)


def test_the_zigzag_flies_straight_legs_at_constant_speed_and_stops_at_the_last_corner():
    z = TrajectorySpec("zigzag", points=((0, 0, 1), (1, 1, 2), (2, 0, 1)), speed=0.5)
    leg = math.sqrt(3.0)
    assert z.duration_s() == pytest.approx(2 * leg / 0.5)
    assert z.reference(leg / 0.5).p_w == pytest.approx((1.0, 1.0, -2.0))
    assert math.hypot(*z.reference(1.0).v_w) == pytest.approx(0.5)
    mid = z.reference(0.5 * leg / 0.5).p_w
    assert mid == pytest.approx((0.5, 0.5, -1.5))
    end = z.reference(100.0)
    assert end.p_w == pytest.approx((2.0, 0.0, -1.0)) and end.v_w == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------- scoring


def fake_result(sc, offset=(0.0, 0.0, 0.0), roll=0.0) -> FlightResult:
    log = FlightLog()
    for k in range(int(sc.duration_s / 0.02)):
        t = k * 0.02
        r = sc.trajectory.reference(t)
        log.t.append(t)
        log.p_w.append(tuple(np.add(r.p_w, offset)))
        log.v_w.append(r.v_w)
        e = r.euler
        log.q_wb.append(tuple(euler_to_quat(e[0] + roll, e[1], e[2])))
        log.omega_b.append((0.0, 0.0, 0.0))
        log.motors.append((0.5, 0.5, 0.5))
        log.latency.append(0.04)
        log.on_ground.append(False)
        log.stick.append((0.0, 0.0, 0.5, 0.0))
        log.attitude_cmd.append(None)
        if abs(t - 2.0) < 1e-9:
            log.fired.append((t, "track", "mode"))
    return FlightResult(sc, "in-process", log, 1.0, len(log.t), [0.04], [100.0], 0, 0, 0, 0, 0,
                        0, [], len(log.t))


def test_tracking_metrics_are_zero_on_the_reference_and_the_offset_off_it():
    sc = load_scenario("trirotor-attitude-hover")
    sc = dataclasses.replace(sc, duration_s=10.0)
    track = score(fake_result(sc))["segments"]["track"]
    assert track["position"]["rms_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert track["attitude"]["max_deg"] == pytest.approx(0.0, abs=1e-5)
    assert track["attitude"]["tilt_max_deg"] > 4.0  # it follows the 0.08 rad wobble
    off = score(fake_result(sc, offset=(0.03, 0.0, -0.04), roll=math.radians(1.0)))
    track = off["segments"]["track"]
    assert track["position"]["rms_error_m"] == pytest.approx(0.05)
    assert track["position"]["max_error_m"] == pytest.approx(0.05)
    assert track["position"]["rms_vertical_m"] == pytest.approx(0.04)
    assert track["position"]["rms_horizontal_m"] == pytest.approx(0.03)
    assert track["attitude"]["roll_max_deg"] == pytest.approx(1.0, rel=1e-6)
    assert track["attitude"]["pitch_max_deg"] == pytest.approx(0.0, abs=1e-6)
    assert track["altitude"]["rms_error_m"] == pytest.approx(0.04)


# ---------------------------------------------------------------- the stack and the PID law


def test_a_child_companion_builds_the_same_trirotor_stack_from_its_pickled_spec():
    sc = with_companion(load_scenario("trirotor-zigzag"), "controller", "pid")
    spec = pickle.loads(pickle.dumps(run_mod.companion_spec(sc, (0.2, 0.0, 0.4))))
    stack = build_stack(spec)
    assert isinstance(stack, TriRotorStack) and isinstance(stack.law, PidPoseController)
    for t in (0.0, 5.0, 20.0):
        assert stack.trajectory(t) == pose_function(sc.trajectory)(t)


def hover_estimate(**kw) -> Estimate:
    base = dict(t=0.0, q_wb=(1.0, 0.0, 0.0, 0.0), omega_b=(0.0, 0.0, 0.0), p_w=(0.0, 0.0, -1.0),
                v_w=(0.0, 0.0, 0.0))
    base.update(kw)
    return Estimate(**base)


def test_pid_pose_law_at_the_setpoint_carries_the_weight_only():
    law = PidPoseController(PidPoseGains())
    w = law.update(hover_estimate(), PoseSetpoint((0.0, 0.0, -1.0)), 0.02)
    assert w.thrust == pytest.approx(1.5 * G)
    assert (w.mx, w.my, w.mz, w.fx, w.fy) == pytest.approx((0.0,) * 5)


def test_pid_pose_law_signs_and_its_match_with_backstepping_near_hover():
    g = PidPoseGains.matching(1.5, (0.115, 0.115, 0.230))
    for f in dataclasses.fields(PidPoseGains):
        np.testing.assert_allclose(getattr(g, f.name), getattr(PidPoseGains(), f.name), rtol=1e-3)
    pid = PidPoseController(g)
    bs = BacksteppingController(BacksteppingGains(inertia=(0.115, 0.115, 0.230), mass=1.5))
    sp = PoseSetpoint((0.0, 0.0, -1.0))
    for est in (hover_estimate(p_w=(0.1, -0.2, -0.9)),  # north, west, low
                hover_estimate(q_wb=tuple(euler_to_quat(0.02, -0.01, 0.03))),
                hover_estimate(omega_b=(0.1, -0.2, 0.05))):
        a, b = pid.update(est, sp, 0.0), bs.update(est, sp, 0.0)  # dt 0: no integral yet
        np.testing.assert_allclose([a.fx, a.fy, a.thrust], [b.fx, b.fy, b.thrust], atol=1e-9)
        np.testing.assert_allclose([a.mx, a.my, a.mz], [b.mx, b.my, b.mz], atol=2e-3)
    w = pid.update(hover_estimate(p_w=(0.1, -0.2, -0.9)), sp, 0.0)
    assert w.fx < 0 and w.fy > 0 and w.thrust > 1.5 * G  # back south, east, and up


def test_pid_integral_removes_a_steady_force_error_and_is_bounded():
    law = PidPoseController(PidPoseGains())
    est, sp = hover_estimate(p_w=(0.0, 0.0, -0.9)), PoseSetpoint((0.0, 0.0, -1.0))
    first = law.update(est, sp, 0.02).thrust
    for _ in range(2000):
        last = law.update(est, sp, 0.02).thrust
    assert last > first  # the integral pushes up further
    assert last - first == pytest.approx(5.0, abs=0.05)  # i_max_pos z
    law.reset()
    assert law.update(est, sp, 0.02).thrust == pytest.approx(first, abs=0.01)


def test_the_study_verbatim_pid_gains_diverge_in_the_50_hz_loop():
    """PidPoseGains.paper(): s_13 Δt / m ≈ 13 and attitude damping ζ ≈ 0.06 (see its docstring)."""
    frame = load_airframe("trirotor")
    config = SensorConfig()
    config = dataclasses.replace(config, gps=dataclasses.replace(config.gps, walk_h=0.0,
                                                                 walk_v=0.0))
    spec = TrajectorySpec("ellipse", start_s=1.0)
    plant = Plant(frame, sensors=SensorSuite(frame, config, np.random.default_rng(3)),
                  initial=InitialState(p_w=spec.start_position()))
    stack = TriRotorStack(frame, trajectory=pose_function(spec),
                          law=PidPoseController(PidPoseGains.paper()))
    queue = deque()
    for _ in range(int(4.0 / 0.02)):
        out = stack.step(plant.frame(0.02), Mode.POSITION, None, 0.02)
        queue.append(out.commands)
        if len(queue) > 2:
            u = queue.popleft()
            plant.set_command(ActuatorCommand(u[:3], u[3:], True))
        if any(kind == "crash" for _, kind, _ in plant.events):
            break
    tr = plant.truth()
    off = math.dist(tr.p_w, spec.reference(tr.t).p_w)
    assert any(kind == "crash" for _, kind, _ in plant.events) or off > 1.0


def test_a_gcs_attitude_target_tilts_the_trirotor_in_place():
    """SET_ATTITUDE_TARGET from a ground station (the scenario's ``attitude`` action): fully
    actuated, the tri-rotor takes the attitude and holds its position (it used to crash the
    companion: the multirotor's pilot maths on a stack without a pilot law)."""
    sc = parse_scenario({
        "duration_s": 7.0, "seed": 2, "vehicle": {"airframe": "trirotor", "gps_walk": False},
        "link": {"latency_ms": 20.0},
        "initial": {"position": [0.0, 0.0, -1.5], "mode": "ALT_HOLD"},
        "timeline": [{"t": 2.0, "action": "attitude", "roll_deg": 6.0, "name": "tilt"},
                     {"t": 5.0, "action": "release", "name": "level"}]}, "tilt.toml")
    r = run_scenario(sc, in_process=True)
    t = np.asarray(r.log.t)
    roll = np.degrees([math.atan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1]**2 + q[2]**2))
                       for q in r.log.q_wb])
    held = (t > 3.5) & (t < 5.0)
    assert np.all(np.abs(roll[held] - 6.0) < 2.5), (roll[held].min(), roll[held].max())
    assert np.all(np.abs(roll[t > 6.5]) < 1.5)
    p = np.asarray(r.log.p_w)
    assert np.max(np.hypot(p[:, 0], p[:, 1])) < 0.3 and np.all(np.abs(p[:, 2] + 1.5) < 0.3)
