"""companion/vehicle_time.py: which sample times are flown, dropped, refused or a new vehicle."""

from __future__ import annotations

import pytest

from companion.vehicle_time import AHEAD, BACK, FIRST, NEW, NEXT, STALE, VehicleTime


def run(times_walls) -> list[str]:
    vt = VehicleTime()
    return [vt.judge(t, w) for t, w in times_walls]


def test_frames_at_50_hz_are_next_and_a_duplicate_stale():
    assert run([(0.0, 100.0), (0.02, 100.02), (0.04, 100.04), (0.04, 100.05)]) == \
        [FIRST, NEXT, NEXT, STALE]


def test_a_frame_an_hour_ahead_is_refused_and_the_clock_kept():
    vt = VehicleTime()
    vt.judge(10.0, 100.0)
    assert vt.judge(3610.0, 100.02) == AHEAD and vt.t == 10.0
    assert vt.judge(10.04, 100.04) == NEXT


def test_a_radio_outage_moves_both_clocks_alike():
    assert run([(10.0, 100.0), (11.5, 101.5)]) == [FIRST, NEXT]


def test_a_long_gone_vehicle_is_new_whatever_its_clock_says():
    assert run([(10.0, 100.0), (13.0, 103.5)]) == [FIRST, NEW]  # silent 3.5 s of wall


def test_a_restarted_vehicle_is_new_once_its_clock_runs_on_for_three_frames():
    frames = [(10.0, 100.0), (0.0, 100.5), (0.02, 100.52), (0.04, 100.54), (0.06, 100.56)]
    assert run(frames) == [FIRST, BACK, BACK, NEW, NEXT]


def test_one_frame_stamped_in_the_past_among_good_ones_is_dropped_and_changes_nothing():
    vt = VehicleTime()
    good = [(10.0 + 0.02 * i, 100.0 + 0.02 * i) for i in range(10)]
    verdicts = []
    for i, (t, w) in enumerate(good):
        verdicts.append(vt.judge(t, w))
        if i % 2:  # every other frame, a stamp from the distant past between two good ones
            verdicts.append(vt.judge(0.0 + 0.02 * i, w + 0.001))
    assert NEW not in verdicts and verdicts.count(NEXT) == 9


def test_a_clock_that_truly_jumped_is_taken_once_the_vehicle_counts_as_gone():
    vt = VehicleTime()
    vt.judge(10.0, 100.0)
    assert vt.judge(5000.0, 100.02) == AHEAD
    assert vt.judge(5004.0, 104.0) == NEW  # 4 s of refused frames: a new vehicle
