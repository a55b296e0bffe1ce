"""What the pilot's sticks ask for, as the companion reads a MANUAL_CONTROL (mavhil/wire.py
scales it): the node hands it to the flight stack each frame (companion/flight.py).

A module of its own so that the node, which does I/O only, imports no part of the stack.
"""

from __future__ import annotations

from mavhil.records import record

__all__ = ["PilotCommand", "CENTRED"]


@record
class PilotCommand:
    """MANUAL_CONTROL scaled: x forward tilt, y right tilt (−1..1, the pilot's frame), z 0..1
    thrust (0.5 = hold in the altitude modes), r yaw rate (−1..1). ``live`` False: no pilot
    is flying the sticks (a ground station without them, or theirs gone quiet): the sticks
    are centred, and in ATTITUDE the thrust is the hover thrust in the air, none on the
    ground, never the stick's."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    r: float = 0.0
    live: bool = True


#: no pilot on the sticks: centred, hold (PilotCommand.live)
CENTRED = PilotCommand(z=0.5, live=False)
