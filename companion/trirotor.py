"""The tilting tri-rotor's flight stack: full pose control, pure (frame in, setpoint out).

The tri-rotor is fully actuated (the tri-rotor study, §3): it can hold any attitude while it
translates. Per radio frame:

    estimate = estimator.prior(frame)                         (a position estimate: the nav
               EKF; its corrections after the setpoint, companion/estimators/deferred.py)
    pose_d   = trajectory(t) or a held pose                   PoseSetpoint, NED
    wrench   = law.update(estimate, pose_d, dt)              → [X Y Z L M N]
               (default: backstepping eq. (11) attitude + eq. (12) position; or the study's
               comparison PID, companion/control/pid_pose.py: any PoseLaw, companion/api.py)
    F_i, δ_i = nonlinear allocation eq. (14–17)
    u_i      = f_mot⁻¹(√(F_i / k_T) / a, V_batt),   tilt_i = δ_i mapped onto [−1, 1]

Commands come out as ``(u_1, u_2, u_3, s_1, s_2, s_3)``: the layout the plant's
HIL_ACTUATOR_CONTROLS expects for a tilting airframe (motors, then tilt servos).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

from companion import registry
from companion.allocation import TriRotorAllocation
from companion.api import PoseLaw
from companion.control import AttitudeSetpoint, PoseSetpoint, Wrench
from companion.estimate import Estimate
from companion.estimators.deferred import DeferredCorrection
from companion.flight import LAND_RATE_RANGE, TAKEOFF_RANGE, FrameOutput
from companion.modes import Mode
from mavhil.airframe import Airframe
from mavhil.geometry import IDENTITY
from mavhil.measurements import SensorFrame

__all__ = ["TriRotorStack", "TriRotorConfig"]

Trajectory = Callable[[float], PoseSetpoint]


@dataclass(frozen=True)
class TriRotorConfig:
    # parameter ranges as the multirotor's (companion/flight.py)
    takeoff_altitude: float = field(default=1.5, metadata=TAKEOFF_RANGE)  # m
    land_rate: float = field(default=0.5, metadata=LAND_RATE_RANGE)  # m/s


@dataclass
class TriRotorStack:
    """The tri-rotor's per-frame work. ``law`` (a PoseLaw) and ``estimator`` (with a position)
    are built by the composition root (companion/assembly.py); None: the bundled defaults,
    backstepping and the nav EKF."""

    airframe: Airframe
    config: TriRotorConfig = field(default_factory=TriRotorConfig)
    trajectory: Trajectory | None = None  # plant time → pose; None: hold where the mode began
    law: PoseLaw | None = None
    estimator: object = None

    def __post_init__(self) -> None:
        af = self.airframe
        if af.tilt is None:
            raise ValueError(f"airframe {af.name}: not a tilting airframe")
        if self.law is None:
            self.law = registry.make_controller(registry.default_controller(af), af)
        if self.estimator is None:
            self.estimator = registry.make_estimator(registry.default_estimator(af), af)
        self._estimation = DeferredCorrection(self.estimator)
        self.allocation = TriRotorAllocation(af)
        self._start()

    def _start(self) -> None:
        """The state one vehicle's flight builds up (reset starts it again)."""
        self.latency = 0.0
        self._hold: PoseSetpoint | None = None
        self._gcs_attitude = None  # q_d from the GCS for the next step (pilot_for_attitude)
        self._goto: tuple | None = None  # m NED, where the next hold is (go_to)
        self._v_batt: float | None = None
        self._mode = Mode.DISARMED

    def reset(self) -> None:
        """Start afresh, as on a new vehicle (FlightStack.reset)."""
        self.estimator.reset()
        self._estimation = DeferredCorrection(self.estimator)
        self.law.reset()
        self._start()

    def battery_lost(self) -> None:
        """No battery report for long: allocate at the nominal voltage from now on."""
        self._v_batt = None

    def step(self, frame: SensorFrame, mode: Mode, pilot, dt: float) -> FrameOutput:
        est = self._estimation.estimate(frame, dt)
        if frame.battery is not None:
            self._v_batt = frame.battery.voltage
        if mode != self._mode:
            self._mode = mode
            self.law.reset()
            self._hold = None
        n = self.airframe.n_rotors
        if mode == Mode.DISARMED or est.p_w is None or est.v_w is None:
            return FrameOutput((0.0,) * (2 * n), Wrench(), AttitudeSetpoint(est.q_wb), est, False)
        if self._hold is None and (est.health.converged or self._goto):
            # the pose a mode holds is where it began, once the estimate knows where that is
            # (an airborne start: the navigation EKF starts at the origin, 1 s from converged),
            # or where a go-to asked
            self._hold = PoseSetpoint(p_w=self._goto or est.p_w)
            self._goto = None
        pose = self._pose(est, mode, frame.t)
        wrench = self.law.update(est, pose, dt)
        out = self.allocation.allocate(wrench)
        return FrameOutput(self._commands(out.thrusts, out.tilts), wrench,
                           AttitudeSetpoint(pose.q_d, wrench.thrust), est, out.saturated)

    def finish(self) -> None:
        """The estimator's corrections for the last step, once its setpoint has gone
        (FlightStack.finish)."""
        self._estimation.finish()

    def go_to(self, p_w, in_position: bool) -> None:
        """Hold ``p_w`` (m NED): now if ``in_position``, else from the next mode entered."""
        if in_position:
            self._hold = PoseSetpoint(p_w=tuple(p_w))
        else:
            self._goto = tuple(p_w)

    def pilot_for_attitude(self, q_d, thrust, pilot):
        """A GCS attitude target: fully actuated, the tri-rotor holds its position with the
        attitude ``q_d`` on the next step (not while it tracks its trajectory); the thrust is
        its own position loop's."""
        self._gcs_attitude = tuple(q_d)
        return pilot

    def _pose(self, est: Estimate, mode: Mode, t: float) -> PoseSetpoint:
        if self.trajectory is not None and mode == Mode.POSITION:
            return self.trajectory(t)
        hold = self._hold or PoseSetpoint(p_w=est.p_w)  # not converged: hold still, not a place
        q_gcs = self._gcs_attitude
        self._gcs_attitude = None
        if q_gcs is not None:
            hold = replace(hold, q_d=q_gcs)
        if mode == Mode.TAKEOFF:
            return replace(hold, p_w=(hold.p_w[0], hold.p_w[1], -self.config.takeoff_altitude))
        if mode == Mode.LAND:
            return replace(hold, p_w=(hold.p_w[0], hold.p_w[1], est.p_w[2] + 0.5),
                           v_w=(0.0, 0.0, self.config.land_rate))
        return hold

    def _commands(self, thrusts, tilts) -> tuple[float, ...]:
        af = self.airframe
        motor, v_nom = af.motor, af.battery.nominal_v
        v = self._v_batt or v_nom
        u = [motor.command((max(f, 0.0) / af.k_T) ** 0.5 / motor.gain, v, v_nom) for f in thrusts]
        lo, hi = af.tilt.min, af.tilt.max
        s = [max(-1.0, min(1.0, 2.0 * (d - lo) / (hi - lo) - 1.0)) for d in tilts]
        return tuple(u + s)

    def landed(self, est: Estimate) -> bool:
        return est.p_w is not None and -est.p_w[2] < 0.15

    def level(self) -> PoseSetpoint:
        return PoseSetpoint(q_d=IDENTITY)
