"""The companion's GCS link, where it speaks for the vehicle (mavhil/contract.py: sysid 1,
component 1), in parts:

- :mod:`~companion.ground.side` — what comes in, dispatched; the pilot's input (MANUAL_CONTROL,
  a GCS SET_ATTITUDE_TARGET); STATUSTEXT out (chunked past 50 characters);
- :mod:`~companion.ground.commands` — COMMAND_LONG: arming, the emergency stop, modes,
  take-off, landing;
- :mod:`~companion.ground.parameters` — the PARAM protocol;
- :mod:`~companion.ground.services` — missions (an empty plan) and MAVFTP (a NAK);
- :mod:`~companion.ground.streams` — what goes out unasked and when (HEARTBEAT, the telemetry
  streams, their intervals within the link's budget), message requests, the legacy data
  streams;
- :mod:`~companion.ground.messages` — what each of those messages says about the vehicle.

I/O only: modes and arming are the supervisor's (companion/modes.py), the meaning of an
attitude target the stack's (``pilot_for_attitude``); the node (companion/node.py) owns the
clock and the vehicle.
"""

from companion.ground.side import GCS_TARGET_HOLD_S, GcsSide

__all__ = ["GcsSide", "GCS_TARGET_HOLD_S"]
