"""Flight modes, arming and failsafes: the companion's supervisor, a pure state machine.

Modes (mavhil/contract.py ``Mode``; their HEARTBEAT custom_mode numbers: ``CUSTOM_MODE``):

    DISARMED   motors stopped (the armed flag, not a custom mode)
    ATTITUDE   pilot tilt → attitude, pilot thrust
    ALT_HOLD   pilot tilt → attitude, altitude held (pilot z → climb rate)
    VELOCITY   pilot tilt → horizontal velocity, altitude held; needs a position estimate
    POSITION   hold / go to a position; needs a position estimate
    TAKEOFF    climb to the take-off altitude, then ALT_HOLD
    LAND       descend at the landing rate, disarm on touchdown

Arming requires: estimator converged, vehicle link alive, throttle low (pilot z below
``throttle_low``, when a pilot's sticks are live), battery above ``battery_min_v``. A refused
request says why, and whether it can pass later (:data:`TEMPORARY`: a command answer
TEMPORARILY_REJECTED rather than DENIED).

Failsafes, each a STATUSTEXT and a mode change:
- GCS link lost (no MANUAL_CONTROL or HEARTBEAT for ``gcs_timeout_s``, 5 s: five periods of
  the 1 Hz heartbeat stock ground stations send): level and hold altitude (ALT_HOLD, sticks
  centred), then LAND after ``gcs_land_after_s``. Losing the pilot's sticks alone
  (MANUAL_CONTROL that was flowing stops for ``stick_timeout_s``) is not this failsafe: the
  GCS side centres the sticks (companion/ground/side.py);
- vehicle link lost (no sensor frame for ``vehicle_timeout_s``): stop commanding, report;
- battery below ``battery_land_v`` for ``battery_low_s`` without a break: LAND;
- a crash or a flip, armed: DISARMED, and a STATUSTEXT saying which. A flip is the estimated
  tilt more than ``flip_deg`` (60°) from the attitude target for ``flip_s`` (1 s) without a
  break (ArduCopter's crash check: 30° past the lean limit for 2 s); an impact is the
  accelerometer reading more than ``impact_g`` (12 g) in one radio frame — a touchdown over
  about 2.2 m/s (sitl/ground.py: the frame-averaged stop reads 1 g + 5.1 g per m/s; a hard
  landing at 1.5 m/s is 8.7 g), which no multirotor's thrust can make in the air (2–3 g).
  Before, a crashed vehicle kept its motors running and bounced (dozens of take-offs and
  landings). 0 turns either check off.
Emergency stop (force disarm) goes to DISARMED at once, from any state, and is remembered
(``emergency_stopped``) until the next arming.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mavhil.contract import Mode
from mavhil.records import record

__all__ = ["Mode", "ModeConfig", "Supervisor", "VehicleStatus", "Notice"]

NEEDS_POSITION = {Mode.VELOCITY, Mode.POSITION}
#: refusals that can pass by themselves, given time (answered TEMPORARILY_REJECTED)
TEMPORARY = ("estimator not converged", "vehicle link down", "throttle not low",
             "no position estimate", "GCS failsafe active")
TAKEOFF_MARGIN = 0.1  # m below the take-off altitude where TAKEOFF hands over to ALT_HOLD


@dataclass(frozen=True)
class ModeConfig:
    # ranges (companion/params.py): the GCS timeout at least 2 heartbeats (1 Hz); the vehicle's
    # at least 5 sensor frames of a 50 Hz link, at most 5 s blind; a voltage 0 (never) to a
    # 14S pack's 58.8 V full; the arming throttle above 0, or arming could never happen
    gcs_timeout_s: float = field(default=5.0, metadata={"lo": 2.0, "hi": 60.0})
    gcs_land_after_s: float = field(default=10.0, metadata={"lo": 0.0, "hi": 600.0})
    stick_timeout_s: float = field(default=0.5, metadata={"lo": 0.1, "hi": 10.0})
    # 20 frames of a 50 Hz link: a plant that died is reported within half a second
    vehicle_timeout_s: float = field(default=0.4, metadata={"lo": 0.1, "hi": 5.0})
    # V, refuse to arm below this (3S: 3.5 V/cell)
    battery_min_v: float = field(default=10.5, metadata={"lo": 0.0, "hi": 60.0})
    # V, land below this (3S: 3.3 V/cell)
    battery_land_v: float = field(default=9.9, metadata={"lo": 0.0, "hi": 60.0})
    # s below battery_land_v before the landing (a sag under a climb is not a flat pack)
    battery_low_s: float = field(default=5.0, metadata={"lo": 0.5, "hi": 60.0})
    # pilot z (0..1) must be below this to arm
    throttle_low: float = field(default=0.15, metadata={"lo": 0.01, "hi": 0.5})
    require_estimator: bool = True
    flip_deg: float = field(default=60.0, metadata={"lo": 0.0, "hi": 180.0})  # 0: off
    flip_s: float = field(default=1.0, metadata={"lo": 0.1, "hi": 10.0})
    impact_g: float = field(default=12.0, metadata={"lo": 0.0, "hi": 100.0})  # 0: off


@record
class VehicleStatus:
    """What the supervisor needs to know each frame."""

    now: float  # s, companion clock
    last_sensor: float | None  # time the newest sensor frame arrived
    last_gcs: float | None  # time the newest MANUAL_CONTROL or HEARTBEAT from the GCS arrived
    estimator_converged: bool
    has_position: bool
    battery_v: float | None
    throttle: float  # pilot z, 0..1 (0 while no sticks are live)
    landed: bool  # on the ground (altitude estimate near zero and not climbing)
    tilt_error: float = 0.0  # rad, the estimated thrust axis from the attitude target's
    specific_force: float = 9.80665  # m/s², |f_b| of the newest accelerometer reading


@dataclass(frozen=True)
class Notice:
    """A STATUSTEXT to send: MAV_SEVERITY number and text (≤ 50 characters)."""

    severity: int
    text: str


EMERGENCY, CRITICAL, WARNING, NOTICE, INFO = 0, 2, 4, 5, 6


@dataclass
class Supervisor:
    config: ModeConfig = field(default_factory=ModeConfig)
    mode: Mode = Mode.DISARMED
    armed_mode: Mode = Mode.ATTITUDE  # the mode arming enters
    gcs_failsafe: bool = False
    vehicle_failsafe: bool = False
    battery_failsafe: bool = False
    emergency_stopped: bool = False  # motors cut by a forced disarm, until the next arming
    _gcs_lost_at: float | None = None
    _battery_low_at: float | None = None  # since when the battery reads below battery_land_v
    _flipped_at: float | None = None  # since when the tilt error is past flip_deg
    notices: list[Notice] = field(default_factory=list)

    @property
    def armed(self) -> bool:
        return self.mode != Mode.DISARMED

    @property
    def shown_mode(self) -> Mode:
        """The flight mode a HEARTBEAT names: the mode in force, or disarmed the one arming
        will enter (the armed flag says which)."""
        return self.mode if self.armed else self.armed_mode

    def _say(self, severity: int, text: str) -> None:
        self.notices.append(Notice(severity, text[:50]))

    def take_notices(self) -> list[Notice]:
        out, self.notices = self.notices, []
        return out

    # ------------------------------------------------------------ requests

    def arm(self, status: VehicleStatus) -> tuple[bool, str]:
        """Arm into ``armed_mode`` if every check passes; the reason when it does not."""
        if self.armed:
            return True, "already armed"
        reason = self.arming_refusal(status)
        if reason:
            self._say(WARNING, f"Arming refused: {reason}")
            return False, reason
        self.mode = self.armed_mode
        self.emergency_stopped = False
        self._say(INFO, f"Armed in {self.mode.name}")
        return True, "armed"

    def arming_refusal(self, s: VehicleStatus) -> str:
        """Why arming into ``armed_mode`` would be refused now; "" when it would pass."""
        c = self.config
        if c.require_estimator and not s.estimator_converged:
            return "estimator not converged"
        if s.last_sensor is None or s.now - s.last_sensor > c.vehicle_timeout_s:
            return "vehicle link down"
        if s.throttle > c.throttle_low:
            return "throttle not low"
        if s.battery_v is not None and s.battery_v < c.battery_min_v:
            return f"battery {s.battery_v:.1f} V low"
        if self.armed_mode in NEEDS_POSITION and not s.has_position:
            return "no position estimate"
        return ""

    def disarm(self, force: bool = False, landed: bool = True,
               why: str | None = None) -> tuple[bool, str]:
        """Disarm; refused in the air unless forced (the emergency stop always works). ``why``
        replaces the notice of a forced disarm that is not an emergency stop."""
        if not self.armed:
            return True, "already disarmed"
        if not force and not landed:
            self._say(WARNING, "Disarm refused: in the air (use kill)")
            return False, "in the air"
        self.mode = Mode.DISARMED
        self.emergency_stopped = force and why is None
        text = why or ("EMERGENCY STOP: motors cut" if force else "Disarmed")
        self._say(CRITICAL if force else INFO, text)
        self._clear_failsafes()
        return True, "disarmed"

    def set_mode(self, mode: Mode, status: VehicleStatus) -> tuple[bool, str]:
        if mode == Mode.DISARMED:
            return self.disarm(landed=status.landed)
        if mode in NEEDS_POSITION and not status.has_position:
            self._say(WARNING, f"{mode.name} refused: no position estimate")
            return False, "no position estimate"
        if not self.armed:
            self.armed_mode = mode  # the mode the next arming enters
            return True, f"{mode.name} on arming"
        if self.gcs_failsafe and mode not in (Mode.LAND,):
            self._say(WARNING, f"{mode.name} refused: GCS failsafe active")
            return False, "GCS failsafe active"
        self.mode = mode
        self._say(INFO, f"Mode {mode.name}")
        return True, mode.name

    def takeoff_progress(self, altitude: float | None, target: float,
                         status: VehicleStatus) -> None:
        """TAKEOFF hands over to ALT_HOLD once the altitude (m) is within
        :data:`TAKEOFF_MARGIN` of the take-off ``target``."""
        if self.mode == Mode.TAKEOFF and altitude is not None \
                and altitude >= target - TAKEOFF_MARGIN:
            self.set_mode(Mode.ALT_HOLD, status)

    # ------------------------------------------------------------ every frame

    def update(self, s: VehicleStatus) -> Mode:
        """Run the failsafes; returns the mode in force."""
        c = self.config
        vehicle_ok = s.last_sensor is not None and s.now - s.last_sensor <= c.vehicle_timeout_s
        if not vehicle_ok and not self.vehicle_failsafe and s.last_sensor is not None:
            self.vehicle_failsafe = True
            self._say(CRITICAL, "Vehicle link lost: not commanding")
        elif vehicle_ok and self.vehicle_failsafe:
            self.vehicle_failsafe = False
            self._say(NOTICE, "Vehicle link back")
        if not self.armed:
            return self.mode
        self._gcs_check(s)
        if self._battery_low_for(s) >= c.battery_low_s and not self.battery_failsafe:
            self.battery_failsafe = True
            self.mode = Mode.LAND
            self._say(CRITICAL, f"Battery {s.battery_v:.1f} V: landing")
        if self.mode == Mode.LAND and s.landed:
            self.mode = Mode.DISARMED
            self._say(INFO, "Landed: disarmed")
            self._clear_failsafes()
        crash = self._crash(s)
        if crash:
            self.disarm(force=True, why=crash)
        return self.mode

    def _crash(self, s: VehicleStatus) -> str:
        """Why the vehicle has crashed or flipped ("" if it has not): see the module doc."""
        c = self.config
        g = s.specific_force / 9.80665
        if c.impact_g > 0.0 and g > c.impact_g:
            return f"Crash: impact {g:.1f} g: disarmed"
        if c.flip_deg > 0.0 and s.tilt_error > math.radians(c.flip_deg):
            if self._flipped_at is None:
                self._flipped_at = s.now
            if s.now - self._flipped_at >= c.flip_s:
                return f"Crash: tilt {math.degrees(s.tilt_error):.0f} deg off for " \
                       f"{s.now - self._flipped_at:.1f} s: disarmed"
        else:
            self._flipped_at = None
        return ""

    def _battery_low_for(self, s: VehicleStatus) -> float:
        """How long (s) the battery has read below ``battery_land_v`` without a break: one
        low report (a sag under a burst of thrust, a corrupt packet) does not land."""
        if s.battery_v is None or s.battery_v >= self.config.battery_land_v:
            self._battery_low_at = None
            return 0.0
        if self._battery_low_at is None:
            self._battery_low_at = s.now
        return s.now - self._battery_low_at

    def _gcs_check(self, s: VehicleStatus) -> None:
        c = self.config
        gcs_ok = s.last_gcs is not None and s.now - s.last_gcs <= c.gcs_timeout_s
        if not gcs_ok and not self.gcs_failsafe:
            self.gcs_failsafe = True
            self._gcs_lost_at = s.now
            if self.mode not in (Mode.LAND, Mode.TAKEOFF):
                self.mode = Mode.ALT_HOLD
            self._say(CRITICAL, "GCS link lost: level, hold altitude")
        elif gcs_ok and self.gcs_failsafe:
            self.gcs_failsafe = False
            self._gcs_lost_at = None
            self._say(NOTICE, "GCS link back")
        elif (self.gcs_failsafe and self.mode != Mode.LAND and self._gcs_lost_at is not None
              and s.now - self._gcs_lost_at >= c.gcs_land_after_s):
            self.mode = Mode.LAND
            self._say(CRITICAL, "GCS still lost: landing")

    def _clear_failsafes(self) -> None:
        self.gcs_failsafe = self.battery_failsafe = False
        self._gcs_lost_at = self._flipped_at = None
