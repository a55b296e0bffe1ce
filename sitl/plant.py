"""The plant: rigid body, rotors, battery, environment, ground and sensors, stepped at 1 kHz.

One physics step of ``h = 1 / physics_rate`` seconds (zero-order hold on the actuator command,
the battery voltage, the wind and the disturbances over the step):

1. rotor speeds at the RK4 stage points (sitl/motors.py) and tilt servo angles
   (first-order lags ``τ_δ δ̇ + δ = δ_cmd``, integrated exactly);
2. the rotors' body wrench at those points (sitl/dynamics.py ``rotor_loads``), plus any active
   disturbance pulse (sitl/environment.py);
3. on the ground: held while the net vertical force pushes down, else take-off
   (sitl/ground.py); airborne: one RK4 step of the rigid body with drag on the air-relative
   velocity (sitl/dynamics.py, sitl/aero.py), then touchdown detection;
4. the battery delivers the motors' power (sitl/battery.py); the wind advances;
5. the sensors accumulate the step's ``(ω_b, f_b, Ω)`` (``suite.accumulate``).

Fast path: while the rotors are fixed (not tilting), the motors open-loop, the air still or
steady, no disturbance pulse pending and the vehicle airborne, steps 1–5 run inside one
generated function per plant (sitl/dynamics.py ``make_flight``: the same equations, with the
steps of a whole radio frame in one call and the sensor sums handed over once per call through
``suite.accumulate_steps`` when the suite has it), compiled by numba for a lockstep plant
(``compiled``; sitl/jit.py: the same numbers, bit for bit). Everything else takes the general path;
tests/sitl/test_flight_paths.py flies the two side by side.

``frame(frame_dt)`` runs the steps of one radio frame and returns the sensors' ``SensorFrame``.
Units SI, frames NED / FRD (../shared/DESIGN.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Protocol, Sequence

import numpy as np

from mavhil.airframe import G, Airframe
from mavhil.geometry import IDENTITY, quat_rotate_inv
from mavhil.measurements import AttitudeSample, BatterySample, ImuSample, SensorFrame
from sitl.battery import Battery
from sitl.dynamics import Dynamics, make_flight
from sitl.environment import ConstantWind, Disturbance, Disturbances, NoWind, Wind
from sitl.ground import GroundContact, impact, level
from sitl.motors import Motors
from sitl.state import ActuatorCommand, Truth

__all__ = ["Plant", "InitialState", "Sensors"]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# Earth field for the ideal magnetometer when no sensor suite is attached (tesla, NED;
# roughly central Europe: 20 µT north, 44 µT down).
_MAG_W: Vec3 = (2.0e-5, 0.0, 4.4e-5)


class Sensors(Protocol):
    """What the plant needs from a sensor suite (sitl/sensors/)."""

    def accumulate(self, omega_b: Vec3, f_b: Vec3, rotor_speeds: tuple[float, ...]) -> None:
        """Called after every physics step with the true body rates, specific force, speeds."""

    def sample(self, truth: Truth) -> SensorFrame:
        """Called once per radio frame."""

    # optional: ``accumulate_steps(n, omega_sum, f_sum, speed_sums, omega_b, f_b,
    # rotor_speeds)``, n steps at once (sums and the last step's values); without it the plant
    # calls ``accumulate`` after every step.


@dataclass(frozen=True)
class InitialState:
    """Where the plant starts. ``p_w[2] < 0`` (above ground) starts airborne.

    ``rotor_speeds`` None: the hover speed when airborne (so the vehicle does not drop while
    the motors spin up), 0 on the ground. ``tilts`` None: all 0. On the ground the attitude is
    levelled (its yaw kept) and velocity and rates are zero.
    """

    p_w: Vec3 = (0.0, 0.0, 0.0)
    v_w: Vec3 = (0.0, 0.0, 0.0)
    q_wb: Quat = IDENTITY
    omega_b: Vec3 = (0.0, 0.0, 0.0)
    rotor_speeds: tuple[float, ...] | None = None
    tilts: tuple[float, ...] | None = None


def _finite(values: Sequence[float], n: int, name: str) -> tuple[float, ...]:
    try:
        out = tuple(map(float, values))
    except (TypeError, ValueError):
        raise ValueError(f"{name}: need {n} numbers, got {values!r}") from None
    if len(out) != n or not all(map(math.isfinite, out)):
        raise ValueError(f"{name}: need {n} finite numbers, got {values!r}")
    return out


class Plant:
    """The simulated vehicle (see the module docstring).

    ``physics_rate`` Hz; ``wind`` (default still air); ``disturbances`` a ``Disturbances`` or
    iterable of ``Disturbance``; ``sensors`` a suite with ``accumulate``/``sample`` (None:
    ``frame()`` reports ideal values from truth); ``motor_gains`` per-motor a_i;
    ``rotor_gyro`` the rotor gyroscopic term; ``initial`` an ``InitialState``; ``rng`` kept for
    parts that draw noise (the plant's own physics draws none); ``compiled``: the fused loop
    compiled by numba (sitl/jit.py: the same numbers; numba's import and the cached machine
    code take a fraction of a second, a first compile seconds), for a plant that runs faster
    than real time (lockstep); in real time the Python loop keeps up at a fraction of a core
    and the plant starts at once.
    """

    def __init__(self, airframe: Airframe, *, physics_rate: float = 1000.0,
                 rng: np.random.Generator | None = None, wind: Wind | None = None,
                 disturbances: Disturbances | Iterable[Disturbance] | None = None,
                 sensors: Sensors | None = None, motor_gains: Sequence[float] | None = None,
                 rotor_gyro: bool = True, initial: InitialState | None = None,
                 compiled: bool = False):
        if not (math.isfinite(physics_rate) and physics_rate > 0.0):
            raise ValueError(f"physics_rate must be > 0 Hz, got {physics_rate!r}")
        self.airframe = airframe
        self.physics_rate = float(physics_rate)
        self.dt = 1.0 / self.physics_rate
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.wind = wind if wind is not None else NoWind()
        if disturbances is None:
            disturbances = Disturbances()
        elif not isinstance(disturbances, Disturbances):
            disturbances = Disturbances(disturbances)
        self.disturbances = disturbances
        self.sensors = sensors
        self.motors = Motors(airframe, motor_gains)
        self.battery = Battery(airframe.battery)
        self.dynamics = Dynamics(airframe, rotor_gyro=rotor_gyro)
        self.ground = GroundContact(airframe.crash_speed)
        self.n = airframe.n_rotors
        self._has_disturbances = bool(self.disturbances)
        # still or constant air needs no stepping: its velocity, else None
        self._static_wind = (self.wind.velocity_w(0.0)
                             if isinstance(self.wind, (NoWind, ConstantWind)) else None)
        self._rotor_loads = self.dynamics.rotor_loads
        self._body_step = self.dynamics.step
        self._weight = airframe.mass * G
        self._power_coef = airframe.k_Q / airframe.battery.efficiency  # W per (rad/s)³
        self._tilting = airframe.tilting and airframe.tilt is not None
        self._tilt_fixed = tuple(r.tilt_axis is None for r in airframe.rotors)
        # the fused flight loop (sitl/dynamics.py make_flight) for the common case: fixed
        # rotors, open-loop motors, steady air, no pending disturbance, airborne
        self._batch_sensors = getattr(sensors, "accumulate_steps", None)
        self._flight = None
        if not airframe.tilting and self._static_wind is not None:
            self._flight = make_flight(airframe, self.dt, rotor_gyro=rotor_gyro,
                                       wind_w=self._static_wind, sums=sensors is not None,
                                       segment=self.battery.segment, compiled=compiled)
        self._disturbed_until = (self.disturbances.end if self._has_disturbances
                                 else -math.inf)
        self._steps = 0
        self._truth = None
        self.t = 0.0
        self._a_w: Vec3 = (0.0, 0.0, 0.0)
        self._tilt_target = [0.0] * self.n
        self._h_tilt = -1.0
        self.command = ActuatorCommand(motors=(0.0,) * self.n, armed=False)
        self.motors.set_command(self.command.motors, False)
        self.set_state(initial or InitialState())

    # ------------------------------------------------------------------ state

    @property
    def events(self) -> list[tuple[float, str, str]]:
        """(t, kind, text) with kind 'takeoff', 'landing' or 'crash'."""
        return self.ground.events

    @property
    def on_ground(self) -> bool:
        return self.ground.on_ground

    def set_state(self, initial: InitialState | None = None, **fields) -> None:
        """Put the rigid body, rotors and tilts in a state (``InitialState`` or its fields).

        Time, battery and the held command are kept.
        """
        if initial is not None and fields:
            raise TypeError("set_state: give an InitialState or fields, not both")
        s = initial if initial is not None else InitialState(**fields)
        n = self.n
        p = _finite(s.p_w, 3, "p_w")
        v = _finite(s.v_w, 3, "v_w")
        q = _finite(s.q_wb, 4, "q_wb")
        w = _finite(s.omega_b, 3, "omega_b")
        qn = math.sqrt(sum(x * x for x in q))
        if qn < 1e-9:
            raise ValueError(f"q_wb must be a non-zero quaternion, got {s.q_wb!r}")
        q = tuple(x / qn for x in q)
        airborne = p[2] < 0.0
        if s.rotor_speeds is None:
            omega = [self.airframe.hover_omega() if airborne else 0.0] * n
        else:
            omega = list(_finite(s.rotor_speeds, n, "rotor_speeds"))
            if any(x < 0.0 for x in omega):
                raise ValueError(f"rotor_speeds must be ≥ 0, got {s.rotor_speeds!r}")
        tilts = [0.0] * n if s.tilts is None else list(_finite(s.tilts, n, "tilts"))
        if airborne:
            self._y = (*p, *v, *q, *w)
        else:
            self._y = (p[0], p[1], 0.0, 0.0, 0.0, 0.0, *level(q), 0.0, 0.0, 0.0)
        self.ground.on_ground = not airborne
        self._omega = omega
        self._tilts = tilts
        self._a_w = (0.0, 0.0, 0.0)
        self._l_next = None
        self._truth = None

    # ------------------------------------------------------------------ command

    def set_command(self, cmd: ActuatorCommand) -> None:
        """Hold ``cmd`` (zero-order) until the next one; a bad command raises ValueError and
        changes nothing (wrong length, NaN, motors outside [0, 1], tilts outside [−1, 1])."""
        n = self.n
        motors = _finite(cmd.motors, n, "motor commands")
        if min(motors) < 0.0 or max(motors) > 1.0:
            raise ValueError(f"motor commands must be within [0, 1], got {cmd.motors!r}")
        if len(cmd.tilts) == 0:
            tilts = (0.0,) * n
        else:
            tilts = _finite(cmd.tilts, n, "tilt commands")
            if any(c < -1.0 or c > 1.0 for c in tilts):
                raise ValueError(f"tilt commands must be within [-1, 1], got {cmd.tilts!r}")
        self.command = cmd
        self.motors.set_command(motors, bool(cmd.armed))
        spec = self.airframe.tilt
        if spec is not None:
            mid, half = 0.5 * (spec.max + spec.min), 0.5 * (spec.max - spec.min)
            self._tilt_target = [0.0 if fixed else mid + half * c
                                 for fixed, c in zip(self._tilt_fixed, tilts)]

    # ------------------------------------------------------------------ stepping

    def step(self) -> None:
        """One physics step of ``dt`` seconds."""
        self._run(1)

    def _run(self, n: int) -> None:
        """n physics steps: through the fused flight loop while it applies, else one by one."""
        while n > 0:
            if (self._flight is not None and self.motors._open and not self.ground.on_ground
                    and self.t >= self._disturbed_until):
                n -= self._fly(n if self._batch_sensors is not None or self.sensors is None
                               else 1)
            else:
                self._step()
                n -= 1

    def _fly(self, n: int) -> int:
        """Up to n steps of the fused loop (see ``make_flight``); returns the steps taken."""
        b = self.battery
        (k, y, omega, a_w, b.soc, b.voltage, b.current, b._lo, b._hi, b._a, b._b, touched,
         sums) = self._flight(n, self._y, self._omega, self.motors._base, b.soc, b.voltage,
                              b._lo, b._hi, b._a, b._b)
        self._steps += k
        self.t = t = self._steps * self.dt
        self._omega = list(omega)
        self._l_next = None
        if touched:
            a_w = impact(y, self.dt)
            y = self.ground.touchdown(t, y)
        self._y = y
        self._a_w = a_w
        sensors = self.sensors
        if sensors is not None:
            done = k - 1 if touched else k
            if done > 0:
                nr = self.n
                if self._batch_sensors is not None:
                    self._batch_sensors(done, sums[0:3], sums[3:6], sums[6:6 + nr],
                                        (y[10], y[11], y[12]), sums[6 + nr:], omega)
                else:  # done == 1: the sums are that step's values
                    sensors.accumulate((y[10], y[11], y[12]), sums[6 + nr:], omega)
            if touched:
                sensors.accumulate((y[10], y[11], y[12]), self._specific_force(), omega)
        return k

    def _step(self) -> None:
        """One physics step along the general path (any airframe, wind and disturbance)."""
        h = self.dt
        t = self.t
        y = self._y
        battery = self.battery
        s1, s2, s3, s4, omega = self.motors.stages(self._omega, battery.voltage, h)
        loads = self._rotor_loads
        if self._tilting:
            d1, dm, d4 = self._tilt_stages(h)
            self._tilts = d4
        else:
            d1 = dm = d4 = self._tilts
        # the previous step's end loads are this step's start loads (same speeds, same tilts)
        l1 = self._l_next
        if l1 is None:
            l1 = loads(s1, d1)
        l2 = loads(s2, dm)
        l3 = l2 if s3 is s2 else loads(s3, dm)
        l4 = loads(s4, d4)
        self._l_next = l4 if s4 is omega else None
        if self._has_disturbances:
            ext = self.disturbances.at(t)
            if ext is not None:
                l1, l2, l3, l4 = [(a[0] + ext[0], a[1] + ext[1], a[2] + ext[2], a[3] + ext[3],
                                   a[4] + ext[4], a[5] + ext[5], a[6], a[7], a[8])
                                  for a in (l1, l2, l3, l4)]
        ground = self.ground
        airborne = True
        if ground.on_ground:
            # net vertical world force (drag is zero at rest): third row of R(q) times F_b
            qw, qx, qy, qz = y[6], y[7], y[8], y[9]
            fz_w = (2.0 * (qx * qz - qw * qy) * l1[0] + 2.0 * (qy * qz + qw * qx) * l1[1]
                    + (1.0 - 2.0 * (qx * qx + qy * qy)) * l1[2] + self._weight)
            airborne = not ground.holds(t, fz_w)
        self._steps += 1
        self.t = t_next = self._steps * h
        wind = self._static_wind
        if airborne:
            y, self._a_w = self._body_step(y, l1, l2, l3, l4,
                                           wind or self.wind.velocity_w(t), h)
            if y[2] > 0.0:
                self._a_w = impact(y, h)
                y = ground.touchdown(t_next, y)
            self._y = y
        else:
            self._a_w = (0.0, 0.0, 0.0)  # at rest (after a touchdown's impact step too)
        self._omega = omega
        # l4 is at the step's end speeds unless the speed loop's RK4 stages differ from them
        cubes = l4[8] if s4 is omega else sum([w * w * w for w in omega])
        battery.update(self._power_coef * cubes, h)
        if wind is None:
            self.wind.step(h)
        sensors = self.sensors
        if sensors is not None:
            sensors.accumulate((y[10], y[11], y[12]), self._specific_force(), tuple(omega))

    def _tilt_stages(self, h: float):
        spec = self.airframe.tilt
        if h != self._h_tilt:
            self._h_tilt = h
            self._et_half = math.exp(-0.5 * h / spec.tau)
            self._et_full = math.exp(-h / spec.tau)
        d = self._tilts
        eh, ef = self._et_half, self._et_full
        mid = [c + (x - c) * eh for c, x in zip(self._tilt_target, d)]
        end = [c + (x - c) * ef for c, x in zip(self._tilt_target, d)]
        return d, mid, end

    def advance(self, duration: float) -> None:
        """Run ``round(duration / dt)`` physics steps."""
        self._run(self._steps_for(duration))

    def _steps_for(self, duration: float) -> int:
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f"duration must be ≥ 0 s, got {duration!r}")
        return int(round(duration * self.physics_rate))

    def frame(self, frame_dt: float) -> SensorFrame:
        """Run one radio frame's physics steps, then sample the sensors."""
        n = self._steps_for(frame_dt)
        if n < 1:
            raise ValueError(f"frame_dt {frame_dt!r} s is shorter than one physics step")
        self._run(n)
        truth = self.truth()
        if self.sensors is not None:
            return self.sensors.sample(truth)
        return ideal_frame(truth)

    # ------------------------------------------------------------------ truth

    def _specific_force(self) -> Vec3:
        """f_b = R(q)ᵀ (a_w − g) (m/s², FRD)."""
        y = self._y
        qw, qx, qy, qz = y[6], y[7], y[8], y[9]
        ax, ay, az = self._a_w
        az -= G
        # Rᵀ a, with R's columns written out
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        return ((1.0 - 2.0 * (yy + zz)) * ax + 2.0 * (xy + wz) * ay + 2.0 * (xz - wy) * az,
                2.0 * (xy - wz) * ax + (1.0 - 2.0 * (xx + zz)) * ay + 2.0 * (yz + wx) * az,
                2.0 * (xz + wy) * ax + 2.0 * (yz - wx) * ay + (1.0 - 2.0 * (xx + yy)) * az)

    def truth(self) -> Truth:
        y = self._y
        cached = self._truth
        if cached is not None and cached[0] is y and cached[1] == self._steps:
            return cached[2]  # nothing has moved since (a frame's end, the next one's start)
        b = self.battery
        truth = Truth(
            t=self.t,
            p_w=(y[0], y[1], y[2]),
            v_w=(y[3], y[4], y[5]),
            a_w=self._a_w,
            q_wb=(y[6], y[7], y[8], y[9]),
            omega_b=(y[10], y[11], y[12]),
            f_b=self._specific_force(),
            rotor_speeds=tuple(self._omega),
            tilts=tuple(self._tilts),
            battery_voltage=b.voltage,
            battery_current=b.current,
            battery_soc=b.soc,
            on_ground=self.ground.on_ground,
        )
        self._truth = (y, self._steps, truth)
        return truth


def ideal_frame(truth: Truth) -> SensorFrame:
    """A noise-free SensorFrame from truth: IMU, attitude, battery, rotor speeds."""
    mag_b = quat_rotate_inv(truth.q_wb, _MAG_W)
    return SensorFrame(
        t=truth.t,
        imu=ImuSample(truth.t, truth.omega_b, truth.f_b, mag_b),
        attitude=AttitudeSample(truth.t, truth.q_wb, truth.omega_b),
        battery=BatterySample(truth.t, truth.battery_voltage, truth.battery_current,
                              truth.battery_soc),
        rotor_speeds=truth.rotor_speeds,
    )
