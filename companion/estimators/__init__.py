"""The companion's state estimators: pure objects ``update(frame, dt) -> Estimate``.

- :class:`ComplementaryFilter` — the off-board testbed's quaternion filter with QUEST.
- :class:`AttitudeEkf` — quaternion + gyro-bias EKF (filterpy), χ²-gated.
- :class:`NavEkf` — position, velocity, attitude, gyro/accel bias; GPS (delayed), baro, range,
  multirotor drag model.
- :class:`AltitudeEstimator` — altitude and climb rate from baro, range finder, accelerometer.
- :class:`AhrsPassthrough` / :class:`AhrsFusion` — the vehicle's own AHRS, optionally blended.
- :class:`DelayCompensator` — predicts an estimate forward over the link latency.
- :class:`TruthEstimator` — the null object (passes ``frame.attitude`` through).
"""

from companion.estimators.ahrs import AhrsFusion, AhrsPassthrough, slerp
from companion.estimators.altitude import AltitudeConfig, AltitudeEstimator, pressure_altitude
from companion.estimators.base import Estimator, TruthEstimator
from companion.estimators.complementary import ComplementaryConfig, ComplementaryFilter
from companion.estimators.delay import DelayCompensator
from companion.estimators.ekf_attitude import AttitudeEkf, AttitudeEkfConfig
from companion.estimators.ekf_nav import NavEkf, NavEkfConfig
from companion.estimators.quest import accel_mag_quat, quest, triad

__all__ = [
    "Estimator", "TruthEstimator",
    "ComplementaryConfig", "ComplementaryFilter",
    "AttitudeEkfConfig", "AttitudeEkf",
    "NavEkfConfig", "NavEkf",
    "AltitudeConfig", "AltitudeEstimator", "pressure_altitude",
    "AhrsPassthrough", "AhrsFusion", "slerp",
    "DelayCompensator",
    "quest", "triad", "accel_mag_quat",
]
