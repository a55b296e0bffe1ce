"""The UDP lockstep flight with the companion in a child process, overlapped with the plant
(testbed/pipeline.py): the same flight as in-process, with the plant running ahead."""

from __future__ import annotations

import tomllib

from scenario_text import airborne
from testbed import run as run_mod
from testbed.pipeline import Gate, PipelinedServer
from testbed.run import run_scenario
from testbed.scenario import parse_scenario

TILT = """
[[timeline]]
t = 0.5
action = "pilot"
x = 0.3
"""


def hover(link: str):
    text = airborne(duration=1.2, seed=3, link=link, altitude=2.0, pilot=(0, 0, 0.5, 0),
                    extra=TILT)
    return parse_scenario(tomllib.loads(text), "hover.toml")


class FakeTransport:
    def __init__(self, chunks):
        self.chunks = list(chunks)
        self.sent = []
        self.kind = "udpout"

    def read(self):
        out, self.chunks = self.chunks, []
        return out

    def write(self, buf):
        self.sent.append(buf)
        return len(self.sent) != 2  # the second write "fails" (no peer yet)

    def fileno(self):
        return -1


def test_a_gate_releases_only_what_it_is_told_and_counts_what_went_out():
    inner = FakeTransport([b"a", b"b", b"c"])
    gate = Gate(inner)
    gate.fill(2, deadline=0.0)  # all three are there at once: no wait
    assert gate.received == 3 and gate.read() == []
    gate.allow(2)
    assert gate.read() == [b"a", b"b"] and gate.read() == []
    gate.allow(3)
    assert gate.read() == [b"c"]
    for buf in (b"x", b"y", b"z"):
        gate.write(buf)
    assert gate.written == 2  # the failed write is not counted
    assert gate.kind == "udpout"  # the rest is the wrapped transport's


def _same_flight(sc):
    a = run_scenario(sc, in_process=True)
    b = run_scenario(sc)
    assert b.transport == "udp" and b.lockstep_timeouts == 0
    assert a.log.q_wb == b.log.q_wb and a.log.p_w == b.log.p_w and a.log.motors == b.log.motors
    assert a.latencies == b.latencies and a.log.texts == b.log.texts
    return b


def test_without_down_link_latency_nothing_overlaps_and_the_flight_is_the_same():
    _same_flight(hover("latency_ms = 0"))


def _spy_on(monkeypatch, method: str, watch) -> None:
    """The next flights' pipelined server calls ``watch(server, *args)`` before ``method``."""
    real = getattr(PipelinedServer, method)

    def spied(self, *args):
        watch(self, *args)
        return real(self, *args)
    monkeypatch.setattr(run_mod, "PipelinedServer", type("Spy", (PipelinedServer,),
                                                         {method: spied}))


def test_with_down_link_latency_the_plant_runs_ahead_of_the_companion(monkeypatch):
    lead = []  # per collected group: how far the plant had run past its read point [s]

    _spy_on(monkeypatch, "_collect", lambda server, group: lead.append(server.endpoint.t - group.t))
    _same_flight(hover("[link.up]\nlatency_ms = 10\n[link.down]\nlatency_ms = 30\njitter_ms = 5"))
    assert len(lead) > 50
    assert max(lead) < 0.030  # never up to the earliest time the setpoint could be due
    # each setpoint taken at the last physics step before the 30 ms down-link latency ran
    # out, but the last, taken when the flight ended
    assert sum(abs(x - 0.029) < 1e-9 for x in lead) == len(lead) - 1


def test_frame_deliveries_are_told_to_the_companion_a_frame_ahead(monkeypatch):
    ahead = []

    _spy_on(monkeypatch, "_issue_for", lambda server, t, _: ahead.append((server.endpoint.t, t)))
    _same_flight(hover("latency_ms = 20\njitter_ms = 3"))
    assert len(ahead) >= 55  # every frame's delivery but the first's
    assert all(0.0 < t - now <= 0.0231 for now, t in ahead)  # told 20-23 ms ahead


def test_duplicates_frames_without_imu_and_corruption_fly_the_same_as_in_process(monkeypatch):
    # duplicated copies and (at 19200 baud) frames that carry no IMU are told ahead too;
    # a corrupting up link is not (whether a copy still carries its IMU needs decoding)
    import dataclasses
    build = run_mod.build_plant

    def duplicating(sc, codec):
        rig = build(sc, codec)
        up = rig.radio.up
        up.config = dataclasses.replace(up.config, duplicate=0.2)
        return rig
    monkeypatch.setattr(run_mod, "build_plant", duplicating)
    b = _same_flight(hover("latency_ms = 15\nbaud = 19200"))
    assert b.up_lost == 0 and b.latencies
    monkeypatch.setattr(run_mod, "build_plant", build)
    _same_flight(hover("latency_ms = 15\n[link.up]\ncorrupt = 0.002"))


def test_a_spawned_companion_child_flies_the_same(monkeypatch):
    # with other threads about, forking is unsafe: the child is spawned (imports its own)
    import threading
    monkeypatch.setattr(threading, "active_count", lambda: 2)
    _same_flight(hover("latency_ms = 20"))
