"""Sensors with rates of their own reach the companion sample for sample: a 5 Hz GPS is neither
lost to a 5 Hz stream clock running at another phase nor sent twice."""

import numpy as np
import pytest

from sitl.sensors import SensorConfig, SensorSuite
from peer_codec import PeerCodec
from sitl_link_peer import lockstep_frame, pure_endpoint


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_gps_fix_and_range_sample_arrives_once(seed):
    ep = pure_endpoint(seed=seed)
    suite = SensorSuite(ep.airframe, SensorConfig(), np.random.default_rng(seed), ep.plant.dt)
    ep.plant.sensors = suite
    produced = {"GPS_RAW_INT": [], "DISTANCE_SENSOR": []}
    original = suite.sample

    def sample(truth):
        frame = original(truth)
        if frame.gps is not None:
            produced["GPS_RAW_INT"].append(round(frame.gps.t * 1e6))
        if frame.range is not None:
            produced["DISTANCE_SENSOR"].append(round(frame.range.t * 1e3))
        return frame

    suite.sample = sample
    peer = PeerCodec()
    got = []
    for _ in range(150):  # 3 s of frames
        got.extend(lockstep_frame(ep, peer))
    gps = [m.time_usec for m in got if m.get_type() == "GPS_RAW_INT"]
    rng = [m.time_boot_ms for m in got if m.get_type() == "DISTANCE_SENSOR"]
    assert len(produced["GPS_RAW_INT"]) >= 13
    assert gps == produced["GPS_RAW_INT"]
    assert rng == produced["DISTANCE_SENSOR"]
