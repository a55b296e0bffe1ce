"""Rigid-body dynamics and the plant: RK4 against solve_ivp, conservation laws, hover, free fall,
FRD sign conventions on every quad preset, rotor loads against the wrench matrix, drag, commands.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import mavhil  # noqa: F401
from mavhil.airframe import G, DragSpec, load_airframe
from mavhil.geometry import quat_angle
from mavhil.measurements import SensorFrame
from sitl.dynamics import Dynamics, make_rotor_loads
from sitl.environment import ConstantWind
from sitl.plant import InitialState, Plant
from sitl.state import ActuatorCommand

AIRFRAMES = Path(mavhil.__file__).parent / "airframes"
ALL_PRESETS = sorted(p.stem for p in AIRFRAMES.glob("*.toml"))
QUAD_PRESETS = [p.stem for p in sorted(AIRFRAMES.glob("*.toml"))
                if tomllib.loads(p.read_text()).get("mav_type", "quadrotor") == "quadrotor"]


def stiff(airframe):
    """The airframe with an ideal battery: no resistance, no discharge (constant voltage)."""
    return dataclasses.replace(airframe, battery=dataclasses.replace(
        airframe.battery, r_internal=0.0, capacity_mah=math.inf))


def hover_command(airframe, plant: Plant, scale=None) -> ActuatorCommand:
    """Commands whose steady rotor speeds are scale_i × hover speed at the plant's voltage."""
    n = airframe.n_rotors
    scale = scale or [1.0] * n
    v, vn = plant.battery.voltage, airframe.battery.nominal_v
    gains = plant.motors.gains
    return ActuatorCommand(tuple(
        airframe.motor.command(airframe.hover_omega() * s / a, v, vn)
        for s, a in zip(scale, gains)))


def euler(q):
    """(roll, pitch, yaw) from a scalar-first quaternion, by scipy (ZYX)."""
    yaw, pitch, roll = Rotation.from_quat(q, scalar_first=True).as_euler("ZYX")
    return roll, pitch, yaw


# ---------------------------------------------------------------- RK4 against solve_ivp


def reference_rhs(airframe, u, v_batt):
    """The plant's equations written independently with numpy (angular-momentum form)."""
    m = airframe.mass
    J = np.diag(airframe.inertia)
    J_inv = np.linalg.inv(J)
    W = airframe.wrench_matrix()
    spins = np.array([r.spin for r in airframe.rotors], float)
    motor = airframe.motor
    vn = airframe.battery.nominal_v
    target = np.array([min(motor.gain * motor.speed(x, v_batt, vn), motor.omega_max * v_batt / vn)
                       for x in u])
    d = airframe.drag
    lin, quad = np.array(d.linear), 0.5 * d.rho * np.array(d.cd_area)
    n = airframe.n_rotors

    def rhs(_t, s):
        v, q, w, om = s[3:6], s[6:10], s[10:13], s[13:13 + n]
        R = Rotation.from_quat(q, scalar_first=True).as_matrix()
        T = airframe.k_T * om**2
        F = W[:3] @ T
        M = W[3:] @ T
        u_b = R.T @ v
        F = F - (lin + quad * np.abs(u_b)) * u_b
        F = F - d.rotor_drag * om.sum() * np.array([1.0, 1.0, 0.0]) * u_b
        # rotors' angular momentum: CCW seen from above spins about −z (FRD)
        h_r = np.array([0.0, 0.0, -airframe.J_R * (spins @ om)])
        w_dot = J_inv @ (M - np.cross(w, J @ w + h_r))
        qw, qv = q[0], q[1:]
        q_dot = 0.5 * np.concatenate([[-qv @ w], qw * w + np.cross(qv, w)])
        v_dot = R @ F / m + np.array([0.0, 0.0, G])
        om_dot = (target - om) / motor.tau
        return np.concatenate([v, v_dot, q_dot, w_dot, om_dot])

    return rhs


def test_rk4_matches_solve_ivp_under_random_commands():
    af = stiff(load_airframe("quad-1250"))
    rng = np.random.default_rng(42)
    q0 = tuple(Rotation.from_euler("ZYX", [0.3, 0.1, -0.2]).as_quat(scalar_first=True))
    init = InitialState(p_w=(1.0, -2.0, -100.0), v_w=(1.0, 0.5, -0.3), q_wb=q0,
                        omega_b=(0.3, -0.2, 0.1))
    plant = Plant(af, initial=init)
    v_batt = plant.battery.voltage
    s = np.array([*init.p_w, *init.v_w, *q0, *init.omega_b, *plant.truth().rotor_speeds])
    worst_p = worst_q = 0.0
    for _ in range(100):  # 2 s, commands held per 20 ms
        u = tuple(float(x) for x in 0.55 + 0.15 * rng.uniform(-1, 1, 4))
        plant.set_command(ActuatorCommand(u))
        plant.advance(0.02)
        sol = solve_ivp(reference_rhs(af, u, v_batt), (0.0, 0.02), s, method="RK45",
                        rtol=1e-10, atol=1e-12)
        s = sol.y[:, -1]
        s[6:10] /= np.linalg.norm(s[6:10])
        tr = plant.truth()
        worst_p = max(worst_p, float(np.linalg.norm(np.array(tr.p_w) - s[:3])))
        worst_q = max(worst_q, quat_angle(tr.q_wb, s[6:10]))
        np.testing.assert_allclose(tr.rotor_speeds, s[13:17], rtol=1e-9)
    assert plant.battery.voltage == v_batt
    assert not plant.events  # never touched the ground
    assert worst_p < 1e-6
    assert worst_q < 1e-6
    # the test is not vacuous: the vehicle moved and turned
    assert np.linalg.norm(s[:3] - np.array(init.p_w)) > 0.5
    assert quat_angle(q0, s[6:10]) > 0.1


# ---------------------------------------------------------------- conservation laws


def angular_momentum_w(af, y, omega_r):
    R = Rotation.from_quat(y[6:10], scalar_first=True).as_matrix()
    h_b = np.array(af.inertia) * np.array(y[10:13]) + np.array([0, 0, -af.J_R * omega_r])
    return R @ h_b


def tumble(af, omega0, omega_r, seconds, rotor_gyro=True):
    dyn = Dynamics(af, rotor_gyro=rotor_gyro)
    loads = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, omega_r, 0.0, 0.0)
    y = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, *omega0)
    L0 = angular_momentum_w(af, y, omega_r)
    for _ in range(int(round(seconds / 1e-3))):
        y, _ = dyn.step(y, loads, loads, loads, loads, (0.0, 0.0, 0.0), 1e-3)
    return L0, angular_momentum_w(af, y, omega_r), y


def test_torque_free_tumbling_conserves_world_angular_momentum():
    # a genuinely asymmetric body, spun near its unstable intermediate axis
    af = dataclasses.replace(load_airframe("quad-1250"), inertia=(0.02, 0.03, 0.045),
                             drag=DragSpec())
    L0, L1, y = tumble(af, (0.2, 4.0, 0.3), 0.0, 10.0)
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) < 1e-6
    assert abs(math.sqrt(sum(x * x for x in y[6:10])) - 1.0) < 1e-12
    # rotational energy too
    e0 = 0.5 * (0.02 * 0.04 + 0.03 * 16.0 + 0.045 * 0.09)
    e1 = 0.5 * sum(j * w * w for j, w in zip(af.inertia, y[10:13]))
    assert abs(e1 - e0) / e0 < 1e-6


def test_rotor_gyroscopic_term_sign_conserves_total_momentum():
    """With the rotors spinning (net CCW) and no torque, body + rotor momentum is conserved."""
    af = dataclasses.replace(load_airframe("quad-1250"), drag=DragSpec(), J_R=2e-3)
    L0, L1, y = tumble(af, (2.0, 1.0, 0.5), 3000.0, 5.0)
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) < 1e-6
    # without the term the rotors' momentum is not carried along: conservation fails
    L0, L1, _ = tumble(af, (2.0, 1.0, 0.5), 3000.0, 5.0, rotor_gyro=False)
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) > 1e-2


def test_rotor_gyro_direction_for_net_ccw_rotors():
    # Net CCW spin (momentum along −z, up); rolling right (+x rate) precesses it: the reaction
    # on the body is J_R Ω_r (ω × e_z) = J_R Ω_r (0, −ω_x, 0), a nose-down pitch acceleration.
    af = dataclasses.replace(load_airframe("quad-1250"), drag=DragSpec())
    dyn = Dynamics(af)
    loads = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1000.0, 0.0, 0.0)
    y = (0.0,) * 6 + (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    y1, _ = dyn.step(y, loads, loads, loads, loads, (0.0, 0.0, 0.0), 1e-3)
    expected = -af.J_R * 1000.0 * 1.0 / af.inertia[1]
    assert y1[11] / 1e-3 == pytest.approx(expected, rel=1e-3)


# ---------------------------------------------------------------- hover, free fall


@pytest.mark.parametrize("name", QUAD_PRESETS)
def test_exact_hover_thrust_holds_position(name):
    af = stiff(load_airframe(name))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -10.0)))
    plant.set_command(hover_command(af, plant))
    plant.advance(10.0)
    tr = plant.truth()
    assert np.linalg.norm(np.array(tr.p_w) - np.array((0.0, 0.0, -10.0))) < 1e-3
    assert quat_angle(tr.q_wb, (1.0, 0.0, 0.0, 0.0)) < 1e-6
    np.testing.assert_allclose(tr.f_b, (0.0, 0.0, -G), atol=1e-9)


def test_free_fall_follows_half_g_t_squared():
    af = dataclasses.replace(load_airframe("quad-1250"), drag=DragSpec())
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -100.0), rotor_speeds=(0.0,) * 4))
    plant.advance(2.0)
    tr = plant.truth()
    assert tr.p_w[2] == pytest.approx(-100.0 + 0.5 * G * 4.0, abs=1e-9)
    assert tr.v_w[2] == pytest.approx(2.0 * G, abs=1e-9)
    np.testing.assert_allclose(tr.f_b, (0.0, 0.0, 0.0), atol=1e-9)  # weightless


# ---------------------------------------------------------------- FRD sign conventions


def response(name, select, seconds=0.2):
    """Hover, raise the selected motors' speed by 3 %, and report (roll, pitch, yaw) rates."""
    af = stiff(load_airframe(name))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -20.0)))
    scale = [1.03 if select(r) else 1.0 for r in af.rotors]
    assert any(s > 1.0 for s in scale)
    plant.set_command(hover_command(af, plant, scale))
    plant.advance(seconds)
    tr = plant.truth()
    return tr.omega_b, euler(tr.q_wb)


@pytest.mark.parametrize("name", QUAD_PRESETS)
def test_raising_left_motors_rolls_right(name):
    (p, q, r), (roll, pitch, _) = response(name, lambda rot: rot.position[1] < -1e-6)
    assert p > 0.0 and roll > 0.0  # right wing down
    # a single + -frame rotor also changes yaw torque: rotor gyro and ω × Jω couple a little
    assert abs(q) < 0.02 * p and abs(pitch) < 0.02 * roll


@pytest.mark.parametrize("name", QUAD_PRESETS)
def test_raising_front_motors_pitches_up(name):
    (p, q, r), (roll, pitch, _) = response(name, lambda rot: rot.position[0] > 1e-6)
    assert q > 0.0 and pitch > 0.0  # nose up
    assert abs(p) < 0.02 * q and abs(roll) < 0.02 * pitch


@pytest.mark.parametrize("name", QUAD_PRESETS)
def test_speeding_up_ccw_pair_yaws_right(name):
    (p, q, r), (roll, pitch, yaw) = response(name, lambda rot: rot.spin > 0)
    assert r > 0.0 and yaw > 0.0  # clockwise seen from above: FRD +z
    assert abs(p) < 1e-6 and abs(q) < 1e-6


def test_quad_presets_found():
    assert "quad-1250" in QUAD_PRESETS


# ---------------------------------------------------------------- rotor loads


@pytest.mark.parametrize("name", ALL_PRESETS)
def test_rotor_loads_equal_wrench_matrix(name):
    af = load_airframe(name)
    loads = make_rotor_loads(af)
    rng = np.random.default_rng(7)
    n = af.n_rotors
    for _ in range(20):
        om = rng.uniform(0.0, af.motor.omega_max, n)
        tilts = rng.uniform(-1.5, 1.5, n) if af.tilting else np.zeros(n)
        got = loads(tuple(om), tuple(tilts))
        want = af.wrench_matrix(tilts) @ (af.k_T * om**2)
        np.testing.assert_allclose(got[:6], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        spins = np.array([r.spin for r in af.rotors])
        assert got[6] == pytest.approx(spins @ om)
        assert got[7] == pytest.approx(om.sum())
        assert got[8] == pytest.approx((om**3).sum())


def test_trirotor_tilts_follow_servo_lag_and_tilt_the_thrust():
    af = stiff(load_airframe("trirotor"))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -50.0)))
    u = hover_command(af, plant).motors
    plant.set_command(ActuatorCommand(u, tilts=(0.5, 0.0, 0.0)))
    plant.advance(af.tilt.tau)
    target = af.tilt.min + 0.75 * (af.tilt.max - af.tilt.min)
    assert plant.truth().tilts[0] / target == pytest.approx(1 - math.exp(-1), rel=1e-3)
    plant.advance(0.5)
    tr = plant.truth()
    # rotor 1 on the +x arm tilted positively about +x: thrust gains +y (eq. (5): 2 sδ1)
    assert tr.v_w[1] > 0.0


# ---------------------------------------------------------------- drag and wind


def test_drag_decelerates_forward_flight_and_accelerometer_reads_it():
    af = stiff(load_airframe("quad-1250"))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -50.0), v_w=(10.0, 0.0, 0.0)))
    plant.set_command(hover_command(af, plant))
    speeds = []
    for _ in range(10):
        plant.advance(0.1)
        speeds.append(plant.truth().v_w[0])
    assert all(b < a for a, b in zip([10.0] + speeds, speeds))
    assert 0.0 < speeds[-1] < 9.0
    assert plant.truth().f_b[0] < -0.1  # drag along −x in the body: the H-force reads


def test_wind_pushes_a_hovering_vehicle_downwind():
    af = stiff(load_airframe("quad-1250"))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -50.0)),
                  wind=ConstantWind((0.0, 5.0, 0.0)))
    plant.set_command(hover_command(af, plant))
    plant.advance(2.0)
    tr = plant.truth()
    assert 0.0 < tr.v_w[1] < 5.0 and tr.p_w[1] > 0.0
    assert abs(tr.v_w[0]) < 1e-9


# ---------------------------------------------------------------- plant API


def test_set_command_rejects_bad_commands_and_changes_nothing():
    af = load_airframe("quad-1250")
    plant = Plant(af)
    good = ActuatorCommand((0.3,) * 4)
    plant.set_command(good)
    for bad in (ActuatorCommand((0.3,) * 3), ActuatorCommand((0.3, 0.3, float("nan"), 0.3)),
                ActuatorCommand((0.3, 0.3, 1.2, 0.3)), ActuatorCommand((-0.1, 0.3, 0.3, 0.3)),
                ActuatorCommand((0.3,) * 4, tilts=(0.0, 2.0, 0.0, 0.0)),
                ActuatorCommand((0.3,) * 4, tilts=(0.0,))):
        with pytest.raises(ValueError):
            plant.set_command(bad)
        assert plant.command is good
        assert plant.motors.u == good.motors


def test_disarmed_command_stops_the_motors():
    af = stiff(load_airframe("quad-1250"))
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -50.0)))
    plant.set_command(ActuatorCommand((0.9,) * 4, armed=False))
    plant.advance(1.0)
    assert max(plant.truth().rotor_speeds) < 1e-6 * af.motor.omega_max


def test_initial_tilt_in_the_air():
    q = tuple(Rotation.from_euler("ZYX", [0.0, 0.0, math.pi / 4]).as_quat(scalar_first=True))
    af = load_airframe("quad-1250")
    plant = Plant(af, initial=InitialState(p_w=(0.0, 0.0, -5.0), q_wb=q))
    tr = plant.truth()
    assert not tr.on_ground
    assert euler(tr.q_wb)[0] == pytest.approx(math.pi / 4)
    assert tr.rotor_speeds == (af.hover_omega(),) * 4
    plant.set_state(p_w=(0.0, 0.0, -3.0), omega_b=(1.0, 0.0, 0.0))
    assert plant.truth().omega_b == (1.0, 0.0, 0.0) and plant.truth().p_w[2] == -3.0


def test_frame_runs_one_radio_frame_and_returns_ideal_sensors():
    af = stiff(load_airframe("quad-1250"))
    plant = Plant(af)
    frame = plant.frame(0.02)
    assert isinstance(frame, SensorFrame)
    assert frame.t == pytest.approx(0.02) and plant.truth().t == pytest.approx(0.02)
    np.testing.assert_allclose(frame.imu.accel_b, (0.0, 0.0, -G), atol=1e-12)
    assert frame.imu.gyro_b == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        plant.frame(1e-5)


def test_frame_with_the_sensor_suite():
    suite_mod = pytest.importorskip("sitl.sensors.suite")
    af = load_airframe("quad-1250")
    suite = suite_mod.SensorSuite(af, rng=np.random.default_rng(3), physics_dt=1e-3)
    plant = Plant(af, sensors=suite)
    frames = [plant.frame(0.02) for _ in range(50)]
    accel_z = np.mean([f.imu.accel_b[2] for f in frames])
    assert accel_z == pytest.approx(-G, abs=0.2)
