"""The supervisor: arming checks, emergency stop, failsafes — each a mode change and a notice."""

from dataclasses import replace

import pytest

from companion.modes import Mode, ModeConfig, Supervisor, VehicleStatus

READY = VehicleStatus(now=10.0, last_sensor=9.99, last_gcs=9.95, estimator_converged=True,
                      has_position=False, battery_v=12.0, throttle=0.0, landed=True)


def armed_supervisor(**config) -> Supervisor:
    sup = Supervisor(ModeConfig(**config))
    ok, _ = sup.arm(READY)
    assert ok and sup.mode == Mode.ATTITUDE
    sup.take_notices()
    return sup


@pytest.mark.parametrize("change, reason", [
    (dict(estimator_converged=False), "estimator not converged"),
    (dict(last_sensor=None), "vehicle link down"),
    (dict(last_sensor=9.0), "vehicle link down"),
    (dict(throttle=0.5), "throttle not low"),
    (dict(battery_v=10.0), "battery 10.0 V low"),
])
def test_arming_refused_says_why(change, reason):
    sup = Supervisor()
    ok, why = sup.arm(replace(READY, **change))
    assert not ok and why == reason
    assert sup.mode == Mode.DISARMED
    [notice] = sup.take_notices()
    assert reason in notice.text


def test_arming_into_velocity_needs_a_position_estimate():
    sup = Supervisor()
    ok, why = sup.set_mode(Mode.VELOCITY, READY)
    assert not ok and "position" in why
    sup.set_mode(Mode.ALT_HOLD, READY)
    assert sup.arm(READY)[0] and sup.mode == Mode.ALT_HOLD


def test_emergency_stop_in_the_air_always_disarms():
    sup = armed_supervisor()
    assert not sup.disarm(force=False, landed=False)[0]
    assert sup.mode == Mode.ATTITUDE
    ok, _ = sup.disarm(force=True, landed=False)
    assert ok and sup.mode == Mode.DISARMED
    assert any("EMERGENCY" in n.text for n in sup.take_notices())


def test_an_emergency_stop_is_remembered_until_the_next_arming():
    sup = armed_supervisor()
    assert not sup.emergency_stopped
    sup.disarm(force=True, landed=False)
    assert sup.emergency_stopped
    sup.disarm(force=True)  # already disarmed: nothing new
    assert sup.emergency_stopped
    assert sup.arm(READY)[0] and not sup.emergency_stopped
    sup.disarm()  # landed, not forced
    assert not sup.emergency_stopped


def test_the_arming_refusal_can_be_read_without_arming():
    sup = Supervisor()
    assert sup.arming_refusal(READY) == ""
    assert sup.arming_refusal(replace(READY, throttle=0.5)) == "throttle not low"
    assert not sup.armed and sup.take_notices() == []


def test_gcs_loss_levels_and_holds_then_lands():
    sup = armed_supervisor(gcs_timeout_s=1.0, gcs_land_after_s=5.0)
    flying = replace(READY, landed=False)
    assert sup.update(replace(flying, now=10.5)) == Mode.ATTITUDE
    lost = replace(flying, now=11.0, last_sensor=10.99)  # last_gcs 9.95: 1.05 s ago
    assert sup.update(lost) == Mode.ALT_HOLD and sup.gcs_failsafe
    assert any("GCS link lost" in n.text for n in sup.take_notices())
    # a mode asked for meanwhile (the link may be one way) is refused, saying why
    assert sup.set_mode(Mode.ATTITUDE, lost) == (False, "GCS failsafe active")
    assert [n.text for n in sup.take_notices()] == ["ATTITUDE refused: GCS failsafe active"]
    assert sup.update(replace(lost, now=15.5, last_sensor=15.49)) == Mode.ALT_HOLD
    assert sup.update(replace(lost, now=16.1, last_sensor=16.09)) == Mode.LAND
    assert sup.update(replace(lost, now=17.0, last_sensor=16.99, landed=True)) == Mode.DISARMED


def test_gcs_back_before_timeout_clears_the_failsafe():
    sup = armed_supervisor()
    flying = replace(READY, landed=False)
    sup.update(replace(flying, now=15.0, last_sensor=14.99))  # last_gcs 9.95: 5.05 s ago
    assert sup.gcs_failsafe
    sup.update(replace(flying, now=15.1, last_sensor=15.09, last_gcs=15.05))
    assert not sup.gcs_failsafe
    assert sup.set_mode(Mode.ATTITUDE, flying)[0]


def test_a_stock_ground_stations_1_hz_heartbeat_never_trips_the_gcs_failsafe():
    """QGC, MAVProxy and MAVSDK send a HEARTBEAT a second, about half a few ms late: the
    default timeout (5 s, five periods) never trips on them; three missed beats do not
    either; silence does, after 5 s."""
    sup = armed_supervisor()
    flying = replace(READY, landed=False)
    beats = [10.0 + k + (0.04 if k % 2 else 0.0) for k in range(60) if k not in (20, 21, 22)]
    heard = 9.95
    for k in range(0, 3100):  # 62 s of frames
        now = 10.0 + 0.02 * k
        while beats and beats[0] <= now:
            heard = beats.pop(0)
        sup.update(replace(flying, now=now, last_sensor=now - 0.01, last_gcs=heard))
        assert not sup.gcs_failsafe, now
    sup.update(replace(flying, now=heard + 5.1, last_sensor=heard + 5.09, last_gcs=heard))
    assert sup.gcs_failsafe


def test_vehicle_link_loss_is_reported_once():
    sup = armed_supervisor()
    s = replace(READY, now=10.6, last_sensor=10.0, last_gcs=10.59, landed=False)
    sup.update(s)
    sup.update(replace(s, now=10.7))
    texts = [n.text for n in sup.take_notices()]
    assert texts.count("Vehicle link lost: not commanding") == 1 and sup.vehicle_failsafe


def test_a_battery_low_for_battery_low_s_lands():
    sup = armed_supervisor(battery_land_v=9.9, battery_low_s=5.0)
    s = replace(READY, now=10.0, battery_v=9.8, landed=False)
    assert sup.update(s) != Mode.LAND
    assert sup.update(replace(s, now=14.9)) != Mode.LAND
    assert sup.update(replace(s, now=15.0)) == Mode.LAND
    assert any("Battery" in n.text for n in sup.take_notices())


def test_one_low_battery_report_among_good_ones_does_not_land():
    sup = armed_supervisor(battery_land_v=9.9, battery_low_s=5.0)
    s = replace(READY, now=10.0, landed=False)
    for k in range(20):  # a low report every other second for 20 s
        now = 10.0 + k
        assert sup.update(replace(s, now=now, last_sensor=now, last_gcs=now,
                                  battery_v=9.0 if k % 2 else 11.1)) != Mode.LAND


def test_custom_mode_numbers_are_arducopters_where_it_has_the_mode():
    """What MAVProxy and pymavlink name a generic quadrotor's custom_mode (ArduCopter's table)
    is what the mode does; the modes without an equivalent sit clear of that table."""
    from mavhil.contract import ARDUCOPTER_MODES, CUSTOM_MODE, MODE_NAMES, requested_mode
    assert ARDUCOPTER_MODES[CUSTOM_MODE[Mode.ATTITUDE]] == "STABILIZE"
    assert ARDUCOPTER_MODES[CUSTOM_MODE[Mode.ALT_HOLD]] == "ALT_HOLD"
    assert ARDUCOPTER_MODES[CUSTOM_MODE[Mode.POSITION]] == "LOITER"
    assert ARDUCOPTER_MODES[CUSTOM_MODE[Mode.LAND]] == "LAND"
    for mode in (Mode.VELOCITY, Mode.TAKEOFF):
        assert CUSTOM_MODE[mode] not in ARDUCOPTER_MODES
    assert Mode.DISARMED not in CUSTOM_MODE  # the armed flag, not a mode
    assert set(MODE_NAMES.values()) == {m.name for m in Mode} - {"DISARMED"}
    for mode, number in CUSTOM_MODE.items():
        assert requested_mode(number, 0) == (mode, "")
    assert requested_mode(6, 0) == (None, "RTL not supported")
    assert requested_mode(4, 6) == (Mode.LAND, "")  # PX4 AUTO.LAND
    assert requested_mode(float("nan"), 0)[0] is None and requested_mode(2.5, 0)[0] is None


def test_the_heartbeat_names_the_mode_arming_enters_while_disarmed():
    sup = Supervisor()
    assert sup.shown_mode == Mode.ATTITUDE
    sup.set_mode(Mode.ALT_HOLD, READY)
    assert not sup.armed and sup.shown_mode == Mode.ALT_HOLD


def test_on_a_px4_numbered_link_each_mode_is_the_px4_mode_of_the_same_behaviour():
    """MAVSDK decodes a non-ArduPilot custom_mode as PX4's: main mode in bits 16-23, sub mode
    in 24-31 (px4_custom_mode.h); --mode-numbers px4 names each of our modes so."""
    from mavhil.contract import PX4_CUSTOM_MODE, custom_mode, requested_mode
    decoded = {mode: ((n >> 16) & 0xFF, n >> 24) for mode, n in PX4_CUSTOM_MODE.items()}
    assert decoded == {Mode.ATTITUDE: (7, 0), Mode.ALT_HOLD: (2, 0), Mode.VELOCITY: (3, 0),
                       Mode.POSITION: (4, 3), Mode.TAKEOFF: (4, 2), Mode.LAND: (4, 6)}
    for mode, (main, sub) in decoded.items():  # what MAVSDK sends back for each
        assert requested_mode(main, sub, "px4") == (mode, "")
        assert custom_mode(mode, "px4") == PX4_CUSTOM_MODE[mode]
    assert requested_mode(6, 0, "px4") == (None, "OFFBOARD not supported")
    assert requested_mode(3, 0, "arducopter") == (None, "AUTO not supported")


# ---------------------------------------------------------------- crash and flip (issue 16)

def _flying(t: float, **change) -> VehicleStatus:
    return replace(READY, now=t, last_sensor=t, last_gcs=t, landed=False, **change)


def test_a_tilt_far_from_the_target_for_flip_s_disarms_and_says_why():
    import math
    sup = armed_supervisor()
    for k in range(49):  # 0.98 s past 60°: not yet
        sup.update(_flying(10.0 + 0.02 * k, tilt_error=math.radians(150.0)))
    assert sup.armed
    sup.update(_flying(11.0, tilt_error=math.radians(150.0)))
    assert sup.mode == Mode.DISARMED and not sup.emergency_stopped
    [notice] = sup.take_notices()
    assert notice.severity == 2 and notice.text == "Crash: tilt 150 deg off for 1.0 s: disarmed"


def test_a_tilt_error_that_comes_back_restarts_the_flip_timer():
    import math
    sup = armed_supervisor()
    for k in range(200):  # 0.8 s past 60°, a frame under it, again and again
        big = k % 41 != 40
        sup.update(_flying(10.0 + 0.02 * k, tilt_error=math.radians(70.0 if big else 50.0)))
    assert sup.armed and not sup.take_notices()


def test_an_impact_disarms_at_once_and_a_hard_landing_does_not():
    sup = armed_supervisor()
    sup.update(_flying(10.0, specific_force=9.4 * 9.80665))  # 1.64 m/s touchdown: 9.4 g
    assert sup.armed
    sup.update(_flying(10.02, specific_force=16.0 * 9.80665))
    assert sup.mode == Mode.DISARMED
    assert [n.text for n in sup.take_notices()] == ["Crash: impact 16.0 g: disarmed"]


def test_the_crash_checks_can_be_turned_off():
    import math
    sup = armed_supervisor(flip_deg=0.0, impact_g=0.0)
    for k in range(100):
        sup.update(_flying(10.0 + 0.02 * k, tilt_error=math.radians(170.0),
                           specific_force=16.0 * 9.80665))
    assert sup.armed
