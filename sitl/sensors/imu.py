"""Inertial sensors: gyroscope, accelerometer, and the motor vibration the accelerometer feels.

Frames and units (../shared/DESIGN.md): body FRD, rad/s, m/s². The plant feeds the true body
rate ω_b and specific force f_b = R(q)ᵀ(a_w − g_w) at the physics rate; the suite averages
them over a radio frame (or keeps the latest) and each model here turns that mean into a
reading. The models follow the standard MEMS error model (e.g. the Kalibr IMU noise model,
Nikolic et al.; the lecture lists gyro drift from integrated noise and bias):

    gyro:   ω̃ = sat(ω̄ + b_g + k_T (T − T_ref) + σ_g z),      ḃ_g = σ_bg w(t)
    accel:  f̃ = sat(f̄ + v̄ + b_a + σ_a z),                   ḃ_a = σ_ba w(t)

with z ~ N(0, I₃) per reading and w white. For white noise of density n (per √Hz), a reading
that averages over T seconds has σ = n / √T; a single sample at the physics rate f_s has
σ = n √f_s (``root_bw`` below is 1/√T or √f_s). Over a frame of length T the bias random walk
advances by σ_b √T z. Saturation clamps the reported value of each axis at ±limit (a transient
overrange inside one frame is not modelled).

Vibration (``RotorVibration``): each rotor's imbalance shakes the board at its rotation
frequency with an amplitude growing as Ω², rotating in the rotor plane with the rotor:

    v_b = Σ_i (Ω_i / Ω_hover)² [A_xy cos φ_i,  −s_i A_xy sin φ_i,  A_z sin φ_i],   φ̇_i = Ω_i

(s_i = +1 counter-clockwise seen from above, −1 clockwise; coaxial pairs count as +1; a
tilting rotor's plane is taken as untilted, and the phase origin φ_i = 0 is arbitrary). The
phases are integrated from the rotor speeds; the frame mean uses the exact mean of sin and cos
over the phase advanced during the frame, ⟨sin φ⟩ = (cos φ₀ − cos φ₁)/(φ₁ − φ₀), so the mean
is free of physics-rate aliasing and falls as 1/(Ω T) for fast rotors: the averaging IMU
filters vibration out, the "latest" IMU sees it whole.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mavhil.airframe import Airframe
from sitl.sensors.config import AccelConfig, GyroConfig

__all__ = ["Gyro", "Accelerometer", "RotorVibration"]

Vec3 = tuple[float, float, float]


def _clamp(v: float, limit: float) -> float:
    return limit if v > limit else -limit if v < -limit else v


class _BiasedSensor:
    """The bias both inertial sensors share: ``b = b_fixed + σ_turn-on z₀``, then a random walk
    ``b += σ_b √dt z`` advanced by the suite once per frame. ``config`` has ``bias``,
    ``bias_sigma`` and ``bias_walk``."""

    def __init__(self, config, rng: np.random.Generator):
        self.config = config
        s = config.bias_sigma
        b0 = rng.standard_normal(3).tolist()  # drawn whatever σ, so the stream stays the same
        self._bias = [config.bias[i] + s * b0[i] for i in range(3)]

    @property
    def bias(self) -> Vec3:
        return (self._bias[0], self._bias[1], self._bias[2])

    def advance(self, dt: float, z: Sequence[float]) -> None:
        """Advance the bias random walk by dt seconds (z: 3 standard normals)."""
        k = self.config.bias_walk * math.sqrt(dt) if dt > 0.0 else 0.0
        b = self._bias
        b[0] += k * z[0]
        b[1] += k * z[1]
        b[2] += k * z[2]


class Gyro(_BiasedSensor):
    """Rate gyro: noise density, fixed + turn-on bias, bias random walk, temperature drift,
    saturation. ``bias`` is the current bias (rad/s) without the temperature term."""

    def __init__(self, config: GyroConfig, rng: np.random.Generator,
                 temperature_reference: float = 25.0):
        super().__init__(config, rng)
        self.temperature_reference = temperature_reference  # °C, T_ref

    def measure(self, omega_b: Sequence[float], root_bw: float, temperature: float,
                z: Sequence[float]) -> Vec3:
        """Reading (rad/s) for the true (mean) rate omega_b at board temperature (°C);
        σ = noise_density · root_bw."""
        c = self.config
        sig = c.noise_density * root_bw
        dT = temperature - self.temperature_reference
        b, kt, lim = self._bias, c.temp_coeff, c.saturation
        return (
            _clamp(omega_b[0] + b[0] + kt[0] * dT + sig * z[0], lim),
            _clamp(omega_b[1] + b[1] + kt[1] * dT + sig * z[1], lim),
            _clamp(omega_b[2] + b[2] + kt[2] * dT + sig * z[2], lim),
        )


class Accelerometer(_BiasedSensor):
    """Accelerometer of specific force: noise density, fixed + turn-on bias, bias random walk,
    vibration (added by the caller, see RotorVibration), saturation."""

    def __init__(self, config: AccelConfig, rng: np.random.Generator):
        super().__init__(config, rng)

    def measure(self, f_b: Sequence[float], vibration_b: Sequence[float], root_bw: float,
                z: Sequence[float]) -> Vec3:
        """Reading (m/s²) for the true (mean) specific force f_b plus vibration_b."""
        c = self.config
        sig = c.noise_density * root_bw
        b, lim = self._bias, c.saturation
        return (
            _clamp(f_b[0] + vibration_b[0] + b[0] + sig * z[0], lim),
            _clamp(f_b[1] + vibration_b[1] + b[1] + sig * z[1], lim),
            _clamp(f_b[2] + vibration_b[2] + b[2] + sig * z[2], lim),
        )


class RotorVibration:
    """Imbalance vibration of each rotor at its rotation frequency (equations in the module
    docstring). Holds the rotor phases φ_i (rad), started at random from ``rng``."""

    def __init__(self, airframe: Airframe, config: AccelConfig, rng: np.random.Generator):
        self.n = airframe.n_rotors
        self.spin = [(-1.0 if r.spin < 0 else 1.0) for r in airframe.rotors]
        w_ref = airframe.hover_omega()
        self._kxy = config.vibration_xy / (w_ref * w_ref)
        self._kz = config.vibration_z / (w_ref * w_ref)
        self.phases = (rng.random(self.n) * 2.0 * math.pi).tolist()

    @property
    def active(self) -> bool:
        return self._kxy != 0.0 or self._kz != 0.0

    def advance_mean(self, phase_advance: Sequence[float], duration: float) -> Vec3:
        """Advance each phase by phase_advance[i] = ∫Ω_i dt over ``duration`` s and return the
        mean vibration (m/s², body) over that interval."""
        vx = vy = vz = 0.0
        kxy, kz, two_pi = self._kxy, self._kz, 2.0 * math.pi
        ph = self.phases
        for i in range(self.n):
            d = phase_advance[i]
            p0 = ph[i]
            p1 = p0 + d
            if d > 1e-9:
                ms = (math.cos(p0) - math.cos(p1)) / d
                mc = (math.sin(p1) - math.sin(p0)) / d
            else:
                ms, mc = math.sin(p0), math.cos(p0)
            w = d / duration if duration > 0.0 else 0.0
            w2 = w * w
            vx += kxy * w2 * mc
            vy -= self.spin[i] * kxy * w2 * ms
            vz += kz * w2 * ms
            ph[i] = math.fmod(p1, two_pi)
        return (vx, vy, vz)

    def advance_latest(self, phase_advance: Sequence[float],
                       rotor_speeds: Sequence[float]) -> Vec3:
        """Advance the phases and return the instantaneous vibration at the new phases for the
        given (latest) rotor speeds (rad/s)."""
        vx = vy = vz = 0.0
        kxy, kz, two_pi = self._kxy, self._kz, 2.0 * math.pi
        ph = self.phases
        for i in range(self.n):
            p = math.fmod(ph[i] + phase_advance[i], two_pi)
            ph[i] = p
            w = rotor_speeds[i]
            w2 = w * w
            s = math.sin(p)
            vx += kxy * w2 * math.cos(p)
            vy -= self.spin[i] * kxy * w2 * s
            vz += kz * w2 * s
        return (vx, vy, vz)
