"""Landed or not when the flight began in the air (companion/flight.py ``landed``).

The altitude estimate is relative to where the flight began. A vehicle armed with its rotors
turning (an airborne start, a companion restarted in flight) hovers at that zero: before, it
counted as landed there, so LAND disarmed it at once 5 m up (a crash), a ground station's
disarm was not refused in the air, and ATTITUDE with no pilot on the sticks gave it zero thrust.
Now, off the ground reference, landed also needs the commanded collective under half the
hover thrust: the ground carries the vehicle, as PX4's land detector's low-thrust test."""

from __future__ import annotations

import tomllib

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from companion.assembly import CompanionSpec, build_stack
from companion.estimate import Estimate
from mavhil.airframe import G
from scenario_text import airborne
from testbed.run import run_scenario
from testbed.scenario import parse_scenario


def fly(timeline: str, duration: float = 20.0, estimator: str = "ekf"):
    text = airborne(name="airborne-start", duration=duration, estimator=estimator,
                    controller="quaternion", extra=timeline)
    return run_scenario(parse_scenario(tomllib.loads(text), "airborne.toml"), in_process=True)


@pytest.mark.parametrize("estimator", ["ekf", "complementary"])
def test_land_after_an_airborne_start_lands_on_the_ground_then_disarms(estimator):
    result = fly("[[timeline]]\nt = 2.0\naction = \"land\"\n", estimator=estimator)
    landings = [(t, text) for t, kind, text in result.plant_events if kind == "landing"]
    assert landings, result.plant_events
    touchdown = landings[0][0]
    assert "crash" not in " ".join(text for _, _, text in result.plant_events)
    disarmed = [t for t, _, text in result.log.texts if text == "Landed: disarmed"]
    assert disarmed and touchdown <= disarmed[0] <= touchdown + 1.0, (disarmed, touchdown)
    assert min(p[2] for p in result.log.p_w) > -5.2  # it never climbed away either


def test_a_disarm_in_the_air_is_refused_after_an_airborne_start():
    result = fly("[[timeline]]\nt = 2.0\naction = \"disarm\"\n", duration=4.0)
    texts = [text for _, _, text in result.log.texts]
    assert "Disarm refused: in the air (use kill)" in texts, texts
    assert not [e for e in result.plant_events if e[1] == "landing"]  # still flying
    assert abs(result.log.p_w[-1][2] + 5.0) < 0.3


def test_hovering_at_the_zero_of_an_airborne_start_is_not_landed():
    stack = build_stack(CompanionSpec(airframe="quad-1250"))
    hover = stack.airframe.mass * G
    est = Estimate(t=1.0, q_wb=(1.0, 0.0, 0.0, 0.0), omega_b=(0.0, 0.0, 0.0), altitude=0.02,
                   climb_rate=0.01)
    stack._ground_zero, stack._thrust = False, hover  # began in the air, holding its weight
    assert not stack.landed(est)
    stack._thrust = 0.3 * hover  # the ground carries it
    assert stack.landed(est)
    stack._ground_zero, stack._thrust = True, hover  # began on the ground: zero is the ground
    assert stack.landed(est)
