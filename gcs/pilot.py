"""The pilot input model: tilt vector, yaw, thrust; spring-back, rate limit, maximum tilt.

Plain objects, clock passed in (``now`` in s), no terminal. The app calls ``press(key, now)``
on each key event and ``step(now)`` on each refresh tick, and hands ``manual_control()`` to
the link worker.

Tilt vector (DESIGN.md, "Pilot tilt"): ``(x, y)`` in the pilot's frame, dimensionless, full
stick = 1; ``x`` = forward tilt (pitch forward, nose down), ``y`` = right tilt. Its norm is
``α`` and its direction ``γ = atan2(y, x)``; the companion makes ``θ = arcsin(K_s α)``. On the
wire (MANUAL_CONTROL): ``x, y = round(1000·tilt)`` in −1000..1000, ``z`` = thrust or climb in
0..1000, ``r`` = yaw in −1000..1000 (positive = clockwise seen from above, E).

Keys: terminals send no key-up, so a key that is not repeated within ``release_s`` (0.15 s;
auto-repeat is ~30 Hz) counts as released. Each press adds ``step`` to the target along its
axis; released axes spring back to 0; the target norm is clamped to ``max_tilt``; the output
slews toward the target at most ``slew_per_s`` per second (rate limit). Yaw behaves the same
(springs back).

The z axis (MANUAL_CONTROL z, 0..1000) means what the vehicle's mode makes of it, and behaves
as a pilot expects of that (``set_flight(armed, mode, hover)``, from each HEARTBEAT):

- ``"thrust"`` (ATTITUDE, :data:`THRUST_MODES`): a throttle. z is the collective thrust as a
  fraction of full thrust and stays where the pilot leaves it; each press moves it by
  ``thrust_step``. Entering it in the air, z starts at ``hover`` (the thrust the vehicle flies
  with now, ATTITUDE_TARGET.thrust), so a mode change never cuts the thrust;
- ``"climb"`` (ALT_HOLD and every other armed mode): a spring-centred climb stick. z rests on
  the hold detent :data:`DETENT` (0.5: the companion holds altitude there,
  ``climb = 2z − 1``, ±0.1 dead band); each press moves it ``climb_step`` further from the
  detent, and it springs back to the detent once the key is released (``release_s``), so a
  pilot who lets go holds altitude;
- ``"off"`` (disarmed): z is 0, the throttle-low that arming needs; z keys are ignored;
- ``None``: no vehicle heard yet; z behaves as a throttle.

Pilot board (``PilotBoard``): the tilt of a second MAVLink device's attitude relative to NED.
The board's up axis ``u = −z_b`` in NED is ``R(q)·[0, 0, −1]``; its horizontal projection
``(u_N, u_E) = sin(tilt)·(cos γ, sin γ)`` is the tilt vector, scaled so that a tilt of
``full_scale_deg`` is full stick: ``x = u_N / sin(full_scale)``, ``y = u_E / sin(full_scale)``.
So a board rolled right (east) by 10° gives ``y = sin 10° / sin 30° = 0.347`` with the default
30° full scale, and a board pitched nose-down gives ``x > 0`` (forward). Silence longer than
``timeout_s`` (0.5 s) centres the command and raises ``stale``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mavhil.geometry import euler_to_quat, quat_rotate

__all__ = ["PilotConfig", "PilotInput", "PilotBoard", "KEY_AXES", "DETENT", "THRUST_MODES",
           "z_mode_of"]

DETENT = 0.5  # z of the climb stick's hold detent (0..1)
#: the modes whose z is a throttle (the rest take z as a climb rate about DETENT)
THRUST_MODES = frozenset({"ATTITUDE"})

#: key → (axis, sign); axis is "x" (forward), "y" (right), "r" (yaw) or "z" (thrust).
KEY_AXES: dict[str, tuple[str, int]] = {
    "up": ("x", 1), "w": ("x", 1),
    "down": ("x", -1), "s": ("x", -1),
    "right": ("y", 1), "d": ("y", 1),
    "left": ("y", -1), "a": ("y", -1),
    "e": ("r", 1), "q": ("r", -1),
    "r": ("z", 1), "pageup": ("z", 1),
    "f": ("z", -1), "pagedown": ("z", -1),
}


@dataclass
class PilotConfig:
    """Pilot input settings (dimensionless stick units; full stick = 1)."""

    step: float = 0.1  # tilt added per key press
    max_tilt: float = 0.6  # maximum norm of the tilt vector
    slew_per_s: float = 4.0  # rate limit of the output (stick units per second)
    release_s: float = 0.15  # a key not repeated within this counts as released
    yaw_step: float = 0.2
    yaw_max: float = 1.0
    thrust_step: float = 0.05  # of 0..1, a throttle press
    climb_step: float = 0.1  # of 0..1 from the detent, a climb-stick press (full: ±0.5)
    thrust_initial: float = 0.0


def z_mode_of(armed: bool, mode: str) -> str:
    """The z behaviour for a vehicle ``armed`` in ``mode`` (module docstring)."""
    return "off" if not armed else "thrust" if mode in THRUST_MODES else "climb"


def _approach(value: float, target: float, dmax: float) -> float:
    d = target - value
    if d > dmax:
        return value + dmax
    if d < -dmax:
        return value - dmax
    return target


class PilotInput:
    """Keyboard and mouse pilot input; see the module docstring for the law."""

    def __init__(self, config: PilotConfig | None = None):
        self.config = config or PilotConfig()
        self.target_x = self.target_y = self.target_r = 0.0
        self.x = self.y = self.r = 0.0
        self.z = self.config.thrust_initial
        self.z_mode: str | None = None  # "thrust" | "climb" | "off" | None (module doc)
        self._last_press: dict[str, float] = {"x": -math.inf, "y": -math.inf, "r": -math.inf,
                                              "z": -math.inf}
        self._t: float | None = None
        self.dragging = False
        self.board: PilotBoard | None = None

    # -------------------------------------------------------------- inputs
    def press(self, key: str, now: float) -> bool:
        """One key event (a press or an auto-repeat); returns whether the key is a pilot key."""
        got = KEY_AXES.get(key)
        if got is None:
            return False
        axis, sign = got
        c = self.config
        if axis == "z":
            self._press_z(sign, now)
            return True
        self._last_press[axis] = now
        if axis == "r":
            self.target_r = min(max(self.target_r + sign * c.yaw_step, -c.yaw_max), c.yaw_max)
            return True
        if axis == "x":
            # reversing direction starts from zero rather than unwinding the old tilt
            base = self.target_x if self.target_x * sign >= 0 else 0.0
            self.target_x = base + sign * c.step
        else:
            base = self.target_y if self.target_y * sign >= 0 else 0.0
            self.target_y = base + sign * c.step
        m = c.max_tilt  # each axis to ±max here; the norm is clamped in step()
        self.target_x = min(max(self.target_x, -m), m)
        self.target_y = min(max(self.target_y, -m), m)
        return True

    def _press_z(self, sign: int, now: float) -> None:
        c = self.config
        if self.z_mode == "off":
            return
        if self.z_mode == "climb":
            self._last_press["z"] = now
            base = self.z if (self.z - DETENT) * sign >= 0 else DETENT
            self.z = min(max(base + sign * c.climb_step, 0.0), 1.0)
            return
        self.z = min(max(self.z + sign * c.thrust_step, 0.0), 1.0)

    def set_flight(self, armed: bool, mode: str, hover: float | None = None) -> None:
        """The vehicle's state changed (HEARTBEAT): what z means now (module docstring).
        ``hover``: the thrust (0..1) it flies with, for a throttle taken over in the air."""
        new = z_mode_of(armed, mode)
        if new == self.z_mode:
            return
        old, self.z_mode = self.z_mode, new
        if new == "off":
            self.z = 0.0
        elif new == "climb":
            self.z = DETENT
        elif old == "climb":  # an altitude mode handing over in the air: hold its thrust
            self.z = min(max(hover, 0.0), 1.0) if hover is not None else DETENT

    def drag(self, x: float, y: float, now: float) -> None:
        """Mouse drag on the pad: set the tilt target directly (pad coordinates, full stick = 1)."""
        self.dragging = True
        self.target_x, self.target_y = self._clamp(x, y)
        self._last_press["x"] = self._last_press["y"] = now

    def release_drag(self) -> None:
        """The mouse button went up: spring back."""
        self.dragging = False
        self.target_x = self.target_y = 0.0

    def _clamp(self, x: float, y: float) -> tuple[float, float]:
        m = self.config.max_tilt
        n = math.hypot(x, y)
        if n > m:
            return x * m / n, y * m / n
        return x, y

    # -------------------------------------------------------------- time
    def step(self, now: float) -> None:
        """Advance to ``now``: spring-back of released axes, then the rate-limited output."""
        c = self.config
        dt = 0.0 if self._t is None else max(now - self._t, 0.0)
        self._t = now
        if not self.dragging:
            if now - self._last_press["x"] > c.release_s:
                self.target_x = 0.0
            if now - self._last_press["y"] > c.release_s:
                self.target_y = 0.0
        if now - self._last_press["r"] > c.release_s:
            self.target_r = 0.0
        if self.z_mode == "climb" and now - self._last_press["z"] > c.release_s:
            self.z = DETENT  # the climb stick springs back to the hold detent
        tx, ty = self._clamp(self.target_x, self.target_y)
        if self.board is not None:
            tx, ty = self._clamp(*self.board.tilt(now))
        d = c.slew_per_s * dt
        self.x = _approach(self.x, tx, d)
        self.y = _approach(self.y, ty, d)
        self.r = _approach(self.r, self.target_r, d)

    def set_thrust(self, z: float) -> None:
        self.z = min(max(z, 0.0), 1.0)

    def z_meaning(self, climb_rate_max: float = 1.5) -> str:
        """What z asks for now, in words: "climb +0.6 m/s", "hold", "thrust 52 %"."""
        if self.z_mode == "off":
            return "throttle low (disarmed)"
        if self.z_mode == "climb":
            climb = 2.0 * self.z - 1.0
            return "hold alt" if abs(climb) < 0.1 else f"climb {climb * climb_rate_max:+.1f} m/s"
        return f"thrust {self.z * 100:.0f} %"

    def centre(self) -> None:
        """Centre everything except thrust at once (after an emergency stop)."""
        self.target_x = self.target_y = self.target_r = 0.0
        self.x = self.y = self.r = 0.0
        self.dragging = False

    # -------------------------------------------------------------- outputs
    @property
    def tilt(self) -> tuple[float, float]:
        """The commanded tilt vector (x forward, y right), full stick = 1."""
        return self.x, self.y

    def manual_control(self) -> tuple[int, int, int, int]:
        """``(x, y, z, r)`` in MANUAL_CONTROL units: x, y, r in −1000..1000, z in 0..1000."""

        def s(v: float) -> int:
            return max(-1000, min(1000, int(round(v * 1000.0))))

        return s(self.x), s(self.y), max(0, s(self.z)), s(self.r)


class PilotBoard:
    """Tilt command from a hand-held board's attitude stream (ATTITUDE / ATTITUDE_QUATERNION).

    ``update(msg, now)`` with pymavlink messages; ``tilt(now)`` → ``(x, y)`` (north, east),
    full stick = a tilt of ``full_scale_deg``; centred and ``stale`` after ``timeout_s``.
    """

    def __init__(self, full_scale_deg: float = 30.0, timeout_s: float = 0.5):
        self.scale = 1.0 / math.sin(math.radians(full_scale_deg))
        self.timeout_s = timeout_s
        self.t_last: float | None = None
        self._x = self._y = 0.0
        self.q: tuple[float, float, float, float] | None = None

    def update(self, msg: Any, now: float) -> None:
        mtype = msg.get_type()
        if mtype == "ATTITUDE_QUATERNION":
            q = (msg.q1, msg.q2, msg.q3, msg.q4)
        elif mtype == "ATTITUDE":
            q = euler_to_quat(msg.roll, msg.pitch, msg.yaw)
        else:
            return
        self.set_attitude(q, now)

    def set_attitude(self, q_wb: tuple[float, float, float, float], now: float) -> None:
        """Board attitude, quaternion body FRD → NED, scalar first."""
        self.q = q_wb
        u = quat_rotate(q_wb, (0.0, 0.0, -1.0))  # the board's up axis in NED
        self._x, self._y = u[0] * self.scale, u[1] * self.scale
        self.t_last = now

    def stale(self, now: float) -> bool:
        """True when no attitude arrived for more than ``timeout_s`` (or never)."""
        return self.t_last is None or now - self.t_last > self.timeout_s

    def tilt(self, now: float) -> tuple[float, float]:
        if self.stale(now):
            return 0.0, 0.0
        return self._x, self._y
