"""Issue 16's defects off the bundled combinations: each a short, seeded, in-process lockstep
flight (bit for bit the flight over UDP, testbed/pipeline.py) that failed before its fix."""

from __future__ import annotations

import tomllib

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from testbed.run import run_scenario
from testbed.scenario import parse_scenario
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
