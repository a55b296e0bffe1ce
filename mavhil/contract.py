"""The MAVLink contract between the three programs, written once (docs/architecture.md).

**Roles.** One system, the vehicle (sysid 1). On the vehicle link the plant (or the real
vehicle) is its autopilot, component 1, and the companion is its onboard computer, component
191. On the GCS link the companion speaks for the vehicle as component 1. The pilot console is
system 255, component 190 (MAV_COMP_ID_MISSIONPLANNER).

**Modes.** HEARTBEAT ``base_mode`` has MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and, when armed,
MAV_MODE_FLAG_SAFETY_ARMED; ``custom_mode`` is the number of the companion's flight mode
(:data:`CUSTOM_MODE`; disarmed: of the mode arming will enter). Stock ground stations read a
generic autopilot's custom_mode with ArduCopter's table (pymavlink ``mode_mapping_acm``,
MAVProxy), so a mode with an ArduCopter equivalent has its number there: ATTITUDE is
STABILIZE 0, ALT_HOLD 2, POSITION is LOITER 5, LAND 9; the two with none, VELOCITY and TAKEOFF,
take 64 and 65, clear of ArduCopter's. A DO_SET_MODE is read by :func:`requested_mode`: a
number of ours, an ArduCopter mode we do not fly (refused, named), or PX4's encoding as MAVSDK
sends it (main mode, sub mode).

MAVSDK reads the custom_mode of any autopilot but ArduPilot as PX4's (main mode in bits
16–23, sub mode in 24–31), so no one numbering names the modes for both it and MAVProxy: a
GCS link speaks one of :data:`MODE_NUMBERINGS` (``mavhil companion --mode-numbers``).
``arducopter`` (the default) is the table above; ``px4`` is :data:`PX4_CUSTOM_MODE`, PX4's
mode of the same behaviour: ATTITUDE STABILIZED, ALT_HOLD ALTCTL, VELOCITY POSCTL (the sticks
a velocity, centred holds), POSITION AUTO.LOITER, TAKEOFF AUTO.TAKEOFF, LAND AUTO.LAND;
OFFBOARD is refused (the companion does not follow MAVSDK's setpoints). The MAVLink standard modes (MAV_STANDARD_MODE, for
AVAILABLE_MODES, CURRENT_MODE and MAV_CMD_DO_SET_STANDARD_MODE) are :data:`STANDARD_MODE`.

**Commands.** COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM with param1 0 and param2
:data:`FORCE_DISARM` is the emergency stop: the motors are cut at once, in the air too.

**Setpoints.** HIL_ACTUATOR_CONTROLS ``controls[0:n]`` the motors in [0, 1] and, for a tilting
airframe, ``controls[n:2n]`` its tilt servos in [−1, 1]; ``mode`` carries the armed flag;
``time_usec`` the sample it answers. Or SET_ATTITUDE_TARGET (``time_boot_ms`` the sample it
answers, ``q``, body-rate feed-forward, thrust 0..1 of full thrust) with the ``type_mask`` bits
below.

**Named values.** NAMED_VALUE_FLOAT :data:`LOOP_MS` (plant → companion: the measured loop
latency, ms); :data:`LOOP_US` and :data:`LATENCY_MS` (companion → GCS: its compute per frame,
µs, and the loop latency it flies with, ms; :data:`RADIO_LOSS`, with each RADIO_STATUS it
forwards from the vehicle, the vehicle link's packet loss since the previous one, %);
NAMED_VALUE_INT :data:`LATENCY_SOURCE` (companion
→ GCS, beside it: where that latency comes from, the index in :data:`LATENCY_SOURCES`);
NAMED_VALUE_INT :data:`SIGNING_VEHICLE` and :data:`SIGNING_GCS` (companion → GCS, 2 Hz: the
signing of the vehicle link and of its GCS links: −1 unsigned, else how many packets the
signing refused so far, 0 signed and nothing refused).

**Pilot.** MANUAL_CONTROL x, y, z, r in ±:data:`STICK_SCALE`; the companion reads x, y (the
tilt), r (yaw) as −1..1 and z as 0..1.
"""

from __future__ import annotations

import enum
import math

from mavhil.dialect import mavlink2

__all__ = ["VEHICLE_SYSID", "AUTOPILOT_COMPID", "COMPANION_COMPID", "GCS_SYSID", "GCS_COMPID",
           "FORCE_DISARM", "Mode", "MODE_NAMES", "CUSTOM_MODE", "MODE_OF_CUSTOM",
           "STANDARD_MODE", "MODE_OF_STANDARD", "ARDUCOPTER_MODES", "requested_mode",
           "MODE_NUMBERINGS", "OUTPUTS", "PX4_CUSTOM_MODE", "custom_mode", "IGNORE_ROLL_RATE",
           "IGNORE_PITCH_RATE",
           "IGNORE_YAW_RATE", "IGNORE_RATES", "IGNORE_THRUST", "IGNORE_ATTITUDE", "LOOP_MS",
           "LOOP_US", "LATENCY_MS", "RADIO_LOSS", "LATENCY_SOURCE", "LATENCY_SOURCES",
           "SIGNING_VEHICLE", "SIGNING_GCS", "UNSIGNED", "STICK_SCALE",
           "ACTUATOR_CHANNELS"]

M = mavlink2

VEHICLE_SYSID = 1
AUTOPILOT_COMPID = M.MAV_COMP_ID_AUTOPILOT1  # 1: the plant; the companion on the GCS link
COMPANION_COMPID = M.MAV_COMP_ID_ONBOARD_COMPUTER  # 191: the companion on the vehicle link
GCS_SYSID = 255
GCS_COMPID = M.MAV_COMP_ID_MISSIONPLANNER  # 190: the pilot console

#: COMMAND_LONG ARM_DISARM param2 that disarms in the air (the emergency stop)
FORCE_DISARM = 21196


class Mode(enum.IntEnum):
    """The companion's flight modes (the supervisor's states; on the wire: CUSTOM_MODE)."""

    DISARMED = 0  # motors stopped
    ATTITUDE = 1  # pilot tilt → attitude, pilot thrust
    ALT_HOLD = 2  # pilot tilt → attitude, altitude held (pilot z → climb rate)
    VELOCITY = 3  # pilot tilt → horizontal velocity, altitude held; needs a position
    POSITION = 4  # hold / go to a position; needs a position
    TAKEOFF = 5  # climb to the take-off altitude, then ALT_HOLD
    LAND = 6  # descend at the landing rate, disarm on touchdown


#: HEARTBEAT custom_mode of each flight mode (DISARMED is the armed flag, not a mode)
CUSTOM_MODE: dict[Mode, int] = {
    Mode.ATTITUDE: 0,  # ArduCopter STABILIZE: self-levelling, the pilot's tilt and thrust
    Mode.ALT_HOLD: 2,  # ArduCopter ALT_HOLD
    Mode.POSITION: 5,  # ArduCopter LOITER: holds its position
    Mode.LAND: 9,  # ArduCopter LAND
    Mode.VELOCITY: 64,  # no ArduCopter equivalent: the tilt is a horizontal velocity
    Mode.TAKEOFF: 65,  # no ArduCopter equivalent (it takes off in GUIDED)
}
MODE_OF_CUSTOM: dict[int, Mode] = {number: mode for mode, number in CUSTOM_MODE.items()}
#: custom_mode → name, as the console shows it
MODE_NAMES: dict[int, str] = {number: mode.name for mode, number in CUSTOM_MODE.items()}

#: ArduCopter's custom modes (pymavlink mode_mapping_acm), to name a request we cannot fly
ARDUCOPTER_MODES = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 8: "POSITION", 9: "LAND", 10: "OF_LOITER", 11: "DRIFT", 13: "SPORT",
    14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
    20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG",
    25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE", 29: "RATE_ACRO"}

#: MAV_STANDARD_MODE of each flight mode that has one (the others: NON_STANDARD)
STANDARD_MODE: dict[Mode, int] = {
    Mode.POSITION: M.MAV_STANDARD_MODE_POSITION_HOLD,
    Mode.ALT_HOLD: M.MAV_STANDARD_MODE_ALTITUDE_HOLD,
    Mode.LAND: M.MAV_STANDARD_MODE_LAND,
    Mode.TAKEOFF: M.MAV_STANDARD_MODE_TAKEOFF,
}
MODE_OF_STANDARD: dict[int, Mode] = {number: mode for mode, number in STANDARD_MODE.items()}

# PX4's custom_mode (px4_custom_mode.h): main mode in bits 16–23, sub mode in 24–31; as MAVSDK
# sends it in a DO_SET_MODE, param2 the main mode, param3 the sub mode (AUTO's only)
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                  7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"}
PX4_AUTO = 4
PX4_AUTO_MODES = {1: "AUTO.READY", 2: "AUTO.TAKEOFF", 3: "AUTO.LOITER", 4: "AUTO.MISSION",
                  5: "AUTO.RTL", 6: "AUTO.LAND", 8: "AUTO.FOLLOW_TARGET", 9: "AUTO.PRECLAND"}
PX4_MODE = {2: Mode.TAKEOFF, 3: Mode.POSITION, 6: Mode.LAND}  # AUTO sub mode → ours
PX4_MAIN = {2: Mode.ALT_HOLD, 3: Mode.VELOCITY, 7: Mode.ATTITUDE}  # main mode → ours

MODE_NUMBERINGS = ("arducopter", "px4")
#: what a companion sends its vehicle each frame: HIL_ACTUATOR_CONTROLS (motors, every loop
#: closed on the companion) or SET_ATTITUDE_TARGET (attitude, the vehicle closes the inner loop)
OUTPUTS = ("motors", "attitude")


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


#: HEARTBEAT custom_mode of each flight mode on a GCS link speaking PX4's numbers (MAVSDK)
PX4_CUSTOM_MODE: dict[Mode, int] = {
    Mode.ATTITUDE: _px4(7), Mode.ALT_HOLD: _px4(2), Mode.VELOCITY: _px4(3),
    Mode.POSITION: _px4(PX4_AUTO, 3), Mode.TAKEOFF: _px4(PX4_AUTO, 2),
    Mode.LAND: _px4(PX4_AUTO, 6)}


def custom_mode(mode: Mode, numbering: str = "arducopter") -> int:
    """The HEARTBEAT custom_mode of ``mode`` in ``numbering`` (one of MODE_NUMBERINGS)."""
    return (PX4_CUSTOM_MODE if numbering == "px4" else CUSTOM_MODE)[mode]


def requested_mode(param2: float, param3: float,
                   numbering: str = "arducopter") -> tuple[Mode | None, str]:
    """The flight mode a MAV_CMD_DO_SET_MODE asks for (param2 custom mode, param3 custom sub
    mode), or None and why it is refused. A sub mode (param3 ≠ 0) is PX4's AUTO encoding
    (MAVSDK's ``hold()``: 4, 3 → POSITION); else param2 is a number of the link's
    ``numbering`` — ours, where an ArduCopter number we do not fly is refused by its name,
    never taken for another mode; or PX4's main mode."""
    if not (math.isfinite(param2) and math.isfinite(param3)):
        return None, "NaN mode"
    custom, sub = int(param2), int(param3)
    if custom != param2 or sub != param3:
        return None, f"mode {param2:g} is not a whole number"
    if sub:
        name = PX4_AUTO_MODES.get(sub, f"sub mode {sub}") if custom == PX4_AUTO \
            else f"PX4 mode {custom}.{sub}"
        mode = PX4_MODE.get(sub) if custom == PX4_AUTO else None
        return (mode, "") if mode is not None else (None, f"{name} not supported")
    if numbering == "px4":
        if custom in PX4_MAIN:
            return PX4_MAIN[custom], ""
        return None, f"{PX4_MAIN_MODES.get(custom, f'PX4 mode {custom}')} not supported"
    if custom in MODE_OF_CUSTOM:
        return MODE_OF_CUSTOM[custom], ""
    if custom in ARDUCOPTER_MODES:
        return None, f"{ARDUCOPTER_MODES[custom]} not supported"
    return None, f"unknown mode {custom}"

# SET_ATTITUDE_TARGET / ATTITUDE_TARGET type_mask bits
IGNORE_ROLL_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE  # 1
IGNORE_PITCH_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE  # 2
IGNORE_YAW_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE  # 4
IGNORE_RATES = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE | IGNORE_YAW_RATE
IGNORE_THRUST = M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE  # 64
IGNORE_ATTITUDE = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128

# NAMED_VALUE_FLOAT names
LOOP_MS = "loop_ms"  # plant → companion: loop latency, ms
LOOP_US = "loop_us"  # companion → GCS: compute per frame, µs
LATENCY_MS = "lat_ms"  # companion → GCS: the loop latency it flies with, ms
RADIO_LOSS = "radio_loss"  # companion → GCS: the vehicle link's packet loss it counts, %
# NAMED_VALUE_INT names
LATENCY_SOURCE = "lat_src"  # companion → GCS: the index in LATENCY_SOURCES
#: where the companion's loop latency comes from (companion/latency.py): fixed by a parameter,
#: the plant's loop_ms, measured over the link, or not known
LATENCY_SOURCES = ("none", "param", "plant", "link")
SIGNING_VEHICLE = "sign_veh"  # companion → GCS: the vehicle link's signing (UNSIGNED, or refused)
SIGNING_GCS = "sign_gcs"  # companion → GCS: its GCS links' signing (UNSIGNED, or refused)
UNSIGNED = -1  # a SIGNING_* value: the link is not signed

STICK_SCALE = 1000  # MANUAL_CONTROL full deflection
ACTUATOR_CHANNELS = 16  # HIL_ACTUATOR_CONTROLS controls[]
