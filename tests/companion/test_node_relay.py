"""What the ground station is told about the radio and the altitude target
(companion/ground/relay.py): the vehicle's RADIO_STATUS passed on with the vehicle link's loss,
and POSITION_TARGET_LOCAL_NED with the altitude the stack holds."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from pymavlink import mavutil

from companion.ground.relay import Z_ONLY, Relay
from mavhil.contract import RADIO_LOSS
from mavhil.link import mavlink2
from node_rig import NodeRig

ML = mavutil.mavlink


@pytest.fixture
def rig():
    r = NodeRig()
    yield r
    r.close()


def of(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


def test_radio_status_is_passed_on_with_the_vehicle_links_loss(rig):
    rig.frames(110)  # 2.2 s: the plant's 1 Hz RADIO_STATUS twice
    radio = of(rig.gcs_msgs, "RADIO_STATUS")
    assert len(radio) >= 2
    assert (radio[-1].rssi, radio[-1].remrssi, radio[-1].noise) == (180, 180, 40)  # clean
    loss = [m for m in of(rig.gcs_msgs, "NAMED_VALUE_FLOAT") if m.name == RADIO_LOSS]
    assert loss and loss[-1].value == 0.0


def test_the_altitude_held_goes_out_as_a_position_target(rig):
    rig.converge()
    ack = rig.command(ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 2.0)
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    rig.frames(60)
    targets = of(rig.gcs_msgs, "POSITION_TARGET_LOCAL_NED")
    assert targets and targets[-1].z == pytest.approx(-2.0)
    assert targets[-1].type_mask == Z_ONLY and targets[-1].coordinate_frame == 1  # LOCAL_NED


class _Side:
    def __init__(self):
        self.sent = []
        self.link = SimpleNamespace(mav=mavlink2.MAVLink(None), send_many=self.sent.extend,
                                    send=self.sent.append)


def test_radio_loss_is_the_share_of_packets_lost_since_the_last_report():
    side = _Side()
    relay = Relay(side)
    status = side.link.mav.radio_status_encode(150, 160, 90, 40, 40, 3, 0)
    senders = {"plant": SimpleNamespace(lost=0, received=100)}
    stats = SimpleNamespace(senders=senders)
    relay.radio(status, stats, 1000)
    assert [m.get_type() for m in side.sent] == ["RADIO_STATUS"]  # no interval yet
    senders["plant"] = SimpleNamespace(lost=10, received=140)  # 10 of 50 lost
    relay.radio(status, stats, 2000)
    loss = side.sent[-1]
    assert loss.get_type() == "NAMED_VALUE_FLOAT" and loss.value == pytest.approx(20.0)
    assert side.sent[-2].rssi == 150 and side.sent[-2].rxerrors == 3


def test_no_position_target_while_the_pilot_flies_the_thrust():
    side = _Side()
    relay = Relay(side)
    relay.targets(7, SimpleNamespace(altitude_target=None), 1.0)
    relay.targets(6, SimpleNamespace(altitude_target=1.0), 1.0)  # not its frame
    assert side.sent == []
    relay.targets(17, SimpleNamespace(altitude_target=1.5), 1.0)
    assert side.sent[-1].z == pytest.approx(-1.5)
