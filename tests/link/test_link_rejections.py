"""What the links refused is reported: at once the first time, then summed, and in a summary."""

from mavhil.link import Codec, Rejections, Signing, key_from_passphrase
from mavhil.refusals import Refusals

KEY = key_from_passphrase("rejections")


def arm(codec):
    return codec.encode(codec.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))


def test_refusals_are_reported_first_at_once_then_summed_per_period():
    vehicle, gcs = Codec(1, 1, Signing(KEY)), Codec(1, 1, Signing(KEY))
    report = Rejections([("vehicle", vehicle.stats), ("gcs", gcs.stats)], period_s=10.0)
    intruder = Codec(255, 190)
    assert report.poll(0.0) == []
    gcs.decode(arm(intruder))
    assert report.poll(0.5) == ["gcs: unsigned COMMAND_LONG refused"]
    gcs.decode(arm(intruder) * 3)
    assert report.poll(1.0) == []  # within the period: summed
    gcs.decode(arm(intruder))
    assert report.poll(10.6) == ["gcs: unsigned COMMAND_LONG refused (3 more)"]
    assert report.poll(11.0) == []  # nothing new
    assert report.total == 5
    assert report.summary() == "gcs: unsigned COMMAND_LONG 5"


def test_each_link_and_reason_is_reported_on_its_own():
    vehicle, gcs = Codec(1, 191, Signing(KEY)), Codec(1, 1, Signing(KEY))
    report = Rejections([("vehicle", vehicle.stats), ("gcs", gcs.stats)])
    signed = Codec(255, 190, Signing(KEY))
    pkt = arm(signed)
    gcs.decode(pkt + pkt)  # the second is a replay
    vehicle.decode(arm(Codec(1, 1)))
    assert report.poll(0.0) == ["vehicle: unsigned COMMAND_LONG refused",
                                "gcs: replay refused"]
    assert report.summary() == "vehicle: unsigned COMMAND_LONG 1; gcs: replay 1"


def test_nothing_refused_is_an_empty_summary():
    report = Rejections([("gcs", Codec(1, 1).stats)])
    assert report.poll(0.0) == [] and report.summary() == "" and report.total == 0


def test_refusals_count_several_at_once():
    r = Refusals(period_s=1.0)
    assert r.refuse("x", 0.0, n=3) == "x (2 more)"
    assert r.refuse("x", 0.5, n=2) is None
    assert r.refuse("x", 1.5) == "x (2 more)"
    assert r.counts["x"] == 6
