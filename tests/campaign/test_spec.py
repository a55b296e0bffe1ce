"""Campaign files (testbed/campaign/spec.py): read with the field named on an error,
expanded into the same flights every time, slices and samples."""

from __future__ import annotations

import tomllib
from collections import Counter

import pytest

from campaign_files import write_campaign
from mavhil.errors import ConfigError
from testbed.campaign.spec import expand, load_campaign, parse_campaign, sample, select
from testbed.overrides import parse_override


def test_a_campaign_expands_to_its_grid_times_its_seeds(tmp_path):
    spec = load_campaign(write_campaign(tmp_path))
    flights = expand(spec)
    assert Counter(f.family for f in flights) == {"hover": 8, "heavy": 4}
    assert len({f.scenario_hash for f in flights}) == 12
    hover = [f for f in flights if f.family == "hover"]
    assert {(f.value("controller"), f.value("latency_ms"), f.seed) for f in hover} == {
        (c, lat, s) for c in ("quaternion", "pid") for lat in (20.0, 60.0) for s in (0, 1)}
    f = hover[0]
    sc = f.scenario()
    assert sc.link.up.latency_ms == sc.link.down.latency_ms == f.value("latency_ms")
    assert sc.companion.controller == f.value("controller") and sc.seed == f.seed


def test_random_draws_are_the_same_every_time_and_within_their_range(tmp_path):
    path = write_campaign(tmp_path)
    a, b = expand(load_campaign(path)), expand(load_campaign(path))
    assert [f.scenario_hash for f in a] == [f.scenario_hash for f in b]
    masses = [f.value("mass_scale") for f in a if f.family == "heavy"]
    assert all(0.9 <= m <= 1.1 for m in masses) and len(set(masses)) == len(masses)
    assert all(round(m, 3) == m for m in masses)
    # a grid point's draws are its own: adding a value to a grid axis leaves them as they were
    other = tmp_path / "other"
    other.mkdir()
    wider = expand(load_campaign(write_campaign(other, latency="[20.0, 60.0, 100.0]")))
    drawn = {(f.value("controller"), f.value("latency_ms")): f.value("mass_scale")
             for f in wider if f.family == "heavy"}
    assert len(drawn) == 6
    assert [drawn[(f.value("controller"), f.value("latency_ms"))] for f in a
            if f.family == "heavy"] == masses


def test_the_command_of_a_flight_sets_exactly_its_scenario(tmp_path, monkeypatch):
    """The overrides in the command, read back, give the flight's own table."""
    import shlex

    from testbed.campaign.spec import scenario_hash
    from testbed.overrides import apply_overrides
    from testbed.scenario import scenario_table

    monkeypatch.chdir(tmp_path)
    flights = expand(load_campaign(write_campaign(tmp_path)))
    for f in flights:
        argv = shlex.split(f.command)
        assert argv[:4] == ["mavhil", "fly", "hover.toml", "--in-process"]
        assert set(argv[4::2]) == {"--override"}
        overrides = [parse_override(v) for v in argv[5::2]]
        assert scenario_hash(apply_overrides(scenario_table(argv[2])[0], overrides)) \
            == f.scenario_hash


@pytest.mark.parametrize("text, field", [
    ("[[family]]\nname = 'a'\nscenario = 'hover.toml'\nsurprise = 1\n", "family[0].surprise"),
    ("[[family]]\nname = 'a'\nscenario = 'nowhere.toml'\n", "family[0].scenario"),
    ("[axes]\nmas_scale = [1.0]\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.mas_scale"),
    ("[axes]\n\"vehicle.mass_scale\" = [-1.0]\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.vehicle.mass_scale"),
    ("[axes]\nloss = { uniform = [0.0, 2.0] }\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.loss"),
    ("[axes]\nloss = { uniform = [0.2, 0.1] }\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.loss.uniform"),
    ("[axes]\nloss = { normal = 1 }\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.loss.normal"),
    ("[axes]\ncontroller = ['pid', 'pid']\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.controller"),
    ("[axes]\ncontroller = ['magic']\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n",
     "axes.controller"),
    ("[axes]\nseed = [1, 2]\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n", "axes.seed"),
    # a family's wrong axis is named, not the campaign's first axis it was checked with
    ("[axes]\ncontroller = ['pid']\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n"
     "[family.axes]\nlatency = [20.0]\n", "family[0].axes.latency"),
    ("[axes]\ncontroller = ['pid']\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n"
     "[family.axes]\n\"link.up.latncy_ms\" = [20.0]\n", "family[0].axes.link.up.latncy_ms"),
    ("[axes]\nlatency_ms = [20.0]\nlink.up.latency_ms = [30.0]\n"
     "[[family]]\nname = 'a'\nscenario = 'hover.toml'\n", "axes.link.up.latency_ms"),
    ("seeds = 0\n[[family]]\nname = 'a'\nscenario = 'hover.toml'\n", "seeds"),
    ("[[family]]\nname = 'a'\nscenario = 'hover.toml'\n[[family]]\nname = 'a'\n"
     "scenario = 'hover.toml'\n", "family[1].name"),
    ("name = 'x'\n", "family"),
    ("[[family]]\nname = 'a'\nscenario = 'hover.toml'\n[slices.ci]\nsample = 2\n"
     "[[slices.ci.include]]\nestimator = 'ekf'\n", "slices.ci.include[0].estimator"),
])
def test_a_wrong_campaign_names_the_file_and_field(tmp_path, text, field):
    write_campaign(tmp_path)
    with pytest.raises(ConfigError) as err:
        parse_campaign(tomllib.loads(text), "c.toml", tmp_path)
    assert err.value.source == "c.toml" and err.value.field == field, str(err.value)


def test_a_slice_takes_its_includes_and_a_spread_over_every_value(tmp_path):
    spec = load_campaign(write_campaign(tmp_path, extra=(
        "[slices.few]\nsample = 4\n[[slices.few.include]]\nfamily = 'heavy'\n"
        "controller = ['pid']\n")))
    flights = expand(spec)
    few = spec.slice("few")
    included = select(flights, few.include)
    assert {(f.family, f.value("controller")) for f in included} == {("heavy", "pid")}
    assert len(included) == 2
    spread = sample(flights, spec, 4)
    assert len(spread) == 4 and len({f.scenario_hash for f in spread}) == 4
    assert {f.family for f in spread} == {"hover", "heavy"}
    assert {f.value("controller") for f in spread} == {"quaternion", "pid"}
    assert {f.value("latency_ms") for f in spread} == {20.0, 60.0}
    with pytest.raises(ConfigError) as err:
        spec.slice("nope")
    assert err.value.source == "--slice" and "few" in err.value.problem


def test_the_bundled_envelope_campaign_reads_and_has_a_few_thousand_flights():
    spec = load_campaign("campaigns/envelope.toml")
    flights = expand(spec)
    assert 2000 <= len(flights) <= 5000
    assert {f.value("controller") for f in flights} == {"quaternion", "pid", "nonlinear",
                                                         "backstepping", "lqr"}
    assert {f.value("airframe") for f in flights} == {"quad-1250", "quad-650",
                                                       "quad-offboard", "quad-x-px4"}
    ci = sample(flights, spec, spec.slice("ci").sample)
    pairs = {(f.value("controller"), f.value("airframe")) for f in ci}
    assert len(pairs) == 20  # every law on every airframe
    assert {f.family for f in ci} == {fam.name for fam in spec.families}
