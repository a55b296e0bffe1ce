"""Ground contact: rest without jitter, take-off, landing, levelling, crash events."""

from __future__ import annotations

import math

import pytest
from scipy.spatial.transform import Rotation

import mavhil  # noqa: F401
from mavhil.airframe import G, load_airframe
from sitl.ground import level
from sitl.plant import InitialState, Plant
from sitl.state import ActuatorCommand


@pytest.fixture
def af():
    return load_airframe("quad-1250")


def thrust_command(af, plant, fraction_of_weight):
    omega = math.sqrt(fraction_of_weight * af.mass * G / (af.n_rotors * af.k_T))
    u = af.motor.command(omega, plant.battery.voltage, af.battery.nominal_v)
    return ActuatorCommand((u,) * af.n_rotors)


def test_rests_on_the_ground_without_jitter(af):
    plant = Plant(af)
    plant.set_command(thrust_command(af, plant, 0.8))  # spinning, below weight
    for _ in range(2000):
        plant.step()
        tr = plant.truth()
        assert tr.on_ground
        assert tr.p_w == (0.0, 0.0, 0.0) and tr.v_w == (0.0, 0.0, 0.0)
        assert tr.omega_b == (0.0, 0.0, 0.0) and tr.q_wb == (1.0, 0.0, 0.0, 0.0)
        assert tr.f_b == (0.0, 0.0, -G)
    assert plant.events == []
    assert max(plant.truth().rotor_speeds) > 0.5 * af.hover_omega()


def test_takes_off_when_thrust_exceeds_weight(af):
    plant = Plant(af)
    plant.set_command(thrust_command(af, plant, 1.3))
    plant.advance(1.5)
    tr = plant.truth()
    assert not tr.on_ground and tr.p_w[2] < -0.1 and tr.v_w[2] < 0.0
    kinds = [k for _, k, _ in plant.events]
    assert kinds == ["takeoff"]
    t_takeoff = plant.events[0][0]
    assert 0.0 < t_takeoff < 0.5


def test_lands_gently_and_comes_to_rest_level(af):
    q = tuple(Rotation.from_euler("ZYX", [0.7, 0.1, -0.15]).as_quat(scalar_first=True))
    plant = Plant(af, initial=InitialState(p_w=(3.0, 4.0, -0.15), v_w=(1.0, 0.0, 0.0), q_wb=q,
                                           omega_b=(0.2, 0.1, 0.0), rotor_speeds=(0.0,) * 4))
    plant.advance(1.0)
    tr = plant.truth()
    assert [k for _, k, _ in plant.events] == ["landing"]
    assert tr.on_ground and tr.p_w[2] == 0.0 and tr.v_w == (0.0, 0.0, 0.0)
    assert tr.omega_b == (0.0, 0.0, 0.0)
    yaw, pitch, roll = Rotation.from_quat(tr.q_wb, scalar_first=True).as_euler("ZYX")
    assert abs(pitch) < 1e-12 and abs(roll) < 1e-12
    assert yaw == pytest.approx(0.7, abs=0.05)  # heading kept
    assert tr.p_w[0] > 3.0  # slid a little before touching down, then stopped
    x = tr.p_w[0]
    plant.advance(0.5)
    assert plant.truth().p_w[0] == x


def test_hard_touchdown_is_a_crash(af):
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -5.0), rotor_speeds=(0.0,) * 4))
    plant.advance(2.0)
    events = plant.events
    assert [k for _, k, _ in events] == ["crash"]
    t, _, text = events[0]
    assert math.sqrt(2 * 5.0 / G) < t < math.sqrt(2 * 5.0 / G) + 0.05  # drag slows it a bit
    assert "m/s" in text and plant.ground.crashed
    assert plant.truth().on_ground


@pytest.mark.parametrize("tilt_deg, kind", [(30.0, "landing"), (59.0, "landing"),
                                            (61.0, "crash"), (115.0, "crash"), (180.0, "crash")])
def test_a_touchdown_on_its_side_or_top_is_a_crash_at_any_speed(af, tilt_deg, kind):
    """Touching down slowly (0.5 m/s, far under the crash speed) tilted past 60°: the rotors
    strike the ground. Before, a quad that flipped at lift-off and came down on its back at
    2.7 m/s was scored "crashed no"."""
    q = tuple(Rotation.from_euler("ZYX", [0.3, math.radians(tilt_deg), 0.0])
              .as_quat(scalar_first=True))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -0.01), v_w=(0.0, 0.0, 0.5),
                                           q_wb=q, rotor_speeds=(0.0,) * 4))
    plant.advance(0.2)
    [(_, got, text)] = plant.events
    assert got == kind and plant.ground.crashed == (kind == "crash")
    v = float(text.split("at ")[1].split(" m/s")[0])
    assert v < 1.0 < af.crash_speed
    assert kind == "landing" or f"tilted {tilt_deg:.0f}°" in text


def test_fly_up_land_take_off_again(af):
    plant = Plant(af)
    plant.set_command(thrust_command(af, plant, 1.3))
    plant.advance(1.0)
    plant.set_command(thrust_command(af, plant, 0.9))  # sink slowly
    for _ in range(100):
        plant.advance(0.1)
        if plant.on_ground:
            break
    plant.set_command(thrust_command(af, plant, 1.3))
    plant.advance(1.0)
    assert [k for _, k, _ in plant.events] == ["takeoff", "landing", "takeoff"]


def test_level_keeps_yaw():
    q = tuple(Rotation.from_euler("ZYX", [-2.0, 0.4, 0.3]).as_quat(scalar_first=True))
    yaw, pitch, roll = Rotation.from_quat(level(q), scalar_first=True).as_euler("ZYX")
    assert yaw == pytest.approx(-2.0) and abs(pitch) < 1e-12 and abs(roll) < 1e-12


@pytest.mark.parametrize("v0", [0.5, 1.0, 2.5])
def test_the_accelerometer_feels_the_touchdown(af, v0):
    """The step that stops the vehicle is its acceleration, ``−v/h``: a radio frame's mean
    specific force reads 1 g plus ``v / 0.02 s`` there (5.1 g per m/s), and 1 g at rest after
    (before, the accelerometer read 1 g straight through a crash)."""
    import numpy as np

    from sitl.sensors.config import SensorConfig
    from sitl.sensors.suite import SensorSuite
    rng = np.random.default_rng(3)
    plant = Plant(af, sensors=SensorSuite(af, SensorConfig.ideal(), rng), rng=rng,
                  initial=InitialState(p_w=(0.0, 0.0, -0.05), v_w=(0.0, 0.0, v0),
                                       rotor_speeds=(0.0,) * 4))
    frames = [plant.frame(0.02) for _ in range(10)]
    [(t, _, text)] = plant.events
    v = float(text.split("at ")[1].split(" m/s")[0])  # touchdown speed
    k = next(i for i, f in enumerate(frames) if f.t >= t - 1e-9)
    on_ground_steps = round((frames[k].t - t) / 0.001)
    f_z = -(v / 0.001 + G * on_ground_steps) / 20  # the frame's mean, ideal IMU
    assert frames[k].imu.accel_b[2] == pytest.approx(max(f_z, -16 * G), rel=0.02)
    for f in frames[k + 1:]:
        assert f.imu.accel_b == pytest.approx((0.0, 0.0, -G))
