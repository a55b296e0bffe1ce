"""The mixer's compiled desaturation (mixer_kernels.py) against its Python path: the same
thrusts, scales and collective, to the last bit, on every quad airframe, from hover to wrenches
that cut roll/pitch, the collective and yaw, with per-motor gains, a sagging battery, ties and
NaN."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from companion.allocation import Mixer
from companion.allocation.mixer import compiled_mixer
from companion.control import Wrench
from mavhil.airframe import G, load_airframe

pytestmark = pytest.mark.skipif(compiled_mixer() is None, reason="numba missing or MAVHIL_JIT=0")

QUADS = ["quad-1250", "quad-650", "quad-offboard", "quad-x-px4"]


def bits(values):
    """Each float's bit pattern: equal even for NaN, and -0.0 is not 0.0."""
    return [struct.pack("<d", float(v)) for v in values]


def both(mixer, wrench, v_batt, gains):
    compiled = mixer.thrusts(wrench, v_batt, gains)
    k, mixer._compiled = mixer._compiled, None
    try:
        return compiled, mixer.thrusts(wrench, v_batt, gains)
    finally:
        mixer._compiled = k


def wrenches(rng, af, n):
    hover = af.mass * G
    for scale in (0.05, 0.5, 3.0, 30.0):  # inside the box .. far past it on every axis
        for _ in range(n):
            yield Wrench(float(hover * rng.uniform(0.0, 2.5)),
                         *(float(v) for v in rng.standard_normal(3) * scale * (1, 1, 0.1)))
    yield Wrench(hover, 0.0, 0.0, 0.0)
    yield Wrench(0.0, 0.0, 0.0, 0.0)
    yield Wrench(-hover, 1.0, -1.0, 0.2)
    yield Wrench(math.nan, 0.1, 0.0, 0.0)
    yield Wrench(hover, math.nan, 0.0, 0.0)


@pytest.mark.parametrize("name", QUADS)
def test_compiled_desaturation_is_the_python_one(name):
    af = load_airframe(name)
    mixer = Mixer(af)
    rng = np.random.default_rng(17)
    cut = 0
    for gains in (None, tuple(float(g) for g in rng.uniform(0.8, 1.1, af.n_rotors))):
        for v_batt in (None, 0.85 * af.battery.nominal_v):
            for w in wrenches(rng, af, 40):
                (t1, sat1), (t2, sat2) = both(mixer, w, v_batt, gains)
                assert bits(t1) == bits(t2) and sat1 == sat2, w
                cut += sat1
    assert cut > 100  # the desaturation's branches were taken, not only the plain mix
