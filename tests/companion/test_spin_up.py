"""The ground spin-up (companion/flight.py): armed on the ground with motor-gain estimation,
the collective is held at ``spin_up_thrust`` × weight until the ESC reports have taught every
motor's gain, so a weak motor is compensated before the vehicle leaves the ground.

On the ground the barometer-led altitude wanders ±0.2 m. Before, the spin-up began only when
the estimate was under ``landed``'s 0.15 m and ended as soon as it was not: with seed 2
(complementary) or 4 (nav) (the estimate 0.15–0.18 m at arming, or over 0.15 m or 0.3 m/s
during the spin-up) the take-off went straight to climb thrust on an unlearned motor at 0.7 and
quad-offboard flipped at lift-off (115°), the envelope campaign's flight c9e45c3ae1b223fc."""

from __future__ import annotations

from dataclasses import replace

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
import companion.flight as flight
from companion.estimate import Estimate
from mavhil.airframe import G, load_airframe
from testbed.overrides import parse_override
from testbed.run import run_scenario
from testbed.scenario import load_scenario
from testbed.score import score

TAKEOFF = "campaigns/envelope/takeoff-hover.toml"


@pytest.mark.parametrize("estimator, seed", [("complementary", 2), ("nav", 4)])
def test_a_weak_motor_is_learned_on_the_ground_whatever_the_barometer_reads(estimator, seed,
                                                                            monkeypatch):
    seen = []  # (t, thrust asked, spin-up on, motor gains) per frame after arming
    step = flight.FlightStack.step

    def watched(self, frame, mode, pilot, dt):
        out = step(self, frame, mode, pilot, dt)
        if mode.name == "TAKEOFF":
            seen.append((frame.t, out.wrench.thrust, self._spin_up_t is not None,
                         self.gains_est.gains, self.landed(out.estimate)))
        return out

    monkeypatch.setattr(flight.FlightStack, "step", watched)
    sc = load_scenario(TAKEOFF, [parse_override(x) for x in (
        "companion.controller=quaternion", "vehicle.airframe=quad-offboard",
        f"companion.estimator={estimator}", "vehicle.motor_scale=[1.0, 1.0, 0.7, 1.0]",
        f"seed={seed}")])
    result = run_scenario(sc, in_process=True)
    lift_off = next(t for t, kind, _ in result.plant_events if kind == "takeoff")
    # on the ground, yet not ``landed`` (0.15 m, 0.3 m/s) by the estimate: the case that failed
    assert not all(landed for t, *_, landed in seen if t < lift_off)
    spun = [s for s in seen if s[2]]
    weight = load_airframe("quad-offboard").mass * G
    assert spun and max(thrust for _, thrust, *_ in spun) <= 0.8 * weight + 1e-9
    learned = [gains for t, _, on, gains, _ in seen if t < lift_off][-1]
    assert learned[2] == pytest.approx(0.7, abs=0.05)  # the weak motor, before lift-off
    assert max(abs(a - 1.0) for i, a in enumerate(learned) if i != 2) < 0.05
    s = score(result)
    assert not s["flight"]["crashed"] and s["flight"]["max_tilt_deg"] < 5.0
    assert s["passed"], s["failed"]


def test_a_spin_up_ends_when_the_vehicle_rises():
    """Lighter than its model, a vehicle can lift at spin-up thrust: 0.3 m above where the
    spin-up began, or climbing at 0.5 m/s, ends it (the take-off proceeds)."""
    stack = flight.FlightStack.__new__(flight.FlightStack)  # _lifted reads one field
    stack._spin_up_alt = 0.17
    rest = Estimate(t=0.0, q_wb=(1.0, 0.0, 0.0, 0.0), omega_b=(0.0, 0.0, 0.0))
    assert not stack._lifted(replace(rest, altitude=0.4, climb_rate=0.2))
    assert stack._lifted(replace(rest, altitude=0.48, climb_rate=0.2))
    assert stack._lifted(replace(rest, altitude=0.2, climb_rate=0.6))
    assert not stack._lifted(rest)  # no altitude known: only the rotors and the clock end it
