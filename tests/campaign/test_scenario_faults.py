"""The faults a campaign flies that a scenario file states (testbed/scenario.py): an upset as a
torque doublet for the plant's own inertia, and a weak motor relative to the airframe's gain."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from mavhil.airframe import load_airframe
from mavhil.errors import ConfigError
from scenario_text import airborne
from testbed.run import run_scenario
from testbed.scenario import parse_scenario, upset_torque
from testbed.score import score


def _scenario(duration=1.0, airframe="quad-1250", vehicle="", extra=""):
    text = airborne(duration=duration, airframe=airframe, vehicle=vehicle, estimator="truth",
                    altitude=10.0, pilot=(0, 0, 0.5, 0), extra=extra)
    return parse_scenario(tomllib.loads(text), "faults.toml")


def test_the_upset_doublet_turns_a_free_body_by_the_angle_and_stops_it():
    """θ(d) of +τ for d/2 then −τ for d/2 on J: twice ½ (τ/J)(d/2)² = τ d² / (4 J)."""
    inertia = (0.02, 0.03, 0.05)
    tau = upset_torque(45.0, (1.0, 1.0, 0.0), 0.1, inertia)
    n = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    j_n = float(n @ np.diag(inertia) @ n)
    np.testing.assert_allclose(np.asarray(tau) / np.linalg.norm(tau), n)
    assert np.linalg.norm(tau) * 0.1 ** 2 / (4.0 * j_n) == pytest.approx(math.pi / 4)


def test_an_upset_is_two_opposite_pulses_for_the_plant_s_scaled_inertia():
    extra = ("[[disturbance]]\nstart = 0.5\nduration = 0.2\nupset_deg = 30.0\n"
             "axis = [0.0, 1.0, 0.0]\nforce_b = [1.0, 0.0, 0.0]\n")
    sc = _scenario(vehicle="inertia_scale = [1.0, 1.2, 1.0]", extra=extra)
    first, second = sc.disturbances
    assert (first.start, first.duration, second.start, second.duration) == (0.5, 0.1, 0.6, 0.1)
    j_yy = load_airframe("quad-1250").inertia[1] * 1.2
    assert first.torque_b[1] == pytest.approx(4.0 * j_yy * math.radians(30.0) / 0.2 ** 2)
    assert second.torque_b == tuple(-x for x in first.torque_b)
    assert first.force_b == (1.0, 0.0, 0.0) and second.force_b == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("airframe", ["quad-1250", "quad-650"])
def test_a_45_degree_upset_tilts_the_hovering_vehicle_to_about_45_degrees(airframe):
    """The loop fights the 0.1 s doublet only for what it reacts within it (40 ms of loop):
    the peak is just below 45° on a light and on a heavy quad alike."""
    extra = "[[disturbance]]\nstart = 0.3\nduration = 0.1\nupset_deg = 45.0\n"
    flight = score(run_scenario(_scenario(1.0, airframe, extra=extra), in_process=True))
    assert 40.0 < flight["flight"]["max_tilt_deg"] < 46.0


@pytest.mark.parametrize("extra, field", [
    ("[[disturbance]]\nstart = 1\nduration = 0.1\nupset_deg = 45\ntorque_b = [1, 0, 0]\n",
     "disturbance[0].upset_deg"),
    ("[[disturbance]]\nstart = 1\nduration = 0.1\naxis = [1, 0, 0]\n", "disturbance[0].axis"),
    ("[[disturbance]]\nstart = 1\nduration = 0.1\nupset_deg = 45\naxis = [0, 0, 0]\n",
     "disturbance[0].axis"),
    ("[[disturbance]]\nstart = 1\nduration = 0.1\nupset_deg = 200\n",
     "disturbance[0].upset_deg"),
])
def test_a_wrong_upset_is_named(extra, field):
    with pytest.raises(ConfigError) as err:
        _scenario(extra=extra)
    assert err.value.field == field, str(err.value)


def test_motor_scale_is_relative_to_the_airframe_s_motor_gain():
    sc = _scenario(airframe="quad-650", vehicle="motor_scale = [1.0, 1.0, 1.0, 0.7]")
    gain = load_airframe("quad-650").motor.gain
    assert gain != 1.0
    assert sc.vehicle.motor_gains == pytest.approx((gain, gain, gain, 0.7 * gain))
    for vehicle, field in (("motor_scale = [1, 1, 0.7]", "vehicle.motor_scale"),
                           ("motor_scale = [1, 1, 1, 0.7]\nmotor_gains = [1, 1, 1, 1]",
                            "vehicle.motor_scale")):
        with pytest.raises(ConfigError) as err:
            _scenario(vehicle=vehicle)
        assert err.value.field == field
