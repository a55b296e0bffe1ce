"""Altitude and climb rate: baro + range finder + accelerometer, switching without steps."""

import dataclasses
import math

import numpy as np

from companion.estimators import AltitudeConfig, AltitudeEstimator, pressure_altitude
from mavhil.geometry import euler_to_quat, quat_rotate_inv
from mavhil.measurements import BaroSample, ImuSample, RangeSample, SensorFrame

G = 9.80665


def climb_profile(t):
    """Altitude (m) and climb rate: 1 m hover, smooth climb to 7 m between 10 and 20 s."""
    if t < 10.0:
        return 1.0, 0.0, 0.0
    if t > 20.0:
        return 7.0, 0.0, 0.0
    s = (t - 10.0) / 10.0
    h = 1.0 + 6.0 * (3 * s * s - 2 * s * s * s)
    v = 6.0 * (6 * s - 6 * s * s) / 10.0
    a = 6.0 * (6 - 12 * s) / 100.0
    return h, v, a


def frames(duration=30.0, seed=0, tilt=0.15, baro_offset_rate=0.0, range_max=4.0):
    rng = np.random.default_rng(seed)
    out, truth = [], []
    for k in range(int(duration * 50)):
        t = 0.02 * (k + 1)
        h, v, a = climb_profile(t)
        q = euler_to_quat(tilt * math.sin(0.5 * t), 0.0, 0.2)
        f_b = quat_rotate_inv(q, (0.0, 0.0, -a - G))  # f = Rᵀ(a_w − g), a_w,z = −a (NED)
        accel = tuple(f_b[i] + rng.normal(0, 0.2) for i in range(3))
        imu = ImuSample(t, (0.0, 0.0, 0.0), accel, (2e-5, 0.0, 4e-5))
        hb = h + baro_offset_rate * t
        p = 101325.0 * (1 - 0.0065 * hb / 288.15) ** 5.2561 + rng.normal(0, 1.2)
        r22 = 1 - 2 * (q[1] ** 2 + q[2] ** 2)
        d = h / r22
        valid = 0.2 <= d <= range_max
        rs = RangeSample(t, d + rng.normal(0, 0.01) if valid else 0.0, valid, 0.2, range_max)
        out.append(SensorFrame(t, imu, baro=BaroSample(t, p, 15.0), range=rs))
        truth.append((h, v, q))
    return out, truth


def run(est, fr, truth, inject=None):
    res = []
    for i, (f, (h, v, q)) in enumerate(zip(fr, truth)):
        if inject:
            f = inject(i, f)
        e = est.update(f, 0.02, q_wb=q)
        res.append((e.altitude, e.climb_rate, h, v, est.source))
    return e, res


def test_pressure_altitude_inverts_the_design_model():
    for h in (0.0, 10.0, 500.0):
        p = 101325.0 * (1 - 0.0065 * h / 288.15) ** 5.2561
        assert abs(pressure_altitude(p, 101325.0) - h) < 1e-6


def test_tracks_climb_and_switches_sources_without_steps():
    # baro drifts 5 mm/s: the range finder calibrates it out while it is valid
    fr, truth = frames(baro_offset_rate=0.005)
    est = AltitudeEstimator(AltitudeConfig(h0=1.0))
    e, res = run(est, fr, truth)
    alt = np.array([r[0] for r in res])
    h = np.array([r[2] for r in res])
    src = [r[4] for r in res]
    assert src[400] == "range" and src[-1] == "baro"
    err = alt - h
    assert np.max(np.abs(err[100:])) < 0.3
    assert math.sqrt(np.mean(err[100:] ** 2)) < 0.12
    # no step where the source changes: frame-to-frame change matches the truth's
    switch = next(i for i in range(1, len(src)) if src[i] != src[i - 1])
    steps = np.abs(np.diff(alt) - np.diff(h))
    assert np.max(steps[switch - 5:switch + 50]) < 0.05
    climb = np.array([r[1] for r in res])
    v = np.array([r[3] for r in res])
    assert np.max(np.abs(climb[100:] - v[100:])) < 0.3


def test_range_beyond_tilt_limit_ignored_and_nan_rejected():
    fr, truth = frames(duration=8.0, tilt=0.0)
    nan = float("nan")

    def inject(i, f):
        if 200 <= i < 260:
            return dataclasses.replace(
                f, baro=dataclasses.replace(f.baro, pressure=nan),
                range=dataclasses.replace(f.range, distance=nan),
                imu=dataclasses.replace(f.imu, accel_b=(nan, nan, nan)))
        return f

    est = AltitudeEstimator(AltitudeConfig(h0=1.0))
    e, res = run(est, fr, truth, inject)
    assert e.health.rejected >= 3 * 60 - 5
    assert all(math.isfinite(r[0]) for r in res)
    assert abs(res[-1][0] - 1.0) < 0.1
    # a 60° tilt: the range finder's slant distance is not used
    est2 = AltitudeEstimator(AltitudeConfig(h0=1.0))
    q = euler_to_quat(math.radians(60), 0.0, 0.0)
    f = fr[0]
    est2.update(dataclasses.replace(f, range=dataclasses.replace(f.range, distance=5.0)), 0.02,
                q_wb=q)
    assert est2.source != "range"


def test_outlier_gated():
    fr, truth = frames(duration=6.0, tilt=0.0)

    def inject(i, f):
        if i == 200:
            return dataclasses.replace(f, range=dataclasses.replace(f.range, distance=3.5))
        return f

    est = AltitudeEstimator(AltitudeConfig(h0=1.0))
    e, res = run(est, fr, truth, inject)
    assert abs(res[200][0] - 1.0) < 0.1
    assert e.health.rejected >= 1


def test_resets_to_the_barometer_when_it_keeps_being_refused():
    """A gap in the frames while the vehicle fell 6 m: every barometer sample is now a 'χ²
    outlier'. After 0.5 s of that the filter re-initialises from the barometer; a single outlier
    (test_outlier_gated) does not."""
    fr, truth = frames(duration=10.0, tilt=0.0, range_max=0.5)  # barometer only above 0.5 m
    drop = 6.0

    def inject(i, f):
        if i < 300:
            return f
        p = 101325.0 * (1 - 0.0065 * (truth[i][0] - drop) / 288.15) ** 5.2561
        return dataclasses.replace(f, baro=dataclasses.replace(f.baro, pressure=p), range=None)

    est = AltitudeEstimator(AltitudeConfig(h0=1.0))  # starts hovering at 1 m
    _, res = run(est, fr, truth, inject)
    assert est.resets == 1
    after = [alt - (h - drop) for alt, _, h, _, _ in res[300 + 40:]]  # 0.8 s after the drop
    assert max(abs(e) for e in after) < 0.5
