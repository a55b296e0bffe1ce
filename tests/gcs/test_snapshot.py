"""Snapshots of the main screen with a scripted telemetry feed and a frozen clock, at the
terminal sizes pilots use (80 × 24, the smallest supported, 120 × 36, 160 × 48), and at each the
essentials checked by region: the banner, attitude, altitude, battery, link state and the
E-STOP key are on screen, inside it, not covered."""

from __future__ import annotations

import math

import pytest

from gcs_helpers import Feed, ManualClock

from gcs.app import GcsApp
from gcs.pilot import PilotInput
from gcs.telemetry import LinkReport, TelemetryModel
from mavhil.geometry import euler_to_quat


RATES = {"ATTITUDE": 50.0, "ATTITUDE_TARGET": 50.0, "LOCAL_POSITION_NED": 50.0, "HEARTBEAT": 1.0,
         "SYS_STATUS": 1.0, "SERVO_OUTPUT_RAW": 1.0, "NAMED_VALUE_FLOAT": 1.0}


def scripted_app() -> GcsApp:
    clock = ManualClock(20.0)
    tm = TelemetryModel()
    f = Feed()
    for i in range(750):  # 15 s at 50 Hz of a vehicle rocking about a 2 m hover
        t = 5.0 + i * 0.02
        tr, tp = 0.15 * math.sin(0.8 * t), 0.08 * math.cos(0.5 * t)
        tm.update(f.make("attitude_target", 0, 0, euler_to_quat(tr, tp, 0.6), 0, 0, 0, 0.55), t)
        tm.update(f.make("attitude", 0, tr * 0.9, tp * 0.9, 0.6, 0, 0, 0), t)
        tm.update(f.make("local_position_ned", 0, 0, 0, -2.0 - 0.2 * math.sin(0.3 * t), 0, 0,
                         0.06 * math.cos(0.3 * t)), t)
        if i % 50 == 0:
            tm.update(f.make("heartbeat", 2, 12, 128 | 1, 2, 4), t)
            tm.update(f.make("sys_status", 0, 0, 0, 0, 15800, 1420, 81, 0, 0, 0, 0, 0, 0), t)
            tm.update(f.make("servo_output_raw", 0, 0, 1540, 1580, 1520, 1560, 0, 0, 0, 0), t)
            tm.update(f.make("named_value_float", 0, b"loop_ms", 3.4), t)
            tm.update(f.make("named_value_float", 0, b"lat_ms", 41.0), t)  # the companion's
            tm.update(f.make("named_value_int", 0, b"lat_src", 3), t)  # loop latency, measured
        if i % 10 == 0:  # the link layer's 5 Hz reports: 1 packet in 100 lost, 4.2 ms RTT
            n = 3 * i + 5 * (i // 50)
            tm.update_link(LinkReport(packets_in=n, bytes_in=41 * n, received=n, lost=n // 100,
                                      rx_rates=RATES, rtt_s=0.0042, rtt_min_s=0.0038), t)
    tm.update(f.make("statustext", 6, b"companion: estimator ok"), 19.95)
    tm.update(f.make("command_ack", 400, 0), 19.96)
    tm.update(f.make("statustext", 4, b"battery 81 %"), 19.97)
    pilot = PilotInput()
    pilot.x, pilot.y, pilot.z, pilot.r = 0.3, -0.2, 0.5, 0.4
    pilot.step(clock())
    return GcsApp(telemetry=tm, pilot=pilot, clock=clock)


SIZES = [(80, 24), (120, 36), (160, 48)]


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_main_screen_snapshot(snap_compare, size):
    assert snap_compare(scripted_app(), terminal_size=size)


@pytest.mark.parametrize("size", SIZES + [(120, 40), (100, 30), (90, 26)],
                         ids=lambda s: f"{s[0]}x{s[1]}")
async def test_the_essentials_are_visible(size):
    app = scripted_app()
    async with app.run_test(size=size) as pilot:
        for _ in range(30):
            app.tick()
        await pilot.pause()
        screen = app.screen
        width, height = size
        for wid in ("#state", "#attitude", "#link", "#keys", "#pad", "#log"):
            region = screen.query_one(wid).region
            assert region.width > 0 and region.height > 0, wid
            assert region.right <= width and region.bottom <= height, wid
        lines = [s.text for s in screen._compositor.render_strips()]
        text = "\n".join(lines)
        for needed in ("A R M E D", "ALT_HOLD", "roll", "ALT ", "BATT", "81 %", "GCS OK",
                       "radio", "SPACE E-STOP", "messages"):
            assert needed in text, needed
        assert lines[-1].startswith(" SPACE E-STOP")
        assert app.draw_errors == 0
