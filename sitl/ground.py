"""Ground contact: rest on flat ground at z = 0 (NED), take off, touch down, detect crashes.

The ground is a unilateral constraint, handled between physics steps rather than with a stiff
spring (which would sink and jitter at 1 kHz):

- On the ground the vehicle is held exactly: z = 0, v = 0, ω = 0, attitude level (its yaw kept;
  friction kills horizontal motion and rates). It stays held while the net vertical world force
  ``F_z = (R(q) F_b)_z + m g`` (NED, + down) pushes it into the ground, ``F_z ≥ 0``.
- When the thrust exceeds the weight (``F_z < 0``) it takes off: a 'takeoff' event, then the
  rigid body integrates freely.
- Airborne, a step that ends below the ground (z > 0) is a touchdown: a 'landing' event, or a
  'crash' event if the vertical speed then exceeds ``airframe.crash_speed``, or if it comes down
  tilted more than ``CRASH_TILT`` (on its side or upside down: the rotors strike the ground,
  however slowly; cos tilt = 1 − 2(q_x² + q_y²), the body z axis against the world's); the
  vehicle comes to rest on the ground. That step's acceleration is the stop, ``a_w = −v / h``
  over the step ``h`` (:func:`impact`): the accelerometer feels the impact (averaged over a
  20 ms radio frame, ``v / 0.02``: 5 g at 1 m/s, 15 g at the 3 m/s crash speed), as a real IMU
  does.
"""

from __future__ import annotations

import math

__all__ = ["GroundContact", "level", "rest", "impact", "CRASH_TILT"]

CRASH_TILT = math.radians(60.0)  # rad: a touchdown tilted more is a crash at any speed

Quat = tuple[float, float, float, float]


def level(q: Quat) -> Quat:
    """The level attitude (roll = pitch = 0) with the heading (ZYX yaw) of q."""
    w, x, y, z = q
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


class GroundContact:
    """Contact state and its event log: ``events`` is a list of (t, kind, text)."""

    def __init__(self, crash_speed: float, on_ground: bool = True):
        self.crash_speed = float(crash_speed)
        self.on_ground = on_ground
        self.crashed = False
        self.events: list[tuple[float, str, str]] = []

    def holds(self, t: float, fz_w: float) -> bool:
        """On the ground, given the net vertical world force (N, + down): still held?"""
        if fz_w >= 0.0:
            return True
        self.on_ground = False
        self.events.append((t, "takeoff", f"lift-off, net force {-fz_w:.2f} N up"))
        return False

    def touchdown(self, t: float, y: tuple) -> tuple:
        """Airborne state ``y`` (p, v, q, ω) that ended below ground → the resting state."""
        vz = y[5]
        cos_tilt = 1.0 - 2.0 * (y[7] * y[7] + y[8] * y[8])
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))
        if vz > self.crash_speed:
            self.crashed = True
            self.events.append((t, "crash", f"touchdown at {vz:.2f} m/s "
                                             f"(crash speed {self.crash_speed:.2f} m/s)"))
        elif tilt > math.degrees(CRASH_TILT):
            self.crashed = True
            self.events.append((t, "crash", f"touchdown at {vz:.2f} m/s tilted {tilt:.0f}° "
                                             f"(over {math.degrees(CRASH_TILT):.0f}°)"))
        else:
            self.events.append((t, "landing", f"touchdown at {vz:.2f} m/s"))
        self.on_ground = True
        return rest(y)


def impact(y: tuple, h: float) -> tuple[float, float, float]:
    """The world acceleration (m/s², NED) of stopping the state ``y``'s velocity in ``h`` s."""
    return (-y[3] / h, -y[4] / h, -y[5] / h)


def rest(y: tuple) -> tuple:
    """The state ``y`` (p, v, q, ω) put at rest on the ground below its position."""
    qw, qx, qy, qz = level((y[6], y[7], y[8], y[9]))
    return (y[0], y[1], 0.0, 0.0, 0.0, 0.0, qw, qx, qy, qz, 0.0, 0.0, 0.0)
