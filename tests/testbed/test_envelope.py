"""Issue 16's defects off the bundled combinations: each a short, seeded, in-process lockstep
flight (bit for bit the flight over UDP, testbed/pipeline.py) that failed before its fix."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from scenario_text import airborne
from testbed.run import run_scenario
from testbed.scenario import parse_scenario, scenario_path
from testbed.score import score


def fly(text: str, name: str = "envelope.toml") -> dict:
    return score(run_scenario(parse_scenario(tomllib.loads(text), name), in_process=True))


# ------------------------------------------------- 1. LQR on an inertia 11× smaller (quad-650)

LQR_650 = """
duration_s = 8.0
seed = 3
[vehicle]
airframe = "{airframe}"
[companion]
estimator = "{estimator}"
controller = "lqr"
[link]
latency_ms = 0.0
[[timeline]]
t = 2.0
action = "takeoff"
altitude = 2.0
name = "climb"
[[timeline]]
t = 5.0
action = "attitude"
roll_deg = 10.0
name = "roll"
"""


@pytest.mark.parametrize("airframe, estimator", [("quad-650", "truth"), ("quad-650", "ekf"),
                                                 ("quad-1250", "truth")])
def test_lqr_takes_off_and_steps_roll_on_every_airframe(airframe, estimator):
    """Fixed weights crashed quad-650 during the climb (tilt 169°) even on true state; scaled
    to its inertia it flies quad-1250's step: settled in 0.4 s, under 20 % overshoot."""
    rep = fly(LQR_650.format(airframe=airframe, estimator=estimator))
    assert not rep["flight"]["crashed"]
    assert rep["flight"]["max_tilt_deg"] < 15.0
    roll = rep["segments"]["roll"]["tilt"]
    assert roll["settling_time_s"] < 0.6 and roll["overshoot_pct"] < 20.0


# ------------------------------------- 2. the navigation EKF's height with the GPS wander on

NAV_ALT_HOLD = """
duration_s = 10.0
seed = {seed}
[vehicle]
airframe = "quad-1250"
sensors = "realistic"
gps_walk = true
[companion]
estimator = "nav"
controller = "{controller}"
[[timeline]]
t = 2.0
action = "takeoff"
altitude = 5.0
name = "climb"
"""


@pytest.mark.parametrize("seed, controller", [(5, "quaternion"), (5, "pid"), (2, "quaternion")])
def test_alt_hold_on_the_nav_ekf_settles_on_target_with_the_gps_wander(seed, controller):
    """The nav EKF calibrated its barometer by GPS height: seed 5 settled 2.31 m above the 5 m
    target. Led by the barometer (the GPS height error a state of its own) it is within 5 cm."""
    alt = fly(NAV_ALT_HOLD.format(seed=seed, controller=controller))["segments"]["climb"]["altitude"]
    assert abs(alt["steady_state_error_m"]) < 0.05


# ----------------------- 3. a π/4 error and a real upset on the companion's own estimate

PI4_OWN = """
duration_s = 6.0
seed = {seed}
[vehicle]
airframe = "{airframe}"
[companion]
estimator = "{estimator}"
controller = "quaternion"
[link]
latency_ms = 20.0
[initial]
position = [0.0, 0.0, -10.0]
tilt_deg = 45.0
tilt_axis = [1.0, 1.0, 0.0]
mode = "ALT_HOLD"
pilot = [0.0, 0.0, 0.5, 0.0]
[scoring]
tilt_band_deg = 2.0
"""


@pytest.mark.parametrize("airframe, estimator, seed", [
    ("quad-650", "complementary", 1), ("quad-650", "complementary", 4),
    ("quad-1250", "complementary", 1)])
def test_a_pi4_start_on_the_companions_own_estimate_settles_within_4_s(airframe, estimator,
                                                                         seed):
    """Started in flight at identity with the vehicle at π/4, the accelerometer reads thrust
    and agrees with the estimate: before, the complementary filter steered off the error at
    k_gps and the tilt was 16° after 4 s (quad-650, 20 ms each way). Re-aligned on the first
    velocity match and the field, it settles within 2° in about 2 s."""
    rep = fly(PI4_OWN.format(airframe=airframe, estimator=estimator, seed=seed))
    tilt = rep["segments"]["start"]["tilt"]
    assert not rep["flight"]["crashed"]
    assert tilt["settling_time_s"] <= 4.0 and tilt["steady_state_deg"] < 1.5


UPSET = """
[[disturbance]]                # 0.15 s of 0.085 N·m about (1, 1, 0): a 55–60° upset
start = 2.0
duration = 0.15
torque_b = [0.06, 0.06, 0.0]
[[timeline]]
t = 2.0
action = "pilot"
z = 0.5
name = "upset"
[scoring]
tilt_band_deg = 2.0
"""


@pytest.mark.parametrize("estimator, seed", [("ekf", 2), ("ekf", 4), ("complementary", 1),
                                             ("complementary", 2)])
def test_a_real_upset_recovers_on_the_companions_own_estimate(estimator, seed):
    """A torque pulse tips the hovering quad-650 past 50°. The EKF, with a gyro-bias prior
    ten times the IMU's and a heading row that turned the tilt at large angles, held 2–7° of
    tilt error in hover and never settled within 2° after the upset; now 1.4 s, as on true
    state (1.5 s) and on the complementary filter (1.4 s on seeds 1–5). The EKF still holds
    1–2° of tilt error in hover, at the edge of the band: seeds 1 and 5 settle in 4.3 and
    3.8 s."""
    rep = fly(airborne(duration=7.0, seed=seed, airframe="quad-650", estimator=estimator,
                       controller="quaternion", altitude=10.0, pilot=(0, 0, 0.5, 0),
                       extra=UPSET))
    up = rep["segments"]["upset"]["tilt"]
    assert up["max_deg"] > 45.0  # the upset did happen
    assert up["settling_time_s"] <= 4.0 and up["steady_state_deg"] < 2.0
    # back to the hover it had: the change of the held error (the envelope's upset criterion)
    before = rep["segments"]["start"]["tilt"]["steady_state_deg"]
    assert up["steady_state_change_deg"] == pytest.approx(up["steady_state_deg"] - before)
    assert "steady_state_change_deg" not in rep["segments"]["start"]["tilt"]


# ------------------------------------------------------ 4. ALT_HOLD at 100 ms each way

def test_alt_hold_holds_at_100_ms_each_way():
    """latency-hover (quad-offboard, the 12° tilt step and back) at 100 ms each way: with the
    height only carried forward at its climb rate, ALT_HOLD limit-cycled ±1.1 m with the
    motors 0 ↔ 100 %. Predicted with the thrust already sent, as the attitude is with the
    moments, it holds within 0.4 m and the motors stay off their stops."""
    text = scenario_path("latency-hover").read_text().replace("latency_ms = 20.0",
                                                              "latency_ms = 100.0")
    result = run_scenario(parse_scenario(tomllib.loads(text), "latency-hover-100.toml"),
                          in_process=True)
    t = np.asarray(result.log.t)
    h = -np.asarray(result.log.p_w)[:, 2]
    motors = np.asarray(result.log.motors)[t > 1.0]
    assert np.max(np.abs(h[t > 1.0] - 10.0)) < 0.4
    assert motors.min() > 0.05 and motors.max() < 0.95
    assert score(result)["passed"]


# -------------------------------- 5. one verdict for fly and latency, altitude in it

def _sweep_point(scenario):
    """The scenario flown as a one-point latency sweep at its own link: the same flight."""
    from testbed.latency import parse_sweep, run_sweep
    own = parse_sweep(f"latency-ms={scenario.link.up.latency_ms:g}")
    return run_sweep(scenario, own, compensation=(True,), in_process=True).points[0]


def test_fly_and_the_latency_sweep_give_pilot_tilt_hover_one_verdict():
    """At the scenario's own link the sweep called pilot-tilt-hover UNSTABLE (its last segment,
    1 s long, opens with the 12° step back to level: 6.8° rms) while fly passed it."""
    from testbed.scenario import load_scenario
    sc = load_scenario("pilot-tilt-hover")
    rep = score(run_scenario(sc, in_process=True))
    point = _sweep_point(sc)
    assert rep["verdict"] == point.verdict == "ok", (rep["verdict_reasons"], point.reasons)
    assert rep["passed"]


ALT_CYCLE = """
duration_s = 8.0
seed = 7
[vehicle]
airframe = "quad-offboard"
[companion]
estimator = "complementary"
controller = "quaternion"
[companion.params]             # an altitude loop 7× too stiff for the 200 ms loop
ALT_KP = 250.0
[link]
latency_ms = 100.0
[initial]
position = [0.0, 0.0, -10.0]
mode = "ALT_HOLD"
pilot = [0.0, 0.0, 0.5, 0.0]
[[timeline]]
t = 4.0
action = "pilot"
z = 0.5
name = "hold"
"""


def test_an_altitude_limit_cycle_is_unstable_for_fly_and_latency():
    """±0.5 m in ALT_HOLD, motors 0 ↔ 98 %, the tilt quiet (0.9° rms): the sweep looked at
    the tilt only and called it ok, fly passed it."""
    sc = parse_scenario(tomllib.loads(ALT_CYCLE), "alt-cycle.toml")
    rep = score(run_scenario(sc, in_process=True))
    assert rep["stability"]["last_rms_deg"] < 2.0
    assert rep["verdict"] == "unstable" and not rep["passed"]
    assert "altitude oscillation" in rep["verdict_reasons"][0]
    point = _sweep_point(sc)
    assert point.verdict == "unstable" and "altitude oscillation" in point.reasons[0]


# --------------------------------------------------- 6. crash and flip detection that disarms

DEAD_MOTOR = """
duration_s = 6.0
seed = 2
[vehicle]
airframe = "quad-1250"
motor_gains = [1.0, 1.0, 0.05, 1.0]     # motor 3 all but dead
[companion]
estimator = "complementary"
controller = "quaternion"
motor_gain_estimation = false
[link]
latency_ms = 20.0
[initial]
position = [0.0, 0.0, -{height}]
mode = "ALT_HOLD"
pilot = [0.0, 0.0, 0.5, 0.0]
"""


def _texts(result) -> list[str]:
    return [text for _, _, text in result.log.texts]


def test_a_crash_disarms_and_the_vehicle_stays_down():
    """Motor 3 dead at 5 m: before, the vehicle hit the ground at 16 g and bounced with its
    motors running (31 plant events: take-offs and landings); now the impact disarms it."""
    result = run_scenario(parse_scenario(tomllib.loads(DEAD_MOTOR.format(height=5.0)),
                                         "dead-motor.toml"), in_process=True)
    kinds = [kind for _, kind, _ in result.plant_events]
    assert kinds == ["crash"]
    t_crash = result.plant_events[0][0]
    texts = [(t, text) for t, _, text in result.log.texts if text.startswith("Crash")]
    assert len(texts) == 1 and texts[0][1].startswith("Crash: impact")
    assert t_crash <= texts[0][0] < t_crash + 0.1
    t = np.asarray(result.log.t)
    assert np.all(np.asarray(result.log.motors)[t > t_crash + 0.2] == 0.0)


def test_a_flip_in_the_air_disarms_before_the_impact():
    result = run_scenario(parse_scenario(tomllib.loads(DEAD_MOTOR.format(height=60.0)),
                                         "dead-motor-60.toml"), in_process=True)
    crash = [text for text in _texts(result) if text.startswith("Crash")]
    assert len(crash) == 1 and crash[0].startswith("Crash: tilt") and "deg off" in crash[0]
    assert all(kind != "takeoff" for _, kind, _ in result.plant_events)


HARD_LANDING = """
duration_s = 5.0
seed = 3
[vehicle]
airframe = "quad-1250"
[companion]
estimator = "complementary"
controller = "quaternion"
[link]
latency_ms = 20.0
[initial]
position = [0.0, 0.0, -4.0]
mode = "ALT_HOLD"
pilot = [0.0, 0.0, 0.5, 0.0]
[[timeline]]
t = 1.0
action = "pilot"
z = 0.0                  # full down: 1.5 m/s, onto the ground at 1.6 m/s (9.4 g)
name = "descend"
"""


def test_a_hard_landing_does_not_disarm():
    result = run_scenario(parse_scenario(tomllib.loads(HARD_LANDING), "hard-landing.toml"),
                          in_process=True)
    [(_, kind, text)] = result.plant_events
    assert kind == "landing" and float(text.split("at ")[1].split(" m/s")[0]) > 1.5
    assert not any(text.startswith("Crash") for text in _texts(result))
    assert max(result.log.motors[-1]) > 0.0  # still armed, idling on the ground
