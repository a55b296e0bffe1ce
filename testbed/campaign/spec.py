"""A campaign file: base scenarios (families) and the axes they are flown over, read into
dataclasses and expanded into flights.

Layout (read by mavhil/config.py's Table; a wrong key or value is a ConfigError naming the
file and the dotted field)::

    name = "envelope"              # default: the file's stem
    description = "…"
    seed = 16                      # root of every random draw
    seeds = 3                      # scenario seeds 0, 1, 2 per grid point; or a list [1, 5]

    [axes]                         # every family's axes
    controller = ["pid", "lqr"]    # a list: a grid axis, each value flown
    estimator = { choice = ["complementary", "ekf"] }   # a random draw per flight
    mass_scale = { uniform = [0.8, 1.2] }               # … uniform in [lo, hi]
    inertia_scale = { uniform = [0.8, 1.2], size = 3, digits = 3 }  # a vector of 3 draws,
                                                        #   each rounded to 3 decimals (default)
    link.up.latency_ms = [20, 100] # any field of the scenario, by its dotted path

    [[family]]
    name = "upset"
    scenario = "envelope/upset.toml"   # relative to this file, or a bundled scenario's name
    seeds = 5                          # optional: this family's own seeds
    [family.axes]                      # optional: this family's own axes (a name that is also
    "disturbance[0].axis" = { choice = [[1, 0, 0], [0, 1, 0]] }   # in [axes] replaces it)

    [slices.ci]                        # a named part of the campaign (--slice ci)
    sample = 36                        # a spread of 36 flights (see :func:`sample`)
    [[slices.ci.include]]              # and every flight that matches all of these
    family = "upset"
    controller = ["lqr", "pid"]        # a value or a list of accepted values

An axis is named by an alias (:data:`ALIASES`: ``controller``, ``estimator``, ``airframe``,
``mass_scale``, ``inertia_scale``, ``motor_gains``, ``motor_scale``, and the link impairments
each way, ``latency_ms``, ``jitter_ms``, ``loss``, ``burst_ms``, ``baud``, ``corrupt``, which
set both ``link.up.X`` and ``link.down.X``) or by the dotted path of a scenario field
(testbed/overrides.py). A flight of a family is one point of the product of its grid axes and
one of its seeds, with each random axis drawn from a generator seeded by (``seed``, the
family, the grid point, the scenario seed): the same file gives the same flights, the draws
paired across grid points that share a seed. Its scenario is the base file's table with the
axes' values and ``seed`` set as overrides, so ``mavhil fly BASE --override …`` flies it alone
(:attr:`Flight.command`); its hash (SHA-256 of the resolved table) identifies it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavhil.config import Table, load_toml
from mavhil.errors import ConfigError
from testbed.overrides import apply_overrides, override_arg, parse_steps
from testbed.scenario import SCENARIO_DIR, parse_scenario, scenario_path, scenario_table

__all__ = ["ALIASES", "Axis", "Grid", "Choice", "Uniform", "Family", "Slice", "CampaignSpec",
           "Flight", "load_campaign", "parse_campaign", "expand", "select", "sample",
           "scenario_hash", "make_flight", "family_of"]

_EACH_WAY = ("latency_ms", "jitter_ms", "loss", "burst_ms", "baud", "corrupt")
#: axis name → the scenario fields it sets
ALIASES: dict[str, tuple[str, ...]] = {
    "controller": ("companion.controller",),
    "estimator": ("companion.estimator",),
    "airframe": ("vehicle.airframe",),
    "mass_scale": ("vehicle.mass_scale",),
    "inertia_scale": ("vehicle.inertia_scale",),
    "motor_gains": ("vehicle.motor_gains",),
    "motor_scale": ("vehicle.motor_scale",),
    **{k: (f"link.up.{k}", f"link.down.{k}") for k in _EACH_WAY},
}
RESERVED = ("family", "seed")  # selectable, not axes
MAX_FLIGHTS = 1_000_000


# ---------------------------------------------------------------- axes


@dataclass(frozen=True)
class Grid:
    values: tuple  # every one flown

    def describe(self) -> str:
        return f"grid of {len(self.values)}"


@dataclass(frozen=True)
class Choice:
    values: tuple  # one drawn per flight, each as likely

    def draw(self, rng: np.random.Generator) -> Any:
        return self.values[int(rng.integers(len(self.values)))]

    def describe(self) -> str:
        return f"choice of {len(self.values)}"


@dataclass(frozen=True)
class Uniform:
    lo: float
    hi: float
    size: int | None = None  # None: one number; n: a list of n independent draws
    digits: int = 3  # decimals each draw is rounded to

    def draw(self, rng: np.random.Generator) -> Any:
        if self.size is None:
            return round(float(rng.uniform(self.lo, self.hi)), self.digits)
        return [round(float(x), self.digits) for x in rng.uniform(self.lo, self.hi, self.size)]

    def describe(self) -> str:
        return f"uniform [{self.lo:g}, {self.hi:g}]" + (f" × {self.size}" if self.size else "")


@dataclass(frozen=True)
class Axis:
    name: str
    paths: tuple[str, ...]  # the scenario fields it sets
    kind: Grid | Choice | Uniform
    field: str  # where the file says it, for errors

    @property
    def random(self) -> bool:
        return not isinstance(self.kind, Grid)


@dataclass(frozen=True)
class Family:
    name: str
    base: str  # the base scenario as a command names it (a path, or a bundled name)
    source: str  # its file, for errors
    stem: str  # the scenario's default name
    data: dict = field(compare=False, repr=False)  # its TOML table
    axes: tuple[Axis, ...] = ()
    seeds: tuple[int, ...] = (0,)


@dataclass(frozen=True)
class Slice:
    name: str
    sample: int = 0  # a spread of this many flights (:func:`sample`)
    include: tuple[tuple[tuple[str, tuple], ...], ...] = ()  # (axis, accepted values) sets


@dataclass(frozen=True)
class CampaignSpec:
    name: str
    source: str
    description: str = ""
    seed: int = 0
    families: tuple[Family, ...] = ()
    slices: tuple[Slice, ...] = ()

    def slice(self, name: str) -> Slice:
        for s in self.slices:
            if s.name == name:
                return s
        known = ", ".join(s.name for s in self.slices) or "none"
        raise ConfigError("--slice", "slice", f"no slice {name!r} in {self.source} "
                                              f"(slices: {known})")

    @property
    def axis_names(self) -> list[str]:
        names: list[str] = []
        for fam in self.families:
            names += [a.name for a in fam.axes if a.name not in names]
        return names


@dataclass(frozen=True)
class Flight:
    """One flight of a campaign: its family, axis values, seed, and the scenario they make."""

    campaign: str
    family: str
    base: str  # the base scenario as the command names it
    source: str
    stem: str
    axes: tuple[tuple[str, Any], ...]  # (axis name, value), in the family's order
    seed: int
    overrides: tuple[tuple[str, Any], ...]  # (scenario field, value), applied to the base
    scenario_hash: str
    data: dict = field(compare=False, repr=False)  # the resolved scenario table

    @property
    def flight_id(self) -> str:
        return self.scenario_hash[:16]

    def value(self, name: str) -> Any:
        if name == "family":
            return self.family
        if name == "seed":
            return self.seed
        return dict(self.axes).get(name)

    @property
    def command(self) -> str:
        """The command that flies this flight alone, as the campaign flew it (in-process)."""
        args = ["mavhil", "fly", self.base, "--in-process"]
        for path, value in self.overrides:
            args += ["--override", override_arg(path, value)]
        return shlex.join(args)

    def scenario(self):
        """The flight's Scenario, read (and checked) as a scenario file is."""
        return parse_scenario(self.data, self.source, self.stem)


# ---------------------------------------------------------------- reading


def load_campaign(path: str | Path) -> CampaignSpec:
    """A campaign file; its families' scenarios relative to its folder (or bundled names)."""
    data, source = load_toml(path, "campaign")
    return parse_campaign(data, source, Path(path).parent, Path(path).stem)


def parse_campaign(data: dict, source: str, folder: Path = Path("."),
                   default_name: str = "campaign") -> CampaignSpec:
    r = Table(data, source)
    name = r.text("name", default_name)
    description = r.text("description", None) or ""
    seed = r.integer("seed", 0, ge=0)
    seeds = _seeds(r, (0,))
    common = _axes(r.sub("axes"))
    families = tuple(_family(t, common, seeds, folder) for t in r.tables("family"))
    if not families:
        raise r.error("family", "a campaign needs at least one [[family]]")
    names = [f.name for f in families]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise r.tables("family")[i].error("name", f"duplicate family name {n!r}")
    spec = CampaignSpec(name=name, source=source, description=description, seed=seed,
                        families=families)
    slices = _slices(r.sub("slices"), spec)
    r.done()
    return CampaignSpec(name=name, source=source, description=description, seed=seed,
                        families=families, slices=slices)


def _seeds(r: Table, default: tuple[int, ...]) -> tuple[int, ...]:
    """``seeds = N`` (0 … N−1) or a list of distinct non-negative integers."""
    if not r.has("seeds"):
        return default
    raw = r.raw("seeds")
    if isinstance(raw, int) and not isinstance(raw, bool):
        if not 1 <= raw <= 10_000:
            raise r.error("seeds", f"a count must be within [1, 10000], got {raw!r}")
        return tuple(range(raw))
    arr = r.array("seeds", kind="a count or a list of integers")
    seeds = tuple(arr.integer(k, ge=0) for k in arr.keys())
    if not seeds or len(set(seeds)) != len(seeds):
        raise r.error("seeds", f"must be a non-empty list of distinct integers, got {raw!r}")
    return seeds


def _axes(t: Table, prefix: str = "") -> tuple[Axis, ...]:
    """Every axis of an ``[axes]`` table; a nested table that is not an axis's own (``choice``
    or ``uniform``) is a dotted path (``link.up.latency_ms = …`` unquoted)."""
    out: list[Axis] = []
    for key in t.keys():
        raw = t.raw(key)
        name = f"{prefix}{key}"
        if isinstance(raw, dict) and not ({"choice", "uniform"} & set(raw)):
            out += _axes(t.sub(key), f"{name}.")
            continue
        out.append(_axis(t, key, name, raw))
    return tuple(out)


def _axis(t: Table, key: str, name: str, raw: Any) -> Axis:
    if name in RESERVED:
        raise t.error(key, f"{name!r} is not an axis: the campaign's seeds are `seeds`, its "
                           f"families [[family]]")
    paths = ALIASES.get(name) or (name,)
    for path in paths:
        try:
            parse_steps(path, t.source)
        except ConfigError as exc:
            raise t.error(key, f"not an axis name ({', '.join(ALIASES)}) nor a scenario field: "
                               f"{exc.problem}") from None
    if isinstance(raw, list):
        if not raw:
            raise t.error(key, "a grid axis needs at least one value")
        if len({_canonical(v) for v in raw}) != len(raw):
            raise t.error(key, f"repeated values in {raw!r}")
        kind: Grid | Choice | Uniform = Grid(tuple(raw))
    elif isinstance(raw, dict):
        a = t.sub(key)
        if a.has("choice") and a.has("uniform"):
            raise a.error("choice", "give choice or uniform, not both")
        if a.has("choice"):
            values = a.raw("choice")
            if not isinstance(values, list) or not values:
                raise a.error("choice", f"must be a non-empty list of values, got {values!r}")
            kind = Choice(tuple(values))
        else:
            lo, hi = a.vector("uniform", n=2)
            if not lo < hi:
                raise a.error("uniform", f"needs lo < hi, got [{lo:g}, {hi:g}]")
            kind = Uniform(lo, hi, a.integer("size", None, lo=1, hi=64),
                           a.integer("digits", 3, lo=0, hi=12))
        a.done()
    else:
        raise t.error(key, f"must be a list of values (a grid), {{choice = [...]}} or "
                           f"{{uniform = [lo, hi]}}, got {raw!r}")
    return Axis(name, paths, kind, t.field(key))


def _merged(common: tuple[Axis, ...], own: tuple[Axis, ...], t: Table) -> tuple[Axis, ...]:
    """The campaign's axes with the family's: a name in both is the family's; two axes that
    set the same scenario field are an error."""
    names = {a.name for a in own}
    axes = tuple(a for a in common if a.name not in names) + own
    seen: dict[str, Axis] = {}
    for a in axes:
        for p in a.paths:
            if p in seen:
                raise ConfigError(t.source, a.field, f"sets {p}, which {seen[p].field} sets "
                                                     f"already")
            seen[p] = a
    return axes


def _family(t: Table, common: tuple[Axis, ...], seeds: tuple[int, ...], folder: Path
            ) -> Family:
    name = t.text("name")
    if name in RESERVED or not name.replace("-", "").replace("_", "").isalnum():
        raise t.error("name", f"must be letters, digits, - and _ (and not 'family' or 'seed'), "
                              f"got {name!r}")
    written = t.text("scenario")
    path = _base_path(written, folder)
    try:
        data, source, stem = scenario_table(path)
    except ConfigError as exc:
        raise t.error("scenario", str(exc)) from None
    own = _axes(t.sub("axes"))
    fam = Family(name=name, base=_as_command_path(path, written), source=source, stem=stem,
                 data=data, axes=_merged(common, own, t), seeds=_seeds(t, seeds))
    t.done()
    _check_family(fam, t)
    return fam


def _base_path(written: str, folder: Path) -> str | Path:
    """A path relative to the campaign file's folder, or a bundled scenario's name."""
    p = Path(written)
    if p.suffix == ".toml" or "/" in written:
        return p if p.is_absolute() else folder / p
    return written  # a bundled name (testbed/scenarios/NAME.toml)


def _as_command_path(path: str | Path, written: str) -> str:
    """How a command names the base: a bundled name as it is, else the path from the
    current folder when it is below it, else absolute."""
    if isinstance(path, str):
        return path
    resolved = Path(path).resolve()
    try:
        return str(resolved.relative_to(Path.cwd()))
    except ValueError:
        return str(resolved)


def _check_family(fam: Family, t: Table) -> None:
    """Every grid value, every choice and both ends of every uniform range give a scenario
    that reads (the other axes at their first value), so that a wrong axis is named before
    anything flies; an error names the axis and its value."""
    first = {a.name: _first(a.kind) for a in fam.axes}
    for axis in fam.axes:  # each alone first: a wrong one is named, not the first checked
        data = apply_overrides(fam.data, _overrides((axis,), first, fam.seeds[0]), axis.field)
        try:
            parse_scenario(data, fam.source, fam.stem)
        except ConfigError as exc:
            hint = f"not an axis name ({', '.join(ALIASES)}) nor a scenario field: " \
                if "unknown key" in exc.problem else ""
            raise ConfigError(t.source, axis.field, f"{hint}{exc}") from None
    for axis in fam.axes:
        k = axis.kind
        values = k.values if isinstance(k, (Grid, Choice)) else \
            [[k.lo] * k.size, [k.hi] * k.size] if k.size else [k.lo, k.hi]
        for v in values:
            point = {**first, axis.name: v}
            data = apply_overrides(fam.data, _overrides(fam.axes, point, fam.seeds[0]),
                                   axis.field)
            try:
                parse_scenario(data, fam.source, fam.stem)
            except ConfigError as exc:
                raise ConfigError(t.source, axis.field, f"{v!r}: {exc}") from None


def _first(kind) -> Any:
    if isinstance(kind, (Grid, Choice)):
        return kind.values[0]
    return [kind.lo] * kind.size if kind.size else kind.lo


def _slices(t: Table, spec: CampaignSpec) -> tuple[Slice, ...]:
    out = []
    known = set(spec.axis_names) | set(RESERVED)
    for name in t.keys():
        s = t.sub(name)
        include = []
        for inc in s.tables("include"):
            conds = []
            for key in inc.keys():
                if key not in known:
                    raise inc.error(key, f"not an axis of this campaign (axes: "
                                         f"{', '.join(sorted(known))})")
                raw = inc.raw(key)  # a list: the accepted values ([[1, 0, 0]]: one list)
                conds.append((key, tuple(raw) if isinstance(raw, list) else (raw,)))
            if not conds:
                raise inc.error("family", "an include needs at least one axis = value")
            include.append(tuple(conds))
        sl = Slice(name=name, sample=s.integer("sample", 0, ge=0), include=tuple(include))
        if not sl.sample and not sl.include:
            raise s.error("sample", "a slice needs a sample or an [[include]]")
        s.done()
        out.append(sl)
    return tuple(out)


# ---------------------------------------------------------------- flights


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def scenario_hash(data: dict) -> str:
    """SHA-256 (hex) of a scenario table in canonical JSON: equal tables, equal flights."""
    return hashlib.sha256(_canonical(data).encode()).hexdigest()


def _overrides(axes: tuple[Axis, ...], values: dict, seed: int) -> list[tuple[str, Any]]:
    return [(p, values[a.name]) for a in axes for p in a.paths] + [("seed", seed)]


def _rng(spec_seed: int, family: str, grid: tuple, seed: int) -> np.random.Generator:
    digest = hashlib.sha256(_canonical([spec_seed, family, list(grid), seed]).encode()).digest()
    return np.random.default_rng([int.from_bytes(digest[i:i + 4], "little")
                                  for i in range(0, 16, 4)])


def expand(spec: CampaignSpec) -> list[Flight]:
    """Every flight of the campaign, family by family, grid point by grid point, seed by seed
    (a flight whose scenario another one already is, is listed once)."""
    flights: list[Flight] = []
    seen: set[str] = set()
    for fam in spec.families:
        grid = [a for a in fam.axes if not a.random]
        count = len(fam.seeds)
        for a in grid:
            count *= len(a.kind.values)
        if len(flights) + count > MAX_FLIGHTS:
            raise ConfigError(spec.source, "family", f"more than {MAX_FLIGHTS} flights")
        for point in itertools.product(*(a.kind.values for a in grid)):
            for seed in fam.seeds:
                rng = _rng(spec.seed, fam.name, point, seed)
                values = dict(zip((a.name for a in grid), point))
                for a in fam.axes:
                    if a.random:
                        values[a.name] = a.kind.draw(rng)
                flight = make_flight(spec.name, fam, tuple((a.name, values[a.name])
                                                           for a in fam.axes),
                                     _overrides(fam.axes, values, seed), seed)
                if flight.scenario_hash in seen:
                    continue
                seen.add(flight.scenario_hash)
                flights.append(flight)
    return flights


def make_flight(campaign: str, family: Family, axes: tuple, overrides: list, seed: int
                ) -> Flight:
    """The flight of ``family``'s base scenario with ``overrides`` (seed included) set."""
    data = apply_overrides(family.data, overrides)
    return Flight(campaign=campaign, family=family.name, base=family.base,
                  source=family.source, stem=family.stem, axes=axes, seed=seed,
                  overrides=tuple(overrides), scenario_hash=scenario_hash(data), data=data)


def family_of(name: str, scenario: str, folder: Path = Path(".")) -> Family:
    """A family of one base scenario (a path, or a bundled name) with no axes: flights made
    by :func:`make_flight` (``mavhil tune``'s)."""
    path = _base_path(scenario, folder)
    data, source, stem = scenario_table(path)
    return Family(name=name, base=_as_command_path(path, scenario), source=source, stem=stem,
                  data=data)


def _matches(flight: Flight, conds) -> bool:
    return all(any(_canonical(flight.value(k)) == _canonical(v) for v in accepted)
               for k, accepted in conds)


def select(flights: list[Flight], include) -> list[Flight]:
    """The flights that match any of the ``include`` condition sets (each: every axis one of
    its accepted values)."""
    return [f for f in flights if any(_matches(f, c) for c in include)]


def _coverage(flight: Flight, spec_axes: dict[str, bool]) -> set[tuple]:
    """What a flight shows: the family and seed, and each of its grid and choice axes' values
    (alone and in pairs)."""
    values = [("family", flight.family), ("seed", flight.seed)] + [
        (name, _canonical(v)) for name, v in flight.axes if spec_axes.get(name)]
    items: set[tuple] = {("one", *nv) for nv in values}
    items |= {("pair", *a, *b) for a, b in itertools.combinations(values, 2)}
    return items


def sample(flights: list[Flight], spec: CampaignSpec, n: int) -> list[Flight]:
    """A spread of ``n`` flights over the whole campaign, by greedy pairwise coverage: the
    families in turn, each time the flight of that family that shows the most (axis, value)
    and (axis, value) × (axis, value) combinations not yet shown (grid and choice axes,
    family and seed; the first such flight in the campaign's order on a tie)."""
    discrete = {a.name: not isinstance(a.kind, Uniform) for fam in spec.families
                for a in fam.axes}
    by_family: dict[str, list[tuple[Flight, set]]] = {}
    for f in flights:
        by_family.setdefault(f.family, []).append((f, _coverage(f, discrete)))
    order = [fam.name for fam in spec.families if fam.name in by_family]
    shown: set[tuple] = set()
    chosen: list[Flight] = []
    for k in range(min(n, len(flights))):
        candidates = by_family[order[k % len(order)]]
        if not candidates:
            candidates = next(c for c in by_family.values() if c)
        best = max(range(len(candidates)), key=lambda i: len(candidates[i][1] - shown))
        flight, items = candidates.pop(best)
        shown |= items
        chosen.append(flight)
    return chosen
