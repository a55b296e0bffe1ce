"""The link-latency suite: sweep one radio impairment over a scenario, classify each flight.

A sweep re-flies one scenario once per value of one impairment of the vehicle link (and per
setting of the companion's delay compensation), scores each flight from the plant's truth
(testbed/score.py) and classifies it. Everything here is pure: grids, scenario
rewriting, metrics from a scored flight, the verdicts and the table; the flying is
``testbed.run.run_scenario``, passed in.

Impairments (``PARAMETERS``), applied to both directions (``direction="both"``, the default:
"each way") or to one (``"up"`` plant → companion, ``"down"`` back), replacing the scenario's
value; ``fixed`` impairments (``--with loss=0.2``) are applied first, to the same directions:

- ``latency-ms``: fixed one-way delay (ms), 0–200;
- ``jitter-ms``: extra one-way delay drawn uniformly from [0, jitter] per packet (ms);
- ``loss``: packet loss probability, 0–0.4 (with ``burst-ms`` > 0 the long-run loss fraction);
- ``burst-ms``: mean outage length of the Gilbert–Elliott bursty loss (ms; needs ``loss`` > 0);
- ``baud``: UART rate of the radio (bit/s, 8N1), 9600–921600; 0 = unlimited.

Grids: ``NAME=START:STOP:STEP`` (STOP included when the steps land on it) or a list
``NAME=V1,V2,…``; a single ``NAME=V`` is a one-point sweep.

Signals (per radio frame, from the plant's truth as score.py defines them): the tilt error
``e(t)`` (deg) between the body's thrust axis and the target's (the pilot's tilt, the streamed
attitude, a trajectory's reference, or level), and the altitude error.

Metrics per flight: ``max_tilt_deg`` (of the body from level, airborne), ``attitude_rms_deg``
(``√(mean e²)`` over the whole flight), ``settle_s`` (the tilt settling time of the *step
segment*: the first segment whose target tilt steps by more than 1°, else ``start``),
``last_rms_deg`` (tilt error RMS over the hold window, the last segment's second half),
``alt_oscillation_m`` (the altitude error's RMS about its trend over the altitude window),
``crashed``, ``latency_ms_p50`` (the measured loop latency, sample → setpoint applied),
``frames_lost``, ``passed`` (the scenario's criteria).

Verdicts: ok / degraded / unstable (and error when the flight could not run) by
testbed/verdict.py's rule, the one ``mavhil fly`` applies (score.py): a sweep point's verdict is
its flight's ``score(result, thresholds)["verdict"]``.

Along the sweep, "degrades at" is the first value, in the order of a worsening link (rising
value; falling baud, with 0 = unlimited the best), whose verdict is degraded or unstable, and
"unstable at" the first that is unstable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mavhil.errors import ConfigError
from testbed.run import FlightError, run_scenario
from testbed.scenario import CHANNEL_KEYS, Scenario
from testbed.score import score, tilt_errors, to_jsonable
from testbed.verdict import VERDICTS, Thresholds, classify

__all__ = ["PARAMETERS", "Parameter", "Sweep", "Thresholds", "SweepPoint", "SweepResult",
           "parse_sweep", "parse_setting", "apply_impairment", "with_compensation",
           "flight_metrics", "classify", "run_sweep", "boundaries", "sweep_table", "to_json",
           "VERDICTS"]

@dataclass(frozen=True)
class Parameter:
    """One sweepable impairment: its ChannelSpec field, unit, admissible range and which way
    the link gets worse (+1: a larger value is worse; -1: a smaller one, 0 the best)."""

    name: str
    key: str  # ChannelSpec field
    unit: str
    lo: float
    hi: float
    worse: int = 1
    integer: bool = False

    def check(self, value: float, source: str) -> float:
        if not math.isfinite(value) or value < self.lo or value > self.hi:
            unit = f" {self.unit}" if self.unit else ""
            raise ConfigError(source, self.name, f"must be within [{self.lo:g}, {self.hi:g}]"
                                                 f"{unit}, got {value!r}")
        if self.integer:
            if value != int(value):
                raise ConfigError(source, self.name, f"must be a whole number, got {value!r}")
            if self.name == "baud" and 0 < value < 1200:
                raise ConfigError(source, self.name, f"must be 0 (unlimited) or ≥ 1200, got "
                                                     f"{value!r}")
            return int(value)
        return float(value)

    def order_key(self, value: float) -> float:
        """Sorts values from the best link to the worst."""
        if self.worse < 0:
            return -math.inf if value == 0 else -value
        return value


PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter("latency-ms", "latency_ms", "ms", 0.0, 10_000.0),
    Parameter("jitter-ms", "jitter_ms", "ms", 0.0, 10_000.0),
    Parameter("loss", "loss", "", 0.0, 0.99),
    Parameter("burst-ms", "burst_ms", "ms", 0.0, 60_000.0),
    Parameter("baud", "baud", "bit/s", 0.0, 10_000_000.0, worse=-1, integer=True),
)}
assert all(p.key in CHANNEL_KEYS for p in PARAMETERS.values())


@dataclass(frozen=True)
class Sweep:
    parameter: Parameter
    values: tuple[float, ...]


def _parameter(name: str, source: str) -> Parameter:
    p = PARAMETERS.get(name.strip())
    if p is None:
        raise ConfigError(source, "parameter", f"unknown impairment {name.strip()!r} (known: "
                                               f"{', '.join(PARAMETERS)})")
    return p


def _number(text: str, source: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(source, what, f"not a number: {text.strip()!r}") from None
    if not math.isfinite(v):
        raise ConfigError(source, what, f"must be finite, got {text.strip()!r}")
    return v


def parse_sweep(text: str, source: str = "--sweep") -> Sweep:
    """``latency-ms=0:200:20`` (start:stop:step, stop included when the grid lands on it, to
    1e-9 of a step), ``baud=9600,19200,57600`` or ``loss=0.1``. ConfigError on anything else."""
    if "=" not in text:
        raise ConfigError(source, "sweep", f"want NAME=START:STOP:STEP or NAME=V1,V2,…, got "
                                           f"{text!r}")
    name, _, spec = text.partition("=")
    p = _parameter(name, source)
    spec = spec.strip()
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ConfigError(source, p.name, f"a range is START:STOP:STEP, got {spec!r}")
        start, stop, step = (_number(x, source, p.name) for x in parts)
        if step <= 0:
            raise ConfigError(source, p.name, f"STEP must be > 0, got {step:g}")
        if stop < start:
            raise ConfigError(source, p.name, f"STOP {stop:g} is below START {start:g}")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > 1000:
            raise ConfigError(source, p.name, f"{n} points is too many (at most 1000)")
        raw = [start + i * step for i in range(n)]
        raw = [round(v, 12) for v in raw]  # 0.1 * 3 → 0.3, not 0.30000000000000004
    else:
        raw = [_number(x, source, p.name) for x in spec.split(",") if x.strip()]
        if not raw:
            raise ConfigError(source, p.name, "no values")
    values = tuple(p.check(v, source) for v in raw)
    if len(set(values)) != len(values):
        raise ConfigError(source, p.name, f"repeated values in {spec!r}")
    return Sweep(p, values)


def parse_setting(text: str, source: str = "--with") -> tuple[Parameter, float]:
    """``loss=0.2``: one fixed impairment applied under the sweep."""
    name, eq, value = text.partition("=")
    if not eq:
        raise ConfigError(source, "setting", f"want NAME=VALUE, got {text!r}")
    p = _parameter(name, source)
    return p, p.check(_number(value, source, p.name), source)


def apply_impairment(scenario: Scenario, parameter: Parameter | str, value: float,
                     direction: str = "both") -> Scenario:
    """The scenario with the vehicle link's ``parameter`` set to ``value`` in ``direction``
    (``both`` | ``up`` | ``down``); everything else, seed included, unchanged."""
    p = _parameter(parameter, "apply_impairment") if isinstance(parameter, str) else parameter
    if direction not in ("both", "up", "down"):
        raise ValueError(f"direction must be both, up or down, got {direction!r}")
    v = p.check(value, scenario.source_file)
    link = scenario.link
    up = replace(link.up, **{p.key: v}) if direction in ("both", "up") else link.up
    down = replace(link.down, **{p.key: v}) if direction in ("both", "down") else link.down
    return replace(scenario, link=replace(link, up=up, down=down))


def with_compensation(scenario: Scenario, on: bool) -> Scenario:
    """The scenario with the companion's delay compensation (FlightConfig.delay_compensation)
    on or off."""
    return replace(scenario, companion=replace(scenario.companion, delay_compensation=bool(on)))


# ---------------------------------------------------------------- metrics and verdicts


def _step_segment(report: dict) -> str:
    for name, seg in report["segments"].items():
        if "target_deg" in seg.get("tilt", {}):
            return name
    return "start"


def flight_metrics(result, report: dict) -> dict:
    """The sweep's figures for one flight (``result`` from run_scenario, ``report`` its
    score()); see the module docstring. Also the last segment's three peak errors."""
    _, e = tilt_errors(result)
    segs = report["segments"]
    step = _step_segment(report)
    f = report["flight"]
    st = report["stability"]
    return {
        "max_tilt_deg": f["max_tilt_deg"],
        "attitude_rms_deg": float(np.sqrt(np.mean(e * e))) if len(e) else math.nan,
        "step_segment": step,
        "settle_s": segs.get(step, {}).get("tilt", {}).get("settling_time_s", math.nan),
        "last_segment": st["last_segment"],
        "last_rms_deg": st["last_rms_deg"],
        "last_peaks_deg": st["last_peaks_deg"],
        "alt_oscillation_m": st["alt_oscillation_m"],
        "crashed": bool(f["crashed"]),
        "latency_ms_p50": f["latency_ms_p50"],
        "latency_ms_p99": f["latency_ms_p99"],
        "frames_lost": int(f["frames_lost"]),
        "motor_cuts": int(f["motor_cuts"]),
        "passed": bool(report["criteria_passed"]),
        "failed": [c["metric"] for c in report["criteria"] if not c["passed"]],
    }


# ---------------------------------------------------------------- the sweep


@dataclass
class SweepPoint:
    value: float
    compensation: bool
    verdict: str
    reasons: list[str]
    metrics: dict = field(default_factory=dict)
    wall_s: float = math.nan


@dataclass
class SweepResult:
    scenario: Scenario
    sweep: Sweep
    direction: str
    fixed: tuple[tuple[str, float], ...]
    transport: str
    thresholds: Thresholds
    points: list[SweepPoint]

    def series(self, compensation: bool) -> list[SweepPoint]:
        return [p for p in self.points if p.compensation == compensation]


def run_sweep(scenario: Scenario, sweep: Sweep, *, compensation: tuple[bool, ...] = (True, False),
              direction: str = "both", fixed: tuple[tuple[Parameter, float], ...] = (),
              thresholds: Thresholds = Thresholds(), in_process: bool = False,
              runner=None, on_point=None) -> SweepResult:
    """Fly the scenario at every value of the sweep, for each compensation setting (True: on).

    ``runner(scenario, in_process=…) -> FlightResult`` defaults to run_scenario;
    ``on_point(point)`` is told of each point as it is flown (progress)."""
    runner = runner or run_scenario
    base = scenario
    for p, v in fixed:
        base = apply_impairment(base, p, v, direction)
    points = []
    for value in sweep.values:
        impaired = apply_impairment(base, sweep.parameter, value, direction)
        for comp in compensation:
            sc = with_compensation(impaired, comp)
            try:
                result = runner(sc, in_process=in_process)
            except FlightError as exc:
                point = SweepPoint(value, comp, "error", [str(exc)])
            else:
                report = score(result, thresholds)
                point = SweepPoint(value, comp, report["verdict"], report["verdict_reasons"],
                                   flight_metrics(result, report), result.wall_s)
            points.append(point)
            if on_point is not None:
                on_point(point)
    return SweepResult(scenario, sweep, direction, tuple((p.name, v) for p, v in fixed),
                       "in-process" if in_process else "udp", thresholds, points)


def boundaries(result: SweepResult) -> dict:
    """Per compensation setting flown ("on"/"off"), along a worsening link: ``degrades_at``,
    the first value whose verdict is not ok, and ``unstable_at``, the first unstable (or
    error) one (None: none in the sweep); ``ok_up_to`` and ``stable_up_to``, the values just
    before them (the whole sweep's worst when none; None when the first point already is)."""
    out = {}
    key = result.sweep.parameter.order_key
    for comp in (True, False):
        pts = sorted(result.series(comp), key=lambda p: key(p.value))
        if not pts:
            continue
        side = {}
        for name, bad in (("degrades_at", lambda p: p.verdict != "ok"),
                          ("unstable_at", lambda p: p.verdict in ("unstable", "error"))):
            i = next((i for i, p in enumerate(pts) if bad(p)), len(pts))
            side[name] = pts[i].value if i < len(pts) else None
            side["ok_up_to" if name == "degrades_at" else "stable_up_to"] = \
                pts[i - 1].value if i > 0 else None
        out["on" if comp else "off"] = side
    return out


# ---------------------------------------------------------------- output


def _fmt(v, width: int, digits: str = ".3g") -> str:
    if isinstance(v, bool):
        s = "yes" if v else "no"
    elif v is None or (isinstance(v, float) and not math.isfinite(v)):
        s = "—"
    elif isinstance(v, float):
        s = format(v, digits) if abs(v) < 10_000 else f"{v:.0f}"
    else:
        s = str(v)
    return f"{s:>{width}}"


def _value_text(p: Parameter, v, none: str = "none in the sweep") -> str:
    if v is None:
        return none
    if p.name == "baud" and v == 0:
        return "unlimited"
    return f"{v:g} {p.unit}".strip()


def sweep_table(result: SweepResult) -> str:
    """The sweep as a text table, with where the loop degrades and goes unstable."""
    p = result.sweep.parameter
    sc = result.scenario
    ways = {"both": "each way", "up": "plant → companion", "down": "companion → plant"}
    fixed = "".join(f", {n}={v:g}" for n, v in result.fixed)
    lines = [f"latency sweep: {sc.name} ({result.transport}, lockstep), {p.name} "
             f"{ways[result.direction]}{fixed}",
             f"step segment: {_first(result, 'step_segment')}; last segment: "
             f"{_first(result, 'last_segment')}; unstable = crash, or hold tilt rms > "
             f"{result.thresholds.unstable_rms_deg:g}°, or diverging oscillation, or altitude "
             f"oscillation > {result.thresholds.unstable_alt_m:g} m rms (testbed/verdict.py)",
             ""]
    cols = [(f"{p.name}", 11), ("comp", 5), ("max tilt°", 10), ("att rms°", 9),
            ("settle s", 9), ("last rms°", 10), ("alt osc m", 10), ("crash", 6), ("loop ms", 8),
            ("lost", 6),
            ("verdict", 10)]
    head = "".join(f"{c:>{w}}" for c, w in cols)
    lines += [head, "-" * (len(head) + 16)]
    first_bad: dict[bool, float | None] = {}
    first_unstable: dict[bool, float | None] = {}
    b = boundaries(result)
    for comp in (True, False):
        side = b.get("on" if comp else "off", {})
        first_bad[comp] = side.get("degrades_at")
        first_unstable[comp] = side.get("unstable_at")
    for pt in result.points:
        m = pt.metrics
        v = "unlimited" if p.name == "baud" and pt.value == 0 else f"{pt.value:g}"
        row = (f"{v:>11}{'on' if pt.compensation else 'off':>5}"
               + _fmt(m.get("max_tilt_deg"), 10) + _fmt(m.get("attitude_rms_deg"), 9)
               + _fmt(m.get("settle_s"), 9) + _fmt(m.get("last_rms_deg"), 10)
               + _fmt(m.get("alt_oscillation_m"), 10)
               + _fmt(m.get("crashed"), 6) + _fmt(m.get("latency_ms_p50"), 8, ".4g")
               + _fmt(m.get("frames_lost"), 6)
               + f"{pt.verdict if pt.verdict == 'ok' else pt.verdict.upper():>10}")
        marks = []
        if pt.value == first_unstable[pt.compensation]:
            marks.append("← unstable")
        elif pt.value == first_bad[pt.compensation]:
            marks.append("← degrades")
        if pt.reasons and pt.verdict != "ok":
            marks.append("(" + "; ".join(pt.reasons) + ")")
        lines.append(row + ("  " + " ".join(marks) if marks else ""))
    lines.append("")
    for comp_name, side in b.items():
        lines.append(f"compensation {comp_name}: degrades at {_value_text(p, side['degrades_at'])}"
                     f", unstable at {_value_text(p, side['unstable_at'])} (meets the criteria "
                     f"up to {_value_text(p, side['ok_up_to'], 'no value swept')}, stable up to "
                     f"{_value_text(p, side['stable_up_to'], 'no value swept')})")
    return "\n".join(lines)


def _first(result: SweepResult, key: str) -> str:
    for pt in result.points:
        if key in pt.metrics:
            return pt.metrics[key]
    return "—"


def to_json(result: SweepResult) -> dict:
    """One JSON-ready object: the sweep, each point's verdict and metrics, the boundaries."""
    p = result.sweep.parameter
    return to_jsonable({
        "scenario": result.scenario.name, "parameter": p.name, "unit": p.unit,
        "direction": result.direction, "fixed": dict(result.fixed),
        "values": list(result.sweep.values), "transport": result.transport,
        "thresholds": {"unstable_rms_deg": result.thresholds.unstable_rms_deg,
                       "growth": result.thresholds.growth,
                       "unstable_alt_m": result.thresholds.unstable_alt_m,
                       "tilt_band_deg": result.scenario.scoring.tilt_band_deg},
        "points": [{"value": pt.value, "compensation": pt.compensation,
                    "verdict": pt.verdict, "reasons": pt.reasons, "wall_s": pt.wall_s,
                    **pt.metrics} for pt in result.points],
        "boundaries": boundaries(result),
    })
