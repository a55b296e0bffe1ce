"""Commands from a ground station, by the MAVLink command protocol (mavlink.io, services/command).

COMMAND_LONG and COMMAND_INT alike; each is answered with exactly one COMMAND_ACK addressed to
its sender (target system and component = the sender's ids). A command a refusal may pass
later (the estimator not yet converged, the vehicle link down, no position yet) is answered
TEMPORARILY_REJECTED; one that cannot be done now is DENIED; an unknown one UNSUPPORTED. NaN in
a parameter a command does not use is "unused" (MAVSDK sends NaN there): only the parameters a
command acts on must be finite.

- MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arms (the supervisor's checks, always: a "force"
  param2 of 2989 skips none), 0 disarms; param2 = ``FORCE_DISARM`` (21196) disarms in the air
  too: the emergency stop; so does MAV_CMD_DO_FLIGHTTERMINATION with param1 1;
- MAV_CMD_DO_SET_MODE: param2 the custom mode, param3 a sub mode (mavhil/contract.py
  ``requested_mode``: ours, ArduCopter's refused by name, PX4's as MAVSDK sends it);
- MAV_CMD_DO_SET_STANDARD_MODE: param1 a MAV_STANDARD_MODE (contract ``MODE_OF_STANDARD``);
  one we do not fly is FAILED, as the standard-modes service says;
- MAV_CMD_NAV_TAKEOFF: param7 (COMMAND_INT: z) the altitude above the start point, m;
  arming first if need be; ACCEPTED once the climb has begun;
- MAV_CMD_NAV_LAND;
- MAV_CMD_DO_REPOSITION (COMMAND_INT only, a position): go to x, y (degE7), z (m, AMSL or
  relative to home by its frame) in POSITION;
- the message requests and intervals (REQUEST_MESSAGE, SET/GET_MESSAGE_INTERVAL,
  REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION) are the streams' (``Streams.command``).

The SET_MODE *message* (#11, deprecated for MAV_CMD_DO_SET_MODE but what QGroundControl sends
to every autopilot but ArduPilot: its generic and PX4 firmware plugins'
``MAV_CMD_DO_SET_MODE_is_supported()`` is false, so ``Vehicle::setFlightMode`` packs SET_MODE)
is taken as DO_SET_MODE with its custom_mode: a sub mode in bits 24–31 with PX4 numbers
(``--mode-numbers px4``), none with ArduCopter's; its base_mode must have
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (the base-mode bits alone name no mode of ours). It is
answered as ArduPilot answers it, with a COMMAND_ACK whose command is the message id, 11 (a
ground station that expects nothing, as QGC, drops an ack it did not ask for); a refusal also
gets its STATUSTEXT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from companion.modes import TEMPORARY, Mode
from mavhil import wire
from mavhil.contract import FORCE_DISARM, MODE_OF_STANDARD, requested_mode

__all__ = ["Commands", "Command"]

M = wire.M
ACCEPTED, TEMPORARILY_REJECTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED
DENIED, UNSUPPORTED, FAILED = M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED
INT_ONLY = M.MAV_RESULT_COMMAND_INT_ONLY
SET_MODE_ID = M.MAVLINK_MSG_ID_SET_MODE  # 11: the "command" of SET_MODE's ack (ArduPilot's)
#: COMMAND_INT frames of a position in degE7 with its altitude AMSL, or relative to home
AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT: its seven parameters (COMMAND_INT's x, y as given, degE7),
    the frame (None: COMMAND_LONG), and who sent it."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None
    sender: tuple[int, int]

    @staticmethod
    def of(msg) -> "Command":
        if msg.get_type() == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x),
                      float(msg.y), msg.z)
            frame = msg.frame
        else:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                      msg.param7)
            frame = None
        return Command(msg.command, params, frame, (msg.get_srcSystem(), msg.get_srcComponent()))

    def finite(self, *which: int) -> bool:
        """True when the parameters numbered ``which`` (1..7) are all finite."""
        return all(math.isfinite(self.params[i - 1]) for i in which)


def _main_and_sub(custom: int, numbering: str) -> tuple[float, float]:
    """DO_SET_MODE's (param2, param3) of a SET_MODE custom_mode: PX4 packs its main mode in
    bits 16–23 and the sub mode in 24–31 (contract ``PX4_CUSTOM_MODE``), ArduCopter the number."""
    if numbering == "px4":
        return float((custom >> 16) & 0xFF), float((custom >> 24) & 0xFF)
    return float(custom), 0.0


class Commands:
    """The commands of a GCS link (``side``: its GcsSide; ``side.node`` the CompanionNode)."""

    def __init__(self, side):
        self.side, self.node = side, side.node
        self._handlers = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_FLIGHTTERMINATION: self._terminate,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_DO_SET_STANDARD_MODE: self._set_standard_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: self._land,
            M.MAV_CMD_DO_REPOSITION: self._reposition,
        }

    def handle(self, msg) -> None:
        """A COMMAND_LONG or COMMAND_INT, answered with one COMMAND_ACK to its sender."""
        cmd = Command.of(msg)
        handler = self._handlers.get(cmd.command)
        if handler is not None:
            result = handler(cmd)
        else:
            result = self.side.streams.command(cmd)
        self._ack(cmd, UNSUPPORTED if result is None else result)

    def set_mode_message(self, msg) -> None:
        """SET_MODE (the message): as DO_SET_MODE, acknowledged with command 11 (module doc)."""
        main, sub = _main_and_sub(msg.custom_mode, self.node.mode_numbers)
        cmd = Command(SET_MODE_ID, (float(msg.base_mode), main, sub, 0.0, 0.0, 0.0, 0.0), None,
                      (msg.get_srcSystem(), msg.get_srcComponent()))
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = self._set_mode(cmd)
        else:
            # one STATUSTEXT (50 characters): the flag is MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            self.side.text(4, f"Mode refused: base_mode {msg.base_mode} has no custom mode")
            result = DENIED
        self._ack(cmd, result)

    def _ack(self, cmd: Command, result: int) -> None:
        link = self.side.link
        link.send(link.mav.command_ack_encode(cmd.command, result, 0, 0, *cmd.sender))

    def _refused(self, ok: bool, why: str) -> int:
        """The answer to a supervisor request that said ``ok``, or refused for ``why``."""
        if ok:
            return ACCEPTED
        return TEMPORARILY_REJECTED if why in TEMPORARY else DENIED

    def _status(self):
        return self.node.status(self.node.now())

    # ------------------------------------------------------------ arming

    def _arm_disarm(self, cmd: Command) -> int:
        if not cmd.finite(1):
            return self._nan()
        sup = self.node.supervisor
        if cmd.params[0] >= 0.5:
            return self._refused(*sup.arm(self._status()))
        force = cmd.finite(2) and round(cmd.params[1]) == FORCE_DISARM
        ok, why = sup.disarm(force=force, landed=self._status().landed)
        if ok:
            self.node.cut_motors()
        return self._refused(ok, why)

    def _terminate(self, cmd: Command) -> int:
        if not cmd.finite(1) or cmd.params[0] < 0.5:
            return DENIED
        self.node.supervisor.disarm(force=True)
        self.node.cut_motors()
        return ACCEPTED

    # ------------------------------------------------------------ modes

    def _set_mode(self, cmd: Command) -> int:
        mode, why = requested_mode(cmd.params[1], cmd.params[2] if cmd.finite(3) else 0.0,
                                   self.node.mode_numbers)
        if mode is None:
            self.side.text(4, f"Mode refused: {why}")
            return DENIED
        return self._refused(*self.node.supervisor.set_mode(mode, self._status()))

    def _set_standard_mode(self, cmd: Command) -> int:
        mode = MODE_OF_STANDARD.get(int(cmd.params[0])) if cmd.finite(1) else None
        if mode is None:
            self.side.text(4, f"Mode refused: standard mode {cmd.params[0]:g} not supported")
            return FAILED
        if mode == Mode.TAKEOFF:
            return self._start_takeoff(math.nan)
        return self._refused(*self.node.supervisor.set_mode(mode, self._status()))

    # ------------------------------------------------------------ flight

    def _takeoff(self, cmd: Command) -> int:
        return self._start_takeoff(cmd.params[6])

    def _start_takeoff(self, altitude: float) -> int:
        """TAKEOFF to ``altitude`` (m above the start point; outside 0.3–100 m or NaN: the
        configured one), arming first if need be."""
        node, sup = self.node, self.node.supervisor
        status = self._status()
        if math.isfinite(altitude) and 0.3 < altitude < 100.0:
            node.stack.config = replace(node.stack.config, takeoff_altitude=altitude)
        if sup.armed:
            return self._refused(*sup.set_mode(Mode.TAKEOFF, status))
        armed_mode = sup.armed_mode
        sup.armed_mode = Mode.TAKEOFF  # this arming only
        result = self._refused(*sup.arm(status))
        sup.armed_mode = armed_mode if armed_mode != Mode.TAKEOFF else Mode.ATTITUDE
        return result

    def _land(self, cmd: Command) -> int:
        sup = self.node.supervisor
        if not sup.armed:
            self.side.text(4, "LAND refused: disarmed")
            return DENIED
        return self._refused(*sup.set_mode(Mode.LAND, self._status()))

    def _reposition(self, cmd: Command) -> int:
        """Go to a position (COMMAND_INT: x, y degE7, z m in its frame) and hold it there."""
        if cmd.frame is None:
            return INT_ONLY
        if cmd.frame not in AMSL_FRAMES + RELATIVE_FRAMES or not cmd.finite(5, 6, 7):
            self.side.text(4, f"Reposition refused: frame {cmd.frame} or NaN position")
            return DENIED
        node, sup = self.node, self.node.supervisor
        status = self._status()
        if not sup.armed:
            self.side.text(4, "Reposition refused: disarmed")
            return DENIED
        if not status.has_position:
            self.side.text(4, "Reposition refused: no position estimate")
            return TEMPORARILY_REJECTED
        home = wire.Home()
        z = cmd.params[6] + (home.alt_m if cmd.frame in RELATIVE_FRAMES else 0.0)
        p_w = home.to_ned(int(cmd.params[4]), int(cmd.params[5]), round(z * 1000.0))
        in_position = sup.mode == Mode.POSITION
        node.stack.go_to(p_w, in_position)
        if in_position:
            return ACCEPTED
        return self._refused(*sup.set_mode(Mode.POSITION, status))

    def _nan(self) -> int:
        self.side.text(4, "Command refused: NaN parameter")
        return DENIED
