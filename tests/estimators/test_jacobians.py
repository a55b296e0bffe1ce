"""EKF models: f, h and their Jacobians against central finite differences; gating."""

import math

import numpy as np
import pytest

from companion.estimators.ekf_attitude import (AttitudeEkf, AttitudeEkfConfig, F_att, H_dir,
                                               H_heading, H_yaw, f_att, h_dir, h_yaw,
                                               quat_exp_jacobian)
from companion.estimators.ekf_nav import N as NAV_N, F_nav, H_drag, f_nav, h_drag
from mavhil.geometry import IDENTITY, euler_to_quat, quat_exp, quat_normalize, quat_rotate_inv


def numeric_jacobian(fun, x, eps=1e-6):
    f0 = np.atleast_1d(fun(x))
    J = np.zeros((f0.size, x.size))
    for i in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[i] += eps
        xm[i] -= eps
        J[:, i] = (np.atleast_1d(fun(xp)) - np.atleast_1d(fun(xm))) / (2 * eps)
    return J


def states(n, dim, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        x = rng.normal(size=dim)
        x[:4] = quat_normalize(rng.normal(size=4))
        x[4:7] *= 0.05
        yield x, rng


@pytest.mark.parametrize("x,rng", list(states(5, 7, 1)))
def test_attitude_f_jacobian(x, rng):
    gyro, dt = tuple(rng.normal(size=3)), 0.02
    np.testing.assert_allclose(F_att(x, gyro, dt), numeric_jacobian(lambda s: f_att(s, gyro, dt), x),
                               atol=1e-8)


@pytest.mark.parametrize("rv", [(0.0, 0.0, 0.0), (1e-9, -2e-9, 3e-9), (0.01, -0.02, 0.005),
                                (1.0, 2.0, -0.5)])
def test_quat_exp_jacobian(rv):
    num = numeric_jacobian(lambda v: np.array(quat_exp(v)), np.array(rv, float))
    np.testing.assert_allclose(quat_exp_jacobian(rv), num, atol=1e-8)


@pytest.mark.parametrize("x,rng", list(states(5, 7, 2)))
def test_direction_and_yaw_jacobians(x, rng):
    u = tuple(quat_normalize((0.0, *rng.normal(size=3)))[1:])
    np.testing.assert_allclose(H_dir(x, u), numeric_jacobian(lambda s: h_dir(s, u), x), atol=1e-8)
    np.testing.assert_allclose(H_yaw(x), numeric_jacobian(h_yaw, x), atol=1e-7)


@pytest.mark.parametrize("tilt_deg", [0.0, 20.0, 50.0])
def test_heading_row_moves_the_heading_only(tilt_deg):
    """H_heading is yaw's rate along a turn about world z, and zero along the two tilt
    directions; at level it acts as H_yaw on every rotation (away from level H_yaw has tilt
    components). Rows are compared on rotations: P has no variance along q itself."""
    from companion.estimators.ekf_attitude import _lmat
    q = np.array(euler_to_quat(math.radians(tilt_deg), math.radians(0.6 * tilt_deg), 0.7))
    x = np.r_[q, 0.0, 0.0, 0.0]
    H = H_heading(x)[0, :4]
    turn = [0.5 * _lmat(e) @ q for e in ((0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))]
    assert H @ turn[2] == pytest.approx(1.0)
    assert H @ turn[0] == pytest.approx(0.0, abs=1e-12)
    assert H @ turn[1] == pytest.approx(0.0, abs=1e-12)
    eps = 1e-6  # yaw along the turn, numerically
    xp, xm = x.copy(), x.copy()
    xp[:4] += eps * turn[2]
    xm[:4] -= eps * turn[2]
    assert (h_yaw(xp)[0] - h_yaw(xm)[0]) / (2 * eps) == pytest.approx(1.0, rel=1e-6)
    if tilt_deg == 0.0:
        np.testing.assert_allclose([H @ t for t in turn], [H_yaw(x)[0, :4] @ t for t in turn],
                                   atol=1e-12)
    else:
        assert abs(H_yaw(x)[0, :4] @ turn[0]) > 0.05  # the gradient would turn the tilt


def test_velocity_match_realigns_a_lost_attitude_exactly():
    """The estimate is the truth turned by E (a 45° tilt and a 30° heading error); the match's
    force integral F = E F_true with the vehicle tilted, and the field: TRIAD gives the truth
    back, where the shortest rotation of F onto F_true alone leaves degrees of tilt."""
    from companion.estimators.velmatch import VelocityMatcher
    from mavhil.geometry import quat_angle, quat_mul, quat_rotate
    q_true = euler_to_quat(math.radians(35.0), math.radians(-25.0), 0.4)
    E = quat_mul(quat_exp((0.0, 0.0, math.radians(30.0))),
                 quat_exp((math.radians(32.0), math.radians(32.0), 0.0)))
    q_est = quat_mul(E, q_true)
    f_b = (0.3, -0.2, -12.0)  # thrust and a little drag, body
    vm = VelocityMatcher()
    vm.force_true = tuple(0.6 * c for c in quat_rotate(q_true, f_b))  # 0.6 s of it
    vm.force = quat_rotate(E, vm.force_true)
    m_w = (2.0e-5, 0.2e-5, 4.5e-5)
    m_b = quat_rotate_inv(q_true, m_w)
    assert vm.mismatch_deg() > 30.0
    assert math.degrees(quat_angle(vm.realigned(q_est, m_b, m_w), q_true)) < 1e-4
    assert math.degrees(quat_angle(vm.realigned(q_est), q_true)) > 5.0


def test_h_dir_is_world_to_body():
    q = euler_to_quat(0.3, -0.4, 1.2)
    np.testing.assert_allclose(h_dir(np.array([*q, 0, 0, 0]), (0.0, 0.0, 1.0)),
                               quat_rotate_inv(q, (0.0, 0.0, 1.0)), atol=1e-12)
    assert abs(h_yaw(np.array([*q, 0, 0, 0]))[0] - 1.2) < 1e-12


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_nav_f_and_drag_jacobians(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=NAV_N)
    x[6:10] = quat_normalize(rng.normal(size=4))
    x[10:16] *= 0.05
    gyro, accel, dt = tuple(rng.normal(size=3)), (0.3, -0.2, -9.7), 0.02
    np.testing.assert_allclose(F_nav(x, gyro, accel, dt),
                               numeric_jacobian(lambda s: f_nav(s, gyro, accel, dt), x), atol=1e-8)
    np.testing.assert_allclose(H_drag(x, 0.25), numeric_jacobian(lambda s: h_drag(s, 0.25), x),
                               atol=1e-8)
    # with the quadratic body drag (the bundled quads': c2 ≈ 0.01 1/m)
    np.testing.assert_allclose(H_drag(x, 0.29, 0.3),
                               numeric_jacobian(lambda s: h_drag(s, 0.29, 0.3), x), atol=1e-7)


def test_nav_f_free_fall_and_hover():
    x = np.zeros(NAV_N)
    x[6:10] = IDENTITY
    # hovering: f = −g, nothing moves
    xn = f_nav(x, (0.0, 0.0, 0.0), (0.0, 0.0, -9.80665), 0.1)
    np.testing.assert_allclose(xn, x, atol=1e-12)
    # free fall: f = 0, v_z = g dt, p_z = ½ g dt²
    xn = f_nav(x, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.1)
    np.testing.assert_allclose(xn[3:6], (0.0, 0.0, 0.980665))
    np.testing.assert_allclose(xn[0:3], (0.0, 0.0, 0.5 * 9.80665 * 0.01))


def test_outlier_accel_gated_and_counted_state_untouched():
    ekf = AttitudeEkf(AttitudeEkfConfig())
    g = 9.80665
    for _ in range(100):
        ekf.predict((0.0, 0.0, 0.0), 0.02)
        assert ekf.update_accel((0.0, 0.0, -g))
    q_before, rejected = ekf.q_wb, ekf.estimate().health.rejected
    tilted = quat_rotate_inv(euler_to_quat(math.radians(40), 0.0, 0.0), (0.0, 0.0, -g))
    assert not ekf.update_accel(tilted)
    assert ekf.q_wb == q_before
    e = ekf.estimate()
    assert e.health.rejected == rejected + 1
    assert e.health.innovation_ratio > 1.0
