"""The plant: 6-DoF multirotor physics, motors, battery, environment, sensors, radio emulation.

Imports only the ``mavhil`` core, never ``companion`` or ``gcs``.
"""

import mavhil  # noqa: F401  (sets MAVLINK20 before anything imports pymavlink)
