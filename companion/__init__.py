"""The companion: estimators, control laws, allocation, modes and failsafes, and its node.

Imports only the ``mavhil`` core, never ``sitl`` or ``gcs``.
"""

import mavhil  # noqa: F401  (sets MAVLINK20 before anything imports pymavlink)
