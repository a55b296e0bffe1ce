"""A GCS link's front: what comes in, dispatched to its parts (companion/ground/__init__.py),
and the pilot's input.

MANUAL_CONTROL gives the pilot's sticks (−1..1, z 0..1); a SET_ATTITUDE_TARGET (scripted
flights) is flown in place of the pilot's tilt while it keeps coming, each for
:data:`GCS_TARGET_HOLD_S`; a GCS HEARTBEAT or MANUAL_CONTROL keeps the link alive for the
supervisor's GCS failsafe.
"""

from __future__ import annotations

import math

from companion.pilot_command import CENTRED, PilotCommand
from companion.ground.commands import Commands
from companion.ground.parameters import Parameters
from companion.ground.relay import Relay
from companion.ground.services import Services
from companion.ground.streams import Streams
from mavhil import wire
from mavhil.contract import AUTOPILOT_COMPID, VEHICLE_SYSID
from mavhil.refusals import Refusals

__all__ = ["GcsSide", "GCS_TARGET_HOLD_S", "for_us"]

M = wire.M
GCS_TARGET_HOLD_S = 0.5  # s, a GCS SET_ATTITUDE_TARGET is flown this long after it arrives
SERVICE_MESSAGES = ("MISSION_REQUEST_LIST", "MISSION_COUNT", "MISSION_CLEAR_ALL",
                    "FILE_TRANSFER_PROTOCOL")


class GcsSide:
    """The GCS link of ``node`` (a CompanionNode: its clock, supervisor, stack, parameters).

    Only messages for this vehicle are acted on: a target system of 0 (broadcast) or ours, a
    target component of 0 or ours (mavhil/contract.py); the rest are counted
    (``stats.not_for_us``) and dropped.
    """

    def __init__(self, link, node):
        self.link, self.node = link, node
        self.pilot = CENTRED  # the pilot's sticks: the newest MANUAL_CONTROL, or centred
        self.last_heard: float | None = None  # companion time of the newest MANUAL/HEARTBEAT
        self._sticks_at: float | None = None  # companion time of the newest MANUAL_CONTROL
        self._target: tuple | None = None  # (q_d, thrust or None, held until) from the GCS
        self._text_id = 0  # the id of the last chunked STATUSTEXT
        # sticks and attitude targets come at 10–50 Hz: a stream of bad ones is one
        # STATUSTEXT a second, summed ("… (49 more)"), not one each
        self.refusals = Refusals()
        self.commands = Commands(self)
        self.parameters = Parameters(self)
        self.services = Services(self)
        self.streams = Streams(self)
        self.relay = Relay(self)

    # ------------------------------------------------------------ in

    def handle(self, msg) -> None:
        if not for_us(msg):
            self.node.stats.not_for_us += 1
            return
        kind = msg.get_type()
        if kind == "MANUAL_CONTROL":
            self._manual(msg)
        elif kind == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self.last_heard = self.node.now()
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.handle(msg)
        elif kind == "SET_MODE":
            self.commands.set_mode_message(msg)
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self.parameters.handle(msg)
        elif kind == "SET_ATTITUDE_TARGET":
            self._attitude_target(msg)
        elif kind in SERVICE_MESSAGES:
            self.services.handle(msg)
        elif kind == "REQUEST_DATA_STREAM":
            self.streams.data_stream(msg)

    def _manual(self, msg) -> None:
        axes = wire.decode_manual_control(msg)
        if axes is None:
            self._refuse("MANUAL_CONTROL refused: out of range")
            return
        x, y, z, r = axes
        self.pilot = PilotCommand(x, y, max(0.0, z), r)
        self.last_heard = self._sticks_at = self.node.now()

    def sticks(self, now: float) -> PilotCommand:
        """The pilot's sticks as they stand: the newest MANUAL_CONTROL while they keep coming
        (within FS_STICK_TMO_S), else centred; a pilot who comes back is flown from their
        next MANUAL_CONTROL, never from the last one before the gap."""
        at = self._sticks_at
        if at is not None and now - at > self.node.supervisor.config.stick_timeout_s:
            self.pilot, self._sticks_at = CENTRED, None
            self.text(4, "Pilot input lost: sticks centred")
        return self.pilot

    def _attitude_target(self, msg) -> None:
        """The attitude ``q`` (and, unless the type_mask ignores it, the thrust 0..1 of full
        thrust) replaces the pilot's tilt, heading (and throttle) while the targets keep
        coming. Rates in it are not used. A NaN, infinite or non-unit quaternion, or a thrust
        outside [0, 1], is refused with a STATUSTEXT."""
        cmd = wire.decode_set_attitude_target(msg)
        q, thrust = cmd.q, cmd.thrust
        why = ""
        if q is None:
            why = "attitude ignored by type_mask"
        elif not all(math.isfinite(c) for c in q):
            why = "NaN in quaternion"
        elif abs(math.sqrt(sum(c * c for c in q)) - 1.0) > 1e-3:
            why = "quaternion not unit"
        elif thrust is not None and not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            why = "thrust not in [0, 1]"
        if why:
            self._refuse(f"SET_ATTITUDE_TARGET refused: {why}")
            return
        n = math.sqrt(sum(c * c for c in q))
        now = self.node.now()
        self._target = (tuple(c / n for c in q), thrust, now + GCS_TARGET_HOLD_S)
        self.last_heard = now

    def pilot_command(self, now: float, failsafe: bool) -> PilotCommand:
        """What the stack flies this frame: the pilot's sticks (:meth:`sticks`), or the GCS
        attitude target while it is held; centred in the GCS failsafe."""
        sticks = self.sticks(now)
        if failsafe:
            return CENTRED
        target = self._target
        if target is None or now > target[2]:
            return sticks
        q_d, thrust, _ = target
        return self.node.stack.pilot_for_attitude(q_d, thrust, sticks)

    # ------------------------------------------------------------ out

    def housekeeping(self, wall: float) -> None:
        """Every pass of the node's loop: the parameter values taken in it saved, and what the
        streams owe (replies to requests, a mode change); once a second (wall time): the
        heartbeat, and a chunk of a pending parameter list."""
        self.parameters.save()
        self.streams.service()
        if self.streams.beat(wall):
            self.parameters.send_chunk()

    def telemetry(self, k: int, out, loop_us: float, battery_v: float | None) -> None:
        self.streams.telemetry(k, out, loop_us, battery_v)
        self.relay.targets(k, self.node.stack, out.estimate.t)

    def radio(self, msg) -> None:
        """A RADIO_STATUS from the vehicle, passed on (companion/ground/relay.py)."""
        self.relay.radio(msg, self.node.vehicle.stats, wire.msec(self.node.now()))

    def text(self, severity: int, text: str) -> None:
        """A STATUSTEXT, in 50-byte chunks (MAVLink 2 ``id`` and ``chunk_seq``) if longer."""
        self._text_id = self._text_id % 65535 + 1  # 1..65535: 0 is "one chunk only"
        self.link.send_many(wire.statustext(self.link.mav, severity, text, self._text_id))

    def _refuse(self, text: str) -> None:
        self.node.stats.refused_gcs += 1
        said = self.refusals.refuse(text, self.node.now())
        if said is not None:
            self.text(4, said)


def for_us(msg) -> bool:
    """True unless the message names another system or component as its target (0: all)."""
    system = getattr(msg, "target_system", getattr(msg, "target", 0))  # MANUAL_CONTROL: target
    component = getattr(msg, "target_component", 0)
    return system in (0, VEHICLE_SYSID) and component in (0, AUTOPILOT_COMPID)

