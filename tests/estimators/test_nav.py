"""The navigation EKF on synthetic multirotor flights: accuracy, GPS dropout, outliers, NaN."""

import dataclasses
import math

import numpy as np
import pytest

from companion.estimators import NavEkf, NavEkfConfig
from estim_synth import Noise, bench_profile, fly, hover_profile, tilt_heading_error
from mavhil.geometry import quat_mul


def run(est, frames, truth, inject=None):
    out = []
    for i, (fr, tr) in enumerate(zip(frames, truth)):
        if inject is not None:
            fr = inject(i, fr)
        e = est.update(fr, 0.02)
        tilt, head = tilt_heading_error(e.q_wb, tr.q_wb)
        out.append((math.degrees(tilt), math.degrees(head),
                    float(np.linalg.norm(np.subtract(e.p_w, tr.p_w))),
                    float(np.linalg.norm(np.subtract(e.v_w, tr.v_w)))))
    return e, np.array(out)


def make(truth, **kw):
    return NavEkf(NavEkfConfig(q0=truth[0].q_wb, p0=truth[0].p_w, **kw))


@pytest.fixture(scope="module")
def manoeuvres():
    return fly(45.0, bench_profile, Noise(), seed=21)


def test_tracks_manoeuvring_flight(manoeuvres):
    frames, truth = manoeuvres
    e, out = run(make(truth), frames, truth)
    assert np.max(out[100:, 0]) < 2.0  # tilt, deg
    assert math.sqrt(np.mean(out[100:, 0] ** 2)) < 0.6
    assert np.max(out[100:, 2]) < 1.0  # position, m
    assert np.max(out[100:, 3]) < 0.5  # velocity, m/s
    assert abs(e.altitude + truth[-1].p_w[2]) < 0.5
    assert e.health.converged


def test_gps_dropout_does_not_diverge(manoeuvres):
    frames, truth = manoeuvres
    dropped = fly(45.0, bench_profile, Noise(gps_dropout=((20.0, 35.0),)), seed=21)[0]
    est = make(truth)
    e, out = run(est, dropped, truth)
    ts = np.array([t.t for t in truth])
    during = (ts > 20.0) & (ts < 35.2)
    assert np.max(out[during, 2]) < 5.0  # the drag model bounds the velocity error ...
    assert np.max(out[during, 3]) < 1.0
    assert np.max(out[during, 0]) < 2.0  # ... and the tilt
    after = ts > 40.0
    assert np.max(out[after, 2]) < 1.0  # and GPS pulls it back
    assert est.position_sigma < 2.0


def test_gps_outlier_rejected_and_counted(manoeuvres):
    frames, truth = manoeuvres

    def inject(i, fr):
        if fr.gps is not None and 1000 <= i < 1010:
            g = fr.gps
            return dataclasses.replace(fr, gps=dataclasses.replace(
                g, p_w=(g.p_w[0] + 50.0, g.p_w[1], g.p_w[2])))
        return fr

    _, clean = run(make(truth), frames[:1300], truth[:1300])
    e, out = run(make(truth), frames[:1300], truth[:1300], inject)
    assert e.health.rejected >= 2
    assert np.max(out[1000:, 2]) < 1.0
    assert np.max(np.abs(out[:, 2] - clean[:, 2])) < 0.3


def test_nan_samples_rejected(manoeuvres):
    frames, truth = manoeuvres
    nan = float("nan")

    def inject(i, fr):
        if 600 <= i < 700 and i % 4 == 0:
            imu = dataclasses.replace(fr.imu, accel_b=(nan, 0.0, 0.0)) if i % 8 == 0 else \
                dataclasses.replace(fr.imu, gyro_b=(0.0, nan, 0.0))
            baro = dataclasses.replace(fr.baro, pressure=nan)
            return dataclasses.replace(fr, imu=imu, baro=baro)
        return fr

    e, out = run(make(truth), frames[:1000], truth[:1000], inject)
    assert all(math.isfinite(v) for v in e.q_wb + e.p_w + e.v_w)
    assert e.health.rejected >= 25
    assert np.max(out[100:, 0]) < 2.0 and np.max(out[100:, 2]) < 1.0


def test_converges_from_90_degree_attitude_error():
    frames, truth = fly(30.0, hover_profile, Noise(), seed=22)
    s = math.sqrt(0.5)
    q0 = quat_mul(truth[0].q_wb, (s, s, 0.0, 0.0))
    est = NavEkf(NavEkfConfig(q0=q0, p0=truth[0].p_w, p0_att=0.05))
    e, out = run(est, frames, truth)
    assert out[0, 0] > 80.0
    assert np.all(out[-250:, 0] < 1.5)
    assert np.all(np.abs(out[-250:, 1]) < 3.0)
    assert np.all(out[-250:, 2] < 1.5)
    assert est.realignments >= 1


def test_quaternion_unit_norm_through_flight(manoeuvres):
    frames, truth = manoeuvres
    est = make(truth)
    for fr in frames[:600]:
        q = est.update(fr, 0.02).q_wb
        assert abs(math.sqrt(sum(c * c for c in q)) - 1.0) < 1e-9


def test_gps_without_vertical_speed_still_tracks(manoeuvres):
    """GPS_RAW_INT carries no down speed (mavhil.wire decodes it as NaN): the filter fuses the
    rest of the fix instead of refusing it."""
    frames, truth = manoeuvres

    def no_vd(i, fr):
        if fr.gps is None:
            return fr
        v = fr.gps.v_w
        return dataclasses.replace(fr, gps=dataclasses.replace(fr.gps, v_w=(v[0], v[1], math.nan)))

    e, out = run(make(truth), frames, truth, inject=no_vd)
    full, _ = run(make(truth), frames, truth)
    assert e.health.rejected <= full.health.rejected + 1  # the fixes are used, not refused
    assert np.max(out[100:, 2]) < 1.0  # position, m
    assert np.max(out[100:, 3]) < 0.5  # velocity, m/s
    assert abs(e.altitude + truth[-1].p_w[2]) < 0.5


def test_does_not_depend_on_the_sign_of_its_quaternion():
    """q and −q are one attitude: a filter holding the other sign (x_q → −x_q, and P's rows
    and columns of q negated with it) gives the same estimates. Heading south (w ≈ 0) the
    filter's own w ≥ 0 rule flips the sign back and forth."""
    import copy

    from companion.estimators.ekf_nav import Q_

    def south(t):
        return 0.02 * math.sin(0.7 * t), 0.015 * math.sin(0.5 * t + 1.0), \
            math.pi + 0.05 * math.sin(0.5 * t)
    frames, truth = fly(12.0, south, Noise(gyro_bias=(0.02, -0.02, 0.02)), seed=15)
    a = make(truth)
    for fr in frames[:300]:
        a.update(fr, 0.02)
    b = copy.deepcopy(a)
    ekf = b._ekf
    x, P = ekf.x.copy(), ekf.P.copy()
    x[Q_] *= -1.0
    P[Q_, :] *= -1.0
    P[:, Q_] *= -1.0
    ekf.x, ekf.P = x, P
    for fr in frames[300:]:
        ea, eb = a.update(fr, 0.02), b.update(fr, 0.02)
        sign = 1.0 if np.dot(ea.q_wb, eb.q_wb) >= 0 else -1.0
        np.testing.assert_allclose(ea.q_wb, sign * np.asarray(eb.q_wb), atol=1e-9)
        np.testing.assert_allclose(ea.p_w, eb.p_w, atol=1e-9)


def test_height_is_led_by_the_barometer_not_the_gps_wander():
    """Issue 16: the GPS height error wanders (a random walk, metres over minutes); fused as
    white noise on the height it took the height along (baro offset calibrated by GPS). Led by
    the barometer, with the GPS height error a state of its own, a 3 m wander in 30 s moves the
    height by centimetres, and the filter's estimate of that error follows it."""
    frames, truth = fly(30.0, hover_profile, Noise(), seed=23)

    def wander(i, fr):  # +0.1 m/s down: the GPS says the vehicle sinks 3 m in 30 s
        if fr.gps is None:
            return fr
        g = fr.gps
        return dataclasses.replace(fr, gps=dataclasses.replace(
            g, p_w=(g.p_w[0], g.p_w[1], g.p_w[2] + 0.1 * g.t)))

    est = make(truth)
    e, _ = run(est, frames, truth, inject=wander)
    assert abs(e.altitude + truth[-1].p_w[2]) < 0.15
    from companion.estimators.ekf_nav import BGZ
    assert est.x[BGZ] == pytest.approx(3.0, abs=0.6)


@pytest.mark.parametrize("name", ["quad-1250", "quad-650", "quad-offboard", "quad-x-px4"])
def test_the_drag_measurement_is_the_airframes_drag_at_hover(name):
    """The bundled nav EKF models the accelerometer's x/y as the plant's drag (sitl/aero.py):
    linear, rotor H-force at hover speed and quadratic body drag, within 1 % from 0 to 8 m/s."""
    from companion.estimators.ekf_nav import for_airframe
    from mavhil.airframe import load_airframe
    from sitl.aero import Aero
    af = load_airframe(name)
    c = for_airframe(af).config
    omega_sum = af.n_rotors * math.sqrt(af.mass * 9.80665 / (af.n_rotors * af.k_T))
    aero = Aero(af.drag)
    for u in (0.5, 2.0, 4.0, 8.0):
        plant = aero.force_b((u, -u, 0.0), omega_sum)
        model = -(c.drag_c + c.drag_c2 * u) * u
        assert plant[0] / af.mass == pytest.approx(model, rel=0.01)
        assert plant[1] / af.mass == pytest.approx(-model, rel=0.01)


def test_a_height_the_barometer_is_locked_out_of_is_reset_to_it():
    """A crash's impact, between two IMU samples, leaves metres a second of climb in the state;
    with P small the barometer is then gated out for good and the height runs away (after a
    kill at 2 m: 3 m/s, 566 m in 3 min). Rejected for ``height_reset_s``, the height and the
    climb are reset to the barometer's, and the estimate holds from there."""
    frames, truth = fly(12.0, hover_profile, Noise(), seed=4)
    est = make(truth)
    for fr in frames[:250]:  # 5 s: converged
        est.update(fr, 0.02)
    x = est.x.copy()
    x[5] += 3.0  # the impact's missed deceleration
    est._ekf.P[5, 5] = est._ekf.P[2, 2] = 1e-6  # a confident filter
    est._set_x(x)
    errs = []
    for fr, tr in zip(frames[250:], truth[250:]):
        e = est.update(fr, 0.02)
        errs.append(abs(e.p_w[2] - tr.p_w[2]))
    assert est.height_resets == 1
    assert max(errs) < 9.0 and max(errs[-100:]) < 0.5  # reset within ~2 s, held after it
