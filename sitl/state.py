"""The plant's true state, as the physics integrates it and as sensors and scoring read it.

Frames (../shared/DESIGN.md): world NED with its origin on the ground at the start point, body
FRD, ``q_wb`` Hamilton scalar-first rotating body vectors into the world. SI units.
"""

from __future__ import annotations

from mavhil.records import record

__all__ = ["Truth", "ActuatorCommand"]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@record
class Truth:
    """A snapshot of the true state at plant time ``t`` (s)."""

    t: float
    p_w: Vec3  # m, NED; altitude = −p_w[2]
    v_w: Vec3  # m/s, NED
    a_w: Vec3  # m/s², NED, kinematic acceleration (gravity not removed: ``a_w = v̇_w``)
    q_wb: Quat
    omega_b: Vec3  # rad/s, body
    f_b: Vec3  # m/s², specific force R(q)ᵀ(a_w − g): what an ideal accelerometer reads
    rotor_speeds: tuple[float, ...]  # rad/s, ≥ 0
    tilts: tuple[float, ...]  # rad, one per rotor (0 for fixed rotors)
    battery_voltage: float  # V, at the terminals (sagged under load)
    battery_current: float  # A
    battery_soc: float  # 0..1
    on_ground: bool


@record
class ActuatorCommand:
    """What the plant holds (zero-order) until the next command arrives.

    ``motors``: one command per rotor in [0, 1]; ``tilts``: one per rotor in [−1, 1], mapped
    linearly onto [tilt.min, tilt.max] (ignored for fixed rotors); ``armed``: False stops the
    motors whatever ``motors`` says.
    """

    motors: tuple[float, ...]
    tilts: tuple[float, ...] = ()
    armed: bool = True
