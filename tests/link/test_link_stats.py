"""Sequence accounting and rate meters."""

import pytest

from mavhil.link import RateMeter, SenderStats
from mavhil.link.stats import REORDER_WINDOW


def test_sequence_wrap_is_not_loss():
    s = SenderStats()
    for i in range(600):
        s.on_seq(i & 0xFF)
    assert (s.received, s.lost, s.reordered) == (600, 0, 0)


def test_gap_across_wrap_counts_missing_packets():
    s = SenderStats()
    for seq in (250, 251, 252, 3, 4):        # 253, 254, 255, 0, 1, 2 missing
        s.on_seq(seq)
    assert s.lost == 6 and s.received == 5
    assert s.loss_fraction == pytest.approx(6 / 11)


def test_duplicates_and_late_packets_are_not_loss():
    s = SenderStats()
    for seq in (10, 11, 11, 13, 12, 14):
        s.on_seq(seq)
    assert s.lost == 1 and s.reordered == 2   # 12 looked lost when 13 came, then arrived late


def test_long_outage_counts_as_loss_not_reordering():
    s = SenderStats()
    s.on_seq(0)
    s.on_seq(256 - REORDER_WINDOW - 1)        # just outside the reorder window behind
    assert s.lost == 256 - REORDER_WINDOW - 2 and s.reordered == 0


def test_rate_meter_exact_for_regular_stream():
    r = RateMeter(window_s=1.0)
    for k in range(500):
        r.add(k * 0.01)
    assert r.rate(499 * 0.01) == pytest.approx(100.0)
    assert r.rate(499 * 0.01 + 0.005) == pytest.approx(100.0, rel=0.01)
    assert r.rate(10.0) == 0.0
    assert len(r.times) == 0 and r.count == 500
