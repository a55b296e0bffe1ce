"""`mavhil sitl --protocol px4-hil` against an independent pymavlink peer playing PX4 over TCP
on 127.0.0.1: the sensor stream, PX4's lockstep, hover, GPS and its UTC, SYSTEM_TIME, and
reconnection."""

from __future__ import annotations

import argparse
import calendar
import math

import pytest
from pymavlink import mavextra

from px4hil_peer import (Px4Peer, hover_u, of_type, port_of, px4_sitl, serve, serve_disarmed,
                         until_quiet)
from mavhil import wire
from sitl.state import ActuatorCommand

PERIOD_US = 4000  # 250 Hz
HOME = wire.Home()
# the lockstep default UTC at plant time 0, 2024-01-01T00:00:00Z, computed independently
UTC0_US = calendar.timegm((2024, 1, 1, 0, 0, 0)) * 1_000_000
Y2020_US = calendar.timegm((2020, 1, 1, 0, 0, 0)) * 1_000_000


def _hovering(p_w):
    """Start in the air, the motors holding hover (as if PX4 were already flying it)."""
    def setup(sitl):
        plant = sitl.endpoint.plant
        plant.set_state(p_w=p_w)
        plant.set_command(ActuatorCommand((hover_u(plant.battery.voltage),) * 4, (), True))
    return setup


def test_cli_defaults_follow_the_protocol():
    from sitl import cli
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    px4 = cli.settings(p.parse_args(["--protocol", "px4-hil"]))
    assert px4["link"] == "tcpin:0.0.0.0:4560" and px4["rate"] == 250.0
    assert px4["airframe"] == "quad-x-px4"  # PX4's rotor order and spin
    own = cli.settings(p.parse_args([]))
    assert own["link"] == "udpout:127.0.0.1:14540" and own["rate"] == 50.0
    assert own["airframe"] == "quad-1250"
    assert cli.settings(p.parse_args(["--protocol", "px4-hil", "--rate", "400"]))["rate"] == 400
    chosen = cli.settings(p.parse_args(["--protocol", "px4-hil", "--airframe", "quad-650"]))
    assert chosen["airframe"] == "quad-650"
    assert "quad-x-px4" in p.format_help()


def test_cli_utc_start_is_fixed_in_lockstep_now_in_real_time_or_as_given(monkeypatch):
    from types import SimpleNamespace

    from mavhil.errors import ConfigError
    from sitl import cli
    p = argparse.ArgumentParser()
    cli.add_arguments(p)

    def utc0(*argv):
        return cli.settings(p.parse_args(["--protocol", "px4-hil", *argv]))["utc_start_usec"]
    assert utc0("--clock", "lockstep") == UTC0_US  # the same on every run
    # real time: the wall clock's reading (a fixed one here, so nothing depends on the host)
    monkeypatch.setattr(cli, "time", SimpleNamespace(time=lambda: 1_900_000_000.25))
    assert utc0("--clock", "realtime") == 1_900_000_000_250_000
    monkeypatch.undo()
    assert utc0("--utc-start", "2030-05-01T12:00:00+02:00") == (
        calendar.timegm((2030, 5, 1, 10, 0, 0)) * 1_000_000)
    assert utc0("--utc-start", "2030-05-01T10:00:00") == utc0("--utc-start", "1903860000")
    for bad in ("2001-01-01T00:00:00Z", "yesterday", "nan"):
        with pytest.raises(ConfigError) as err:
            utc0("--utc-start", bad)
        assert err.value.field == "utc_start"


def test_lockstep_sensor_stream_units_bits_and_time():
    with px4_sitl(["--clock", "lockstep", "--duration-s", "2"]) as run:
        got = serve_disarmed(run)
    sensors = of_type(got, "HIL_SENSOR")
    times = [m.time_usec for m in sensors]
    assert times[0] == PERIOD_US  # never 0: PX4 reads a zero timestamp as "unset"
    assert all(b - a == PERIOD_US for a, b in zip(times, times[1:]))
    assert len(times) == 499  # 4 ms … 1.996 s
    for m in sensors:
        assert m.fields_updated & 0x1FF == 0x1FF  # accel 0–2, gyro 3–5, mag 6–8
        assert not m.fields_updated & (1 << 10)  # no differential pressure on a multirotor
        assert m.id == 0
    baro = [m for m in sensors if m.fields_updated & (1 << 9)]
    assert all(m.fields_updated & (1 << 11) and m.fields_updated & (1 << 12) for m in baro)
    assert len(baro) == pytest.approx(100, abs=1)  # 50 Hz
    rest = sensors[-1]
    assert (rest.xacc, rest.yacc, rest.zacc) == pytest.approx((0.0, 0.0, -9.80665), abs=1e-3)
    assert baro[-1].abs_pressure == pytest.approx(1013.25, abs=0.01)  # hPa at 0 m
    assert baro[-1].pressure_alt == pytest.approx(0.0, abs=0.05)
    # earth field about Zürich, 48 µT at 63.5° down: ≈ 0.21 G north, 0.43 G down
    assert math.hypot(rest.xmag, rest.ymag, rest.zmag) == pytest.approx(0.48, rel=1e-3)
    truth = of_type(got, "HIL_STATE_QUATERNION")
    assert [m.time_usec for m in truth] == times  # ground truth with every sensor message
    beats = of_type(got, "HEARTBEAT")
    assert len(beats) == 2 and beats[0].autopilot == 8  # MAV_AUTOPILOT_INVALID
    # SYSTEM_TIME once a second: UTC (after 2020) and plant time, both of the frame it rode in
    clocks = of_type(got, "SYSTEM_TIME")
    assert len(clocks) == 2
    sent_with = [_sensor_before(got, m).time_usec for m in clocks]
    assert [m.time_boot_ms * 1000 for m in clocks] == sent_with
    assert [m.time_unix_usec - UTC0_US for m in clocks] == sent_with
    assert sent_with[1] - sent_with[0] == 1_000_000 and clocks[0].time_unix_usec > Y2020_US
    assert run.sitl.server.px4.connects == 1 and run.sitl.server.stats.lockstep_timeouts == 0


def _sensor_before(got: list, msg):
    """The last HIL_SENSOR received before ``msg``: the sensor message of its frame."""
    return [m for m in got[:got.index(msg)] if m.get_type() == "HIL_SENSOR"][-1]


def test_plant_freewheels_until_px4_answers_then_waits_for_every_answer():
    with px4_sitl(["--clock", "lockstep", "--lockstep-timeout-s", "0.2"]) as run:
        server, ep = run.sitl.server, run.sitl.endpoint
        peer = Px4Peer(port_of(run.sitl))
        try:
            # PX4 boots: no answer yet, the simulator keeps sending (paced by the wall clock)
            boot = serve(peer, lambda m: None, max_sensors=10)
            times = [m.time_usec for m in of_type(boot, "HIL_SENSOR")]
            assert len(times) >= 10 and times == [PERIOD_US * (k + 1) for k in range(len(times))]
            assert not server.live
            # PX4 answers every sensor message it gets, 50 times
            answered = []

            def answer(m):
                if len(answered) < 50:
                    answered.append(m.time_usec)
                    peer.actuators([0.0] * 4, armed=False)
            got = boot + serve(peer, answer, max_sensors=50)
            assert server.live and len(answered) == 50
            got += until_quiet(peer)  # what was already on its way
            times = [m.time_usec for m in of_type(got, "HIL_SENSOR")]
            assert times == [PERIOD_US * (k + 1) for k in range(len(times))]
            last = times[-1]
            # without answers the plant stands still at the last message it sent
            assert of_type(until_quiet(peer), "HIL_SENSOR") == []
            assert round(ep.t * 1e6) == last
            assert server.stats.lockstep_timeouts >= 1  # it was waiting, not gone
            # one answer releases exactly one sensor period
            for k in range(1, 4):
                peer.actuators([0.0] * 4, armed=False)
                (m,) = of_type(serve(peer, lambda m: None, max_sensors=1), "HIL_SENSOR")
                assert m.time_usec == last + k * PERIOD_US
                assert of_type(until_quiet(peer, 0.3), "HIL_SENSOR") == []
                assert round(ep.t * 1e6) == m.time_usec
        finally:
            peer.close()
    assert server.px4.freewheel_frames >= 10


def test_hover_keeps_the_truth_level_and_gps_reports_at_5_hz():
    start = (30.0, -40.0, -10.0)  # NED m: 10 m up, 30 m north and 40 m west of home
    with px4_sitl(["--clock", "lockstep", "--duration-s", "3"], setup=_hovering(start)) as run:
        battery = run.sitl.endpoint.plant.battery
        peer = Px4Peer(port_of(run.sitl))
        try:
            got = serve(peer, lambda m: peer.actuators([hover_u(battery.voltage)] * 4),
                        max_sensors=10_000, alive=lambda: run.alive)
            run.wait(10.0)
        finally:
            peer.close()
    truth = of_type(got, "HIL_STATE_QUATERNION")
    assert len(truth) == 749
    lat0, lon0 = mavextra.gps_offset(HOME.lat_deg, HOME.lon_deg, start[1], start[0])
    for m in truth:
        w, x, y, z = m.attitude_quaternion
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        assert abs(roll) < math.radians(0.1) and abs(pitch) < math.radians(0.1)
        assert abs(m.alt - (HOME.alt_m + 10.0) * 1000) < 20  # mm
        assert abs(m.vz) <= 1  # cm/s
        assert m.zacc == pytest.approx(-1000, abs=5)  # mG: hovering, the thrust holds 1 g
    assert truth[-1].lat * 1e-7 == pytest.approx(lat0, abs=2e-7)
    assert truth[-1].lon * 1e-7 == pytest.approx(lon0, abs=2e-7)
    gps = of_type(got, "HIL_GPS")
    times = [m.time_usec for m in gps]
    # UTC, µs since the Unix epoch, as PX4 reads it (sensor_gps.time_utc_usec): the lockstep
    # default start 2024-01-01T00:00:00Z plus the measurement's plant time, 5 Hz from the
    # first sensor message on (4 ms, 204 ms, …, 2.804 s), each reported once, 150 ms later
    assert all(t > Y2020_US for t in times)
    assert [t - UTC0_US for t in times] == [PERIOD_US + 200_000 * k for k in range(15)]
    # each rides in the frame 152 ms of plant time after its measurement (the receiver's 150 ms
    # delay, rounded up to the 4 ms frames): the UTC is the measurement's, on the plant's clock
    lags = {_sensor_before(got, m).time_usec - (m.time_usec - UTC0_US) for m in gps}
    assert lags == {152_000}
    for m in gps:
        assert m.fix_type == 3
        assert m.lat * 1e-7 == pytest.approx(lat0, abs=2e-7)  # about 2 cm
        assert m.lon * 1e-7 == pytest.approx(lon0, abs=3e-7)
        assert abs(m.alt - (HOME.alt_m + 10.0) * 1000) < 20
        assert abs(m.vn) <= 1 and abs(m.ve) <= 1 and abs(m.vd) <= 1


def test_disconnect_pauses_and_cuts_the_motors_and_a_new_px4_carries_on():
    with px4_sitl(["--clock", "lockstep"]) as run:
        server, ep = run.sitl.server, run.sitl.endpoint
        port = port_of(run.sitl)
        first = Px4Peer(port)
        try:
            n = []

            def answer(m):
                if len(n) < 30:
                    n.append(m.time_usec)
                    first.actuators([0.1] * 4, armed=True)  # armed, idle on the ground
            got1 = serve(first, answer, max_sensors=30)
            assert ep.plant.command.armed
        finally:
            first.close()
        second = Px4Peer(port)
        try:
            got2 = serve(second, lambda m: second.actuators([0.0] * 4, armed=False),
                         max_sensors=40)
        finally:
            second.close()
    assert server.px4.connects == 2 and server.px4.disconnects == 1
    (lost_after,) = server.px4.lost_after  # the last sensor message sent to the first PX4
    t1 = [m.time_usec for m in of_type(got1, "HIL_SENSOR")]
    t2 = [m.time_usec for m in of_type(got2, "HIL_SENSOR")]
    assert max(t1) <= round(lost_after * 1e6)  # (what the first read; the rest was lost)
    # the plant did not run on while nobody was connected: the new PX4 gets the next period
    assert t2[0] == round(lost_after * 1e6) + PERIOD_US
    assert all(b - a == PERIOD_US for a, b in zip(t2, t2[1:]))
    assert not ep.plant.command.armed  # cut at the disconnect; the second PX4 never armed


def test_realtime_stream_applies_answers_as_they_arrive():
    with px4_sitl(["--clock", "realtime", "--duration-s", "0.4"]) as run:
        got = serve_disarmed(run)
    times = [m.time_usec for m in of_type(got, "HIL_SENSOR")]
    assert times and times[0] >= PERIOD_US
    assert all(b - a == PERIOD_US for a, b in zip(times, times[1:]))  # plant time, every frame
    assert run.sitl.endpoint.stats.commands_applied >= len(times) // 2
