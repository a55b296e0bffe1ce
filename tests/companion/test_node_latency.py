"""The node's loop latency (companion/latency.py wired into companion/node.py), over real UDP
with the plant endpoint in lockstep (tests/companion/node_rig.py): which source it flies with,
what the ground station is told (NAMED_VALUE_FLOAT lat_ms, NAMED_VALUE_INT lat_src), LAT_FIXED,
and the warning when nothing tells it."""

from __future__ import annotations

import pytest
from pymavlink import mavutil

from companion.latency import WARNING
from mavhil.contract import LATENCY_SOURCES
from node_rig import NodeRig

ML = mavutil.mavlink


def _told(rig) -> list[tuple[float, str]]:
    """(lat_ms, source) pairs the GCS received, in order."""
    out, ms = [], None
    for m in rig.gcs_msgs:
        if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "lat_ms":
            ms = m.value
        elif m.get_type() == "NAMED_VALUE_INT" and m.name == "lat_src":
            out.append((ms, LATENCY_SOURCES[m.value]))
    return out


def _timesyncs(rig) -> int:
    return rig.node.latency.link.timesync.requests_sent


@pytest.mark.parametrize("latency_ms", [20.0, 60.0])
def test_without_the_plants_report_the_node_measures_the_loop(latency_ms):
    with NodeRig(latency_s=latency_ms * 1e-3, report_latency=False) as rig:
        rig.frames(120)
        loop = 2 * latency_ms * 1e-3
        current = rig.node.latency.current
        assert current.source == "link"
        assert current.value == pytest.approx(loop, abs=1e-6)
        assert rig.ep.stats.latencies[-1] == pytest.approx(loop, abs=1e-9)  # the truth
        assert rig.node.stack.latency == current.value
        assert _timesyncs(rig) == 3  # one a second (2.4 s), with the setpoints
        told = _told(rig)
        assert told[-1][1] == "link" and told[-1][0] == pytest.approx(loop * 1e3, abs=1e-3)


def test_with_the_plants_report_it_is_used_and_no_timesync_goes():
    with NodeRig() as rig:
        rig.frames(150)
        assert rig.node.latency.current.source == "plant"
        assert rig.node.stack.latency == pytest.approx(0.04, abs=1e-6)
        assert _told(rig)[-1] == (pytest.approx(40.0, abs=1e-3), "plant")
        assert _timesyncs(rig) == 1  # the first setpoint's, before any report


def test_lat_fixed_wins_and_is_refused_outside_a_second():
    with NodeRig(report_latency=False) as rig:
        rig.frames(30)
        rig.gcs.mav.param_set_send(1, 1, b"LAT_FIXED", 0.07, ML.MAV_PARAM_TYPE_REAL32)
        rig.frames(30)
        assert rig.node.latency.current.source == "param"
        assert rig.node.stack.latency == pytest.approx(0.07)
        assert _told(rig)[-1] == (pytest.approx(70.0, abs=1e-3), "param")
        mark = len(rig.gcs_msgs)
        rig.gcs.mav.param_set_send(1, 1, b"LAT_FIXED", 40.0, ML.MAV_PARAM_TYPE_REAL32)  # ms?
        rig.poll_node()
        assert any(t.startswith("PARAM_SET LAT_FIXED: outside") for t in rig.texts(mark))
        rig.gcs.mav.param_set_send(1, 1, b"LAT_FIXED", 0.0, ML.MAV_PARAM_TYPE_REAL32)
        rig.frames(60)
        assert rig.node.latency.current.source == "link"
        assert rig.node.stack.latency == pytest.approx(0.04, abs=1e-6)


class _Deaf:
    """A vehicle's TIMESYNC that never answers."""

    def handle(self, msg, now_ns):
        return None


def test_armed_with_no_source_the_node_warns_once():
    with NodeRig(report_latency=False) as rig:
        rig.ep.timesync = _Deaf()
        rig.converge()
        ack = rig.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == ML.MAV_RESULT_ACCEPTED
        mark = len(rig.gcs_msgs)
        rig.frames(200)  # 4 s armed on the ground
        assert rig.node.latency.current.source == "none"
        assert rig.texts(mark).count(WARNING) == 1
        assert rig.node.stack.latency == 0.0  # the delay compensation has no horizon
