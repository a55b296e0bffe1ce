"""What the console accepts from outside (gcs/inbound.py) and what the telemetry model keeps
when a message is refused: the last good value, with the refusal counted."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_helpers import Feed

from gcs.inbound import refusal, safe_text
from gcs.telemetry import TelemetryModel
from mavhil.geometry import euler_to_quat

BAD = [math.nan, math.inf, -math.inf]


def good_model(feed) -> TelemetryModel:
    m = TelemetryModel()
    m.update(feed.make("attitude", 0, 0.1, -0.2, 1.5, 0.01, 0.02, 0.03), 0.0)
    m.update(feed.make("attitude_target", 0, 0, euler_to_quat(0.05, 0.02, 0.0), 0, 0, 0, 0.5),
             0.0)
    m.update(feed.make("local_position_ned", 0, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3), 0.0)
    return m


@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("message,args,kept", [
    ("attitude", lambda b: (0, b, 0.0, 0.0, 0.0, 0.0, 0.0), ("roll", 0.1)),
    ("attitude", lambda b: (0, 0.0, 0.0, 0.0, 0.0, b, 0.0), ("pitchspeed", 0.02)),
    ("attitude_quaternion", lambda b: (0, b, 0.0, 0.0, 0.0, 0, 0, 0), ("yaw", 1.5)),
    ("attitude_quaternion", lambda b: (0, 1.0, 0.0, 0.0, 0.0, 0, b, 0), ("roll", 0.1)),
    ("attitude_target", lambda b: (0, 0, [b, 0.0, 0.0, 0.0], 0, 0, 0, 0.5),
     ("target_roll", 0.05)),
    ("attitude_target", lambda b: (0, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, b),
     ("target_thrust", 0.5)),
    ("local_position_ned", lambda b: (0, 0.0, 0.0, b, 0.0, 0.0, 0.0), ("altitude", 3.0)),
    ("local_position_ned", lambda b: (0, 0.0, 0.0, -1.0, 0.0, 0.0, b), ("climb", 0.3)),
])
def test_a_non_finite_value_is_refused_and_the_last_good_one_kept(feed, message, args, kept,
                                                                   bad):
    m = good_model(feed)
    attr, value = kept
    rev = dict(m.rev)
    m.update(feed.make(message, *args(bad)), 1.0)
    assert getattr(m, attr) == pytest.approx(value, abs=1e-6)
    assert m.refused == 1
    assert m.rev["attitude"] == rev["attitude"] and m.rev["position"] == rev["position"]
    assert "console " + message.upper() + " refused" in m.log[0].text  # said once, counted


def test_refusals_are_counted_by_reason_and_said_once_a_period(feed):
    m = good_model(feed)
    for k in range(50):
        m.update(feed.make("attitude", 0, math.nan, 0, 0, 0, 0, 0), 1.0 + 0.01 * k)
    assert m.refused == 50
    assert m.refusals.counts["ATTITUDE refused: roll not finite"] == 50
    assert sum("refused" in e.text for e in m.log) == 1
    m.update(feed.make("attitude", 0, math.nan, 0, 0, 0, 0, 0), 7.0)  # a period later
    assert "(49 more)" in m.log[0].text


def test_implausible_values_are_refused(feed):
    assert "outside" in refusal(feed.make("attitude", 0, 100.0, 0, 0, 0, 0, 0))
    assert "norm" in refusal(feed.make("attitude_quaternion", 0, 0.5, 0.5, 0, 0, 0, 0, 0))
    assert "outside" in refusal(feed.make("local_position_ned", 0, 0, 0, -1e9, 0, 0, 0))
    assert refusal(feed.make("attitude_target", 0, 0, [0.0] * 4, 0, 0, 0, 0.5)) == ""  # none
    # NaN is MAVLink's "unknown" in a position target: passes; inf does not
    assert refusal(feed.make("position_target_local_ned", 0, 1, 0, math.nan, math.nan,
                             -2.0, 0, 0, 0, 0, 0, 0, 0, 0)) == ""
    assert "not finite" in refusal(feed.make("position_target_local_ned", 0, 1, 0, 0, 0,
                                             math.inf, 0, 0, 0, 0, 0, 0, 0, 0))


def test_text_from_outside_is_shown_as_text():
    assert safe_text("\x1b]0;PWNED\x07") == "␛]0;PWNED␇"
    assert safe_text("red \x1b[31mX\x1b[0m") == "red ␛[31mX␛[0m"
    assert safe_text("a\x9b2Jb\x00\x00") == "a\ufffd2Jb"  # C1 CSI; trailing NULs dropped
    assert safe_text("bidi \u202etxt") == "bidi \ufffdtxt"
    assert safe_text(b"\xffok") == "\ufffdok"
    assert safe_text("[b]x[/b] é ✓") == "[b]x[/b] é ✓"  # markup is text; Unicode stays


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.text(max_size=60))
def test_no_control_character_survives(text):
    out = safe_text(text)
    assert not any(ord(c) < 0x20 or 0x7F <= ord(c) <= 0x9F for c in out)


def test_statustext_param_ids_and_names_are_made_safe(feed):
    m = TelemetryModel()
    m.update(feed.make("statustext", 4, b"\x1b]0;PWNED\x07"), 0.0)
    m.update(feed.make("param_value", b"EVIL\x1b[2J", 1.0, 9, 1, 0), 0.0)
    m.update(feed.make("named_value_float", 0, b"n\x1b[1m", 2.0), 0.0)
    assert m.log[0].text == "␛]0;PWNED␇"
    assert list(m.params) == ["EVIL␛[2J"]
    assert "n␛[1m" in m.values


FLOAT = st.one_of(st.floats(width=32, allow_nan=True, allow_infinity=True),
                  st.sampled_from([0.0, -0.0, 1e38, -1e38, 1e-45]))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(["attitude", "attitude_quaternion",
                                           "attitude_target", "local_position_ned",
                                           "position_target_local_ned", "vfr_hud",
                                           "named_value_float"]),
                          st.lists(FLOAT, min_size=11, max_size=11)), max_size=12))
def test_every_figure_stays_finite_whatever_comes(msgs):
    """Random extreme floats in every message the console draws: the model's figures stay
    finite, so the widgets' arithmetic and formatting cannot fail."""
    feed = Feed()
    m = TelemetryModel()
    for k, (name, f) in enumerate(msgs):
        args = {
            "attitude": (0, *f[:6]),
            "attitude_quaternion": (0, *f[:7]),
            "attitude_target": (0, 0, f[:4], *f[4:8]),
            "local_position_ned": (0, *f[:6]),
            "position_target_local_ned": (0, 1, 0, *f[:11]),
            "vfr_hud": (f[0], f[1], 0, 0, f[2], f[3]),
            "named_value_float": (0, b"alt_sp", f[0]),
        }[name]
        m.update(feed.make(name, *args), float(k))
    for v in (m.roll, m.pitch, m.yaw, m.rollspeed, m.altitude, m.climb, m.altitude_target,
              m.target_roll, m.target_thrust, m.north, m.v_east, m.ground_speed(100.0),
              *m.values.values()):
        assert v is None or math.isfinite(v)
