"""The plant's sensor suite: accumulates the truth at the physics rate, reports once per frame.

The plant calls ``accumulate(omega_b, f_b, rotor_speeds)`` after every physics step (plain
float tuples: rad/s body, m/s² specific force body, rad/s per rotor), or
``accumulate_steps(n, …)`` once for a run of n steps with their sums. It only adds to running
sums (and so integrates each rotor's phase φ_i = ∫Ω_i dt); it draws no random numbers. Once
per radio frame ``sample(truth)`` turns the sums into a :class:`~mavhil.measurements.SensorFrame`:

- IMU ("average" mode): ω̄ = Σω / N and f̄ = Σf / N over the N steps of length Δt since the
  last frame (T = N Δt); white noise of density n then has σ = n / √T. ("latest" mode): the
  last step's values, σ = n √f_s with f_s = 1/Δt. Biases advance by their random walk over the
  frame. Vibration is the exact mean over the rotor phases swept in the frame (imu.py).
- Magnetometer, AHRS every frame; barometer, range finder, GPS, battery monitor and ESC
  telemetry at their own rates (a field is None in frames where that sensor has nothing new).

Randomness: every frame draws one block of ``n_draws`` standard normals from the Generator it
was given (and the turn-on biases and rotor phases once at construction), whatever fires in
that frame: one seed reproduces a flight, and switching one sensor's rate does not reshuffle
the others' noise.
"""

from __future__ import annotations

import math
from operator import add
from typing import Sequence

import numpy as np

from mavhil.airframe import Airframe
from mavhil.measurements import BatterySample, ImuSample, SensorFrame
from sitl.sensors.ahrs import Ahrs
from sitl.sensors.baro import Barometer
from sitl.sensors.config import BatteryConfig, EscConfig, SensorConfig, ThermalConfig
from sitl.sensors.gps import Gps
from sitl.sensors.imu import Accelerometer, Gyro, RotorVibration
from sitl.sensors.mag import Magnetometer
from sitl.sensors.rangefinder import RangeFinder
from sitl.sensors.schedule import Schedule
from sitl.state import Truth

__all__ = ["SensorSuite", "BatteryMonitor", "EscTelemetry", "board_temperature"]

# Offsets into the per-frame block of standard normals.
_GYRO, _GYRO_WALK, _ACC, _ACC_WALK, _MAG = 0, 3, 6, 9, 12
_BARO, _RANGE, _GPS, _AHRS, _BATT, _ESC = 15, 17, 18, 28, 37, 39


def board_temperature(cfg: ThermalConfig, t: float) -> float:
    """Board temperature (°C) at time t: T_final + (T_start − T_final) e^(−t/τ)."""
    return cfg.final + (cfg.start - cfg.final) * math.exp(-max(t, 0.0) / cfg.tau)


class BatteryMonitor:
    """Voltage and current sense: ``V + σ_V z``, ``I + σ_I z``; remaining = true SoC."""

    def __init__(self, config: BatteryConfig):
        self.config = config

    def measure(self, t: float, voltage: float, current: float, soc: float,
                z: Sequence[float]) -> BatterySample:
        c = self.config
        return BatterySample(t=t, voltage=voltage + c.voltage_noise * z[0],
                             current=current + c.current_noise * z[1],
                             remaining=min(max(soc, 0.0), 1.0))


class EscTelemetry:
    """Rotor speeds as the ESCs report them: ``q · round((Ω + σ z) / q)``, never negative
    (q = ``quantum`` rad/s, the telemetry's eRPM step; 0 disables quantisation)."""

    def __init__(self, config: EscConfig):
        self.config = config

    def measure(self, rotor_speeds: Sequence[float], z: Sequence[float]) -> tuple[float, ...]:
        s, q = self.config.noise, self.config.quantum
        out = []
        for i, w in enumerate(rotor_speeds):
            v = w + s * z[i]
            if q > 0.0:
                v = q * round(v / q)
            out.append(v if v > 0.0 else 0.0)
        return tuple(out)


class SensorSuite:
    """All of a vehicle's sensors, fed by the plant (see the module docstring).

    Every draw from ``rng`` is made whatever the σ it scales (a turn-on bias of zero still
    takes its three normals): turning one error source off leaves every other one's draws as
    they were, so a flight with, say, the accelerometer's bias off differs from the same seed's
    flight in that bias alone."""

    def __init__(self, airframe: Airframe, config: SensorConfig | None = None,
                 rng: np.random.Generator | None = None, physics_dt: float = 0.001):
        if not physics_dt > 0.0:
            raise ValueError(f"physics_dt must be > 0, got {physics_dt!r}")
        self.config = c = config if config is not None else SensorConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.physics_dt = physics_dt
        self.n_rotors = n = airframe.n_rotors
        self.n_draws = _ESC + n
        self._average = c.imu_mode == "average"
        rng = self.rng
        self.gyro = Gyro(c.gyro, rng, temperature_reference=c.thermal.reference)
        self.accel = Accelerometer(c.accel, rng)
        self.vibration = RotorVibration(airframe, c.accel, rng)
        self.mag = Magnetometer(c.mag)
        self.baro = Barometer(c.baro)
        self.range = RangeFinder(c.range)
        self.gps = Gps(c.gps, rng)
        self.ahrs = Ahrs(c.ahrs, rng)
        self.battery = BatteryMonitor(c.battery)
        self.esc = EscTelemetry(c.esc)
        self._baro_due = Schedule(c.baro.rate)
        self._range_due = Schedule(c.range.rate)
        self._battery_due = Schedule(c.battery.rate)
        self._esc_due = Schedule(c.esc.rate)
        self._t_prev: float | None = None
        # running sums since the last frame: ω (3), f (3); ∫Ω_i (n, in rad/s · steps); count
        self._sums = [0.0] * 6
        self._speed_sums = [0.0] * n
        self._n = 0
        self._last_omega: Sequence[float] = (0.0, 0.0, 0.0)
        self._last_f: Sequence[float] = (0.0, 0.0, 0.0)
        self._last_speeds: Sequence[float] = (0.0,) * n

    def accumulate(self, omega_b: Sequence[float], f_b: Sequence[float],
                   rotor_speeds: Sequence[float]) -> None:
        """Add one physics step's truth (rad/s, m/s², rad/s per rotor). No random draws."""
        s = self._sums
        wx, wy, wz = omega_b
        fx, fy, fz = f_b
        s[0] += wx
        s[1] += wy
        s[2] += wz
        s[3] += fx
        s[4] += fy
        s[5] += fz
        self._speed_sums = list(map(add, self._speed_sums, rotor_speeds))
        self._n += 1
        self._last_omega = omega_b
        self._last_f = f_b
        self._last_speeds = rotor_speeds

    def accumulate_steps(self, n: int, omega_sum: Sequence[float], f_sum: Sequence[float],
                         speed_sums: Sequence[float], omega_b: Sequence[float],
                         f_b: Sequence[float], rotor_speeds: Sequence[float]) -> None:
        """Add n ≥ 1 physics steps at once: their sums of ω_b, f_b and Ω_i, and the last
        step's values. The same as n ``accumulate`` calls (sums grouped differently)."""
        s = self._sums
        s[0] += omega_sum[0]
        s[1] += omega_sum[1]
        s[2] += omega_sum[2]
        s[3] += f_sum[0]
        s[4] += f_sum[1]
        s[5] += f_sum[2]
        self._speed_sums = list(map(add, self._speed_sums, speed_sums))
        self._n += n
        self._last_omega = omega_b
        self._last_f = f_b
        self._last_speeds = rotor_speeds

    def sample(self, truth: Truth) -> SensorFrame:
        """The frame's readings at plant time truth.t (s); resets the running sums."""
        t = truth.t
        c = self.config
        dt = self.physics_dt
        z = self.rng.standard_normal(self.n_draws).tolist()
        n = self._n
        if n == 0:  # nothing accumulated: one instantaneous sample of the truth
            omega, f, root_bw = truth.omega_b, truth.f_b, math.sqrt(1.0 / dt)
            vib = (self.vibration.advance_latest((0.0,) * self.n_rotors, truth.rotor_speeds)
                   if self.vibration.active else (0.0, 0.0, 0.0))
        else:
            adv = [w * dt for w in self._speed_sums]
            if self._average:
                s, inv = self._sums, 1.0 / n
                omega = (s[0] * inv, s[1] * inv, s[2] * inv)
                f = (s[3] * inv, s[4] * inv, s[5] * inv)
                root_bw = 1.0 / math.sqrt(n * dt)
                vib = self.vibration.advance_mean(adv, n * dt)
            else:
                omega, f, root_bw = self._last_omega, self._last_f, math.sqrt(1.0 / dt)
                vib = self.vibration.advance_latest(adv, self._last_speeds)
        frame_dt = (t - self._t_prev) if self._t_prev is not None else n * dt
        self._t_prev = t
        if frame_dt > 0.0:
            self.gyro.advance(frame_dt, z[_GYRO_WALK:_GYRO_WALK + 3])
            self.accel.advance(frame_dt, z[_ACC_WALK:_ACC_WALK + 3])
        temperature = board_temperature(c.thermal, t)
        imu = ImuSample(
            t=t,
            gyro_b=self.gyro.measure(omega, root_bw, temperature, z[_GYRO:_GYRO + 3]),
            accel_b=self.accel.measure(f, vib, root_bw, z[_ACC:_ACC + 3]),
            mag_b=self.mag.measure(truth.q_wb, z[_MAG:_MAG + 3]),
            temperature=temperature)
        self._sums = [0.0] * 6
        self._speed_sums = [0.0] * self.n_rotors
        self._n = 0

        baro = (self.baro.measure(t, -truth.p_w[2], z[_BARO], z[_BARO + 1])
                if self._baro_due.due(t) else None)
        rng_ = (self.range.measure(t, truth.p_w, truth.q_wb, z[_RANGE])
                if c.range.enabled and self._range_due.due(t) else None)
        gps = self.gps.update(t, truth.p_w, truth.v_w, z[_GPS:_GPS + 10])
        att = (self.ahrs.update(t, truth.q_wb, truth.omega_b, z[_AHRS:_AHRS + 9])
               if c.ahrs.enabled else None)
        batt = (self.battery.measure(t, truth.battery_voltage, truth.battery_current,
                                     truth.battery_soc, z[_BATT:_BATT + 2])
                if self._battery_due.due(t) else None)
        esc = (self.esc.measure(truth.rotor_speeds, z[_ESC:])
               if self._esc_due.due(t) else None)
        return SensorFrame(t=t, imu=imu, attitude=att, baro=baro, range=rng_, gps=gps,
                           battery=batt, rotor_speeds=esc)
