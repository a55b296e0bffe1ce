"""The plant's sensor models (issue 2, "Sensors"): IMU, magnetometer, barometer, ultrasound
range finder, GPS, emulated AHRS, battery monitor and ESC telemetry, fed by the physics at its
rate and reported once per radio frame as a :class:`mavhil.measurements.SensorFrame`."""

from sitl.sensors.baro import altitude_from_pressure, pressure_from_altitude
from sitl.sensors.config import SensorConfig
from sitl.sensors.suite import SensorSuite

__all__ = ["SensorSuite", "SensorConfig", "altitude_from_pressure", "pressure_from_altitude"]
