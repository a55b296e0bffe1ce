"""Radio configuration (sitl/radio.py): validation names the field, TOML tables, RADIO_STATUS."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from mavhil.errors import ConfigError
from sitl.radio import ChannelConfig, Radio, RadioConfig, RadioStatus

T = 0.02


@pytest.mark.parametrize("field, value", [
    ("latency_s", -0.001), ("jitter_s", -1.0), ("burst_s", -0.1), ("latency_s", float("nan")),
    ("loss", 1.5), ("loss", -0.1), ("corrupt", 2.0), ("duplicate", -0.5),
    ("baud", 0), ("baud", -9600), ("baud", 57600.5), ("queue_bytes", 0), ("reorder", 1),
])
def test_bad_values_name_their_field(field, value):
    with pytest.raises(ConfigError) as err:
        ChannelConfig(**{field: value})
    assert err.value.field == field


def test_defaults_are_a_perfect_link():
    c = ChannelConfig()
    assert (c.latency_s, c.jitter_s, c.loss, c.baud, c.corrupt, c.duplicate, c.reorder) == \
        (0.0, 0.0, 0.0, None, 0.0, 0.0, False)
    assert c.frame_budget_bytes(50.0) is None
    assert ChannelConfig(baud=57600).frame_budget_bytes(50.0) == pytest.approx(115.2)


def test_from_dict_reads_toml_with_ms_aliases():
    d = tomllib.loads("latency_ms = 25\njitter_s = 0.004\nloss = 0.02\nburst_ms = 100\n"
                      "baud = 57600\nqueue_bytes = 4096\nreorder = false\n")
    c = ChannelConfig.from_dict(d, "x.toml")
    assert c == ChannelConfig(latency_s=0.025, jitter_s=0.004, loss=0.02, burst_s=0.1,
                              baud=57600, queue_bytes=4096)


@pytest.mark.parametrize("table, field", [
    ({"latncy_ms": 3}, "radio.latncy_ms"),
    ({"latency_ms": 3, "latency_s": 0.003}, "radio.latency_ms"),
    ({"loss": "high"}, "radio.loss"),
    ({"loss": 1.2}, "radio.loss"),
    ({"latency_ms": -5}, "radio.latency_ms"),
    ({"jitter_s": -5}, "radio.jitter_s"),
    ({"baud": 57600.0}, "radio.baud"),
    ({"reorder": "yes"}, "radio.reorder"),
])
def test_from_dict_errors_name_file_and_field(table, field):
    with pytest.raises(ConfigError) as err:
        ChannelConfig.from_dict(table, "flight.toml", prefix="radio.")
    assert err.value.source == "flight.toml" and err.value.field == field


def test_radio_config_shared_keys_and_per_direction_overrides():
    d = tomllib.loads("latency_ms = 20\nbaud = 57600\nframe_rate = 25\n"
                      "[up]\nloss = 0.05\n[down]\nlatency_s = 0.01\n")
    rc = RadioConfig.from_dict(d, "f.toml")
    assert rc.frame_rate == 25.0
    assert rc.up == ChannelConfig(latency_s=0.02, baud=57600, loss=0.05)
    assert rc.down == ChannelConfig(latency_s=0.01, baud=57600)
    with pytest.raises(ConfigError) as err:
        RadioConfig.from_dict({"up": {"loss": 3}}, "f.toml", prefix="radio.")
    assert err.value.field == "radio.up.loss"
    with pytest.raises(ConfigError) as err:
        RadioConfig.from_dict({"frame_rate": 0}, "f.toml")
    assert err.value.field == "frame_rate"


def test_burst_transitions_match_the_stationary_loss():
    c = ChannelConfig(loss=0.1, burst_s=0.2)
    p_gb, p_bg = c.burst_transitions(T)
    assert p_gb / (p_gb + p_bg) == pytest.approx(0.1)       # π_B = loss
    assert 1 / p_bg == pytest.approx(0.2 / T, rel=0.06)      # mean outage ≈ burst_s / T frames
    assert ChannelConfig(loss=0.1).burst_transitions(T) == (0.0, 1.0)


# ---------------------------------------------------------------- Radio, RADIO_STATUS


def feed(radio: Radio, frames: int, size_up: int = 60, size_down: int = 30, t0: float = 0.0):
    for k in range(frames):
        t = t0 + k * T
        radio.up.send(bytes(size_up), t)
        radio.down.send(bytes(size_down), t)
        radio.up.receive(t)
        radio.down.receive(t)


def test_clean_link_status():
    radio = Radio(ChannelConfig(baud=57600), ChannelConfig(), np.random.default_rng(1))
    feed(radio, 50)
    s = radio.status(1.0)
    assert isinstance(s, RadioStatus)
    assert (s.rssi, s.remrssi, s.noise, s.remnoise) == (180, 180, 40, 40)
    assert (s.rxerrors, s.fixed, s.txbuf) == (0, 0, 100)


def test_rssi_falls_with_loss_and_txbuf_with_queue():
    up = ChannelConfig(baud=57600, queue_bytes=2048)
    down = ChannelConfig(loss=0.5)
    radio = Radio(up, down, np.random.default_rng(2))
    feed(radio, 500)
    s = radio.status(10.0)
    # ℓ ≈ 0.5 on the down link: rssi ≈ midway between the noise floor and a clean link
    assert 40 < s.rssi < 180 and s.rssi == pytest.approx(110, abs=10)
    assert s.remrssi == 180
    assert s.rxerrors == radio.down.stats.lost_random > 0
    # over-feed the up link: 400 B a frame against 115 B a frame of throughput
    t = 10.0
    for k in range(20):
        radio.up.send(bytes(400), t + k * T)
    q = radio.up.queue_bytes(t + 19 * T)
    s = radio.status(t + 19 * T)
    assert s.txbuf == int(100 * (1 - q / 2048)) and s.txbuf < 20


def test_total_outage_puts_rssi_on_the_noise_floor():
    radio = Radio(ChannelConfig(), ChannelConfig(loss=1.0, burst_s=0.5), np.random.default_rng(3))
    feed(radio, 50)
    assert radio.status(1.0).rssi == 40


def test_directions_draw_independent_random_streams():
    def up_delays(down: ChannelConfig) -> list[float]:
        radio = Radio(ChannelConfig(jitter_s=0.01), down, np.random.default_rng(7))
        out = []
        for k in range(200):
            radio.up.send(bytes(10), k * 0.1)
            radio.down.send(bytes(10), k * 0.1)
            out.append(radio.up.next_due() - k * 0.1)
            radio.up.receive(k * 0.1 + 1)
        return out
    assert up_delays(ChannelConfig()) == up_delays(ChannelConfig(loss=0.3, jitter_s=0.02))


def test_next_due_is_the_earlier_direction():
    radio = Radio(ChannelConfig(latency_s=0.05), ChannelConfig(latency_s=0.03),
                  np.random.default_rng(0))
    assert radio.next_due() is None
    radio.up.send(b"a", 0.0)
    assert radio.next_due() == 0.05
    radio.down.send(b"b", 0.0)
    assert radio.next_due() == 0.03
    assert radio.frame_period == 0.02 and radio.frame_budget_bytes() is None


def test_radio_rejects_bad_frame_rate():
    with pytest.raises(ConfigError):
        Radio(ChannelConfig(), ChannelConfig(), np.random.default_rng(0), frame_rate=0.0)
