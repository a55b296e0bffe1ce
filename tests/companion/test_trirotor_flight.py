"""The tilting tri-rotor flown by the companion's tri-rotor stack against the real plant, in
lockstep in one process: 50 Hz frames, commands applied 40 ms after their sample, sensor noise on
(GPS with white noise only: its slow wander would be scored as tracking error)."""

import dataclasses
import math
from collections import deque

import numpy as np
import pytest

from companion.control import PoseSetpoint
from companion.modes import Mode
from companion.trirotor import TriRotorStack
from mavhil.airframe import load_airframe
from mavhil.geometry import euler_to_quat, quat_to_euler
from sitl.plant import InitialState, Plant
from sitl.sensors import SensorConfig, SensorSuite
from sitl.state import ActuatorCommand

W0 = 0.05 * math.pi  # rad/s, the study's trajectories


def ellipse(t: float) -> PoseSetpoint:
    """Exp. 1 of the tri-rotor study: x = 0.5 cos, y = 0.5 sin, up = 3 − 2 cos (NED here)."""
    c, s = math.cos(W0 * t), math.sin(W0 * t)
    return PoseSetpoint((0.5 * c, 0.5 * s, -(3 - 2 * c)),
                        (-0.5 * W0 * s, 0.5 * W0 * c, -2 * W0 * s),
                        (-0.5 * W0 * W0 * c, -0.5 * W0 * W0 * s, -2 * W0 * W0 * c))


def wobble(t: float) -> PoseSetpoint:
    """Hover at 1 m with φ_d = 0.08 cos(0.05πt), θ_d = 0.08 sin(0.05πt), ψ_d = 0.08."""
    q = euler_to_quat(0.08 * math.cos(W0 * t), 0.08 * math.sin(W0 * t), 0.08)
    rates = (-0.08 * W0 * math.sin(W0 * t), 0.08 * W0 * math.cos(W0 * t), 0.0)
    return PoseSetpoint((0.0, 0.0, -1.0), q_d=q, euler_rate_d=rates)


def fly(trajectory, start, seconds: float, seed: int = 3):
    frame = load_airframe("trirotor")
    config = SensorConfig()
    config = dataclasses.replace(config, gps=dataclasses.replace(config.gps, walk_h=0.0,
                                                                 walk_v=0.0))
    plant = Plant(frame, sensors=SensorSuite(frame, config, np.random.default_rng(seed)),
                  initial=InitialState(p_w=start))
    stack = TriRotorStack(frame, trajectory=trajectory)
    in_flight = deque()
    log = []
    for _ in range(int(seconds / 0.02)):
        out = stack.step(plant.frame(0.02), Mode.POSITION, None, 0.02)
        in_flight.append(out.commands)
        if len(in_flight) > 2:  # 20 ms up + 20 ms down
            u = in_flight.popleft()
            plant.set_command(ActuatorCommand(u[:3], u[3:], True))
        truth = plant.truth()
        log.append((truth.t, truth.p_w, truth.q_wb))
    assert not any(kind == "crash" for _, kind, _ in plant.events)
    return log


def test_tracks_the_ellipse_with_level_attitude():
    log = fly(ellipse, (0.5, 0.0, -1.0), 40.0)
    settled = [(t, p, q) for t, p, q in log if t > 5.0]
    err = [math.dist(p, ellipse(t).p_w) for t, p, _ in settled]
    tilt = [math.degrees(math.hypot(*quat_to_euler(q)[:2])) for _, _, q in settled]
    assert max(err) < 0.3 and math.sqrt(np.mean(np.square(err))) < 0.15
    assert max(tilt) < 1.5


def test_holds_position_while_the_attitude_wobbles():
    log = fly(wobble, (0.0, 0.0, -1.0), 30.0)
    settled = [(t, p, q) for t, p, q in log if t > 5.0]
    err = np.degrees([np.subtract(quat_to_euler(q), quat_to_euler(wobble(t).q_d))
                      for t, _, q in settled])
    pos_err = [math.dist(p, (0.0, 0.0, -1.0)) for _, p, _ in settled]
    assert np.abs(err[:, :2]).max() < 1.5  # roll, pitch follow the 4.6° wobble
    assert np.abs(err[:, 2]).max() < 2.5  # yaw: bounded by the magnetometer heading's error
    assert max(pos_err) < 0.3


def test_refuses_an_airframe_that_cannot_tilt():
    with pytest.raises(ValueError, match="not a tilting airframe"):
        TriRotorStack(load_airframe("quad-1250"))
