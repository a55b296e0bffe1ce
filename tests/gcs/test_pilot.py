"""The pilot input model: directions, amounts, spring-back, rate limit, maximum tilt, board."""

from __future__ import annotations

import math

import pytest

from gcs.pilot import PilotBoard, PilotConfig, PilotInput
from mavhil.geometry import euler_to_quat


def settle(p: PilotInput, t: float) -> float:
    """Step at 100 Hz over 0.1 s from t (keys still count as held: 0.1 < release_s)."""
    for k in range(1, 11):
        p.step(t + 0.01 * k)
    return t + 0.1


@pytest.mark.parametrize(
    "key,expect",
    [("up", (100, 0)), ("w", (100, 0)), ("down", (-100, 0)), ("s", (-100, 0)),
     ("right", (0, 100)), ("d", (0, 100)), ("left", (0, -100)), ("a", (0, -100))],
)
def test_key_direction_and_amount(key, expect):
    p = PilotInput(PilotConfig(step=0.1))
    p.step(0.0)
    p.press(key, 0.0)
    settle(p, 0.0)
    x, y, z, r = p.manual_control()
    assert (x, y) == expect and z == 0 and r == 0


def test_presses_accumulate_up_to_max_tilt_norm():
    p = PilotInput(PilotConfig(step=0.1, max_tilt=0.5, slew_per_s=100.0))
    p.step(0.0)
    t = 0.0
    for _ in range(20):
        t += 0.03
        p.press("up", t)
        p.press("right", t)
        p.step(t)
    x, y, _, _ = p.manual_control()
    assert math.hypot(x, y) == pytest.approx(500, abs=2)
    assert x == y


def test_spring_back_after_release():
    p = PilotInput(PilotConfig(step=0.2, release_s=0.15, slew_per_s=4.0))
    p.step(0.0)
    p.press("right", 0.0)
    settle(p, 0.0)
    assert p.manual_control()[1] == 200
    p.step(0.14)
    assert p.manual_control()[1] == 200  # still held (auto-repeat window)
    for k in range(20):
        p.step(0.16 + 0.01 * k)
    assert p.manual_control()[:2] == (0, 0)


def test_rate_limit():
    p = PilotInput(PilotConfig(step=0.5, max_tilt=1.0, slew_per_s=2.0))
    p.step(0.0)
    p.press("up", 0.0)
    p.step(0.1)
    assert p.manual_control()[0] == 200  # 2 /s · 0.1 s, not the 0.5 target
    p.press("up", 0.1)  # target 1.0 (= max_tilt); auto-repeat keeps it held
    p.step(0.2)
    assert p.manual_control()[0] == 400
    p.press("up", 0.2)
    p.step(0.3)
    p.press("up", 0.3)
    p.step(0.42)
    p.press("up", 0.42)
    p.step(0.5)
    assert p.manual_control()[0] == 1000
    p.press("up", 0.5)
    p.step(0.6)
    assert p.manual_control()[0] == 1000  # clamped at max_tilt


def test_reversing_starts_from_zero():
    p = PilotInput(PilotConfig(step=0.1, slew_per_s=100.0))
    p.step(0.0)
    for i in range(3):
        p.press("up", 0.01 * i)
    p.press("down", 0.05)
    p.step(0.06)
    assert p.manual_control()[0] == -100


def test_yaw_springs_back_thrust_holds():
    p = PilotInput(PilotConfig(yaw_step=0.2, thrust_step=0.05, slew_per_s=100.0))
    p.step(0.0)
    p.press("e", 0.0)
    p.press("r", 0.0)
    p.press("pageup", 0.0)
    p.step(0.05)
    assert p.manual_control()[2:] == (100, 200)
    p.press("q", 0.06)
    p.press("q", 0.07)
    p.step(0.08)
    assert p.manual_control()[3] == -200
    p.step(1.0)
    p.step(1.1)
    assert p.manual_control()[2:] == (100, 0)
    for _ in range(5):
        p.press("f", 1.2)
    assert p.manual_control()[2] == 0  # thrust clamped at 0


def test_mouse_drag_sets_tilt_and_release_springs_back():
    p = PilotInput(PilotConfig(max_tilt=0.6, slew_per_s=100.0))
    p.step(0.0)
    p.drag(0.3, -0.4, 0.0)
    p.step(0.5)  # no key press, but a held drag does not spring back
    assert p.manual_control()[:2] == (300, -400)
    p.drag(1.0, 0.0, 0.6)
    p.step(0.7)
    assert p.manual_control()[:2] == (600, 0)
    p.release_drag()
    p.step(0.8)
    assert p.manual_control()[:2] == (0, 0)


def test_zero_everything():
    p = PilotInput()
    p.step(0.0)
    p.step(1.0)
    assert p.manual_control() == (0, 0, 0, 0)


@pytest.mark.parametrize(
    "roll,pitch,yaw,expect",
    [
        (10, 0, 0, (0.0, 1.0)),  # rolled right → east
        (-10, 0, 0, (0.0, -1.0)),  # rolled left → west
        (0, -10, 0, (1.0, 0.0)),  # nose down → north (forward)
        (0, -10, 90, (0.0, 1.0)),  # nose down while facing east → east: relative to NED
        (10, 0, 180, (0.0, -1.0)),  # rolled right facing south → west
    ],
)
def test_board_tilt_is_relative_to_ned(roll, pitch, yaw, expect):
    b = PilotBoard(full_scale_deg=30.0)
    b.set_attitude(euler_to_quat(*(math.radians(v) for v in (roll, pitch, yaw))), 0.0)
    x, y = b.tilt(0.1)
    amount = math.sin(math.radians(10)) / math.sin(math.radians(30))
    assert (x, y) == pytest.approx((expect[0] * amount, expect[1] * amount), abs=1e-9)


def test_board_stream_lost_centres():
    b = PilotBoard(timeout_s=0.5)
    p = PilotInput(PilotConfig(slew_per_s=100.0, max_tilt=1.0))
    p.board = b
    b.set_attitude(euler_to_quat(math.radians(10), 0, 0), 0.0)
    p.step(0.0)
    p.step(0.1)
    assert p.manual_control()[1] == round(1000 * math.sin(math.radians(10)) / 0.5)
    assert not b.stale(0.4)
    p.step(0.6)
    assert b.stale(0.6) and p.manual_control()[:2] == (0, 0)


def test_climb_stick_springs_back_to_the_hold_detent():
    """ALT_HOLD: z rests at 500 (hold), presses move it off the detent, release brings it back:
    a pilot who lets go holds altitude (one long press of R no longer climbs for ever)."""
    p = PilotInput(PilotConfig(climb_step=0.1, release_s=0.15))
    p.set_flight(True, "ALT_HOLD")
    p.step(0.0)
    assert p.manual_control()[2] == 500 and p.z_meaning() == "hold alt"
    for k in range(10):  # held: auto-repeat at 30 Hz
        p.press("r", 0.03 * k)
        p.step(0.03 * k)
    assert p.manual_control()[2] == 1000 and p.z_meaning(1.5) == "climb +1.5 m/s"
    p.step(0.27 + 0.16)
    assert p.manual_control()[2] == 500
    p.press("f", 1.0)
    p.step(1.0)
    assert p.manual_control()[2] == 400  # down from the detent, not from the old climb
    p.step(1.2)
    assert p.manual_control()[2] == 500


def test_attitude_throttle_stays_and_takes_over_at_the_hover_thrust():
    p = PilotInput(PilotConfig(thrust_step=0.05))
    p.set_flight(True, "ALT_HOLD")
    p.set_flight(True, "ATTITUDE", hover=0.52)  # in the air: no cut, no jump
    p.step(0.0)
    assert p.manual_control()[2] == 520 and p.z_meaning() == "thrust 52 %"
    p.press("r", 0.1)
    p.step(5.0)
    assert p.manual_control()[2] == 570  # a throttle stays where the pilot leaves it
    p.set_flight(True, "ALT_HOLD")
    assert p.manual_control()[2] == 500  # back to an altitude mode: the hold detent


@pytest.mark.parametrize("mode", ["ALT_HOLD", "ATTITUDE", "LAND"])
def test_disarmed_z_is_throttle_low_whatever_the_mode(mode):
    p = PilotInput()
    p.set_flight(True, "ALT_HOLD")
    p.set_flight(False, mode)
    p.press("r", 0.0)
    p.step(0.0)
    assert p.manual_control()[2] == 0  # arming needs throttle low
    p.set_flight(True, "ATTITUDE")  # armed on the ground in ATTITUDE: still low
    assert p.manual_control()[2] == 0
