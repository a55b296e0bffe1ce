"""Barometer (ISA formula and its inverse) and the ultrasound range finder."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mavhil.geometry import euler_to_quat
from sitl.sensors.baro import altitude_from_pressure, pressure_from_altitude
from sitl.sensors.config import BaroConfig, RangeConfig, SensorConfig
from sitl.sensors.rangefinder import RangeFinder
from sitl.sensors.suite import SensorSuite

from sensor_helpers import make_truth, run_frames


def test_standard_atmosphere_values():
    assert pressure_from_altitude(0.0) == pytest.approx(101325.0)
    assert pressure_from_altitude(1000.0) == pytest.approx(89875.0, abs=5.0)  # ISA table
    assert pressure_from_altitude(5000.0) == pytest.approx(54020.0, abs=20.0)


@pytest.mark.parametrize("h", [-100.0, 0.0, 0.5, 12.3, 250.0, 3000.0])
@pytest.mark.parametrize("p0,T0", [(101325.0, 288.15), (98000.0, 300.0)])
def test_altitude_from_pressure_inverts(h, p0, T0):
    assert altitude_from_pressure(pressure_from_altitude(h, p0, T0), p0, T0) == pytest.approx(
        h, abs=1e-6)


def test_barometer_inverts_to_altitude(quad):
    cfg = dataclasses.replace(SensorConfig.ideal(), baro=dataclasses.replace(
        BaroConfig(), noise=0.0, temperature_noise=0.0, ground_altitude=400.0))
    suite = SensorSuite(quad, cfg, np.random.default_rng(1))
    for height in (0.0, 1.0, 25.0):
        baro = run_frames(suite, make_truth(p_w=(3.0, -2.0, -height)), 1, t0=height)[0].baro
        assert altitude_from_pressure(baro.pressure) - 400.0 == pytest.approx(height, abs=1e-6)
        assert baro.temperature == pytest.approx(15.0 - 0.0065 * (400.0 + height))


def test_barometer_noise_and_rate(quad):
    cfg = dataclasses.replace(SensorConfig(), baro=BaroConfig(rate=25.0, noise=2.0))
    suite = SensorSuite(quad, cfg, np.random.default_rng(2))
    frames = run_frames(suite, make_truth(p_w=(0.0, 0.0, -10.0)), 2000)
    baro = [f.baro for f in frames if f.baro is not None]
    assert len(baro) == 1000  # 25 Hz in 50 Hz frames: every other frame
    p = np.array([b.pressure for b in baro])
    assert p.std() == pytest.approx(2.0, rel=0.10)
    assert p.mean() == pytest.approx(pressure_from_altitude(10.0), abs=0.3)


def _range(**kw) -> RangeFinder:
    return RangeFinder(dataclasses.replace(RangeConfig(), noise=0.0, **kw))


def test_range_level():
    s = _range().measure(0.0, (1.0, 2.0, -2.0), (1.0, 0.0, 0.0, 0.0), 0.0)
    assert s.valid and s.distance == pytest.approx(2.0)
    assert (s.min_range, s.max_range) == (0.2, 4.0)


@pytest.mark.parametrize("roll,pitch", [(0.3, 0.0), (0.0, -0.3), (0.2, 0.25)])
def test_range_lengthens_with_tilt(roll, pitch):
    q = euler_to_quat(roll, pitch, 1.2)
    s = _range().measure(0.0, (0.0, 0.0, -2.0), q, 0.0)
    assert s.valid
    assert s.distance == pytest.approx(2.0 / (math.cos(roll) * math.cos(pitch)))
    assert s.distance > 2.0


def test_range_out_of_range():
    level = (1.0, 0.0, 0.0, 0.0)
    high = _range().measure(0.0, (0.0, 0.0, -5.0), level, 0.0)
    assert not high.valid and high.distance == 4.0
    low = _range().measure(0.0, (0.0, 0.0, -0.1), level, 0.0)
    assert not low.valid and low.distance == 0.2
    on_ground = _range().measure(0.0, (0.0, 0.0, 0.0), level, 0.0)
    assert not on_ground.valid
    # 3.8 m level is in range; tilted 25° the slant range 4.19 m is not
    assert _range().measure(0.0, (0.0, 0.0, -3.8), level, 0.0).valid
    assert not _range().measure(0.0, (0.0, 0.0, -3.8), euler_to_quat(0.44, 0, 0), 0.0).valid


def test_range_beyond_max_incidence_is_invalid():
    r = _range(max_incidence_deg=30.0)
    assert r.measure(0.0, (0.0, 0.0, -1.0), euler_to_quat(math.radians(29), 0, 0), 0.0).valid
    assert not r.measure(0.0, (0.0, 0.0, -1.0), euler_to_quat(math.radians(31), 0, 0), 0.0).valid
    assert not r.measure(0.0, (0.0, 0.0, -1.0), euler_to_quat(math.pi, 0, 0), 0.0).valid


def test_range_in_the_suite_rate_and_noise(quad):
    suite = SensorSuite(quad, SensorConfig(), np.random.default_rng(3))
    frames = run_frames(suite, make_truth(p_w=(0.0, 0.0, -1.5)), 1000)  # 20 s
    rng = [f.range for f in frames if f.range is not None]
    assert len(rng) == pytest.approx(400, abs=1)  # 20 Hz
    d = np.array([r.distance for r in rng])
    assert all(r.valid for r in rng)
    assert d.mean() == pytest.approx(1.5, abs=0.003)
    assert d.std() == pytest.approx(0.01, rel=0.15)
