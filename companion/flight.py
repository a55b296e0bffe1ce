"""The companion's per-frame work, pure: sensor frame in, setpoint out.

One call of :meth:`FlightStack.step` per radio frame (the off-board testbed's loop, sampled at
the 50 Hz link rate):

    estimate  = estimator.prior(frame)                  attitude (and position), predicted
    estimate += altitude.height(frame, q)               altitude and climb rate
    estimate  = delay.predict(estimate, latency)        forward by the measured loop latency
              + vertical.predict(estimate, latency)     height and climb rate, likewise
    setpoint  = mode law (pilot tilt, altitude hold, position, take-off, land)
    wrench    = attitude law (any AttitudeLaw: companion/api.py, companion/registry.py)
    commands  = mixer(wrench, V_batt, â_i)              allocation + f_mot⁻¹ + motor gains
    … the setpoint goes out …
    finish():   estimator.update(frame)                 the frame's corrections

The EKFs' measurement updates wait until the setpoint has gone (estimators/deferred.py: the
law flies on the prior, the frame's IMU prediction; the filter runs as it would have).

The mode law per flight mode (companion/modes.py): ATTITUDE flies the pilot's tilt and thrust;
ALT_HOLD the pilot's tilt with the altitude held (pilot z → climb rate, live once the stick has
been centred in the mode); VELOCITY turns the tilt into a velocity; POSITION holds the position
where it was entered; TAKEOFF climbs to the take-off altitude; LAND descends at ``land_rate``. The GCS failsafe zeroes the pilot's input
before it gets here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from companion import registry
from companion.allocation import Mixer, MotorGainConfig, MotorGainEstimator
from companion.control import (AltitudeController, AltitudeGains, AltitudeSetpoint,
                               AttitudeSetpoint, PilotGains, PilotInput, PilotTilt,
                               PositionController, PositionGains, PositionSetpoint, Wrench,
                               stick_to_tilt)
from companion.control.pilot import attitude_to_stick
from companion.estimate import Estimate, with_height
from companion.estimators.altitude import AltitudeEstimator
from companion.estimators.deferred import DeferredCorrection
from companion.estimators.delay import DelayCompensator
from companion.estimators.gyro_rest import GyroRestCalibration
from companion.estimators.vertical_delay import VerticalPredictor, climb_acceleration
from companion.modes import Mode
from companion.pilot_command import CENTRED, PilotCommand
from mavhil.airframe import G, Airframe
from mavhil.measurements import SensorFrame
from mavhil.records import record

__all__ = ["FlightConfig", "FlightStack", "FrameOutput", "PilotCommand", "CENTRED"]


#: m, the take-off altitude's parameter range: above TAKEOFF_MARGIN (companion/modes.py)
TAKEOFF_RANGE = {"lo": 0.3, "hi": 100.0}
#: m/s, the landing descent's: slow enough not to bounce, never 0 (it would never land)
LAND_RATE_RANGE = {"lo": 0.1, "hi": 3.0}
#: m, s: the ground spin-up ends early once the estimate climbed SPIN_UP_LIFT above where it
#: began, or climbs faster than SPIN_UP_CLIMB (the vehicle is lighter than its model and lifts
#: at spin-up thrust). Wider than ``landed``'s 0.15 m: on the ground the barometer-led altitude
#: wanders ±0.2 m, and a spin-up cut short by it took off on an unlearned weak motor and flipped
SPIN_UP_LIFT, SPIN_UP_CLIMB = 0.3, 0.5
#: m, |altitude| at arming under which a vehicle with stopped rotors is on the ground (the
#: estimate is relative to the start; ``landed``'s 0.15 m is inside the barometer's wander)
ARM_GROUND_BAND = 0.5
#: fraction of the hover thrust under which the commanded collective says the ground carries
#: the vehicle (``landed`` when the altitude's zero is not known to be the ground)
LANDED_THRUST = 0.5


@dataclass(frozen=True)
class FlightConfig:
    # parameter ranges (companion/params.py): TAKEOFF_RANGE and LAND_RATE_RANGE (the take-off
    # hands over TAKEOFF_MARGIN below its altitude, companion/modes.py); the lags 0 to half a
    # second (a motor lag of at least 10 ms: the lead divides by it); the spin-up thrust below
    # the weight, so the vehicle stays on the ground
    delay_compensation: bool = True
    motor_gain_estimation: bool = True
    # disarmed and still, the gyro's mean rate is its bias: the estimator takes it
    # (estimators/gyro_rest.py)
    gyro_rest_calibration: bool = True
    takeoff_altitude: float = field(default=1.5, metadata=TAKEOFF_RANGE)  # m
    land_rate: float = field(default=0.5, metadata=LAND_RATE_RANGE)  # m/s
    # m/s at full pilot z in the altitude modes
    climb_rate_max: float = field(default=1.5, metadata={"lo": 0.1, "hi": 10.0})
    # rad, the pilot's facing (NED bearing) for stick_to_tilt
    pilot_heading: float = field(default=0.0, metadata={"lo": -math.pi, "hi": math.pi})
    # s, how old the on-board AHRS's attitude is when its frame arrives (the plant emulates one
    # 20 ms frame, sitl AhrsConfig.delay_frames); with an estimator that passes the vehicle's
    # AHRS through (``vehicle_ahrs``, the bundled "ahrs") the delay compensation
    # predicts over latency + ahrs_lag (commands answering a frame then act latency after it,
    # i.e. latency + ahrs_lag after the attitude they saw — what DelayCompensator assumes)
    ahrs_lag: float = field(default=0.02, metadata={"lo": 0.0, "hi": 0.5})
    # s, the motor lag the mixer's speeds are followed with (MotorLead): slower motors (the
    # disturbance study's 0.178 s) are pre-compensated down to it, faster ones left alone
    motor_lag: float = field(default=0.08, metadata={"lo": 0.01, "hi": 0.5})
    # on the ground after arming, with motor-gain estimation: the collective is held at
    # spin_up_thrust × weight (motors near hover speed, the vehicle still on the ground) until
    # every motor's gain agrees with its ESC reports (MotorGainEstimator.ready), at most
    # spin_up_max seconds; then the take-off proceeds
    spin_up_thrust: float = field(default=0.8, metadata={"lo": 0.0, "hi": 0.95})
    spin_up_max: float = field(default=1.5, metadata={"lo": 0.0, "hi": 10.0})  # s


@record
class FrameOutput:
    commands: tuple[float, ...]  # u_i in [0, 1]
    wrench: Wrench  # what the attitude law asked for
    target: AttitudeSetpoint  # the attitude setpoint (for ATTITUDE_TARGET / SET_ATTITUDE_TARGET)
    estimate: Estimate
    saturated: bool


class MotorLead:
    """Motor-lag pre-compensation: the rotors follow the mixer's speeds with a lag τ_c < τ.

    The motor model (quaternion-offboard-controller.txt eq. 12; the disturbance study's rotor
    lag 0.936/(0.178 s + 1), pid-ekf-disturbance-noise.txt eq. 2) held over one frame of
    ``dt``: ``Ω ← Ω + α (c − Ω)``, ``α = 1 − e^{−dt/τ}``, c the steady speed the command asks
    for (``a_i f_mot(u_i, V)``). Commands act in order, one frame each, so running that
    recursion on the commands sent gives ``Ω̂_i``, each rotor's speed when the next command
    starts to act, whatever the loop latency. The command

        c_i = Ω̂_i + (β/α) (Ω_d,i − Ω̂_i),    β = 1 − e^{−dt/τ_c}

    (within what the motor can give, ``[a_i f_mot(0, V), a_i f_mot(1, V)]``) moves the
    rotor toward Ω_d,i as a lag τ_c would: a lead ``(τ s + 1)/(τ_c s + 1)`` in discrete form.
    One lead g for all rotors, the largest in ``[1, β/α]`` that keeps every c_i within its
    limits (``c_i = Ω̂_i + g (Ω_d,i − Ω̂_i)``): when one rotor's lead would clip (a weak motor
    near full command) the others lead no faster than it, so the rotors' speeds move toward
    Ω_d together and the torque they make follows the wrench asked for; clipped per rotor, the
    healthy rotors spun up twice as fast as a weak one at its limit and the difference rolled
    quad-650 (τ = 0.178 s) to 58° at lift-off.
    It is open loop (the ESC reports correct the motor gains, not Ω̂: MotorGainEstimator).
    With τ ≤ τ_c it passes Ω_d through (β/α ≤ 1 is not applied).
    Units: rad/s, s.
    """

    def __init__(self, airframe: Airframe, tau_c: float):
        self.motor = airframe.motor
        self._v_nom = airframe.battery.nominal_v
        self._alpha = self._ratio = 1.0
        self.omega: list[float] | None = None
        self.retarget(tau_c)

    def retarget(self, tau_c: float) -> None:
        """Follow the speeds with the lag ``tau_c`` from the next command on; ``Ω̂`` is kept
        (the rotors do not change speed because the target lag did)."""
        self.tau_c = tau_c
        self.active = self.motor.tau > tau_c
        self._dt = -1.0  # β/α again at the next command

    def reset(self) -> None:
        self.omega = None

    def start(self, omega) -> None:
        """The rotors' speeds (rad/s) when the first command of a run acts."""
        self.omega = [float(w) for w in omega]

    def speeds(self, omega_d, gains, v_batt: float | None, dt: float) -> list[float]:
        """The steady speeds c_i (rad/s) to command for the desired speeds ``omega_d``."""
        m = self.motor
        if dt != self._dt:
            self._dt = dt
            self._alpha = 1.0 - math.exp(-dt / m.tau)
            self._ratio = (1.0 - math.exp(-dt / self.tau_c)) / self._alpha
        if self.omega is None:
            self.omega = [float(w) for w in omega_d]
        v = self._v_nom if v_batt is None else v_batt
        lo, hi = m.speed(0.0, v, self._v_nom), m.speed(1.0, v, self._v_nom)
        g = self._common_lead(omega_d, gains, lo, hi)
        alpha, out = self._alpha, []
        for i, w_d in enumerate(omega_d):
            a = gains[i]
            w = self.omega[i]
            c = w + g * (w_d - w)
            c = a * lo if c < a * lo else a * hi if c > a * hi else c
            self.omega[i] = w + alpha * (c - w)
            out.append(c)
        return out

    def _common_lead(self, omega_d, gains, lo: float, hi: float) -> float:
        """The largest lead g in [1, β/α] with every ``Ω̂_i + g (Ω_d,i − Ω̂_i)`` in its
        rotor's ``[a_i lo, a_i hi]`` (1 when even that is not: those rotors are clipped)."""
        g = self._ratio
        for w_d, w, a in zip(omega_d, self.omega, gains):
            step = w_d - w
            room = a * hi - w if step > 0.0 else w - a * lo if step < 0.0 else math.inf
            if room < g * abs(step):
                g = room / abs(step)
        return g if g > 1.0 else 1.0


@dataclass
class FlightStack:
    """A multirotor's per-frame work. ``law`` (an AttitudeLaw) and ``estimator`` are built by the
    composition root (companion/assembly.py); None: the bundled defaults for the airframe."""

    airframe: Airframe
    config: FlightConfig = field(default_factory=FlightConfig)
    law: object = None
    estimator: object = None

    def _commanded_lag(self) -> float:
        """s, the lag the rotors follow the mixer's speeds with: the lead's, or the motor's own
        when the lead is off (motors faster than FLT_MOTOR_LAG)."""
        return self.lead.tau_c if self.lead.active else self.airframe.motor.tau

    def set_config(self, config: FlightConfig) -> None:
        """A new config (PARAM_SET of an ``FLT_`` parameter): the next frame reads it, and the
        parts built from its motor lag (the lead, the delay compensators' motor model) follow
        a new ``motor_lag`` at once, keeping their state."""
        self.config = config
        self.lead.retarget(config.motor_lag)
        self.delay.motor_tau = self.vertical.motor_tau = self._commanded_lag()

    def __post_init__(self) -> None:
        af, c = self.airframe, self.config
        if self.law is None:
            self.law = registry.make_controller(registry.default_controller(af), af)
        if self.estimator is None:
            self.estimator = registry.make_estimator(registry.default_estimator(af), af)
        self._vehicle_ahrs = bool(getattr(self.estimator, "vehicle_ahrs", False))
        self._estimation = DeferredCorrection(self.estimator)
        self.altitude = AltitudeEstimator()
        self.gyro_rest = GyroRestCalibration()
        # 5 ms substeps: 8 per 40 ms of latency instead of 20 at 2 ms (≈ 20 µs less a frame);
        # the prediction moves by < 0.07° and < 0.05 rad/s even at ±4 rad/s and ±1 N·m
        self.lead = MotorLead(af, c.motor_lag)
        self.delay = DelayCompensator(af.inertia, self._commanded_lag(), substep=0.005)
        self.vertical = VerticalPredictor(af.mass, self._commanded_lag(), substep=0.005)
        t_max = af.max_thrust()
        # ωn = 5 rad/s, ζ = 0.8: a grid over ωn 3–6 × ζ 0.8–1.6 × K_i 2/8 × i_range 0.1/0.4 on
        # the 1 m step at 1.5 m (bench/control.py), 2 seeds: settles in 1.28 s, 1.5 % overshoot
        self.alt_ctl = AltitudeController(AltitudeGains.for_airframe(af, wn=5.0, zeta=0.8))
        self.pilot = PilotTilt(PilotGains(thrust_max=t_max))
        self.position = PositionController(PositionGains(mass=af.mass, thrust_max=t_max))
        self.mixer = Mixer(af)
        # motor gains (motor_gain.py): a Kalman update per ESC report, averaging at 0.05/s near
        # the model (on quad-1250 ±2 rad/s reports learned at 1/s leave 0.1 % gain scatter,
        # 0.5° of hover tilt), learning a motor > 5 % off at once; the model runs on the
        # commands as the motors received them (the loop latency); starting at motor.gain
        self.gains_est = MotorGainEstimator(af, MotorGainConfig.for_airframe(af, rate=0.05))
        self._nominal_gains = (af.motor.gain,) * af.n_rotors
        self._omega_hover = af.hover_omega()
        # the last step's achieved wrench and sample time, for the law's anti-windup and the
        # delay compensators' histories: given after the setpoint (:meth:`finish`)
        self._unrecorded: tuple[Wrench, float] | None = None
        self._start()

    def _start(self) -> None:
        """The state one vehicle's flight builds up (a new vehicle starts it again: reset)."""
        self._spin_up_t: float | None = None  # s, when the ground spin-up began (None: off)
        self._spin_up_alt = 0.0  # m, the estimate's altitude when it began
        self._spin_up_probe = False  # no ESC report known at arming: the first one decides
        self._rpm_seen: tuple | None = None  # rad/s, the last ESC report (any mode)
        # the altitude estimate's zero is where the flight began: the ground, when it began
        # with the rotors stopped (not an airborne start, not a restart in flight)
        self._ground_zero = True
        self._thrust = 0.0  # N, the collective commanded last frame (0 disarmed)
        # s, the loop latency (sample → command applied) the node sets from
        # companion/latency.py (LAT_FIXED, the vehicle's loop_ms, or measured over the link) or
        # a test sets; until it is first set the motor model's timing is unknown and the motor
        # gains are not adapted (MotorGainEstimator: latency None)
        self._latency = 0.0
        self._latency_known = False
        self._hold_alt: float | None = None
        self._climb_live = False
        self._hold_p: tuple | None = None
        self._goto: tuple | None = None  # m NED, where POSITION goes next (go_to)
        self._last_commands: tuple | None = None  # None: nothing sent yet
        self._last_t: float | None = None  # s, the sample the last commands answered
        self._last_saturated = False  # the mixer cut the wrench of the last commands
        self._v_batt: float | None = None
        self._mode = Mode.DISARMED
        #: m up, the altitude the last frame's setpoint held (a moving target in climb-rate
        #: and descent modes); None in ATTITUDE, where the pilot's thrust flies
        self.altitude_target: float | None = None

    @property
    def latency(self) -> float:
        """s, the measured loop latency (sample → command applied at the plant); 0 until set."""
        return self._latency

    @latency.setter
    def latency(self, value: float) -> None:
        self._latency = float(value)
        self._latency_known = True

    def reset(self) -> None:
        """Start afresh, as on a new vehicle (a restarted one: companion/vehicle_time.py): its
        estimates, the motor gains learned, the loops' state, the motor model."""
        self._unrecorded = None  # the old vehicle's last command: forgotten with the rest
        for part in (self.estimator, self.altitude, self.delay, self.vertical, self.gains_est):
            part.reset()
        self.gyro_rest.reset()
        self._estimation = DeferredCorrection(self.estimator)
        self.reset_controllers()
        self._start()

    def reset_controllers(self) -> None:
        self._record()
        for part in (self.law, self.alt_ctl, self.pilot, self.position, self.lead):
            part.reset()
        self._hold_alt = self._hold_p = None

    # ------------------------------------------------------------ per frame

    def estimate(self, frame: SensorFrame, dt: float) -> Estimate:
        est = self._estimation.estimate(frame, dt)
        if est.altitude is None:
            est = with_height(est, *self.altitude.height(frame, dt, est.q_wb))
        return est

    def _calibrate_gyro(self, frame: SensorFrame, dt: float) -> None:
        """Disarmed: the bias a still vehicle's gyro reads (gyro_rest.py) goes to an
        estimator that takes one (``calibrate_gyro(bias, sigma)``), after its pending update."""
        calibrate = getattr(self.estimator, "calibrate_gyro", None)
        if calibrate is None:
            return
        cal = self.gyro_rest.update(frame.imu.gyro_b, frame.imu.accel_b, dt)
        if cal is not None:
            self._estimation.finish()
            calibrate(*cal)

    def battery_lost(self) -> None:
        """No battery report for long: allocate at the nominal voltage from now on."""
        self._v_batt = None

    def step(self, frame: SensorFrame, mode: Mode, pilot: PilotCommand, dt: float) -> FrameOutput:
        self._record()  # the last step's, if finish() has not given it
        if mode == Mode.DISARMED and self.config.gyro_rest_calibration:
            self._calibrate_gyro(frame, dt)
        elif self.gyro_rest.collecting:
            self.gyro_rest.reset()  # a window of stillness is one disarmed stretch
        est = self.estimate(frame, dt)
        if frame.rotor_speeds is not None:
            self._rpm_seen = frame.rotor_speeds
        if frame.battery is not None:  # reported at 2 Hz: hold the last voltage between
            self._v_batt = frame.battery.voltage
        v_batt = self._v_batt
        c = self.config
        est_gains = c.motor_gain_estimation
        if mode != Mode.DISARMED:
            # the motor model runs always (the moment now acting, below); its â only with
            # motor-gain estimation on
            self.gains_est.update(self._last_commands, frame.rotor_speeds, v_batt, dt,
                                  t=frame.t,
                                  latency=self._latency if self._latency_known else None,
                                  t_commands=self._last_t, saturated=self._last_saturated)
            if frame.rotor_speeds is not None and self.gains_est.lost_track(self._omega_hover):
                # the motors are not where the commands sent would have them: start the motor
                # models again from what the ESCs report
                self.gains_est.resync()
                self.lead.start(frame.rotor_speeds)
        gains = self.gains_est.gains if est_gains else self._nominal_gains
        if mode != self._mode:
            self._enter(mode, est, frame)
        self._last_t, self._last_saturated = frame.t, False
        if mode == Mode.DISARMED:
            self._last_commands = (0.0,) * self.airframe.n_rotors
            self._thrust = 0.0
            return FrameOutput(self._last_commands, Wrench(), AttitudeSetpoint(est.q_wb), est,
                               False)
        ctl_est = est
        horizon = self.latency + (c.ahrs_lag if self._vehicle_ahrs else 0.0)
        if c.delay_compensation and horizon > 0.0:
            now = self._wrench_now(gains)
            ctl_est = self.delay.predict(est, horizon, None if now is None else
                                         (now.mx, now.my, now.mz))
            up = self.vertical.predict(est, self.latency,
                                       climb_acceleration(est.q_wb, frame.imu.accel_b),
                                       None if now is None else now.thrust)
            ctl_est = with_height(ctl_est, up.altitude, up.climb_rate)
        target = self._setpoint(ctl_est, mode, pilot, dt)
        wrench = self.law.update(ctl_est, target, dt)
        if self._spin_up_t is not None and self._spin_up_probe and frame.rotor_speeds:
            # armed with no ESC report known: rotors near hover speed in the first report,
            # before anything sent since could have spun them up, are an airborne start
            self._spin_up_probe = False
            if (frame.t <= self._spin_up_t + self._latency + 2.0 * dt
                    and max(frame.rotor_speeds) > 0.5 * self._omega_hover):
                self._spin_up_t = None
                self._ground_zero = False
            else:  # stopped on the ground, as the altitude said at arming
                self._ground_zero = True
        if self._spin_up_t is not None:
            if (self.gains_est.ready or frame.t - self._spin_up_t > c.spin_up_max
                    or self._lifted(est)):
                self._spin_up_t = None
                self.law.reset()  # what it integrated against the ground goes
            else:
                cap = c.spin_up_thrust * self.airframe.mass * G
                if wrench.thrust > cap:
                    wrench = replace(wrench, thrust=cap)
        out = self.mixer.mix(wrench, v_batt, gains)
        commands = out.commands
        if self.lead.active:
            m, vn = self.airframe.motor, self.airframe.battery.nominal_v
            v = vn if v_batt is None else v_batt
            speeds = self.lead.speeds(out.omegas, gains, v_batt, dt)
            commands = tuple(m.command(w / a, v, vn) for w, a in zip(speeds, gains))
        self._unrecorded = (out.achieved, frame.t)
        self._last_commands, self._last_saturated = commands, out.saturated
        self._thrust = wrench.thrust
        return FrameOutput(commands, wrench, target, est, out.saturated)

    def finish(self) -> None:
        """The work of the last :meth:`step` that its commands did not wait for (the
        estimator's corrections; the achieved wrench to the law's anti-windup and to the delay
        compensators' histories): the node calls it once the setpoint has gone; otherwise the
        next step does it first."""
        self._estimation.finish()
        self._record()

    def _record(self) -> None:
        """The last step's achieved wrench, as answering its sample: to the law (``track``,
        when it has one) and to the delay compensators. They read it at the next step."""
        if self._unrecorded is None:
            return
        achieved, t = self._unrecorded
        self._unrecorded = None
        if hasattr(self.law, "track"):
            self.law.track(achieved)
        self.delay.record(t, (achieved.mx, achieved.my, achieved.mz))
        self.vertical.record(t, achieved.thrust)

    def _wrench_now(self, gains) -> Wrench | None:
        """The thrust (N) and body moment (N·m) the rotors make at the sample time, from the
        motor model's speeds ``Ω̂_i = a_i Φ_i`` (MotorGainEstimator, latency-aligned):
        ``A k_T Ω̂²``. None (the delay compensation then takes the command in effect) before
        the model starts."""
        phi = self.gains_est.phi
        if phi is None:
            return None
        k_t = self.airframe.k_T
        return self.mixer.achieved([k_t * (a * p) ** 2 for a, p in zip(gains, phi)])

    def _enter(self, mode: Mode, est: Estimate, frame: SensorFrame | None = None) -> None:
        if self._mode == Mode.DISARMED:
            self.reset_controllers()
            landed = self.landed(est)
            if frame is not None and frame.rotor_speeds is not None:
                self.lead.start(frame.rotor_speeds)
            elif landed:
                self.lead.start((0.0,) * self.airframe.n_rotors)  # disarmed: stopped
            # the ground spin-up: armed on the ground (the estimate near its start: its
            # altitude is relative to the start, so an airborne start looks grounded too)
            # with the rotors stopped (the last ESC report under half the hover speed; none
            # known yet: the first report decides, in step)
            rpm = self._rpm_seen
            turning = rpm is not None and max(rpm) > 0.5 * self._omega_hover
            grounded = est.altitude is not None and abs(est.altitude) < ARM_GROUND_BAND
            self._spin_up_t = (frame.t if frame is not None and grounded and not turning
                               and self.config.motor_gain_estimation
                               and not self.gains_est.ready else None)
            self._spin_up_alt = est.altitude if grounded else 0.0
            self._spin_up_probe = rpm is None
            # no ESC report known: the first one may tell (the spin-up probe, in step);
            # without any, landed takes the thrust's word too
            self._ground_zero = grounded and rpm is not None and not turning
        took_off = self._mode == Mode.TAKEOFF
        self._mode = mode
        self._hold_alt = est.altitude if est.altitude is not None else 0.0
        if took_off:  # the hand-over comes a little short of the target: hold the target
            self._hold_alt = self.config.takeoff_altitude
        self._hold_p = self._goto if mode == Mode.POSITION and self._goto else est.p_w
        self._goto = None
        # the climb stick counts only once it has been centred in this mode, so entering an
        # altitude mode with the thrust stick low (as after arming) does not mean "descend"
        self._climb_live = False

    def _setpoint(self, est: Estimate, mode: Mode, pilot: PilotCommand,
                  dt: float) -> AttitudeSetpoint:
        c = self.config
        alpha, gamma = stick_to_tilt(pilot.x, pilot.y, c.pilot_heading,
                                     self.pilot.gains.alpha_max)
        if mode == Mode.ATTITUDE:
            self.altitude_target = None
            z = pilot.z if pilot.live else 0.0 if self.landed(est) else \
                self.hover_thrust_fraction()
            return self.pilot.update(est, PilotInput(alpha, gamma, z, pilot.r), dt)
        if mode in (Mode.VELOCITY, Mode.POSITION) and est.p_w is not None:
            if mode == Mode.VELOCITY:
                sp = self.pilot.velocity(est, PilotInput(alpha, gamma, 2 * pilot.z - 1, pilot.r), dt)
            else:
                sp = PositionSetpoint(self._hold_p or est.p_w, yaw=self.pilot._yaw(
                    est, PilotInput(), dt))
            self.altitude_target = None if sp.p_w is None else -sp.p_w[2]
            return self.position.update(est, sp, dt)
        # ALT_HOLD, TAKEOFF, LAND (and the position modes without a position estimate)
        if mode == Mode.TAKEOFF:
            alt_sp = AltitudeSetpoint(c.takeoff_altitude)
            alpha = 0.0
        elif mode == Mode.LAND:
            alt_sp = AltitudeSetpoint(None, -c.land_rate)
            alpha = 0.0
        else:
            climb = max(-1.0, min(1.0, 2.0 * pilot.z - 1.0))
            if abs(climb) < 0.1:
                self._climb_live = True
            if abs(climb) < 0.1 or not self._climb_live:
                alt_sp = AltitudeSetpoint(self._hold_alt)
            else:
                alt_sp = AltitudeSetpoint(None, climb * c.climb_rate_max)
                self._hold_alt = est.altitude
        att = self.pilot.update(est, PilotInput(alpha, gamma, 0.0, pilot.r), dt)
        thrust = self.alt_ctl.update(est, alt_sp, dt)
        self.altitude_target = alt_sp.altitude if alt_sp.altitude is not None \
            else self.alt_ctl.target
        return AttitudeSetpoint(att.q_d, thrust, att.omega_ff_b)

    def go_to(self, p_w, in_position: bool) -> None:
        """Hold ``p_w`` (m NED) in POSITION: now if ``in_position`` (the mode in force), else
        from the next entry into POSITION."""
        if in_position:
            self._hold_p = tuple(p_w)
        else:
            self._goto = tuple(p_w)

    def pilot_for_attitude(self, q_d, thrust: float | None, pilot: PilotCommand) -> PilotCommand:
        """The pilot command that flies the attitude ``q_d`` (a GCS SET_ATTITUDE_TARGET, in
        place of the pilot's tilt and heading) with ``thrust`` (0..1, None: the pilot's z);
        the heading becomes the pilot law's commanded yaw."""
        g = self.pilot.gains
        x, y, self.pilot.yaw = attitude_to_stick(q_d, g.k_s, g.alpha_max,
                                                 self.config.pilot_heading)
        return PilotCommand(x, y, pilot.z if thrust is None else thrust, 0.0)

    def hover_thrust_fraction(self) -> float:
        return self.airframe.mass * G / self.airframe.max_thrust()

    def _lifted(self, est: Estimate) -> bool:
        """Off the ground during the spin-up: risen or rising (SPIN_UP_LIFT, SPIN_UP_CLIMB)."""
        alt, climb = est.altitude, est.climb_rate
        return (alt is not None and alt > self._spin_up_alt + SPIN_UP_LIFT) or \
            (climb is not None and climb > SPIN_UP_CLIMB)

    def landed(self, est: Estimate) -> bool:
        """On the ground: the altitude at most 0.15 m above its zero and not climbing or
        sinking faster than 0.3 m/s. The zero is where the flight began; when that was in the
        air (``_ground_zero`` false) the vehicle hovers there, so the commanded collective must
        also be under LANDED_THRUST of the hover thrust: the ground, not the rotors, carries
        it (as PX4's land detector's low-thrust condition)."""
        alt, climb = est.altitude, est.climb_rate
        if alt is None or alt >= 0.15 or (climb is not None and abs(climb) >= 0.3):
            return False
        return self._ground_zero or self._thrust < LANDED_THRUST * self.airframe.mass * G
