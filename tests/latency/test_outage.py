"""A 1.5 s outage triggers the failsafes the contract promises (../shared/DESIGN.md, companion/
modes.py, sitl/endpoint.py), over loopback UDP in lockstep:

- the vehicle link (the radio), both directions dead over [2.0, 3.5) s: the companion, with no
  sensor frame for ``vehicle_timeout_s`` (0.4 s), reports "Vehicle link lost" and stops
  commanding; the plant, with no setpoint for ``command_timeout_s`` (0.5 s), levels and holds
  its height by itself (``--on-command-loss land``) or cuts the motors (``cut``); when the link
  is back, the companion says so and commands again, and the plant's motors are live;
- the GCS link, silent from 2.0 s: after ``stick_timeout_s`` (0.5 s) of no MANUAL_CONTROL the
  pilot's sticks are centred ("Pilot input lost": level, hold); after ``gcs_timeout_s`` (5 s)
  with no message at all the companion reports "GCS link lost" and holds altitude in
  ALT_HOLD; when the ground station talks again, "GCS link back", and its sticks fly again.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.modes import Mode, ModeConfig
from mavhil.contract import CUSTOM_MODE
from testbed.run import run_scenario
from testbed.score import score

T0, T1 = 2.0, 3.5
VEHICLE_TIMEOUT_S = ModeConfig().vehicle_timeout_s


def _first(texts, start: str):
    return next((t for t, _, text in texts if text.startswith(start)), None)


@pytest.mark.parametrize("on_loss", ["cut", "land"])
def test_vehicle_link_outage_triggers_both_failsafes(hover, vehicle_outage, on_loss):
    installed = vehicle_outage(T0, T1)
    result = run_scenario(hover(5.0, altitude=20.0, link="latency_ms = 20.0",
                                on_command_loss=on_loss), in_process=False)
    (up, down), = installed
    assert up.dropped == 75 and down.dropped > 0  # 1.5 s of 50 Hz frames, every one lost
    texts = result.log.texts
    lost, back = _first(texts, "Vehicle link lost"), _first(texts, "Vehicle link back")
    # the last frame before the outage was sampled at 1.98 s: lost once the timeout has passed
    assert lost is not None and 1.98 + VEHICLE_TIMEOUT_S <= lost <= 1.98 + VEHICLE_TIMEOUT_S \
        + 0.04 + 1e-9
    assert back is not None and T1 <= back <= T1 + 0.1
    assert result.motor_cuts == 1
    t = np.asarray(result.log.t)
    alt = -np.asarray(result.log.p_w)[:, 2]
    during = (t > 2.0 + 0.5 + 0.02) & (t < T1)
    cut = np.all(np.asarray(result.log.motors) == 0.0, axis=1)
    if on_loss == "cut":
        # the last setpoint landed at 2.00 s (answering the 1.96 s frame): cut after 0.5 s more
        t_cut = t[cut]
        assert 2.0 + 0.5 <= t_cut[0] <= 2.0 + 0.5 + 0.02 + 1e-9
        assert alt[during].min() < 19.0  # it fell
    else:  # the plant levels and holds its height by itself (sitl/command_loss.py)
        assert not cut.any() and np.abs(alt[during] - 20.0).max() < 1.0
    live = _first(texts, "Commands back: motors live")
    assert live is not None and back <= live <= T1 + 0.2
    assert not cut[t > live + 0.1].all()  # commanding again
    assert result.latencies[-1] == pytest.approx(0.04)


def test_vehicle_is_caught_after_a_vehicle_link_outage(hover, vehicle_outage):
    """After a 1 s motor cut (--on-command-loss cut) the vehicle is metres below what the
    companion's altitude filter predicts; the filter resets to the barometer once the gate has
    refused it for 0.5 s, and ALT_HOLD catches the vehicle."""
    vehicle_outage(T0, T1)
    result = run_scenario(hover(7.0, altitude=20.0, link="latency_ms = 20.0",
                                on_command_loss="cut"), in_process=True)
    f = score(result)["flight"]
    assert not f["crashed"]
    assert f["final_altitude_m"] > 5.0


def test_gcs_link_outage_levels_and_holds_altitude(hover):
    # the pilot tilts forward; the ground station goes silent for 5.5 s, then talks again
    t1 = T0 + 5.5
    extra = f"""
[[timeline]]
t = 1.0
action = "pilot"
x = 0.3
name = "tilt"
[[timeline]]
t = {T0}
action = "gcs"
alive = false
name = "silent"
[[timeline]]
t = {t1}
action = "gcs"
alive = true
name = "back"
"""
    result = run_scenario(hover(t1 + 1.0, link="latency_ms = 20.0", extra=extra),
                          in_process=False)
    texts = result.log.texts
    sticks = _first(texts, "Pilot input lost")
    lost, back = _first(texts, "GCS link lost"), _first(texts, "GCS link back")
    # the last MANUAL_CONTROL went out at 1.98 s at the latest: sticks centred 0.5 s after it,
    # the link lost 5 s after it
    assert sticks is not None and T0 + 0.4 <= sticks <= T0 + 0.5 + 0.04 + 1e-9
    assert lost is not None and T0 + 4.9 <= lost <= T0 + 5.0 + 0.04 + 1e-9
    assert back is not None and t1 <= back <= t1 + 0.1
    assert all(mode == CUSTOM_MODE[Mode.ALT_HOLD] for _, mode in result.log.modes)
    t = np.asarray(result.log.t)
    q = np.asarray(result.log.q_wb)
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1)))
    assert tilt[(t > T0 - 0.5) & (t < T0)].min() > 8.0  # the pilot's tilt before
    # with the sticks centred the target is level at once (ATTITUDE_TARGET, 10 Hz), and the
    # vehicle gets there within the second after
    targets = [(tt, qd) for tt, qd, _ in result.log.targets if sticks + 0.05 < tt < t1]
    assert len(targets) >= 30
    assert all(np.degrees(np.arccos(min(1.0, 1 - 2 * (qd[1] ** 2 + qd[2] ** 2)))) < 0.5
               for _, qd in targets)
    assert tilt[(t > sticks + 1.0) & (t <= t1)].max() < 3.0
    alt = -np.asarray(result.log.p_w)[:, 2]
    assert np.abs(alt[t > sticks] - 10.0).max() < 1.0
    # back, the pilot's (unchanged) stick flies again: the tilt returns
    assert tilt[t > t1 + 0.6].min() > 8.0


def test_a_short_gcs_silence_is_not_a_failsafe(hover):
    extra = """
[[timeline]]
t = 2.0
action = "gcs"
alive = false
name = "silent"
[[timeline]]
t = 2.8
action = "gcs"
alive = true
name = "back"
"""
    result = run_scenario(hover(3.5, link="latency_ms = 20.0", extra=extra), in_process=True)
    assert _first(result.log.texts, "GCS link lost") is None
