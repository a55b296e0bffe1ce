"""The tilting tri-rotor's body wrench equals eq. (5) of the tri-rotor study.

``[X Y Z L M N]ᵀ = ½ B(δ) [F1 F2 F3]ᵀ`` (backstepping-tilting-trirotor.txt, eq. 5), with B's
columns written out below; W(δ) comes from the preset's rotor geometry (arms at 0°, 120°, 240°,
outward tilt axes, coaxial pairs), never from a typed-in matrix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavhil.airframe import load_airframe

FRAME = load_airframe("trirotor")
L = 0.41  # m, the study's centroid-to-rotor distance
S3 = math.sqrt(3.0)

tilt = st.floats(-math.pi / 2, math.pi / 2, allow_nan=False)
thrust = st.floats(0.0, 20.0, allow_nan=False)


def eq5(delta, l: float = L) -> np.ndarray:
    """½ B(δ), 6 × 3, as printed in eq. (5)."""
    s1, s2, s3 = (math.sin(d) for d in delta)
    c1, c2, c3 = (math.cos(d) for d in delta)
    b = np.array([
        [0.0, 2 * s1, -2 * c1, 0.0, 2 * l * c1, 2 * l * s1],
        [-S3 * s2, -s2, -2 * c2, -S3 * l * c2, -l * c2, 2 * l * s2],
        [S3 * s3, -s3, -2 * c3, S3 * l * c3, -l * c3, 2 * l * s3],
    ]).T
    return 0.5 * b


def test_preset_is_the_studys_vehicle():
    assert FRAME.mav_type == "tricopter"
    assert FRAME.mass == 1.5
    assert FRAME.inertia == (0.115, 0.115, 0.230)
    assert FRAME.n_rotors == 3 and FRAME.tilting
    assert all(r.spin == 0 for r in FRAME.rotors)  # coaxial counter-rotating pairs
    for rotor in FRAME.rotors:
        assert math.hypot(*rotor.position) == pytest.approx(L, abs=1e-15)
    assert FRAME.tilt.min == pytest.approx(-math.pi / 2, abs=1e-15)
    assert FRAME.tilt.max == pytest.approx(math.pi / 2, abs=1e-15)
    assert FRAME.max_thrust() > 2.0 * FRAME.mass * 9.80665  # lifts itself with margin


@given(st.tuples(tilt, tilt, tilt), st.tuples(thrust, thrust, thrust))
def test_wrench_equals_eq5(delta, forces):
    f = np.array(forces)
    got = FRAME.wrench_matrix(np.array(delta)) @ f
    np.testing.assert_allclose(got, eq5(delta) @ f, rtol=0, atol=1e-12)


@given(st.tuples(tilt, tilt, tilt))
def test_wrench_matrix_equals_half_b(delta):
    np.testing.assert_allclose(FRAME.wrench_matrix(np.array(delta)), eq5(delta), rtol=0,
                               atol=1e-12)


def test_untilted_is_a_plain_tricopter():
    # δ = 0: pure lift along −z, no side force, no yaw moment (coaxial pairs cancel).
    w = FRAME.wrench_matrix(np.zeros(3))
    np.testing.assert_allclose(w[[0, 1, 5]], 0.0, atol=1e-15)
    np.testing.assert_allclose(w[2], -1.0, atol=1e-15)
    hover = np.full(3, FRAME.hover_thrust())
    np.testing.assert_allclose(w @ hover, [0, 0, -FRAME.mass * 9.80665, 0, 0, 0], atol=1e-12)


def test_equal_tilts_make_pure_yaw():
    # All three pairs tilted by the same δ about their outward arms: the horizontal forces
    # cancel (120° apart) and leave a yaw moment 3 l F sin δ, the fully-actuated yaw channel.
    d = 0.3
    w = FRAME.wrench_matrix(np.full(3, d)) @ np.ones(3)
    np.testing.assert_allclose(w, [0, 0, -3 * math.cos(d), 0, 0, 3 * L * math.sin(d)],
                               atol=1e-12)


def test_tilt_one_gives_side_force():
    # Rotor 1 (arm along +x) tilted by +δ pushes along +y (right), thrusting along
    # (0, sin δ, −cos δ).
    w = FRAME.wrench_matrix(np.array([0.5, 0.0, 0.0]))
    np.testing.assert_allclose(FRAME.thrust_dirs(np.array([0.5, 0.0, 0.0]))[0],
                               [0, math.sin(0.5), -math.cos(0.5)], atol=1e-15)
    assert w[1, 0] > 0


@given(st.tuples(tilt, tilt, tilt))
def test_full_rank_away_from_singular_tilts(delta):
    # Fully actuated: six wrench components from three thrusts and three tilts. The Jacobian
    # of the wrench w.r.t. (F, δ) at F > 0 has rank 6.
    f = np.array([5.0, 5.0, 5.0])
    d = np.array(delta)
    eps = 1e-6
    cols = [FRAME.wrench_matrix(d)[:, i] for i in range(3)]
    for i in range(3):
        dp, dm = d.copy(), d.copy()
        dp[i] += eps
        dm[i] -= eps
        cols.append((FRAME.wrench_matrix(dp) @ f - FRAME.wrench_matrix(dm) @ f) / (2 * eps))
    jac = np.column_stack(cols)
    assert np.linalg.matrix_rank(jac, tol=1e-6) == 6
