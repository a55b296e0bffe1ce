"""The plant's two paths and the compiled loop fly the same flight.

``Plant`` steps a fixed-rotor vehicle in steady air through the fused flight loop
(sitl/dynamics.py ``make_flight``, a whole radio frame per call) and everything else through
its general step (``Plant._step``: motors, rotor loads, ``Dynamics.step``, battery): two
implementations of one model, kept from drifting here by flying both side by side under the
same commands (4 s, manoeuvring, battery sagging, drag). They differ by rounding only (the
fused loop folds constants differently and normalises q with ``hypot``). The fused loop
compiled by numba (sitl/jit.py) must give the Python loop's numbers bit for bit, sensors
included, or the bundled scenarios would no longer fly as they did.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from mavhil.airframe import load_airframe
from sitl import jit
from sitl.battery import Battery
from sitl.plant import InitialState, Plant
from sitl.sensors.suite import SensorSuite
from sitl.state import ActuatorCommand

FRAME_S = 0.02


def commands(airframe, frames: int):
    """A manoeuvring sequence: hover plus per-motor sinusoids (roll, pitch, yaw, climb)."""
    n = airframe.n_rotors
    hover = airframe.motor.command(airframe.hover_omega(), airframe.battery.nominal_v,
                                   airframe.battery.nominal_v)
    out = []
    for k in range(frames):
        t = k * FRAME_S
        out.append(ActuatorCommand(tuple(
            min(1.0, max(0.0, hover * (1.0 + 0.04 * math.sin(2.1 * t + 1.3 * i)
                                       + 0.02 * math.sin(0.7 * t))))
            for i in range(n)), armed=True))
    return out


def fly(plant: Plant, cmds) -> list:
    """Truth at each frame's end, and the sensor frames, under ``cmds`` (one per frame)."""
    out = []
    for cmd in cmds:
        plant.set_command(cmd)
        frame = plant.frame(FRAME_S)
        out.append((plant.truth(), frame))
    return out


def plant(name: str, sensors: bool, *, fused: bool = True, compiled: bool = False) -> Plant:
    af = load_airframe(name)
    suite = SensorSuite(af, rng=np.random.default_rng(7), physics_dt=0.001) if sensors else None
    p = Plant(af, sensors=suite, initial=InitialState(p_w=(0.0, 0.0, -20.0)), compiled=compiled)
    if not fused:
        p._flight = None  # every step along the general path
    return p


def state(truth) -> np.ndarray:
    return np.array(truth.p_w + truth.v_w + truth.q_wb + truth.omega_b + truth.rotor_speeds
                    + (truth.battery_voltage, truth.battery_soc))


@pytest.mark.parametrize("sensors", [False, True])
def test_fused_loop_and_general_step_fly_the_same_trajectory(sensors):
    af = load_airframe("quad-1250")
    cmds = commands(af, 200)  # 4 s
    fused = plant("quad-1250", sensors)
    general = plant("quad-1250", sensors, fused=False)
    steps = []
    original = general._step
    general._step = lambda: steps.append(1) or original()
    a, b = fly(fused, cmds), fly(general, cmds)
    assert fused._flight is not None and len(steps) == 200 * 20  # two paths, really
    assert not fused.on_ground and not general.on_ground
    moved = np.linalg.norm(np.array(a[-1][0].p_w) - (0.0, 0.0, -20.0))
    assert moved > 0.5 and abs(a[-1][0].q_wb[0]) < 0.999  # it manoeuvred
    worst = max(np.abs(state(ta) - state(tb)).max() for (ta, _), (tb, _) in zip(a, b))
    assert worst < 1e-11, worst  # rounding apart: 8.9e-15 here (the review saw 1.8e-14)


def test_the_compiled_loop_gives_the_python_loops_numbers_bit_for_bit(monkeypatch):
    pytest.importorskip("numba")
    af = load_airframe("quad-1250")
    cmds = commands(af, 250)
    monkeypatch.delenv("MAVHIL_JIT", raising=False)
    compiled = plant("quad-1250", True, compiled=True)
    assert hasattr(compiled._flight, "compiled"), "numba is there: the loop is compiled"
    python = plant("quad-1250", True)
    assert not hasattr(python._flight, "compiled")
    for (ta, fa), (tb, fb) in zip(fly(compiled, cmds), fly(python, cmds)):
        assert ta == tb and fa == fb


def _hypot_in_python():
    """sitl/jit.py's hypot, run as plain Python (njit a no-op)."""
    namespace = {"njit": lambda **kw: (lambda f: f), "inf": math.inf, "nan": math.nan,
                 "frexp": math.frexp, "ldexp": math.ldexp, "sqrt": math.sqrt}
    exec(jit.HYPOT_SOURCE, namespace)
    return namespace["hypot"]


def test_the_ported_hypot_is_cpythons():
    hypot = _hypot_in_python()
    r = random.Random(3)
    cases = [(0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (-0.5, 0.5, -0.5, 0.5),
             (math.inf, 1.0, 0.0, 0.0), (5e-324, 1e-320, 0.0, 2e-310), (1e300, 1e300, 1e300, 1e300)]
    for _ in range(20000):
        q = [r.gauss(0.0, 1.0) for _ in range(4)]
        n = math.sqrt(sum(c * c for c in q))
        cases.append(tuple(c / n * (1.0 + r.gauss(0.0, 1e-9)) for c in q))  # near unit
        cases.append(tuple(r.uniform(-1.0, 1.0) * 10.0 ** r.randint(-300, 300) for _ in q))
    for q in cases:
        assert hypot(*q) == math.hypot(*q), q
    assert math.isnan(hypot(math.nan, 1.0, 0.0, 0.0))


def test_the_battery_table_is_the_batterys_curve():
    for name in ("quad-1250", "quad-650"):
        battery = Battery(load_airframe(name).battery)
        assert jit.segment_source(battery.segment) is not None
    assert jit.segment_source(lambda soc: (0.0, 2.0, 1.0, 0.0) if soc < 0.5 else
                              (0.5, 2.0, 1.0, 1.0)) is None  # not what it claims: refused


def test_without_numba_the_plant_keeps_the_python_loop(monkeypatch):
    monkeypatch.setenv("MAVHIL_JIT", "0")
    p = plant("quad-1250", False, compiled=True)
    assert p._flight is not None and not hasattr(p._flight, "compiled")


def test_a_real_time_plant_starts_without_compiling_and_a_lockstep_one_compiles(monkeypatch):
    """A plant in real time keeps up in Python and must answer at once (a ground station
    waits for it: ``mavhil sitl``, ``mavhil up``); a lockstep one runs faster than real time
    and takes the compiled loop (``PlantSpec.compiled``: testbed/run.py's scripted flights,
    ``mavhil sitl --clock lockstep``)."""
    pytest.importorskip("numba")
    monkeypatch.delenv("MAVHIL_JIT", raising=False)
    from mavhil.link import Codec
    from sitl.assembly import PlantSpec, build_plant
    assert not hasattr(build_plant(PlantSpec(), Codec(1, 1)).plant._flight, "compiled")
    rig = build_plant(PlantSpec(compiled=True), Codec(1, 1))
    assert hasattr(rig.plant._flight, "compiled")
