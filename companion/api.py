"""The companion's extension API: what a control law or an estimator of your own provides.

Fly your own law or filter without editing the package: write a class that satisfies one of
the protocols below and a *factory* that builds it for an airframe, then name the factory with
``--controller`` / ``--estimator`` (``mavhil companion``, ``mavhil up``, ``mavhil fly``,
``mavhil latency``, a scenario's ``[companion]``) in one of three ways
(companion/registry.py):

- a bundled name (``quaternion``, ``pid``, ``ekf`` …);
- a path ``package.module:factory``, importable where the companion runs;
- the name of an installed entry point in the group ``mavhil.controllers`` or
  ``mavhil.estimators`` (``[project.entry-points."mavhil.controllers"] mypd = "mypd:make"``).

Frames and units (docs/architecture.md): body FRD, world NED, quaternions scalar first and
rotating body vectors into the world (``q_wb``), SI throughout: rad, rad/s, m, m/s, N, N·m.

**An attitude law** (a multirotor's inner loop) is built by ``factory(airframe) -> law`` and
called once per radio frame (50 Hz over the radio; ``dt`` s, measured and clamped by the
companion to [1 ms, 100 ms]):

    law.update(estimate: Estimate, setpoint: AttitudeSetpoint, dt: float) -> Wrench

``estimate.q_wb``/``omega_b`` is the estimator's attitude and body rate predicted over the loop
latency; ``setpoint.q_d`` the target attitude, ``setpoint.thrust`` the collective (N, pass it
through to the wrench), ``setpoint.omega_ff_b`` a body-rate feed-forward. Return the body
moments ``Wrench(thrust, mx, my, mz)`` (N·m); the companion's mixer allocates them to motors.

**A pose law** (the fully actuated tri-rotor) has ``kind = "pose"`` and takes a
:class:`PoseSetpoint` (position, velocity, acceleration NED; attitude with Euler-rate
feed-forward) and returns the whole six-vector wrench (``fx``, ``fy`` too).

Both declare:

- ``param_prefix`` (class attribute, upper case, ≤ 5 characters): the law's gains appear on the
  GCS link as parameters ``PREFIX_FIELD`` (companion/params.py), so a console or MAVProxy can
  read and set them;
- ``gains``: a frozen dataclass of floats (nested dataclasses and tuples of floats allowed).
  Fields named ``mass`` or ``inertia``, and fields with ``metadata={"param": False}``, are the
  airframe's model, not gains, and are not parameters. A field's ``metadata`` gives its
  range, ``{"lo": 0.0, "hi": 5.0}``, or in multiples of its default ``{"rel": (0.05, 20.0)}``
  (companion/params.py): a value outside it is refused; a field that declares none gets
  [0, 1e4];
- ``set_gains(gains)``: take new gains in flight *without* resetting state (integrators,
  filters), as a PARAM_SET does;
- ``reset()``: forget the state (the companion calls it when the vehicle is armed);
- optionally ``track(achieved: Wrench)``: what the actuators really produced after saturation,
  for anti-windup.

:class:`LawBase` gives ``__init__(gains)``, ``set_gains`` (stores the gains, calls
``configure``) and an empty ``reset``.

**An estimator** is built by ``factory(airframe, mag_w) -> estimator`` (``mag_w``: the Earth's
field in tesla, NED, for heading) and called once per frame:

    estimator.update(frame: SensorFrame, dt: float) -> Estimate
    estimator.reset()

``frame`` holds the frame's IMU (``gyro_b`` rad/s, ``accel_b`` the specific force m/s², ``mag_b``
T) and whatever else arrived (barometer, range finder, GPS, the vehicle's own AHRS, battery,
ESC speeds); ``Estimate`` at least ``q_wb``, ``omega_b`` and ``health.converged`` (arming waits
for it). Optional: ``prior(frame, dt) -> Estimate`` (the IMU prediction alone, nothing changed:
the law then flies on it and ``update`` runs after the setpoint has gone,
companion/estimators/deferred.py); ``provides_position = True`` when the estimate carries
``p_w``/``v_w`` (the position modes and the tri-rotor need it); ``vehicle_ahrs = True`` when
the attitude is the vehicle's own AHRS (one frame old: the delay compensation adds it);
``calibrate_gyro(bias, sigma)``, called each frame once the vehicle has stood disarmed and still
a second, with the gyro's mean rate (rad/s, body) and its 1σ, to take as the gyro bias
(companion/estimators/gyro_rest.py; the multirotor stack only).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from companion.control.base import AttitudeSetpoint, LawBase, PoseSetpoint, Wrench
from companion.estimate import Estimate, EstimatorHealth
from companion.estimators.base import Estimator
from mavhil.airframe import Airframe
from mavhil.measurements import SensorFrame

__all__ = ["AttitudeLaw", "PoseLaw", "Estimator", "LawBase", "Airframe", "AttitudeSetpoint",
           "PoseSetpoint", "Wrench", "Estimate", "EstimatorHealth", "SensorFrame"]


@runtime_checkable
class AttitudeLaw(Protocol):
    """A multirotor's attitude law: the body moments for an attitude target."""

    param_prefix: str
    gains: object

    def update(self, estimate: Estimate, setpoint: AttitudeSetpoint, dt: float) -> Wrench: ...

    def set_gains(self, gains) -> None: ...

    def reset(self) -> None: ...


@runtime_checkable
class PoseLaw(Protocol):
    """A fully actuated airframe's pose law (``kind = "pose"``): the six-vector wrench."""

    kind: str
    param_prefix: str
    gains: object

    def update(self, estimate: Estimate, setpoint: PoseSetpoint, dt: float) -> Wrench: ...

    def set_gains(self, gains) -> None: ...

    def reset(self) -> None: ...
