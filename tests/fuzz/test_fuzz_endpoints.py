"""Hypothesis feeds each endpoint hostile packets (testbed/fuzz.py) while the vehicle hovers:
random bytes, mangled and MAVLink 1 frames, and well-formed messages of every type the
endpoint handles with extreme fields. Invariants: nothing raises, every motor command stays
finite and within [0, 1] (tilt servos [−1, 1]), the plant's state stays finite, and once the
fuzzing stops a sane stream flies normally (armed, in ALT_HOLD, level, holding height).

The rig (tests/companion/node_rig.py) is the real CompanionNode between a plant endpoint and
a ground station over UDP on 127.0.0.1, stepped in lockstep, so every run is the same."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "companion"))
from node_rig import NodeRig, tilt_deg  # noqa: E402

from companion.modes import Mode  # noqa: E402
from testbed.fuzz import PROFILES, Fuzzer  # noqa: E402

HOLD_M = 1.5
EXAMPLES = settings(max_examples=30, derandomize=True, deadline=None, database=None,
                    phases=(Phase.explicit, Phase.generate),  # no shrinking: the rig has state
                    suppress_health_check=list(HealthCheck))


def motor_commands_sane(setpoints, n: int = 4) -> None:
    for _, m in setpoints:
        if m.get_type() == "HIL_ACTUATOR_CONTROLS":
            motors = m.controls[:n]
            assert all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in motors), motors
            assert all(math.isfinite(c) and -1.0 <= c <= 1.0 for c in m.controls), m.controls


def plant_sane(rig) -> None:
    cmd = rig.plant.command
    assert all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in cmd.motors), cmd
    truth = rig.plant.truth()
    assert np.all(np.isfinite(truth.p_w)) and np.all(np.isfinite(truth.q_wb))


def flies_normally(rig, frames: int = 50) -> None:
    """Within ``frames`` (1 s) of sane frames: armed in ALT_HOLD, level, holding height, a
    setpoint for every frame."""
    mark = len(rig.setpoints)
    rig.frames(frames)
    sup = rig.node.supervisor
    assert sup.armed and sup.mode == Mode.ALT_HOLD, (sup.mode, rig.texts())
    assert tilt_deg(rig.plant.truth().q_wb) < 5.0
    assert abs(rig.altitude() - HOLD_M) < 0.3, rig.altitude()
    assert len(rig.setpoints) - mark >= frames - 2


def hovering_rig() -> NodeRig:
    rig = NodeRig()
    try:
        rig.take_off(HOLD_M)
        rig.frames(150)
    except BaseException:
        rig.close()
        raise
    return rig


def test_the_companion_vehicle_side_survives_hostile_plant_packets():
    with hovering_rig() as rig:

        @EXAMPLES
        @given(st.randoms(use_true_random=False))
        def fuzz(rnd):
            f = Fuzzer(PROFILES["companion_vehicle"], rnd, clock=lambda: rig.ep.t)
            mark = len(rig.setpoints)
            for _ in range(10):
                for _ in range(rnd.randint(1, 4)):
                    data = f.packet()
                    if data:
                        rig.plant_link.send_bytes(data)
                rig.frame()
            motor_commands_sane(rig.setpoints[mark:])
            plant_sane(rig)

        fuzz()
        flies_normally(rig)


def test_the_companion_gcs_side_survives_hostile_ground_station_packets():
    with hovering_rig() as rig:

        @EXAMPLES
        @given(st.randoms(use_true_random=False))
        def fuzz(rnd):
            f = Fuzzer(PROFILES["companion_gcs"], rnd, clock=lambda: rig.ep.t)
            mark = len(rig.setpoints)
            for _ in range(10):
                for _ in range(rnd.randint(1, 4)):
                    data = f.packet()
                    if data:
                        rig.gcs.write(data)
                rig.frame()
            motor_commands_sane(rig.setpoints[mark:])
            plant_sane(rig)

        fuzz()
        flies_normally(rig)


def test_the_plant_survives_hostile_companion_packets():
    with hovering_rig() as rig:

        @EXAMPLES
        @given(st.randoms(use_true_random=False))
        def fuzz(rnd):
            f = Fuzzer(PROFILES["plant"], rnd, clock=lambda: rig.ep.t)
            for _ in range(10):
                for _ in range(rnd.randint(1, 4)):
                    rig.ep.receive(f.packet(), rig.ep.t)
                rig.frame()
                plant_sane(rig)

        fuzz()
        flies_normally(rig)
