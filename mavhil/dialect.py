"""The MAVLink dialect every link speaks, named once: pymavlink's generated ``development``.

``development`` is ``common`` plus the messages still being standardised, among them the
standard-modes service (AVAILABLE_MODES, CURRENT_MODE, AVAILABLE_MODES_MONITOR) that
QGroundControl reads to name a vehicle's modes. It includes ``common``: each of its messages
has the same id, fields and CRC_EXTRA here, and each enum the same values
(tests/core/test_dialect.py), so a peer that speaks ``common`` reads every message but the
new ones. Importing it costs what ``common`` does (≈ 30 ms, pymavlink 2.4.50).
"""

from pymavlink.dialects.v20 import development as mavlink2

__all__ = ["mavlink2", "DIALECT"]

DIALECT = "development"  # its name, as mavutil's ``dialect=`` and MAVLINK_DIALECT spell it
