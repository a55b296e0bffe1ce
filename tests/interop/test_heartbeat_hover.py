"""Issue 13's acceptance: "A heartbeat-only GCS at exactly 1 Hz, then MAVProxy's own, 60 s of
hover each: zero failsafe trips, altitude held within 0.2 m".

60 s of real time, twice, is more than the interop tests' whole budget in CI, so:

- **the heartbeat-only ground station, 60 s, in lockstep** (here): heartbeat-hover.toml
  flown by the scripted flight runner over UDP, the companion (the node ``mavhil companion``
  builds, companion/assembly.py) in its own process, driven frame by frame; its clock is plant
  time, so its failsafe timers see exactly the 1 Hz the ground station sends and the 70 s
  flight takes a few seconds. The ground station is a stock one (``gcs.sticks = false``: no
  MANUAL_CONTROL ever, HEARTBEAT and commands only) whose heartbeat intervals are 1 s plus a
  seeded draw from U(0, 50 ms), sent at the frame they fall due (20 ms frames) — never early,
  as MAVProxy's re-armed 1 Hz event; the test checks that the jitter was there;
- **MAVProxy's own heartbeat, in real time, shorter** (test_mavproxy.py, ``HOVER_S``): the
  same checks over the real client's 1 Hz, where a host's scheduling adds what it adds.

Altitude "held within 0.2 m": the hover segment's ``altitude.max_error_m`` against the
take-off altitude (testbed/score.py), from the plant's truth.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from interop_rig import read_tlog
from testbed.run import run_scenario
from testbed.scenario import load_scenario
from testbed.score import score

pytestmark = pytest.mark.interop

SCENARIO = Path(__file__).with_name("heartbeat-hover.toml")


def failsafe_texts(texts) -> list[tuple[float, str]]:
    return [(t, text) for t, _, text in texts if re.search(r"GCS.*lost|failsafe", text, re.I)]


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tlogs = tmp_path_factory.mktemp("heartbeat-hover")
    sc = load_scenario(SCENARIO)
    result = run_scenario(sc, tlog_dir=str(tlogs))
    sent, _ = read_tlog(tlogs / f"{sc.name}.gcs.tlog")
    kinds = {m.get_type() for _, m in sent if m.get_srcSystem() == 255}
    return sc, result, score(result), kinds


def test_the_ground_station_is_heartbeat_only_at_1_hz_with_jitter(flight):
    """Not vacuous: no MANUAL_CONTROL, a heartbeat at least a second apart, some late."""
    sc, result, _, kinds = flight
    assert "MANUAL_CONTROL" not in kinds, kinds
    assert kinds <= {"HEARTBEAT", "COMMAND_LONG"}, kinds
    dt = np.diff(result.log.heartbeats)
    assert len(dt) >= 0.9 * sc.duration_s, len(dt)
    assert dt.min() >= 1.0 - 1e-9, dt.min()
    assert 1.02 <= dt.max() <= 1.07, dt.max()  # 50 ms of jitter, on 20 ms frames
    assert (dt > 1.0 + 1e-9).mean() > 0.3


def test_heartbeat_only_gcs_trips_no_failsafe_in_60_s(flight):
    _, result, _, _ = flight
    trips = failsafe_texts(result.log.texts)
    assert not trips, (f"{len(trips)} failsafe texts, the first {trips[:4]}; heartbeat "
                       f"intervals {np.diff(result.log.heartbeats).max():.2f} s at most, "
                       f"against FS_GCS_TMO_S")


def test_heartbeat_only_gcs_hover_holds_the_altitude(flight):
    _, result, report, _ = flight
    hover = report["segments"]["hover"]["altitude"]
    failed = [c for c in report["criteria"] if not c["passed"]]
    modes = [(round(t, 2), m) for t, m in result.log.modes]
    assert not failed, (f"{failed}; hover altitude max error {hover['max_error_m']:.2f} m, "
                        f"final altitude {report['flight']['final_altitude_m']:.2f} m; modes "
                        f"(t, custom_mode) {modes}; plant events {result.plant_events}; "
                        f"texts {result.log.texts[:8]}")
