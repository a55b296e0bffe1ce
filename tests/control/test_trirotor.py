"""Tri-rotor: nonlinear allocation eq. (14–17) inverts the wrench; backstepping tracks the
study's trajectory with level attitude."""

import math

import numpy as np
import pytest
from ctl_plant import Plant, fly, tilt_deg, trirotor_airframe

from mavhil.airframe import G, load_airframe
from mavhil.errors import ConfigError

from companion.allocation import TriRotorAllocation
from companion.control import BacksteppingController, BacksteppingGains, PoseSetpoint, Wrench


@pytest.fixture(scope="module")
def tri():
    try:  # the bundled preset when it is there (same geometry), else the study's numbers
        return load_airframe("trirotor")
    except ConfigError:
        return trirotor_airframe()


@pytest.fixture(scope="module")
def alloc(tri):
    return TriRotorAllocation(tri)


def test_hover_is_equal_thrusts_untilted(tri, alloc):
    out = alloc.allocate(Wrench(tri.mass * G))
    np.testing.assert_allclose(out.thrusts, tri.mass * G / 3)
    np.testing.assert_allclose(out.tilts, 0.0, atol=1e-12)


def test_all_zero(alloc):
    out = alloc.allocate(Wrench())
    np.testing.assert_allclose(out.thrusts, 0.0, atol=1e-12)


@pytest.mark.parametrize("w", [
    (0.0, 0.0, -14.7, 0.0, 0.0, 0.0),
    (2.0, -1.0, -15.0, 0.3, -0.2, 0.4),
    (-3.0, 2.5, -12.0, -0.5, 0.6, -0.8),
])
def test_allocation_inverts_wrench_matrix(tri, alloc, w):
    out = alloc.allocate(Wrench.from_force_moment(w))
    assert not out.saturated
    got = tri.wrench_matrix(np.array(out.tilts)) @ np.array(out.thrusts)
    np.testing.assert_allclose(got, w, atol=1e-9)


def test_geometry_matrix_equals_paper_eq_15_and_16(alloc):
    """Eq. (15) columns reordered to ours (s1 s2 s3 c1 c2 c3) from (b0 d0 f0 g0 h0 m0) =
    (s2 s3 s1 c1 c2 c3), and eq. (16) its inverse."""
    l, r3 = 0.41, math.sqrt(3.0)
    eq15 = 0.5 * np.array([
        [-r3, r3, 0, 0, 0, 0],
        [-1, -1, 2, 0, 0, 0],
        [0, 0, 0, -2, -2, -2],
        [0, 0, 0, 0, -r3 * l, r3 * l],
        [0, 0, 0, 2 * l, -l, -l],
        [2 * l, 2 * l, 2 * l, 0, 0, 0],
    ])
    # rows M and N lost factors of 2 in the text extraction ("l −l −l", "l l l"); they are
    # rebuilt here from eq. (5), M = ½(2l cδ1 − l cδ2 − l cδ3), N = l Σ sδ_i
    order = [1, 2, 0, 3, 4, 5]  # paper column k is our column order[k]
    ours = alloc.C[:, order]
    np.testing.assert_allclose(ours, eq15, atol=1e-12)
    # eq. (16) rows for g0 h0 m0 (the cos parts), as printed: 1/3 [0 0 −1 0 2/l 0], ...
    inv = np.linalg.inv(ours)
    np.testing.assert_allclose(inv[3], np.array([0, 0, -1, 0, 2 / l, 0]) / 3, atol=1e-12)
    np.testing.assert_allclose(inv[4], np.array([0, 0, -1, -r3 / l, -1 / l, 0]) / 3, atol=1e-12)
    np.testing.assert_allclose(inv[5], np.array([0, 0, -1, r3 / l, -1 / l, 0]) / 3, atol=1e-12)


def test_tilt_limits_respected(tri):
    from dataclasses import replace
    from mavhil.airframe import TiltSpec
    narrow = replace(tri, tilt=TiltSpec(-0.3, 0.3, 0.03))
    out = TriRotorAllocation(narrow).allocate(Wrench(14.7, 0, 0, 0, 10.0, 0.0))
    assert out.saturated
    assert max(abs(d) for d in out.tilts) <= 0.3 + 1e-12
    assert min(out.thrusts) >= 0.0


def test_backstepping_tracks_trajectory_with_level_attitude(tri):
    """The study's Exp 1: x = 0.5 cos(0.05πt), y = 0.5 sin(0.05πt), up = 3 − 2 cos(0.05πt),
    attitude held level (from hovering at the trajectory's start)."""
    w0 = 0.05 * math.pi
    alloc = TriRotorAllocation(tri)
    law = BacksteppingController(BacksteppingGains(inertia=tri.inertia, mass=tri.mass))
    v = tri.battery.nominal_v

    def ref(t):
        c, s = math.cos(w0 * t), math.sin(w0 * t)
        p = (0.5 * c, 0.5 * s, -(3 - 2 * c))
        vel = (-0.5 * w0 * s, 0.5 * w0 * c, -2 * w0 * s)
        acc = (-0.5 * w0 * w0 * c, -0.5 * w0 * w0 * s, -2 * w0 * w0 * c)
        return PoseSetpoint(p, vel, acc)

    def control(est, t, dt):
        out = alloc.allocate(law.update(est, ref(t), dt))
        cmds = [tri.motor.command(math.sqrt(f / tri.k_T), v, v) for f in out.thrusts]
        return cmds, out.tilts

    plant = Plant(tri)
    plant.s.p = [0.5, 0.0, -1.0]
    t, q, p, _ = fly(plant, control, 10.0)
    refs = np.array([ref(ti).p_w for ti in t])
    err = np.linalg.norm(p - refs, axis=1)
    assert err[t > 3.0].max() < 0.05
    assert tilt_deg(q).max() < 1.0
