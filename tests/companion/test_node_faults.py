"""One bad packet, or an ordinary fault, must never bring the vehicle down (issue 14): a frame
stamped far ahead is refused, not adopted as the clock; battery and ESC reports that cannot be
a battery or a rotor are refused and the last good kept; a restarted vehicle is a new vehicle.
Each into a hovering stack (NodeRig: plant endpoint ⇄ UDP ⇄ node ⇄ UDP ⇄ GCS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil

from mavhil.link import Codec
from node_rig import Mode, NodeRig, tilt_deg

ML = mavutil.mavlink
HOUR_US = 3600 * 10**6


@pytest.fixture
def hover():
    with NodeRig() as rig:
        rig.take_off(2.0)
        rig.frames(150)  # settled in ALT_HOLD
        yield rig


def motors_ok(rig) -> bool:
    u = [x for _, m in rig.setpoints[-50:] if m.get_type() == "HIL_ACTUATOR_CONTROLS"
         for x in m.controls[:4]]
    return bool(u) and all(math.isfinite(x) and 0.0 <= x <= 1.0 for x in u)


def holds(rig, frames: int = 100, band: float = 0.25) -> None:
    alts = []
    for _ in range(frames):
        rig.frame()
        alts.append(rig.altitude())
    assert max(abs(a - 2.0) for a in alts) < band, (min(alts), max(alts))
    assert tilt_deg(rig.plant.truth().q_wb) < 5.0 and motors_ok(rig)
    assert rig.node.supervisor.mode == Mode.ALT_HOLD


def imu(rig, time_usec: int):
    return rig.plant_link.mav.highres_imu_encode(time_usec, 0, 0, -9.81, 0, 0, 0, 0.2, 0, 0.4,
                                                 1013.0, 0, 0, 20.0, 0b111111111)


@pytest.mark.parametrize("ahead", [HOUR_US, 2**64 - 1])
def test_one_frame_stamped_far_ahead_is_refused_not_adopted(hover, ahead):
    rig = hover
    t_us = int(rig.ep.t * 1e6)
    mark = len(rig.gcs_msgs)
    rig.inject(imu(rig, min(t_us + ahead, 2**64 - 1)))
    holds(rig)  # the real frames after it are flown
    assert any("Sensor frame refused" in t for t in rig.texts(mark))


def bad_imu(rig, time_usec: int, gyro_x: float, acc_z: float = -9.81):
    return rig.plant_link.mav.highres_imu_encode(time_usec, 0, 0, acc_z, gyro_x, 0, 0, 0.2, 0,
                                                 0.4, 1013.0, 0, 0, 20.0, 0b111111111)


@pytest.mark.parametrize("gyro_x, acc_z", [(math.nan, -9.81), (1e5, -9.81), (0.0, -math.inf),
                                           (0.0, 1e9)])
def test_a_frame_no_imu_could_read_is_refused_before_its_time_is_taken(hover, gyro_x, acc_z):
    """Stamped a few ms ahead of the plant's clock, a garbage IMU taken as the clock made the
    real frames after it stale (dropped, unanswered) and was flown into the estimators."""
    rig = hover
    mark, frames = len(rig.gcs_msgs), rig.node.stats.frames
    rig.inject(bad_imu(rig, int(rig.ep.t * 1e6) + 15_000, gyro_x, acc_z))
    assert rig.node.stats.frames == frames  # not flown
    holds(rig)
    assert rig.node.stats.stale_frames == 0  # and the real frames were not made stale
    assert any(t.startswith("Sensor frame refused: ") and ("not finite" in t or "beyond" in t)
               for t in rig.texts(mark))


@pytest.mark.parametrize("t0_us", [4_294_900_000,  # 71.58 min: uint32 µs wraps
                                   1_766_000_000 * 10**6])  # UNIX time, as many stamp it
def test_a_vehicle_clock_past_the_uint32_range_is_flown_and_its_telemetry_encodes(t0_us):
    """SERVO_OUTPUT_RAW's uint32 time_usec wraps after 71.58 min, ATTITUDE's time_boot_ms
    after 49.7 days: each wraps instead of failing to pack (struct.error killed the node)."""
    with NodeRig() as rig:
        rig.gcs.mav.heartbeat_send(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        rig.poll_node()  # the ground station is a peer: it is sent the telemetry
        for k in range(30):
            rig.inject(imu(rig, t0_us + k * 20_000))
        rig.drain_gcs()
        assert rig.node.stats.frames >= 25
        servo = [m for m in rig.gcs_msgs if m.get_type() == "SERVO_OUTPUT_RAW"]
        assert servo and all(m.time_usec < 2**32 for m in servo)
        if t0_us < 2**32:  # the frames cross 2³² µs: the times after it wrapped
            assert any(m.time_usec < 60_000_000 for m in servo)


@pytest.mark.parametrize("cells, why", [([65535] * 10, "voltage unknown"),
                                        ([0] + [65535] * 9, "voltage 0")])
def test_a_battery_report_without_a_voltage_is_refused(hover, cells, why):
    rig = hover
    v_before = rig.node.status(rig.node.now()).battery_v
    mark = len(rig.gcs_msgs)
    rig.inject(rig.plant_link.mav.battery_status_encode(0, 0, 1, 32767, cells, -1, -1, -1, -1))
    holds(rig)
    assert any(f"BATTERY_STATUS refused: battery {why}" in t for t in rig.texts(mark))
    assert rig.node.status(rig.node.now()).battery_v == pytest.approx(v_before, rel=0.05)


@pytest.mark.parametrize("millivolts", [1, 3000, 54000])  # the airframe's pack is 3S
def test_a_battery_report_the_pack_cannot_give_is_refused_and_neither_lands_nor_scales(
        hover, millivolts):
    rig = hover
    v_before = rig.node.status(rig.node.now()).battery_v
    mark = len(rig.gcs_msgs)
    rig.inject(rig.plant_link.mav.battery_status_encode(
        0, 0, 1, 32767, [millivolts] + [65535] * 9, -1, -1, -1, -1))
    holds(rig)
    assert any("BATTERY_STATUS refused" in t and "not a 3S pack" in t for t in rig.texts(mark))
    assert rig.node.status(rig.node.now()).battery_v == pytest.approx(v_before, rel=0.05)


def test_a_silent_battery_is_flown_at_the_nominal_voltage_with_a_warning(hover):
    rig = hover
    rig.plant.battery.soc = 0.02  # it would read low, and land, if it still reported
    mark = len(rig.gcs_msgs)
    encode = rig.ep._encode  # the plant's battery monitor falls silent

    def no_battery(name):
        return b"" if name == "BATTERY_STATUS" else encode(name)

    rig.ep._encode = no_battery
    holds(rig, frames=250)  # 5 s
    assert "Battery reading lost: no voltage compensation" in rig.texts(mark)
    assert rig.node.status(rig.node.now()).battery_v is None
    assert rig.node.stack._v_batt is None


def test_a_pack_over_65_v_is_read_from_two_cells():
    """MAVLink's rule for a pack over 65.534 V: cell 0 holds 65534 mV, cell 1 the rest."""
    from mavhil import wire
    mav = Codec(1, 1).mav
    msg = mav.battery_status_encode(0, 0, 1, 32767, [65534, 4466] + [65535] * 8, 100, -1, -1, 50)
    assert wire.decode_battery_status(msg, 0.0).voltage == pytest.approx(70.0)


@pytest.mark.parametrize("value", [math.nan, math.inf, -5.0, 1e9])
def test_an_esc_report_that_is_no_rotor_speed_is_refused(hover, value):
    rig = hover
    mark = len(rig.gcs_msgs)
    for index in range(4):
        rig.inject(rig.plant_link.mav.raw_rpm_encode(index, value))
    holds(rig)
    assert any("RAW_RPM refused" in t for t in rig.texts(mark))


@pytest.mark.parametrize("value", [1e9, 1e5, math.nan, -3.0])
def test_a_loop_latency_report_that_cannot_be_is_ignored(hover, value):
    rig = hover
    before = rig.node.stack.latency
    rig.inject(rig.plant_link.mav.named_value_float_encode(int(rig.ep.t * 1e3), b"loop_ms",
                                                           value))
    holds(rig)
    assert rig.node.stack.latency == pytest.approx(before, abs=0.005)


def test_refusals_are_reported_once_a_second_not_each(hover):
    rig = hover
    mark = len(rig.gcs_msgs)
    for _ in range(200):
        rig.plant_link.send_bytes(rig.plant_link.codec.encode(
            rig.plant_link.mav.raw_rpm_encode(0, math.nan)))
    rig.frames(10)
    said = [t for t in rig.texts(mark) if "RAW_RPM refused" in t]
    assert 1 <= len(said) <= 2 and rig.node.refused.counts  # counted, summarised


def test_a_restarted_plant_is_a_new_vehicle_that_is_never_flown_off():
    """kill -9 of the plant while hovering: the companion reports the vehicle link lost; a
    plant that comes back (its clock at 0, on the ground) is a new vehicle: disarmed, and no
    command spins it up until someone arms it again."""
    with NodeRig() as rig:
        rig.take_off(2.0)
        rig.frames(100)
        mark = len(rig.gcs_msgs)
        rig.vehicle_alive = False
        rig.frames(30)  # 0.6 s of silence
        assert rig.node.supervisor.vehicle_failsafe
        assert any("Vehicle link lost" in t for t in rig.texts(mark))
        rig.restart_plant()
        rig.vehicle_alive = True
        rig.setpoints.clear()
        rig.frames(250)  # 5 s of the new plant
        assert not rig.node.supervisor.armed
        assert any("New vehicle" in t for t in rig.texts(mark))
        assert all(not (m.mode & 128) for _, m in rig.setpoints
                   if m.get_type() == "HIL_ACTUATOR_CONTROLS")
        assert rig.altitude() < 0.05  # still on the ground
        rig.pilot = (0, 0, 0, 0)
        rig.frames(60)
        ack = rig.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # a person arms it again
        assert ack.result == ML.MAV_RESULT_ACCEPTED


def test_a_plant_back_after_a_short_radio_outage_is_the_same_vehicle():
    with NodeRig() as rig:
        rig.take_off(2.0)
        rig.frames(100)
        rig.vehicle_alive = False
        rig.frames(40)  # 0.8 s: lost, then back
        rig.vehicle_alive = True
        rig.frames(100)
        assert rig.node.supervisor.armed


def test_rotors_spinning_up_are_no_fault_but_a_dead_esc_reading_still_is(monkeypatch):
    """quad-650's rotors lag 0.178 s: an ESC report just after arming reads them under idle,
    as real rotors spinning up do, not a fault (``mavhil up`` said "motor N reads stopped
    while commanded" four times at each arming). Once they have had time to spin up, a motor
    that reads 0 while commanded is still refused."""
    import node_rig
    from companion.modes import Mode
    monkeypatch.setattr(node_rig, "AIRFRAME", "quad-650")
    with NodeRig() as rig:
        rig.converge()
        rig.node.supervisor.armed_mode = Mode.ALT_HOLD
        rig.pilot = (0, 0, 500, 0)
        ack = rig.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0, 0, 0, 0, 0)
        assert ack is not None and ack.result == ML.MAV_RESULT_ACCEPTED
        rig.frames(2)
        assert min(rig.node.last_output.commands) > 0.05  # commanded above idle

        def stopped_reports() -> str:
            mark = len(rig.gcs_msgs)
            for index in range(4):
                rig.inject(rig.plant_link.mav.raw_rpm_encode(index, 0.0))
            rig.frames(60)
            return "".join(rig.texts(mark))  # a long STATUSTEXT comes in 50-byte chunks

        assert "reads stopped" not in stopped_reports()  # 40 ms after arming: spinning up
        assert not rig.node.refused.counts
        rig.frames(50)
        assert "motor 1 reads stopped while commanded" in stopped_reports()
