"""Closed-form cases, saturation and anti-windup of the individual laws."""

import math
from dataclasses import replace

import numpy as np
import pytest

from mavhil.geometry import euler_to_quat, quat_mul

from companion.control import (AttitudeSetpoint, BacksteppingController, BacksteppingGains,
                               LqrController, LqrGains, NonlinearController, NonlinearGains,
                               PidAxis, PidController, PidGains, TiltPdController, TiltPdGains)
from companion.control.lqr import lqr_gain
from companion.control.nonlinear import for_airframe as nonlinear_for_airframe
from companion.control.nonlinear import outer_gain, tilt_prioritised_target
from companion.control.tilt_pd import tilt_yaw_split
from companion.estimate import Estimate

LEVEL = (1.0, 0.0, 0.0, 0.0)


def est(q=LEVEL, w=(0.0, 0.0, 0.0)):
    return Estimate(0.0, tuple(q), tuple(w))


# ---------------------------------------------------------------- PID

def test_pid_proportional_closed_form():
    g = PidGains(PidAxis(2.0), PidAxis(3.0), PidAxis(4.0))
    m = PidController(g).update(est(), AttitudeSetpoint(euler_to_quat(0.1, -0.05, 0.2), 0.0), 0.02)
    np.testing.assert_allclose((m.mx, m.my, m.mz), (0.2, -0.15, 0.8), atol=1e-12)


def test_pid_yaw_error_wraps():
    g = PidGains(PidAxis(1.0), PidAxis(1.0), PidAxis(1.0))
    q = euler_to_quat(0.0, 0.0, math.radians(170.0))
    m = PidController(g).update(est(q), AttitudeSetpoint(euler_to_quat(0, 0, math.radians(-170.0))), 0.02)
    assert m.mz == pytest.approx(math.radians(20.0))


def test_pid_derivative_on_measured_rate_and_filter():
    g = PidGains(PidAxis(0.0, 0.0, 0.5), PidAxis(0.0), PidAxis(0.0), d_cutoff_hz=0.0)
    assert PidController(g).update(est(w=(2.0, 0, 0)), AttitudeSetpoint(), 0.02).mx == pytest.approx(-1.0)
    gf = PidGains(PidAxis(0.0, 0.0, 0.5), PidAxis(0.0), PidAxis(0.0), d_cutoff_hz=5.0)
    c = PidController(gf)
    c.update(est(), AttitudeSetpoint(), 0.02)
    m = c.update(est(w=(2.0, 0, 0)), AttitudeSetpoint(), 0.02)
    a = 0.02 / (0.02 + 1.0 / (2 * math.pi * 5.0))
    assert m.mx == pytest.approx(-0.5 * 2.0 * a)


def test_pid_integral_and_output_limit():
    g = PidGains(PidAxis(1.0, 2.0, 0.0, i_max=0.3, out_max=0.25), PidAxis(0.0), PidAxis(0.0))
    c = PidController(g)
    sp = AttitudeSetpoint(euler_to_quat(0.05, 0, 0))
    out = [c.update(est(), sp, 0.02).mx for _ in range(200)]
    assert max(out) <= 0.25 + 1e-12  # output limit
    assert c.integral[0] <= 0.3 + 1e-12


@pytest.mark.parametrize("mode", ["clamp", "back_calc"])
def test_pid_anti_windup_recovers_faster_than_plain_integral(mode):
    """Hold a saturating error for 2 s, then reach the target: the integrator must not keep
    pushing for long (a plain integral would hold Ki·e·t = 1 N·m)."""
    axis = PidAxis(1.0, 1.0, 0.0, i_max=math.inf, out_max=0.1)
    c = PidController(PidGains(axis, PidAxis(0.0), PidAxis(0.0), anti_windup=mode, k_t=20.0))
    sp = AttitudeSetpoint(euler_to_quat(0.5, 0, 0))
    for _ in range(100):
        c.update(est(), sp, 0.02)
    if mode == "clamp":  # held at zero: P alone saturates
        assert c.integral[0] == 0.0
    else:  # back-calculation: K_p e + I tracks the limit, İ = Ki e + k_t (u_sat − u) → 0
        assert 1.0 * 0.5 + c.integral[0] == pytest.approx(0.1 + 0.5 / 20.0, abs=1e-3)
    m = c.update(est(), AttitudeSetpoint(), 0.02)  # error now zero
    assert abs(m.mx) < 0.4


def test_pid_track_freezes_integral_when_mixer_cuts():
    c = PidController(PidGains(PidAxis(0.0, 1.0, 0.0), PidAxis(0.0), PidAxis(0.0)))
    sp = AttitudeSetpoint(euler_to_quat(0.05, 0, 0))
    c.update(est(), sp, 0.02)
    w = c.update(est(), sp, 0.02)
    before = c.integral[0]
    c.track(type(w)(w.thrust, 0.0, w.my, w.mz))  # the mixer could not give the roll moment
    c.update(est(), sp, 0.02)
    assert c.integral[0] == before


# ---------------------------------------------------------------- tilt/yaw PD

def test_tilt_yaw_split_closed_form():
    alpha, axis_dir, psi = 0.4, 0.7, -0.9
    q_h = (math.cos(alpha / 2), math.sin(alpha / 2) * math.cos(axis_dir),
           math.sin(alpha / 2) * math.sin(axis_dir), 0.0)
    q_v = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    a, b, p, _ = tilt_yaw_split(quat_mul(q_h, q_v))
    assert (a, b, p) == pytest.approx((alpha, axis_dir, psi))
    a, b, p, _ = tilt_yaw_split(tuple(-v for v in quat_mul(q_h, q_v)))
    assert (a, b, p) == pytest.approx((alpha, axis_dir, psi))


def test_tilt_pd_moments_closed_form():
    g = TiltPdGains(k_ph=2.0, k_dh=0.5, k_pz=1.0, k_dz=0.3)
    alpha, beta, psi = 0.3, 2.0, 0.25
    q_h = (math.cos(alpha / 2), math.sin(alpha / 2) * math.cos(beta), math.sin(alpha / 2) * math.sin(beta), 0)
    q_e = quat_mul(q_h, (math.cos(psi / 2), 0, 0, math.sin(psi / 2)))
    q = euler_to_quat(0.1, 0.2, 0.3)
    q_d = quat_mul(q, q_e)  # q* ⊗ q_d = q_e
    w = (0.1, -0.2, 0.3)
    m = TiltPdController(g).update(est(q, w), AttitudeSetpoint(q_d), 0.02)
    np.testing.assert_allclose((m.mx, m.my, m.mz),
                               (2 * alpha * math.cos(beta) - 0.05, 2 * alpha * math.sin(beta) + 0.1,
                                psi - 0.09), atol=1e-12)


def test_tilt_pd_optional_integral_is_bounded():
    c = TiltPdController(TiltPdGains(k_ih=1.0, k_iz=1.0, i_max=0.05))
    for _ in range(500):
        c.update(est(), AttitudeSetpoint(euler_to_quat(0.3, 0, 0.3)), 0.02)
    assert c.integral[0] == pytest.approx(0.05) and c.integral[2] == pytest.approx(0.05)


# ---------------------------------------------------------------- nonlinear

@pytest.mark.parametrize("tau, kp", [(0.02, 9.0), (0.05, 9.0), (0.065, 8.0), (0.08, 7.0),
                                     (0.178, 7.0)])
def test_nonlinear_outer_gain_follows_the_rotor_lag(tau, kp):
    assert outer_gain(tau) == pytest.approx(kp)


def test_nonlinear_bundled_gain_by_airframe():
    from mavhil.airframe import load_airframe
    kp = {n: nonlinear_for_airframe(load_airframe(n)).gains.k_p
          for n in ("quad-1250", "quad-x-px4", "quad-offboard", "quad-650")}
    assert kp == {"quad-1250": (9.0, 9.0, 6.0), "quad-x-px4": (9.0, 9.0, 6.0),
                  "quad-offboard": (7.0, 7.0, 6.0), "quad-650": (7.0, 7.0, 6.0)}


def test_nonlinear_rate_integrator_scales_with_the_inertia():
    from companion.control import NonlinearGains
    ref = NonlinearGains()
    small = NonlinearGains.for_inertia((0.0021, 0.0021, 0.0017))  # quad-650
    for k in range(3):
        assert small.k_i_rate[k] / small.inertia[k] == pytest.approx(
            ref.k_i_rate[k] / ref.inertia[k])
    assert small.i_max / small.inertia[0] == pytest.approx(ref.i_max / ref.inertia[0])
    same = NonlinearGains.for_inertia(ref.inertia)
    assert (same.k_i_rate, same.i_max) == (ref.k_i_rate, ref.i_max)


def test_nonlinear_closed_form_with_gyroscopic_term():
    g = NonlinearGains(inertia=(0.02, 0.03, 0.05), k_p=(4.0, 4.0, 4.0), k_rate=(0.1, 0.2, 0.3),
                       k_i_rate=(0, 0, 0), rate_max=(100, 100, 100))
    mu, eta = 0.4, (0.0, 0.6, 0.8)
    q_e = (math.cos(mu / 2), *(math.sin(mu / 2) * e for e in eta))
    w = (1.0, -0.5, 2.0)
    m = NonlinearController(g).update(est(LEVEL, w), AttitudeSetpoint(q_e), 0.02)
    wd = [4.0 * math.sin(mu / 2) * e for e in eta]
    jw = np.array(g.inertia) * w
    expect = np.cross(w, jw) + np.array(g.k_rate) * (np.array(wd) - w)
    np.testing.assert_allclose((m.mx, m.my, m.mz), expect, atol=1e-12)


def test_nonlinear_rate_limit():
    g = NonlinearGains(k_p=(100.0, 100.0, 100.0), rate_max=(2.0, 2.0, 1.0))
    c = NonlinearController(g)
    c.update(est(), AttitudeSetpoint(euler_to_quat(1.0, -1.0, 1.0)), 0.02)
    assert max(abs(v) for v in c.omega_d) <= 2.0 and abs(c.omega_d[2]) <= 1.0


def test_tilt_priority_keeps_tilt_and_weights_yaw():
    q = LEVEL
    q_d = euler_to_quat(0.3, 0.0, 1.2)
    full = tilt_prioritised_target(q, q_d, 1.0)
    assert abs(sum(a * b for a, b in zip(full, q_d))) == pytest.approx(1.0)
    red = tilt_prioritised_target(q, q_d, 0.0)
    # same body z as the target, no yaw about it
    def zaxis(qq):
        w, x, y, z = qq
        return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    np.testing.assert_allclose(zaxis(red), zaxis(q_d), atol=1e-12)
    assert abs(red[3]) < abs(q_d[3])
    c_full = NonlinearController(NonlinearGains(rate_max=(50, 50, 50)))
    c_tp = NonlinearController(NonlinearGains(yaw_weight=0.2, rate_max=(50, 50, 50)))
    a = c_full.update(est(), AttitudeSetpoint(q_d), 0.02)
    b = c_tp.update(est(), AttitudeSetpoint(q_d), 0.02)
    assert abs(b.mz) < 0.5 * abs(a.mz)


def test_nonlinear_moment_limit_holds_integrator():
    g = NonlinearGains(moment_max=(0.05, 0.05, 0.05), k_i_rate=(1.0, 1.0, 1.0))
    c = NonlinearController(g)
    for _ in range(200):
        m = c.update(est(), AttitudeSetpoint(euler_to_quat(0.5, 0, 0)), 0.02)
        assert abs(m.mx) <= 0.05 + 1e-12
    assert c.integral[0] == 0.0


# ---------------------------------------------------------------- backstepping

def test_backstepping_is_the_pd_of_eq_11_near_level():
    """Small errors, no rates: U4 = Ix[(c1² − 1) z1 − (c1 + c2) c1 z1] = −Ix(1 + c1 c2) z1."""
    g = BacksteppingGains(inertia=(0.1, 0.2, 0.3), c_att=(3.0, 4.0, 2.0, 5.0, 1.0, 6.0))
    m = BacksteppingController(g).update(est(), AttitudeSetpoint(euler_to_quat(1e-3, -2e-3, 3e-3)), 0.02)
    np.testing.assert_allclose((m.mx, m.my, m.mz),
                               (0.1 * 13 * 1e-3, -0.2 * 11 * 2e-3, 0.3 * 7 * 3e-3), rtol=1e-3)


def test_backstepping_rate_term():
    g = BacksteppingGains(inertia=(0.1, 0.1, 0.2), c_att=(3.0, 4.0, 3.0, 4.0, 3.0, 4.0))
    m = BacksteppingController(g).update(est(w=(0.5, 0.0, 0.0)), AttitudeSetpoint(), 0.02)
    # z2 = x2 = 0.5: U4 = −Ix (c1 + c2) z2
    assert m.mx == pytest.approx(-0.1 * 7 * 0.5)


# ---------------------------------------------------------------- LQR

def test_lqr_scalar_integrator_closed_form():
    q, r = 4.0, 0.25
    assert lqr_gain([[0.0]], [[1.0]], [[q]], [[r]])[0, 0] == pytest.approx(math.sqrt(q / r))


@pytest.mark.parametrize("inertia", [1.0, 0.0232])
def test_lqr_double_integrator_closed_form(inertia):
    q1, q2, r = 2.0, 0.3, 0.5
    k = lqr_gain([[0, 1], [0, 0]], [[0], [1 / inertia]], np.diag([q1, q2]), [[r]])
    k1 = math.sqrt(q1 / r)
    np.testing.assert_allclose(k[0], (k1, math.sqrt(q2 / r + 2 * inertia * k1)), rtol=1e-9)


def _lqr_axis_poles(law, axis: int):
    """Closed-loop poles of one axis of ``[ξ, −e, ω]`` (ξ̇ = −e, ė = −ω about a fixed target,
    ω̇ = M/I) under ``M = −K_ξ ξ − K_e (−e) − K_ω ω``."""
    i = law.gains.inertia[axis]
    k = np.array([[law.K_int[axis], law.K[axis, axis], law.K[axis, 3 + axis]]])
    a, b = np.eye(3, k=1), np.array([[0.0], [0.0], [1.0 / i]])
    return np.linalg.eigvals(a - b @ k)


def test_lqr_bundled_weights_give_every_airframe_the_same_closed_loop():
    """Issue 16: fixed r gave quad-650 (inertia 11× smaller) poles at −15…−131 rad/s, which its
    178 ms motors cannot follow; scaled by (J_ref/J)² every airframe has quad-1250's poles. The
    integral (Q_INT) adds a slow real pole and leaves the pair where the tuning put it."""
    from companion.control.lqr import for_airframe
    from mavhil.airframe import airframe_names, load_airframe
    poles = {}
    for name in airframe_names():
        af = load_airframe(name)
        if af.tilting:
            continue
        law = for_airframe(af)
        ev = np.concatenate([_lqr_axis_poles(law, axis) for axis in range(3)])
        poles[name] = np.array(sorted(ev, key=lambda z: (round(z.real, 6), round(z.imag, 6))))
    assert {"quad-1250", "quad-650", "quad-offboard"} <= set(poles)
    for name, p in poles.items():
        np.testing.assert_allclose(p, poles["quad-1250"], rtol=1e-6, err_msg=name)
    roll = _lqr_axis_poles(for_airframe(load_airframe("quad-1250")), 0)
    pair = [z for z in roll if z.imag > 0.0]
    assert abs(pair[0]) == pytest.approx(5.0, abs=0.1)
    slow = [z.real for z in roll if z.imag == 0.0]
    assert slow == [pytest.approx(-0.32, abs=0.01)]
    assert for_airframe(load_airframe("quad-1250")).gains.r == (3.0, 3.0, 2.0)  # as tuned


def _settled_roll(law, inertia: float, d: float) -> float:
    """Roll (rad) after 30 s of the law at its 50 Hz frame on ``J ω̇ = M + d``, target level
    (ten times the lqr integral's 3.1 s)."""
    roll, rate, dt = 0.0, 0.0, 0.02
    for _ in range(1500):
        m = law.update(est(q=euler_to_quat(roll, 0.0, 0.0), w=(rate, 0.0, 0.0)),
                       AttitudeSetpoint(), dt).mx
        rate += (m + d) / inertia * dt
        roll += rate * dt
    return roll


def _without_integral(law):
    if isinstance(law, LqrController):
        return LqrController(replace(law.gains, q_int=(0.0, 0.0, 0.0)))
    return TiltPdController(replace(law.gains, k_ih=0.0, k_iz=0.0))


@pytest.mark.parametrize("name", ["lqr", "quaternion"])
def test_the_bundled_law_leaves_no_steady_error_under_a_steady_moment(name):
    """Issue 16's weak-motor flights on quad-650: a constant unknown moment d (0.006 N·m, a
    0.3 % gain error on one motor) holds the plain law at e = d / K_e (≈ 6°); the bundled law's
    integral (lqr: Q_INT, quaternion: T_I) brings it back to the target."""
    from companion.registry import make_controller as law_for
    from mavhil.airframe import load_airframe
    af, d = load_airframe("quad-650"), 0.006
    plain = _without_integral(law_for(name, af))
    k_e = plain.K[0, 0] if name == "lqr" else plain.gains.k_ph
    assert _settled_roll(plain, af.inertia[0], d) == pytest.approx(d / k_e, rel=0.02)
    assert abs(_settled_roll(law_for(name, af), af.inertia[0], d)) < 1e-3 * d / k_e


def test_an_upset_does_not_wind_the_integral_up():
    """The integral runs only while the error is under i_range (0.1 rad): 2 s held at 45° off
    leaves it where it was."""
    from companion.registry import make_controller as law_for
    from mavhil.airframe import load_airframe
    for name in ("lqr", "quaternion"):
        law = law_for(name, load_airframe("quad-650"))
        for _ in range(100):
            law.update(est(q=euler_to_quat(math.radians(45.0), 0.0, 0.0)), AttitudeSetpoint(), 0.02)
        held = law.xi if name == "lqr" else law.integral
        assert held == [0.0, 0.0, 0.0], name


def test_lqr_controller_uses_that_gain():
    g = LqrGains()
    c = LqrController(g)
    k1 = math.sqrt(g.q_angle[0] / g.r[0])
    m = c.update(est(), AttitudeSetpoint(euler_to_quat(0.01, 0, 0)), 0.02)
    assert m.mx == pytest.approx(k1 * 0.01, rel=1e-6)
