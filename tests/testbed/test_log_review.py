"""``mavhil log``: a flight reviewed from a tlog (testbed/review.py, testbed/log_cli.py), on a
tlog written here message by message, as the programs write theirs."""

from __future__ import annotations

import json
import math
import struct

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)
import pytest
from cli_run import mavhil as run_mavhil
from pymavlink.dialects.v20 import common as mavlink

from mavhil.contract import CUSTOM_MODE, Mode
from testbed.log_cli import read_tlog
from testbed.review import review, summary_text

ALT_HOLD, ATTITUDE = CUSTOM_MODE[Mode.ALT_HOLD], CUSTOM_MODE[Mode.ATTITUDE]


class TlogWriter:
    """Writes a tlog: each packet after its big-endian µs timestamp."""

    def __init__(self, path, sysid=1, compid=1, wall_scale=1.0):
        self.f = open(path, "wb")
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.t0 = 1_700_000_000.0
        self.wall_scale = wall_scale  # wall s per flight s: 1 in real time, less in lockstep

    def put(self, t: float, name: str, *args) -> None:
        msg = getattr(self.mav, name + "_encode")(*args)
        wall = self.t0 + self.wall_scale * t
        self.f.write(struct.pack(">Q", int(wall * 1e6)) + msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def skip(self, n: int) -> None:
        self.mav.seq = (self.mav.seq + n) % 256  # n packets the link lost

    def close(self) -> None:
        self.f.close()


def beat(w, t, armed, mode):
    w.put(t, "heartbeat", 2, 12, 1 | (128 if armed else 0), mode, 4)


def flight_tlog(path, wall_scale=1.0):
    """Disarmed, take-off in ALT_HOLD to 2 m tilting 10°, ATTITUDE, a GCS failsafe, a 5 m/s
    fall, disarmed; two packets lost; the companion's loop latency 40–48 ms."""
    w = TlogWriter(path, wall_scale=wall_scale)
    beat(w, 0.0, False, ALT_HOLD)
    t = 0.0
    for k in range(200):  # 20 s at 10 Hz
        t = 1.0 + 0.1 * k
        if k == 10:
            beat(w, t, True, ALT_HOLD)
        if k == 100:
            beat(w, t, True, ATTITUDE)
        if k == 120:
            w.put(t, "statustext", 2, b"GCS link lost: level, hold altitude")
        if k == 150:
            w.skip(2)
        alt = 0.0 if k < 20 else min(2.0, 0.1 * (k - 20)) if k < 140 else max(0.0, 2.0 - 0.52 * (k - 140))
        climb = 0.0 if k < 20 else (1.0 if alt < 2.0 and k < 140 else -5.2 if 0 < alt else 0.0)
        w.put(t, "local_position_ned", int(t * 1000), 0.1 * k, 0.0, -alt, 0, 0, -climb)
        tilt = math.radians(10.0) if 40 <= k < 60 else 0.0
        w.put(t, "attitude", int(t * 1000), tilt, 0.0, 0.0, 0, 0, 0)
        w.put(t, "named_value_float", int(t * 1000), b"lat_ms", 40.0 + (k % 9))
        if k == 160:
            beat(w, t, False, ATTITUDE)
    w.close()


def test_a_flight_reviewed(tmp_path):
    path = tmp_path / "console.tlog"
    flight_tlog(path)
    r = review(read_tlog(path))
    assert r.link == "gcs" and r.duration_s == pytest.approx(20.9, abs=0.01)
    assert [(c["armed"], c["mode"]) for c in r.changes] == [
        (False, "ALT_HOLD"), (True, "ALT_HOLD"), (True, "ATTITUDE"), (False, "ATTITUDE")]
    assert r.arms == [pytest.approx(2.0)] and r.disarms == [pytest.approx(17.0)]
    assert r.mode_time_s["ALT_HOLD"] == pytest.approx(9.0)
    assert r.mode_time_s["ATTITUDE"] == pytest.approx(6.0)
    assert [e["kind"] for e in r.events] == ["takeoff", "crash"]
    assert r.crashes[0]["speed"] == pytest.approx(5.2)
    assert r.max_tilt_deg == pytest.approx(10.0, abs=1e-3)
    assert r.failsafes[0]["text"] == "GCS link lost: level, hold altitude"
    assert r.senders["1/1"]["lost"] == 2
    assert r.latency_ms == {"p50": 44.0, "p99": 48.0, "max": 48.0}
    text = summary_text(r, "console.tlog")
    for line in ("console.tlog: gcs link, 20.9 s", "ARMED    ALT_HOLD", "CRASH: touchdown at 5.2",
                 "crashes 1; max tilt airborne 10.0°", "median 44.0 ms",
                 "GCS link lost: level, hold altitude", "2 lost"):
        assert line in text, line


def test_a_lockstep_flight_is_reviewed_on_the_vehicles_clock(tmp_path):
    """The same flight flown 17× faster than real time (a lockstep flight's tlog: the wall
    clock stamps 20.9 s of flight over 1.2 s): times, rates and speeds are the flight's."""
    path = tmp_path / "lockstep.tlog"
    flight_tlog(path, wall_scale=1 / 17)
    r = review(read_tlog(path))
    # the lone heartbeat before the first timed message is placed by the wall clock (1/17 s
    # before it, not 1 s), everything after it on the vehicle's
    off = 1.0 - 1 / 17
    assert r.duration_s == pytest.approx(20.9 - off, abs=0.01)
    assert r.arms == [pytest.approx(2.0 - off, abs=0.1)]
    assert r.disarms == [pytest.approx(17.0 - off, abs=0.1)]
    assert r.crashes[0]["speed"] == pytest.approx(5.2)  # not 17 × 5.2
    assert [e["kind"] for e in r.events] == ["takeoff", "crash"]


def test_mavhil_log_prints_plots_and_speaks_json(tmp_path):
    a, b = tmp_path / "console.tlog", tmp_path / "companion.gcs.tlog"
    flight_tlog(a)
    flight_tlog(b)
    png = tmp_path / "review.png"
    r = run_mavhil("log", str(a), str(b), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert "console.tlog: gcs link" in r.stdout and "companion.gcs.tlog: gcs link" in r.stdout
    for name in ("review-console.png", "review-companion.gcs.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_mavhil("log", str(a), "--json")
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["crashes"] == 1 and got["file"] == str(a) and "series" not in got


def test_a_file_that_is_not_a_tlog_is_refused(tmp_path):
    junk = tmp_path / "notes.txt"
    junk.write_text("hello\n" * 50)
    r = run_mavhil("log", str(junk))
    assert r.returncode == 2
    assert r.stderr.strip() == f"mavhil log: {junk}: tlog: no MAVLink messages in it (not a tlog?)"
    r = run_mavhil("log", str(tmp_path / "missing.tlog"))
    assert r.returncode == 2 and "no such tlog" in r.stderr


def range_flight(path, descent_mps: float) -> None:
    """The plant's tlog of a flight read by DISTANCE_SENSOR (20 cm to 3 m, out of range below:
    max + 1 cm), readings 40 and 60 ms apart with 2 cm of noise (seeded): on the ground 1 s,
    up at 1 m/s to 2.5 m, held, down at ``descent_mps`` to the ground."""
    import random

    rng = random.Random(7)
    w = TlogWriter(path)
    w.put(0.0, "heartbeat", 2, 12, 128, 0, 4)
    t = 0.0
    for k in range(300):
        t += 0.04 if k % 2 else 0.06
        h = min(max(0.0, t - 1.0), 2.5, max(0.0, 2.5 - descent_mps * (t - 5.0)))
        cm = round((h + rng.gauss(0.0, 0.02)) * 100) if h >= 0.2 else 301
        w.put(t, "distance_sensor", int(t * 1000), 20, 300, cm, 0, 0, 25, 0)
    w.close()


@pytest.mark.parametrize("descent,kind", [(0.5, "landing"), (1.5, "landing"), (6.0, "crash")])
def test_a_touchdown_read_by_the_range_finder(tmp_path, descent, kind):
    """The plant's tlog: the step from the last in-range 0.2-0.3 m to the ground in one report,
    and the difference of two noisy readings 40 ms apart, read a 0.5 m/s landing as a 3 m/s
    touchdown (a crash the plant never had)."""
    path = tmp_path / "sitl.tlog"
    range_flight(path, descent)
    r = review(read_tlog(path))
    assert [e["kind"] for e in r.events] == ["takeoff", kind]
    assert r.events[-1]["speed"] == pytest.approx(descent, abs=0.4 if kind == "landing" else 1.5)


def test_the_companions_standard_modes_messages_are_read_not_lost(tmp_path):
    """The companion sends CURRENT_MODE (the development dialect every link speaks): read in
    common, each was a packet from 0/0 and a gap in the vehicle's sequence (a session's
    console.tlog: 63 packets from 0/0, 0.66 % loss of a clean link)."""
    from pymavlink.dialects.v20 import development

    path = tmp_path / "console.tlog"
    w = TlogWriter(path)
    w.mav = development.MAVLink(None, srcSystem=1, srcComponent=1)
    for k in range(20):
        beat(w, 0.1 * k, False, ALT_HOLD)
        w.put(0.1 * k + 0.05, "current_mode", 0, ALT_HOLD, ALT_HOLD)
    w.close()
    r = review(read_tlog(path))
    assert list(r.senders) == ["1/1"]
    assert r.senders["1/1"]["packets"] == 40 and r.senders["1/1"]["lost"] == 0


def test_a_long_text_is_reviewed_whole_not_its_first_chunk(tmp_path):
    """The companion sends a text over 50 characters as chunks (MAVLink 2 id, chunk_seq):
    ``mavhil log`` listed "RAW_RPM refused: motor 1 reads stopped while comma" and dropped
    "nded". The chunks are put back together as the console does."""
    path = tmp_path / "console.tlog"
    w = TlogWriter(path)
    beat(w, 0.0, True, ALT_HOLD)
    w.put(0.5, "statustext", 4, b"RAW_RPM refused: motor 1 reads stopped while comma", 7, 0)
    w.put(0.5, "statustext", 4, b"nded", 7, 1)
    w.put(1.0, "statustext", 6, b"Mode ALT_HOLD", 0, 0)
    w.close()
    r = review(read_tlog(path))
    assert [e["text"] for e in r.texts] == ["RAW_RPM refused: motor 1 reads stopped while "
                                            "commanded", "Mode ALT_HOLD"]
    assert r.refusals[0]["text"].endswith("while commanded")
