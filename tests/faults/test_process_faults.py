"""Faults with real processes (issue 14 §3): ``kill -9`` of the plant or of the companion while
hovering, a TCP plant that goes away, a ground station that falls silent. The programs run as
children (testbed/live.py), the vehicle's truth comes from the plant's truth stream, and every
child is ended by the rig, even when a test fails. Each wait is bounded; the figures are
printed (bench/faults.py measures them), the assertions are about what happens."""

from __future__ import annotations

import time

import pytest

from testbed.live import Live

HOLD_M = 1.5


@pytest.fixture
def hover(tmp_path):
    with Live(tmp_path) as live:
        live.take_off(HOLD_M)
        yield live


def landing_speed(live, since: float) -> float:
    """The vehicle's sink rate (m/s) in the 0.3 s before it first reached the ground."""
    samples = [s for s in list(live.samples) if s.wall >= since]
    touch = next((s.wall for s in samples if s.altitude < 0.03), None)
    assert touch is not None, "it never came down"
    return max(-s.climb for s in samples if touch - 0.3 <= s.wall <= touch)


def test_kill_9_of_the_plant_is_reported_commands_stop_and_a_new_plant_is_a_new_vehicle(hover):
    live = hover
    killed = live.kill("sitl")
    lost = live.wait_until(lambda: live.first_text("Vehicle link lost", killed), 3.0)
    assert lost is not None, [t for _, t in live.texts_since(killed)]
    print(f"vehicle link lost reported {lost - killed:.2f} s after kill -9")
    time.sleep(0.5)  # a window in which nothing may be commanded
    assert not [sp for sp in list(live.setpoints) if sp[0] > lost]
    live.spawn("sitl")  # a new plant: its clock at 0, on the ground
    restarted = time.monotonic()
    new = live.wait_until(lambda: live.first_text("New vehicle", restarted), 5.0)
    assert new is not None, [t for _, t in live.texts_since(restarted)]
    live.wait_until(lambda: False, 3.0)  # 3 s of the new plant, nobody touching anything
    after = [sp for sp in list(live.setpoints) if sp[0] > restarted]
    assert after and not any(armed for _, _, armed in after)
    assert max(s.altitude for s in list(live.samples) if s.wall > restarted) < 0.05
    assert not live.armed()
    live.take_off(1.0)  # a person arms it again: it flies


def test_kill_9_of_the_companion_lands_the_vehicle_softly_and_a_new_companion_takes_over(hover):
    live = hover
    killed = live.kill("companion")
    landed = live.wait_until(lambda: (s := live.truth()) is not None and s.altitude < 0.03
                             and s.wall > killed, 15.0)
    assert landed is not None, live.truth()
    sink = landing_speed(live, killed)
    print(f"companion killed: on the ground after {landed - killed:.1f} s, "
          f"touch-down at {sink:.2f} m/s")
    assert sink < 1.0  # a free fall from 1.5 m lands at 5.3 m/s
    live.spawn("companion")  # a restarted companion takes over a vehicle on the ground
    live.take_off(1.0)


def test_a_ground_station_that_falls_silent_holds_then_lands(hover):
    live = hover
    silent = time.monotonic()
    live.gcs_alive = False
    lost = live.wait_until(lambda: live.first_text("GCS link lost", silent), 8.0)
    assert lost is not None
    print(f"GCS failsafe {lost - silent:.1f} s after the last heartbeat")
    held = [s for s in list(live.samples) if silent <= s.wall <= lost + 5.0]
    assert max(abs(s.altitude - HOLD_M) for s in held) < 0.3  # holds while it waits
    # a silent ground station is no longer sent telemetry (its peer entry lapses after 10 s):
    # what the vehicle does is read from the truth and the setpoints on the vehicle link
    disarmed = live.wait_until(lambda: live.setpoints and not live.setpoints[-1][2], 30.0)
    assert disarmed is not None, ([t for _, t in live.texts_since(silent)], live.truth())
    assert live.truth().altitude < 0.05
    print(f"landed and disarmed {disarmed - lost:.1f} s after the failsafe")
    assert landing_speed(live, lost) < 1.0


def test_a_tcp_plant_that_goes_away_is_reconnected_without_a_crash(tmp_path):
    from testbed.live import free_udp_port
    port = free_udp_port()
    live = Live(tmp_path, mitm=False)
    live._open_sockets()
    live._argv["companion"] = ["companion", "--vehicle", f"tcp:127.0.0.1:{port}",
                               "--gcs", f"udpin:127.0.0.1:{live.gcs_port}"]
    live._argv["sitl"] = ["sitl", "--link", f"tcpin:127.0.0.1:{port}", "--clock", "realtime",
                          "--quiet"]
    try:
        live.spawn("sitl")
        time.sleep(0.5)  # the plant listens before the companion connects (no retry at start)
        live.spawn("companion")
        live.start_io()
        assert live.wait_until(lambda: live.armed() is False and live.heartbeats, 10.0)
        live.kill("sitl")
        noted = live.wait_until(lambda: "closed: reconnecting" in live.log("companion"), 5.0)
        assert noted is not None, live.log("companion")
        # how much of a core it takes while it waits is a wall-clock figure: bench/, not here
        assert live.alive("companion")
        live.spawn("sitl")
        back = live.wait_until(lambda: "reconnected" in live.log("companion"), 10.0)
        assert back is not None, live.log("companion")
        assert live.alive("companion")
    finally:
        live.close()
