"""Magnetometer: the earth field seen in the body frame, with a hard-iron offset and noise.

    m̃_b = R(q_wb)ᵀ B_w + b_hi + σ_m z,        z ~ N(0, I₃)

B_w (tesla, NED) is the local earth field, given directly or built from declination D,
inclination I and intensity F as ``F [cos I cos D, cos I sin D, sin I]`` (MagConfig). The
hard-iron offset b_hi (T, body) is the field of magnetised parts that turn with the body.
MAVLink carries gauss (1 G = 1e-4 T); the conversion lives at the MAVLink edge.
"""

from __future__ import annotations

from typing import Sequence

from mavhil.geometry import quat_rotate_inv
from sitl.sensors.config import MagConfig

__all__ = ["Magnetometer"]

Vec3 = tuple[float, float, float]


class Magnetometer:
    """Three-axis magnetometer (tesla, body FRD)."""

    def __init__(self, config: MagConfig):
        self.config = config
        self.field_w: Vec3 = config.earth_field()

    def measure(self, q_wb: Sequence[float], z: Sequence[float]) -> Vec3:
        """Reading for attitude q_wb (body → NED); z: 3 standard normals."""
        c = self.config
        bx, by, bz = quat_rotate_inv(q_wb, self.field_w)
        s, hi = c.noise, c.hard_iron
        return (bx + hi[0] + s * z[0], by + hi[1] + s * z[1], bz + hi[2] + s * z[2])
