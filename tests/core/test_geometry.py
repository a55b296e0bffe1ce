"""mavhil.geometry against scipy.spatial.transform.Rotation (scalar-LAST quaternions there).

scipy's ``Rotation.from_quat([x, y, z, w])`` is the same active rotation as our scalar-first
``(w, x, y, z)``: ``R.apply(v) == quat_rotate(q, v)`` (body FRD → world NED), and
``from_euler("ZYX", [yaw, pitch, roll])`` is ``Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mavhil import geometry as g

TOL = 1e-9

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
components = st.tuples(finite, finite, finite, finite)


@st.composite
def unit_quats(draw):
    q = draw(components)
    n = math.sqrt(sum(c * c for c in q))
    assume(n > 1e-3)
    return tuple(c / n for c in q)


vectors = st.tuples(*(st.floats(-100.0, 100.0, allow_nan=False) for _ in range(3)))
rotvecs = st.tuples(*(st.floats(-3.0, 3.0, allow_nan=False) for _ in range(3)))
angles = st.floats(-math.pi, math.pi, allow_nan=False)


def scipy_rot(q) -> Rotation:
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w])


def same_rotation(p, q, tol=TOL) -> bool:
    """p and q are one rotation (q and −q are the same)."""
    return min(np.max(np.abs(np.subtract(p, q))), np.max(np.abs(np.add(p, q)))) < tol


# ------------------------------------------------------------------ products and rotation


@given(unit_quats(), unit_quats())
def test_quat_mul_matches_scipy_composition(p, q):
    # scipy: (P * Q).apply(v) == P.apply(Q.apply(v)), as p ⊗ q
    expected = (scipy_rot(p) * scipy_rot(q)).as_quat()  # x, y, z, w
    got = g.quat_mul(p, q)
    assert same_rotation(got, (expected[3], *expected[:3]))
    # with unnormalised-sign care: the Hamilton product itself, not just the rotation
    np.testing.assert_allclose(np.linalg.norm(got), 1.0, atol=1e-12)


def test_quat_mul_hamilton_units():
    i, j, k = (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1)
    assert g.quat_mul(i, j) == (0, 0, 0, 1)  # i j = k
    assert g.quat_mul(j, k) == (0, 1, 0, 0)  # j k = i
    assert g.quat_mul(k, i) == (0, 0, 1, 0)  # k i = j
    assert g.quat_mul(i, i) == (-1, 0, 0, 0)


@given(unit_quats())
def test_conj_is_inverse(q):
    np.testing.assert_allclose(g.quat_mul(q, g.quat_conj(q)), g.IDENTITY, atol=1e-12)
    np.testing.assert_allclose(scipy_rot(g.quat_conj(q)).as_matrix(),
                               scipy_rot(q).inv().as_matrix(), atol=TOL)


@given(unit_quats(), vectors)
def test_quat_rotate_matches_scipy(q, v):
    np.testing.assert_allclose(g.quat_rotate(q, v), scipy_rot(q).apply(v), atol=TOL * 100)
    np.testing.assert_allclose(g.quat_rotate_inv(q, v), scipy_rot(q).inv().apply(v),
                               atol=TOL * 100)


@given(unit_quats(), vectors)
def test_quat_rotate_is_sandwich_product(q, v):
    sandwich = g.quat_mul(g.quat_mul(q, (0.0, *v)), g.quat_conj(q))
    np.testing.assert_allclose(g.quat_rotate(q, v), sandwich[1:], atol=1e-9)


@given(unit_quats(), vectors)
def test_rotation_preserves_norm_and_inverts(q, v):
    w = g.quat_rotate(q, v)
    assert g.norm(w) == pytest.approx(g.norm(v), abs=1e-9)
    np.testing.assert_allclose(g.quat_rotate_inv(q, w), v, atol=1e-9)


def test_yaw_rotates_north_to_east():
    # 90° yaw (clockwise seen from above in NED): body forward points east.
    q = g.euler_to_quat(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(g.quat_rotate(q, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0), atol=1e-15)


# ------------------------------------------------------------------ matrices


@given(unit_quats())
def test_quat_to_matrix_matches_scipy(q):
    np.testing.assert_allclose(g.quat_to_matrix(q), scipy_rot(q).as_matrix(), atol=TOL)


@given(unit_quats())
def test_matrix_round_trip(q):
    back = g.matrix_to_quat(g.quat_to_matrix(q))
    assert back[0] >= 0.0
    assert same_rotation(back, q)


@given(unit_quats())
def test_matrix_to_quat_matches_scipy(q):
    m = scipy_rot(q).as_matrix()
    x, y, z, w = Rotation.from_matrix(m).as_quat()
    assert same_rotation(g.matrix_to_quat(m), (w, x, y, z))


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -2, 3)])
@pytest.mark.parametrize("offset", [0.0, 1e-9, 1e-6, -1e-6])
def test_matrix_to_quat_near_half_turn(axis, offset):
    # Near 180° the trace is ≈ −1 and the naive formula divides by ≈ 0; Shepperd's doesn't.
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    angle = math.pi - offset
    q = g.quat_exp(tuple(a * angle))
    m = g.quat_to_matrix(q)
    back = g.matrix_to_quat(m)
    assert abs(g.norm(back[1:]) ** 2 + back[0] ** 2 - 1.0) < 1e-12
    assert same_rotation(back, q, 1e-9)
    np.testing.assert_allclose(g.quat_to_matrix(back), m, atol=1e-12)


# ------------------------------------------------------------------ Euler ZYX


@given(angles, st.floats(-math.pi / 2, math.pi / 2), angles)
def test_euler_to_quat_matches_scipy(roll, pitch, yaw):
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    assert same_rotation(g.euler_to_quat(roll, pitch, yaw), (w, x, y, z))


@given(unit_quats())
def test_quat_to_euler_matches_scipy(q):
    roll, pitch, yaw = g.quat_to_euler(q)
    assert -math.pi <= roll <= math.pi and -math.pi / 2 <= pitch <= math.pi / 2
    assert -math.pi <= yaw <= math.pi
    # compare as rotations (angles are unique only away from gimbal lock)
    np.testing.assert_allclose(
        Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix(), scipy_rot(q).as_matrix(),
        atol=1e-7)


@given(angles, st.floats(-1.5, 1.5), angles)
def test_euler_round_trip_away_from_gimbal_lock(roll, pitch, yaw):
    got = g.quat_to_euler(g.euler_to_quat(roll, pitch, yaw))
    np.testing.assert_allclose(got[1], pitch, atol=1e-9)
    # roll/yaw of ±π are the same angle
    for a, b in ((got[0], roll), (got[2], yaw)):
        assert abs(math.remainder(a - b, 2 * math.pi)) < 1e-9
    sy, sp, sr = scipy_rot(g.euler_to_quat(roll, pitch, yaw)).as_euler("ZYX")
    assert abs(math.remainder(sr - roll, 2 * math.pi)) < 1e-7
    assert abs(math.remainder(sy - yaw, 2 * math.pi)) < 1e-7
    assert sp == pytest.approx(pitch, abs=1e-7)


@given(angles, st.floats(1e-9, 1e-3), angles, st.sampled_from([1.0, -1.0]))
def test_euler_next_to_gimbal_lock_keeps_pitch(roll, gap, yaw, side):
    # |pitch| = π/2 − gap: pitch must come back to ≪ gap (asin of the matrix element would
    # lose ~1e-8), and the angles must rebuild the rotation.
    pitch = side * (math.pi / 2 - gap)
    q = g.euler_to_quat(roll, pitch, yaw)
    r, p, y = g.quat_to_euler(q)
    assert p == pytest.approx(pitch, abs=1e-12)
    np.testing.assert_allclose(g.quat_to_matrix(g.euler_to_quat(r, p, y)), g.quat_to_matrix(q),
                               atol=1e-12)


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2])
@pytest.mark.parametrize("roll, yaw", [(0.0, 0.0), (0.3, -1.2), (-2.0, 2.5), (1.0, 1.0)])
def test_euler_at_gimbal_lock(pitch, roll, yaw):
    # At pitch ±90° only roll ∓ yaw is defined; the angles returned must still give the
    # same rotation, with pitch exactly ±π/2 and finite angles.
    q = g.euler_to_quat(roll, pitch, yaw)
    r, p, y = g.quat_to_euler(q)
    assert all(math.isfinite(a) for a in (r, p, y))
    assert p == pytest.approx(pitch, abs=1e-7)
    np.testing.assert_allclose(g.quat_to_matrix(g.euler_to_quat(r, p, y)), g.quat_to_matrix(q),
                               atol=1e-7)


@pytest.mark.parametrize("q", [(0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5)),  # pitch −90°, exact
                               (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0),  # pitch +90°, exact
                               (0.5, 0.5, 0.5, -0.5), (0.5, -0.5, -0.5, -0.5)])
def test_euler_of_exact_gimbal_lock_quaternions(q):
    r, p, y = g.quat_to_euler(q)
    assert abs(p) == pytest.approx(math.pi / 2, abs=1e-12)
    np.testing.assert_allclose(g.quat_to_matrix(g.euler_to_quat(r, p, y)), g.quat_to_matrix(q),
                               atol=1e-12)


# ------------------------------------------------------------------ exp / log


@given(rotvecs)
def test_quat_exp_matches_scipy(rv):
    x, y, z, w = Rotation.from_rotvec(rv).as_quat()
    assert same_rotation(g.quat_exp(rv), (w, x, y, z))


@given(rotvecs)
def test_exp_log_round_trip(rv):
    assume(g.norm(rv) < math.pi - 1e-6)
    np.testing.assert_allclose(g.quat_log(g.quat_exp(rv)), rv, atol=1e-9)


@given(unit_quats())
def test_log_exp_round_trip_and_scipy(q):
    rv = g.quat_log(q)
    assert g.norm(rv) <= math.pi + 1e-12
    assert same_rotation(g.quat_exp(rv), q)
    np.testing.assert_allclose(Rotation.from_rotvec(rv).as_matrix(), scipy_rot(q).as_matrix(),
                               atol=TOL)


@pytest.mark.parametrize("rv", [(0.0, 0.0, 0.0), (1e-12, -2e-12, 3e-12), (1e-9, 0.0, 0.0),
                                (0.0, 5e-9, 0.0)])
def test_exp_log_near_zero(rv):
    q = g.quat_exp(rv)
    assert abs(sum(c * c for c in q) - 1.0) < 1e-15
    np.testing.assert_allclose(g.quat_log(q), rv, atol=1e-20, rtol=1e-9)


# ------------------------------------------------------------------ error, angle


@given(unit_quats(), unit_quats())
def test_quat_error_takes_q_to_target(qt, q):
    e = g.quat_error(qt, q)
    assert e[0] >= 0.0
    assert same_rotation(g.quat_mul(q, e), qt)
    # shortest path: the error angle is the angle between the two attitudes
    assert 2.0 * math.acos(min(1.0, e[0])) == pytest.approx(g.quat_angle(qt, q), abs=1e-6)
    # in body axes: scipy's relative rotation q⁻¹ qt; at a half turn (e₀ = 0) +π and −π about
    # the axis are the same rotation, and each library may give either
    rel = scipy_rot(q).inv() * scipy_rot(qt)
    if e[0] > 1e-9:
        np.testing.assert_allclose(g.quat_log(e), rel.as_rotvec(), atol=1e-6)
    else:
        assert np.linalg.norm(g.quat_log(e)) == pytest.approx(math.pi)


def test_a_half_turn_error_ignores_quaternion_sign():
    """The case hypothesis found: q* ⊗ q_t has w = ±0 (a half turn), where w ≥ 0 alone cannot
    choose between e and −e."""
    qt = g.quat_exp((0.1, -0.2, 0.3))
    q = (0.0, -2.0 / math.sqrt(5.0), -1.0 / math.sqrt(5.0), 0.0)
    neg = tuple(-c for c in q)
    assert g.quat_error(qt, q) == g.quat_error(qt, neg)
    assert g.quat_canonical((-0.0, 0.0, -1.0, 0.0)) == (0.0, -0.0, 1.0, -0.0)
    assert g.quat_canonical((0.0, 0.0, 0.0, -1.0)) == (-0.0, -0.0, -0.0, 1.0)


@given(unit_quats())
def test_quat_error_ignores_quaternion_sign(q):
    qt = g.quat_exp((0.1, -0.2, 0.3))
    neg = tuple(-c for c in q)
    np.testing.assert_allclose(g.quat_error(qt, q), g.quat_error(qt, neg), atol=1e-15)
    np.testing.assert_allclose(g.quat_error(qt, qt), g.IDENTITY, atol=1e-15)


@given(unit_quats(), unit_quats())
def test_quat_angle_matches_scipy(p, q):
    expected = (scipy_rot(p).inv() * scipy_rot(q)).magnitude()
    assert g.quat_angle(p, q) == pytest.approx(expected, abs=1e-6)


# ------------------------------------------------------------------ helpers


@given(vectors, vectors)
def test_cross_dot_norm_match_numpy(a, b):
    np.testing.assert_allclose(g.cross(a, b), np.cross(a, b), atol=1e-9)
    assert g.dot(a, b) == pytest.approx(float(np.dot(a, b)), abs=1e-9)
    assert g.norm(a) == pytest.approx(float(np.linalg.norm(a)), abs=1e-12)


@given(components)
def test_normalize_and_canonical(q):
    assume(math.sqrt(sum(c * c for c in q)) > 1e-6)
    n = g.quat_normalize(q)
    assert sum(c * c for c in n) == pytest.approx(1.0, abs=1e-12)
    c = g.quat_canonical(n)
    assert c[0] >= 0.0 and same_rotation(c, n, 1e-15)


def test_normalize_rejects_zero_and_nan():
    with pytest.raises(ValueError):
        g.quat_normalize((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        g.quat_normalize((math.nan, 0.0, 0.0, 1.0))
