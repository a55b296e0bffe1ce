"""QUEST and TRIAD against known attitudes (noiseless vectors), sign and frame conventions."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from companion.estimators.quest import accel_mag_quat, quest, triad
from mavhil.geometry import euler_to_quat, quat_canonical, quat_normalize, quat_rotate_inv, \
    quat_to_euler

MAG = (2.1e-5, 0.07e-5, 4.3e-5)
G = 9.80665


def same_rotation(p, q):
    p, q = np.array(quat_canonical(p)), np.array(quat_canonical(q))
    return min(np.abs(p - q).max(), np.abs(p + q).max())


def attitudes():
    rng = np.random.default_rng(7)
    qs = [quat_normalize(rng.normal(size=4)) for _ in range(40)]
    qs += [(1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0),
           (0.0, 0.0, 0.0, 1.0), quat_normalize((0.0, 0.3, -0.5, 0.8)),
           quat_normalize((1e-7, 0.3, -0.5, 0.8))]
    return qs


@pytest.mark.parametrize("q", attitudes())
def test_quest_recovers_known_attitude_from_gravity_and_field(q):
    f_b = quat_rotate_inv(q, (0.0, 0.0, -G))  # at rest: specific force points up
    m_b = quat_rotate_inv(q, MAG)
    for heading_only in (True, False):
        qe = accel_mag_quat(f_b, m_b, MAG, heading_only=heading_only)
        assert same_rotation(qe, q) < 1e-9
        qt = accel_mag_quat(f_b, m_b, MAG, method="triad", heading_only=heading_only)
        assert same_rotation(qt, q) < 1e-9


@pytest.mark.parametrize("q", attitudes())
def test_quest_three_weighted_vectors(q):
    refs = [(1.0, 0.0, 0.0), (0.0, 0.6, 0.8), (-0.48, 0.6, -0.64)]
    bodies = [quat_rotate_inv(q, r) for r in refs]
    assert same_rotation(quest(bodies, refs, (1.0, 0.5, 0.2)), q) < 1e-9
    assert same_rotation(triad(bodies[0], bodies[1], refs[0], refs[1]), q) < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-1.0, 1.0) for _ in range(4)]).filter(
    lambda v: sum(c * c for c in v) > 1e-3))
def test_quest_any_attitude_unit_w_nonnegative(v):
    q = quat_normalize(v)
    qe = accel_mag_quat(quat_rotate_inv(q, (0.0, 0.0, -G)), quat_rotate_inv(q, MAG), MAG)
    assert abs(math.sqrt(sum(c * c for c in qe)) - 1.0) < 1e-12
    assert qe[0] >= 0.0
    assert same_rotation(qe, q) < 1e-9


def test_level_north_is_identity():
    qe = accel_mag_quat((0.0, 0.0, -G), MAG, MAG)
    assert same_rotation(qe, (1.0, 0.0, 0.0, 0.0)) < 1e-12


def test_heading_only_field_disturbance_moves_heading_not_tilt():
    q = euler_to_quat(0.3, -0.2, 1.0)
    f_b = quat_rotate_inv(q, (0.0, 0.0, -G))
    disturbed = (MAG[0] + 1.0e-5, MAG[1] + 1.0e-5, MAG[2] + 1.0e-5)
    m_b = quat_rotate_inv(q, disturbed)
    qe = accel_mag_quat(f_b, m_b, MAG)
    r, p, y = quat_to_euler(qe)
    assert abs(r - 0.3) < 1e-9 and abs(p + 0.2) < 1e-9
    assert abs(y - 1.0) > math.radians(5.0)
    # full fusion lets the disturbance leak into the tilt
    r2, p2, _ = quat_to_euler(accel_mag_quat(f_b, m_b, MAG, heading_only=False, w_mag=1.0))
    assert abs(r2 - 0.3) + abs(p2 + 0.2) > 1e-3


def test_accelerating_reference_pairs_specific_force_with_a_minus_g():
    # level vehicle accelerating north at 3 m/s² (a fixed-wing-like pull: f = Rᵀ(a − g))
    q = euler_to_quat(0.0, 0.0, 0.4)
    a_w = (3.0, 0.0, 0.0)
    f_b = quat_rotate_inv(q, (a_w[0], a_w[1], a_w[2] - G))
    qe = accel_mag_quat(f_b, quat_rotate_inv(q, MAG), MAG, a_w=a_w)
    assert same_rotation(qe, q) < 1e-9
