"""What each message the GCS link sends says about the vehicle, built from the node's state
(companion/node.py: the newest frame's output, the vehicle's newest reports, the supervisor);
the units are wire.py's. Which message goes when is the streams' (streams.py).

- **HEARTBEAT**: the armed flag, custom_mode the mode in force (disarmed: the one arming
  enters), ``system_status`` (:func:`system_status`): EMERGENCY after an emergency stop (until
  the next arming) and in the battery failsafe (landing on a flat battery), CRITICAL in the GCS
  or the vehicle-link failsafe, else ACTIVE armed and STANDBY disarmed.
- **SYS_STATUS**: the sensor bits of :func:`sensor_bits`; the battery report's voltage,
  current, remaining; ``load`` the frame's compute over the 20 ms frame.
- **GLOBAL_POSITION_INT**: the estimate's position about the start point (wire.Home), or, from
  an estimator without one (attitude and altitude only), the vehicle's GPS fix horizontally
  with the estimate's altitude; not sent with neither. relative_alt: the estimate's altitude.
- **GPS_RAW_INT**: the vehicle's newest GPS report, re-encoded; one older than
  :data:`GPS_STALE_S` goes with no fix.
- **ALTITUDE**, **VFR_HUD**: the estimate's altitude and climb, AMSL by the home altitude; the
  barometer's ISA altitude as the monotonic one; height over the ground and clearance from a
  fresh range reading.
- **EXTENDED_SYS_STATE**: landed_state (:func:`landed_state`).
- **BATTERY_STATUS**: the vehicle's newest battery report, time remaining at the present
  current from the airframe's capacity, charge state LOW below the arming minimum, CRITICAL in
  the battery failsafe.
- **HOME_POSITION**: the start point. **AUTOPILOT_VERSION**: :data:`CAPABILITIES` and the
  package version. **PROTOCOL_VERSION**: MAVLink 2 (mavhil/link/extra.py).
- The standard modes (mavlink.io services/standard_modes): **AVAILABLE_MODES**, one per mode of
  :data:`MODES` (index 1..6 in that order), standard_mode from contract ``STANDARD_MODE``,
  custom_mode from ``CUSTOM_MODE``, a name (contract ``MODE_NAMES``) for the two that are not
  standard; **CURRENT_MODE**: the HEARTBEAT's mode, intended_custom_mode 0 ("not supplied": the
  companion keeps no separate record of the mode last asked for, and ATTITUDE's custom_mode is
  0 itself); **AVAILABLE_MODES_MONITOR**: seq 0, for the set of modes never changes.
"""

from __future__ import annotations

import math
from dataclasses import replace

from companion.modes import Mode
from mavhil import __version__, wire
from mavhil.atmosphere import altitude_from_pressure
from mavhil.contract import (CUSTOM_MODE, LATENCY_MS, LATENCY_SOURCE, LOOP_US, MODE_NAMES,
                             SIGNING_GCS, SIGNING_VEHICLE, STANDARD_MODE, custom_mode)
from mavhil.geometry import quat_to_euler
from mavhil.link import extra

__all__ = ["VehicleMessages", "CAPABILITIES", "MODES", "GPS_STALE_S", "sensor_bits",
           "system_status", "landed_state"]

M = wire.M
HOME = wire.Home()  # the start point, as the node decodes the vehicle's GPS with it
FRAME_S = 0.02  # s, the 50 Hz radio frame, for the load figure
GPS_STALE_S = 1.0  # s (plant time) after its measurement a GPS report stops counting
SENSOR_STALE_S = 0.5  # s, the same for a barometer or range reading

#: what the companion does on the GCS link (MAV_PROTOCOL_CAPABILITY): MAVLink 2, COMMAND_INT
#: answered, parameters as floats (every one is REAL32, so no int encoding is claimed),
#: SET_ATTITUDE_TARGET flown, flight termination. No mission items, fence, rally, FTP (each
#: refused: companion/ground/services.py), no position targets, terrain or compass calibration.
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION)

#: the flight modes of AVAILABLE_MODES, in index order (1-based on the wire)
MODES: tuple[Mode, ...] = tuple(m for m in Mode if m in CUSTOM_MODE)

GYRO, ACCEL, MAG = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                    M.MAV_SYS_STATUS_SENSOR_3D_MAG)
BARO, GPS = M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, M.MAV_SYS_STATUS_SENSOR_GPS
AHRS, MOTORS = M.MAV_SYS_STATUS_AHRS, M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
BATTERY, FENCE = M.MAV_SYS_STATUS_SENSOR_BATTERY, M.MAV_SYS_STATUS_GEOFENCE
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK


def system_status(sup) -> int:
    """HEARTBEAT ``system_status`` (MAV_STATE) of a Supervisor (module docstring)."""
    if sup.emergency_stopped or sup.battery_failsafe:
        return M.MAV_STATE_EMERGENCY
    if sup.gcs_failsafe or sup.vehicle_failsafe:
        return M.MAV_STATE_CRITICAL
    return M.MAV_STATE_ACTIVE if sup.armed else M.MAV_STATE_STANDBY


def landed_state(sup, landed: bool) -> int:
    """EXTENDED_SYS_STATE ``landed_state``: ON_GROUND disarmed; armed, TAKEOFF in the take-off
    mode, LANDING in LAND, else ON_GROUND or IN_AIR by the stack's landed check."""
    if not sup.armed:
        return M.MAV_LANDED_STATE_ON_GROUND
    if sup.mode == Mode.TAKEOFF:
        return M.MAV_LANDED_STATE_TAKEOFF
    if sup.mode == Mode.LAND:
        return M.MAV_LANDED_STATE_LANDING
    return M.MAV_LANDED_STATE_ON_GROUND if landed else M.MAV_LANDED_STATE_IN_AIR


def _finite(v) -> bool:
    return all(math.isfinite(c) for c in v)


def _fresh(sample, t: float, within: float) -> bool:
    return sample is not None and t - sample.t <= within


def sensor_bits(node, est) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, health), MAV_SYS_STATUS_SENSOR bits; ``est`` the newest
    estimate (or None). Present: the gyro and accelerometer once a frame came, the
    magnetometer when it reads a field, the barometer, GPS and battery once they reported; the
    AHRS (the companion's estimator), the motor outputs and the pre-arm check always. Enabled:
    what is present, the motor outputs only armed. Healthy: the IMU's sensors while frames
    come (no vehicle-link failsafe) with finite readings; the barometer while it reports; the
    GPS while it reports with a fix (:data:`GPS_STALE_S`); the AHRS once converged; the motor
    outputs unless the vehicle link is down; the battery above the arming minimum; the pre-arm
    check exactly when arming would pass (or armed). No geofence: not present, and healthy (no
    breach: MAVProxy says "fence breach" for a SYS_STATUS without that health bit). No RC
    receiver."""
    sup = node.supervisor
    present = AHRS | MOTORS | PREARM
    health = FENCE
    frame = node.frame
    live = frame is not None and not sup.vehicle_failsafe
    t = frame.t if frame is not None else -math.inf
    if frame is not None:
        imu = frame.imu
        present |= GYRO | ACCEL
        health |= (GYRO if live and _finite(imu.gyro_b) else 0) \
            | (ACCEL if live and _finite(imu.accel_b) else 0)
        if any(imu.mag_b):
            present |= MAG
            health |= MAG if live and _finite(imu.mag_b) else 0
    baro, gps, bat = node.baro, node.gps, node.battery
    if baro is not None:
        present |= BARO
        health |= BARO if live and _fresh(baro, t, SENSOR_STALE_S) \
            and math.isfinite(baro.pressure) else 0
    if gps is not None:
        present |= GPS
        health |= GPS if live and gps.fix and _fresh(gps, t, GPS_STALE_S) else 0
    if bat is not None:
        present |= BATTERY
        health |= BATTERY if bat.voltage >= sup.config.battery_min_v else 0
    if est is not None and est.health.converged:
        health |= AHRS
    if not sup.vehicle_failsafe:
        health |= MOTORS
    if sup.armed or not sup.arming_refusal(node.status(node.now())):
        health |= PREARM
    enabled = present & ~MOTORS | (MOTORS if sup.armed else 0)
    return present, enabled, health


class VehicleMessages:
    """The messages of the GCS link of ``node`` (a CompanionNode), built on request.

    :meth:`build` gives a message's instances now (most one message; AVAILABLE_MODES one per
    mode, NAMED_VALUE_FLOAT two), or [] when it cannot be sent now (no frame yet, no GPS
    report, no position); :data:`NAMES` says which it can ever send. ``loop_us`` is the compute
    of the last finished frame (NAMED_VALUE_FLOAT loop_us), set by the streams each frame.
    """

    def __init__(self, node):
        self.node = node
        self.loop_us = 0.0
        self._build = {
            "HEARTBEAT": self._heartbeat, "SYS_STATUS": self._sys_status,
            "GPS_RAW_INT": self._gps_raw_int, "ATTITUDE": self._attitude,
            "ATTITUDE_QUATERNION": self._attitude_quaternion,
            "LOCAL_POSITION_NED": self._local_position_ned,
            "GLOBAL_POSITION_INT": self._global_position_int,
            "SERVO_OUTPUT_RAW": self._servo_output_raw, "VFR_HUD": self._vfr_hud,
            "ATTITUDE_TARGET": self._attitude_target, "ALTITUDE": self._altitude,
            "BATTERY_STATUS": self._battery_status,
            "AUTOPILOT_VERSION": self._autopilot_version,
            "HOME_POSITION": self._home_position,
            "EXTENDED_SYS_STATE": self._extended_sys_state,
            "NAMED_VALUE_FLOAT": self._named_value_float,
            "NAMED_VALUE_INT": self._named_value_int,
            "AVAILABLE_MODES": self._available_modes, "CURRENT_MODE": self._current_mode,
            "AVAILABLE_MODES_MONITOR": self._available_modes_monitor,
            "PROTOCOL_VERSION": self._protocol_version,
        }

    @property
    def names(self):
        return self._build.keys()

    def build(self, mav, name: str, out, index: int = 0) -> list:
        """Instances of message ``name`` for frame output ``out`` (None: no frame yet);
        ``index`` an AVAILABLE_MODES mode index (0: all)."""
        if name == "AVAILABLE_MODES":
            return self._available_modes(mav, index)
        return self._build[name](mav, out)

    # ------------------------------------------------------------ identity and state

    def _heartbeat(self, mav, out) -> list:
        sup, node = self.node.supervisor, self.node
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (wire.ARMED_FLAG if sup.armed else 0)
        mav_type = M.MAV_TYPE_TRICOPTER if node.stack.airframe.mav_type == "tricopter" \
            else M.MAV_TYPE_QUADROTOR
        return [mav.heartbeat_encode(mav_type, M.MAV_AUTOPILOT_GENERIC, base,
                                     self._custom(sup.shown_mode), system_status(sup))]

    def _autopilot_version(self, mav, out) -> list:
        return [wire.autopilot_version(mav, CAPABILITIES, __version__)]

    def _protocol_version(self, mav, out) -> list:
        return [extra.protocol_version()] if extra.prepare() else []

    def _home_position(self, mav, out) -> list:
        return [wire.home_position(mav, HOME)]

    def _extended_sys_state(self, mav, out) -> list:
        node = self.node
        landed = node.status(node.now()).landed
        return [mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED,
                                              landed_state(node.supervisor, landed))]

    def _available_modes(self, mav, index: int) -> list:
        which = range(1, len(MODES) + 1) if index == 0 else (index,)
        msgs = []
        for i in which:
            mode = MODES[i - 1]
            standard = STANDARD_MODE.get(mode, M.MAV_STANDARD_MODE_NON_STANDARD)
            custom = self._custom(mode)
            name = b"" if standard else MODE_NAMES[CUSTOM_MODE[mode]].encode()
            msgs.append(mav.available_modes_encode(len(MODES), i, standard, custom, 0, name))
        return msgs

    def current_mode(self) -> tuple[int, int]:
        """(standard_mode, custom_mode) of the mode the HEARTBEAT names."""
        mode = self.node.supervisor.shown_mode
        return STANDARD_MODE.get(mode, M.MAV_STANDARD_MODE_NON_STANDARD), self._custom(mode)

    def _custom(self, mode: Mode) -> int:
        """``mode``'s custom_mode in the numbers the GCS links speak (mavhil/contract.py)."""
        return custom_mode(mode, self.node.mode_numbers)

    def _current_mode(self, mav, out) -> list:
        return [mav.current_mode_encode(*self.current_mode(), 0)]

    def _available_modes_monitor(self, mav, out) -> list:
        return [mav.available_modes_monitor_encode(0)]

    # ------------------------------------------------------------ health and power

    def _sys_status(self, mav, out) -> list:
        est = out.estimate if out is not None else None
        present, enabled, health = sensor_bits(self.node, est)
        return [wire.sys_status(mav, present, enabled, health, self.loop_us * 1e-6 / FRAME_S,
                                self.node.battery)]

    def _battery_status(self, mav, out) -> list:
        node = self.node
        bat, sup = node.battery, node.supervisor
        if bat is None:
            return []
        spec = node.stack.airframe.battery
        left = None
        if bat.current > 0.1 and math.isfinite(bat.remaining):
            left = bat.remaining * spec.capacity_mah * 3.6 / bat.current  # mAh → A·s
        state = M.MAV_BATTERY_CHARGE_STATE_CRITICAL if sup.battery_failsafe \
            else M.MAV_BATTERY_CHARGE_STATE_LOW if bat.voltage < sup.config.battery_min_v \
            else M.MAV_BATTERY_CHARGE_STATE_OK
        return [wire.battery_status(mav, bat, spec.cells, left, state)]

    def _gps_raw_int(self, mav, out) -> list:
        gps, frame = self.node.gps, self.node.frame
        if gps is None:
            return []
        if frame is None or not _fresh(gps, frame.t, GPS_STALE_S):
            gps = replace(gps, fix=False)
        return [wire.gps_raw_int(mav, gps, HOME)]

    # ------------------------------------------------------------ the frame's estimate

    def _attitude(self, mav, out) -> list:
        if out is None:
            return []
        est = out.estimate
        w = est.omega_b
        return [mav.attitude_encode(wire.msec(est.t), *quat_to_euler(est.q_wb), *w)]

    def _attitude_quaternion(self, mav, out) -> list:
        if out is None:
            return []
        est = out.estimate
        q, w = est.q_wb, est.omega_b
        return [mav.attitude_quaternion_encode(wire.msec(est.t), *q, *w)]

    def _thrust(self, out) -> float:
        """The attitude target's collective, 0..1 of full thrust."""
        return max(0.0, min(1.0, out.target.thrust / self.node.stack.airframe.max_thrust()))

    def _attitude_target(self, mav, out) -> list:
        if out is None:
            return []
        t = out.target
        return [mav.attitude_target_encode(wire.msec(out.estimate.t), 0, list(t.q_d),
                                           *t.omega_ff_b, self._thrust(out))]

    def _local_position_ned(self, mav, out) -> list:
        """The position GLOBAL_POSITION_INT gives (:meth:`_position`: the estimate's, or the
        GPS fix's horizontally), about the start; with neither, the altitude and climb only
        (x, y and their speeds exactly 0, which a console reads as no horizontal position)."""
        if out is None:
            return []
        est = out.estimate
        pv = self._position(est)
        if pv is None:
            pv = (0.0, 0.0, -(est.altitude or 0.0)), (0.0, 0.0, -(est.climb_rate or 0.0))
        return [mav.local_position_ned_encode(wire.msec(est.t), *pv[0], *pv[1])]

    def _servo_output_raw(self, mav, out) -> list:
        if out is None:
            return []
        servos = [round(1000 + 1000 * u) for u in out.commands] + [0] * 8
        return [mav.servo_output_raw_encode(wire.usec32(out.estimate.t), 0, *servos[:8])]

    def _position(self, est):
        """(p_w, v_w) m, m/s NED: the estimate's, or the GPS fix's horizontally with the
        estimate's altitude and climb; None with neither."""
        up, climb = est.altitude, est.climb_rate
        if est.p_w is not None:
            v = est.v_w or (0.0, 0.0, -(climb or 0.0))
            return est.p_w, v
        gps = self.node.gps
        if up is None or gps is None or not gps.fix or not _fresh(gps, est.t, GPS_STALE_S):
            return None
        return (gps.p_w[0], gps.p_w[1], -up), (gps.v_w[0], gps.v_w[1], -(climb or 0.0))

    def _global_position_int(self, mav, out) -> list:
        if out is None:
            return []
        est = out.estimate
        pv = self._position(est)
        if pv is None:
            return []
        yaw = quat_to_euler(est.q_wb)[2]
        return [wire.global_position_int(mav, est.t, *pv, yaw, HOME, est.altitude)]

    def _vfr_hud(self, mav, out) -> list:
        if out is None or out.estimate.altitude is None:
            return []
        est = out.estimate
        pv = self._position(est)
        v = pv[1] if pv is not None else (0.0, 0.0, 0.0)
        climb = est.climb_rate if est.climb_rate is not None else -v[2]
        return [wire.vfr_hud(mav, v, quat_to_euler(est.q_wb)[2], self._thrust(out),
                             HOME.alt_m + est.altitude, climb)]

    def _altitude(self, mav, out) -> list:
        if out is None or out.estimate.altitude is None:
            return []
        est = out.estimate
        baro, rng = self.node.baro, self.node.rangefinder
        baro_alt = altitude_from_pressure(baro.pressure) if baro is not None else None
        terrain = clearance = None
        if rng is not None and rng.valid and _fresh(rng, est.t, SENSOR_STALE_S):
            q = est.q_wb
            clearance = rng.distance
            terrain = rng.distance * max(0.0, 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
        return [wire.altitude(mav, est.t, est.altitude, HOME, baro_altitude=baro_alt,
                              terrain=terrain, clearance=clearance)]

    # ------------------------------------------------------------ the companion itself

    def _named_value_float(self, mav, out) -> list:
        if out is None:
            return []
        ms = wire.msec(out.estimate.t)
        return [mav.named_value_float_encode(ms, LOOP_US.encode(), self.loop_us),
                mav.named_value_float_encode(ms, LATENCY_MS.encode(),
                                             self.node.stack.latency * 1e3)]

    def _named_value_int(self, mav, out) -> list:
        """lat_src (companion/latency.py), and sign_veh, sign_gcs: each link's signing
        (``CompanionNode.link_signing``: UNSIGNED, or the packets it refused)."""
        if out is None:
            return []
        ms = wire.msec(out.estimate.t)
        vehicle, gcs = self.node.link_signing()
        return [mav.named_value_int_encode(ms, LATENCY_SOURCE.encode(),
                                           self.node.latency.current.code),
                mav.named_value_int_encode(ms, SIGNING_VEHICLE.encode(), vehicle),
                mav.named_value_int_encode(ms, SIGNING_GCS.encode(), gcs)]
