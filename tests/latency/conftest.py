"""Shared pieces of the link-latency tests: a short airborne hover scenario, and a vehicle-link
outage spliced into the plant's radio of a scripted flight."""

from __future__ import annotations

import tomllib

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from scenario_text import airborne
from testbed import run as flights_run
from testbed.scenario import parse_scenario


def make_hover(duration: float = 2.0, *, seed: int = 1, altitude: float = 10.0, link: str = "",
               mode: str = "ALT_HOLD", extra: str = "", on_command_loss: str = "land"):
    """An airborne hover (quad-offboard, complementary filter, quaternion PD) from ``altitude``
    m in ``mode``, the stick centred; ``link`` is the body of the scenario's [link] table;
    ``on_command_loss`` what the plant does with no setpoint (land | cut)."""
    text = airborne(duration=duration, seed=seed, airframe="quad-offboard",
                    vehicle=f'on_command_loss = "{on_command_loss}"', link=link,
                    altitude=altitude, mode=mode, pilot=(0, 0, 0.5, 0), extra=extra)
    return parse_scenario(tomllib.loads(text), "tests/latency/hover.toml", "hover")


@pytest.fixture
def hover():
    """``hover(duration, seed=…, altitude=…, link=…, …)``: see make_hover."""
    return make_hover


class OutageChannel:
    """A radio channel that drops everything offered within ``[t0, t1)`` (plant time), and
    passes the rest to the channel it wraps: a full outage of one direction."""

    def __init__(self, channel, t0: float, t1: float):
        self._channel, self.t0, self.t1 = channel, t0, t1
        self.dropped = 0

    def send(self, packet: bytes, now: float) -> None:
        if self.t0 <= now < self.t1:
            self.dropped += 1
            return
        self._channel.send(packet, now)

    def __getattr__(self, name):
        return getattr(self._channel, name)


@pytest.fixture
def vehicle_outage(monkeypatch):
    """``vehicle_outage(t0, t1)``: the next scripted flights lose both directions of the
    vehicle link over [t0, t1); returns the list of (up, down) OutageChannels installed."""
    installed = []

    def install(t0: float, t1: float):
        build = flights_run.build_plant

        def build_with_outage(scenario, codec):
            rig = build(scenario, codec)
            rig.radio.up = OutageChannel(rig.radio.up, t0, t1)
            rig.radio.down = OutageChannel(rig.radio.down, t0, t1)
            installed.append((rig.radio.up, rig.radio.down))
            return rig

        monkeypatch.setattr(flights_run, "build_plant", build_with_outage)
        return installed

    return install
