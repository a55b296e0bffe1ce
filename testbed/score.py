"""Scoring a scripted flight from the plant's truth, against the scenario's criteria.

The flight is cut into segments at the timeline's events (``start`` until the first, then one
per event, named by it). Signals, sampled once per radio frame from ``plant.truth()``:

- ``tilt``: the angle (deg) between the body's thrust axis ``R(q) e_z`` and the target's
  ``R(q_d) e_z``. The target is level, or the pilot's tilt (``θ = min(arcsin(K_s α),
  θ_max)``, ``α = |(x, y)| α_max`` toward ``γ = atan2(y, x)``: companion/control/pilot.py,
  default gains, pilot facing north), or the attitude the ground station streams. Yaw is not
  part of it (it is the pilot's heading hold). Metrics: ``settling_time_s`` (from the segment's
  start until the error stays within ``scoring.tilt_band_deg``; NaN if it never does),
  ``rms_deg``, ``max_deg``, ``steady_state_deg`` (mean over the segment's last 0.5 s),
  ``steady_state_change_deg`` (that minus the previous segment's: what the event left the
  hold with, apart from the error it already had; absent for the first segment), and
  ``max_tilt_deg`` (of the body from level). When the target tilt steps by more than 1° at the
  segment's start, also ``rise_time_s`` (10 → 90 % of the response's final value, as
  ``stepinfo``: :func:`_rise`) and ``overshoot_pct`` (past the target) of the tilt projected
  on the target's bearing.
- ``altitude`` (m, up) against the altitude target (the take-off altitude; the start height
  of an airborne start; 0 after ``land``; a trajectory's reference height, frame by frame,
  then without rise time and overshoot): ``rise_time_s`` (10 → 90 % of the step from the
  segment's start to its final value), ``settling_time_s`` (within ``max(altitude_band · |step|,
  altitude_band_min_m)``), ``overshoot_pct``, ``steady_state_error_m`` (target − mean of the
  last 0.5 s), ``rms_error_m``, ``max_error_m``.

With a ``[trajectory]`` (the tilting tri-rotor; companion/trajectory.py) the tilt target
is the reference attitude's thrust axis, the altitude target the reference height, and each
segment also has (truth against the reference at the same plant time):

- ``position``: the distance ``|p − p_ref|`` (m): ``rms_error_m``, ``max_error_m``,
  ``steady_state_error_m`` (mean over the last 0.5 s), ``rms_horizontal_m``,
  ``rms_vertical_m``, ``max_vertical_m``;
- ``attitude``: the rotation angle between the attitude and the reference attitude (deg, yaw
  included): ``rms_deg``, ``max_deg``; the per-axis ZYX Euler errors to φ_ref, θ_ref, ψ_ref
  ``roll_max_deg``, ``pitch_max_deg``, ``yaw_max_deg`` (and ``roll_rms_deg``,
  ``pitch_rms_deg``); and the tilt from level ``tilt_rms_deg``, ``tilt_max_deg`` (for the
  level-attitude trajectories, the attitude error that matters).

The verdict (``"verdict"``: ok / degraded / unstable, with ``"verdict_reasons"``) is
testbed/verdict.py's rule, the one ``mavhil latency`` applies too: ``"passed"`` is
``verdict == "ok"`` (the criteria, ``"criteria_passed"``, and no instability: a crash, a tilt
or altitude limit cycle, a diverging oscillation at the end of the flight); ``"stability"``
holds the figures it judged.

Flight metrics: ``crashed`` (a plant 'crash' event), ``took_off`` (the vehicle left the
ground at some frame), ``arming_refused`` (the companion's "Arming refused" texts),
``max_tilt_deg`` (airborne),
``latency_ms_p50/p99/max`` (every applied setpoint, sample → applied), ``frames_lost`` (radio
losses both ways, queue overflows, lockstep timeouts), ``compute_us_p50/p99`` (the companion's
per-frame work), ``commands_refused``, ``motor_cuts``, ``final_altitude_m``,
``realtime_factor``. Their names are testbed/metrics.py's, checked when a scenario loads.

**The verdict**: every criterion passes, and a scenario with a ``takeoff`` in its timeline took
off (the implicit criterion ``flight.took_off = true``: a flight whose arming was refused never
passes). The table lists what the vehicle warned of (STATUSTEXT severity ≤ WARNING).
"""

from __future__ import annotations

import math

import numpy as np

from mavhil.geometry import euler_to_quat, quat_to_euler
from testbed.run import FlightResult
from testbed.scenario import Scenario
from testbed.verdict import TAIL_S, Thresholds, classify, stability_metrics

__all__ = ["score", "summary_table", "to_jsonable", "segments", "references", "altitude_targets",
           "tilt_errors"]

K_S, ALPHA_MAX, TILT_MAX = 1.0, 0.7, 0.6  # companion/control/pilot.py PilotGains defaults


def _thrust_axis(q) -> np.ndarray:
    """World direction of body z: the third column of R(q) (n × 3 for n quaternions)."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    w, x, y, z = q.T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def _pilot_axis(x: float, y: float) -> np.ndarray:
    rho = min(1.0, math.hypot(x, y))
    if rho == 0.0:
        return np.array([0.0, 0.0, 1.0])
    th = min(math.asin(min(1.0, K_S * rho * ALPHA_MAX)), TILT_MAX)
    g = math.atan2(y, x)
    # body z tilted by θ so the thrust (−z) leans toward bearing γ
    return np.array([-math.sin(th) * math.cos(g), -math.sin(th) * math.sin(g), math.cos(th)])


def segments(result: FlightResult) -> list[tuple[str, float, float]]:
    """(name, t0, t1) of every segment: ``start``, then one from each fired event."""
    t_end = result.log.t[-1] + (result.log.t[1] - result.log.t[0] if len(result.log.t) > 1 else 0)
    marks = [("start", 0.0)] + [(name, t) for t, name, _ in result.log.fired]
    out = []
    for i, (name, t0) in enumerate(marks):
        t1 = marks[i + 1][1] if i + 1 < len(marks) else t_end
        out.append((name, t0, t1))
    return out


def references(result: FlightResult, t: np.ndarray):
    """The trajectory's reference at each frame: positions (n × 3, NED), Euler angles (n × 3)
    and attitudes (n × 4); None without a trajectory."""
    tr = result.scenario.trajectory
    if tr is None:
        return None
    refs = [tr.reference(float(x)) for x in t]
    p = np.array([r.p_w for r in refs]).reshape(-1, 3)
    e = np.array([r.euler for r in refs]).reshape(-1, 3)
    q = np.array([euler_to_quat(*r.euler) for r in refs]).reshape(-1, 4)
    return p, e, q


def altitude_targets(result: FlightResult, t: np.ndarray) -> np.ndarray:
    sc = result.scenario
    target = np.full(len(t), np.nan)
    refs = references(result, t) if sc.trajectory is not None else None
    if refs is not None:  # the reference height, until a kill or disarm
        target = -refs[0][:, 2]
        for tf, _, action in result.log.fired:
            if action in ("kill", "disarm"):
                target[t >= tf - 1e-9] = np.nan
        return target
    current = -sc.initial.position[2] if sc.initial.mode is not None else math.nan
    events = {e.name: e for e in sc.timeline}
    changes = [(0.0, current)]
    for tf, name, action in result.log.fired:
        ev = events[name]
        if action == "takeoff":
            changes.append((tf, ev.altitude))
        elif action == "land":
            changes.append((tf, 0.0))
        elif action in ("kill", "disarm"):
            changes.append((tf, math.nan))
    for tf, value in changes:
        target[t >= tf - 1e-9] = value
    return target


def _last_change(t: np.ndarray, target: np.ndarray) -> float:
    """When ``target`` last changed value (a step; a moving reference changes every frame and
    counts as not stepping), s; 0 if never."""
    if len(target) < 2:
        return 0.0
    a, b = target[:-1], target[1:]
    changed = ~((a == b) | (np.isnan(a) & np.isnan(b)))
    if np.count_nonzero(changed) > 0.5 * len(changed):  # a moving reference
        return 0.0
    idx = np.nonzero(changed)[0]
    return float(t[idx[-1] + 1]) if len(idx) else 0.0


def _settling(t: np.ndarray, err: np.ndarray, band: float, t0: float) -> float:
    out = np.abs(err) > band
    if not out.any():
        return 0.0
    if out[-1]:
        return math.nan
    last = np.nonzero(out)[0][-1]
    return float(t[last + 1] - t0)


def _rise(t: np.ndarray, y: np.ndarray, y0: float, r: float, y_end: float | None = None
          ) -> float:
    """10 → 90 % rise time (s) of the response ``y`` from ``y0`` toward the reference ``r``.

    As textbooks and MATLAB's ``stepinfo`` define it, the percentages are of the response's own
    final value ``y_end`` (:func:`_final`), not of the reference: how far
    that is from ``r`` is the steady-state error, scored apart (``steady_state_deg``, the
    settling band). Against the reference, a 12° tilt step that settled 1.5° short on the
    estimator's accelerometer bias "never rose". A response that ends less than half the step
    from where it began did not rise: NaN. ``y_end`` None: the reference (a step's own rise)."""
    d = r - y0
    if y_end is not None:
        if abs(y_end - y0) < 0.5 * abs(d):
            return math.nan
        d = y_end - y0
    s = (y - y0) / d
    lo, hi = np.nonzero(s >= 0.1)[0], np.nonzero(s >= 0.9)[0]
    if len(lo) == 0 or len(hi) == 0:
        return math.nan
    return float(t[hi[0]] - t[lo[0]])


def _final(t: np.ndarray, y: np.ndarray, t0: float, t1: float) -> float:
    """A segment's final value: the mean over its last ``TAIL_S``, or its second half when
    that is shorter (the last 0.5 s of a 0.6 s segment is mostly the rise; a single last sample
    is a point of whatever ringing is left)."""
    m = t >= max(t1 - TAIL_S, 0.5 * (t0 + t1)) - 1e-9
    return float(y[m].mean()) if m.any() else float(y[-1])


def _tail(t: np.ndarray, t1: float) -> np.ndarray:
    m = t >= t1 - TAIL_S - 1e-9
    return m if m.any() else np.ones(len(t), bool)


def _pct(xs, q: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return float(s[min(len(s) - 1, int(q * len(s)))])


def _steady_state_changes(segs: dict, cuts) -> None:
    """Each segment's ``tilt.steady_state_change_deg``: its steady state minus the previous
    segment's (an upset's recovery judged against the hover it interrupted, whose error the
    estimator's floor already set: issue 16)."""
    for (prev, _, _), (name, _, _) in zip(cuts, cuts[1:]):
        before, after = segs[prev].get("tilt"), segs[name].get("tilt")
        if before is not None and after is not None:
            after["steady_state_change_deg"] = (after["steady_state_deg"]
                                                - before["steady_state_deg"])


def _target_axes(result: FlightResult, refs) -> np.ndarray:
    """The target thrust axis per frame: the reference's, the streamed attitude's, or the
    pilot's tilt."""
    if refs is not None:
        return _thrust_axis(refs[2])
    log = result.log
    target_axis = np.empty((len(log.t), 3))
    for k, (stick, att) in enumerate(zip(log.stick, log.attitude_cmd)):
        target_axis[k] = _thrust_axis(att)[0] if att is not None else _pilot_axis(stick[0],
                                                                                stick[1])
    return target_axis


def tilt_errors(result: FlightResult) -> tuple[np.ndarray, np.ndarray]:
    """(t s, e deg): the tilt error per frame (the module docstring's ``tilt``)."""
    t = np.asarray(result.log.t)
    axis = _thrust_axis(np.asarray(result.log.q_wb))
    target = _target_axes(result, references(result, t))
    return t, np.degrees(np.arccos(np.clip(np.sum(axis * target, axis=1), -1.0, 1.0)))


def score(result: FlightResult, thresholds: Thresholds = Thresholds()) -> dict:
    """The metrics of the flight and its verdict (see the module docstring; ``thresholds``:
    where it counts as unstable, testbed/verdict.py)."""
    sc: Scenario = result.scenario
    log = result.log
    t = np.asarray(log.t)
    q = np.asarray(log.q_wb)
    alt = -np.asarray(log.p_w)[:, 2]
    axis = _thrust_axis(q)
    tilt = np.degrees(np.arccos(np.clip(axis[:, 2], -1.0, 1.0)))
    refs = references(result, t)
    target_axis = _target_axes(result, refs)
    tilt_err = np.degrees(np.arccos(np.clip(np.sum(axis * target_axis, axis=1), -1.0, 1.0)))
    alt_target = altitude_targets(result, t)
    if refs is not None:
        track = _tracking_errors(np.asarray(log.p_w), q, tilt, refs)
    scoring = sc.scoring

    segs = {}
    cuts = segments(result)
    for name, t0, t1 in cuts:
        m = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        seg: dict = {"t0_s": t0, "t1_s": t1}
        if m.sum() >= 2:
            ts, tail = t[m], _tail(t[m], t1)
            e = tilt_err[m]
            tl = {"settling_time_s": _settling(ts, e, scoring.tilt_band_deg, t0),
                  "rms_deg": float(np.sqrt(np.mean(e * e))), "max_deg": float(e.max()),
                  "steady_state_deg": float(e[tail].mean()),
                  "max_tilt_deg": float(tilt[m].max())}
            k0 = int(np.nonzero(m)[0][0])
            before = target_axis[k0 - 1] if k0 > 0 else np.array([0.0, 0.0, 1.0])
            after = target_axis[np.nonzero(m)[0][-1]]
            step = math.degrees(math.acos(max(-1.0, min(1.0, float(before @ after)))))
            if step > 1.0 and refs is None:  # a step of the target (not a moving reference)
                horiz = -after[:2]
                hn = np.linalg.norm(horiz)
                th_d = math.degrees(math.asin(min(1.0, hn)))
                if hn > 1e-9:
                    proj = np.degrees(np.arcsin(np.clip((-axis[m][:, :2] @ (horiz / hn)),
                                                        -1.0, 1.0)))
                    y0 = float(np.degrees(np.arcsin(np.clip(-axis[k0][:2] @ (horiz / hn), -1, 1))))
                    tl["rise_time_s"] = _rise(ts, proj, y0, th_d, _final(ts, proj, t0, t1))
                    tl["overshoot_pct"] = max(0.0, float((proj.max() - th_d) / abs(th_d - y0)
                                                         * 100.0)) if th_d != y0 else 0.0
                    tl["target_deg"] = th_d
            seg["tilt"] = tl
            r = alt_target[m]
            if np.isfinite(r[-1]):
                rr = float(r[-1])
                y = alt[m]
                y0 = float(y[0])
                moving = refs is not None  # a moving reference: errors per frame, no step
                err = (r if moving else rr) - y
                dstep = 0.0 if moving else rr - y0
                band = max(scoring.altitude_band * abs(dstep), scoring.altitude_band_min_m)
                a = {"target_m": rr, "start_m": y0,
                     "settling_time_s": _settling(ts, err, band, t0),
                     "steady_state_error_m": float(err[tail].mean()),
                     "rms_error_m": float(np.sqrt(np.mean(err * err))),
                     "max_error_m": float(np.abs(err).max())}
                if not moving and abs(dstep) > band:
                    a["rise_time_s"] = _rise(ts, y, y0, rr, _final(ts, y, t0, t1))
                    a["overshoot_pct"] = max(0.0, float(np.max((y - rr) * np.sign(dstep))
                                                        / abs(dstep) * 100.0))
                seg["altitude"] = a
            if refs is not None:
                seg.update(_tracking_metrics(track, m, tail))
        segs[name] = seg
    _steady_state_changes(segs, cuts)

    airborne = ~np.asarray(log.on_ground, bool)
    lat_ms = [x * 1e3 for x in result.latencies]
    flight = {
        "crashed": any(kind == "crash" for _, kind, _ in result.plant_events),
        "took_off": bool(airborne.any()),
        "arming_refused": sum("Arming refused" in str(x) for _, _, x in log.texts),
        "max_tilt_deg": float(tilt[airborne].max()) if airborne.any() else 0.0,
        "latency_ms_p50": _pct(lat_ms, 0.5), "latency_ms_p99": _pct(lat_ms, 0.99),
        "latency_ms_max": max(lat_ms) if lat_ms else math.nan,
        "frames_lost": result.up_lost + result.down_lost + result.lockstep_timeouts,
        "up_lost": result.up_lost, "down_lost": result.down_lost,
        "lockstep_timeouts": result.lockstep_timeouts,
        "compute_us_p50": _pct(result.compute_us, 0.5),
        "compute_us_p99": _pct(result.compute_us, 0.99),
        "commands_refused": result.commands_refused, "motor_cuts": result.motor_cuts,
        "final_altitude_m": float(alt[-1]), "duration_s": sc.duration_s,
        "wall_s": result.wall_s, "realtime_factor": result.realtime_factor,
        "frames": result.frames,
    }
    checks = []
    for c in sc.criteria:
        value = _lookup(c.metric, flight, segs)
        checks.append({"metric": c.metric, "value": value, "limit": c.describe(),
                       "passed": c.check(value)})
    if any(e.action == "takeoff" for e in sc.timeline) and \
            not any(c.metric == "flight.took_off" for c in sc.criteria):
        checks.append({"metric": "flight.took_off", "value": flight["took_off"],
                       "limit": "= true (a take-off in the timeline)",
                       "passed": flight["took_off"]})
    criteria_passed = all(ch["passed"] for ch in checks)
    stability = stability_metrics(t, tilt_err, alt_target - alt, cuts[-1],
                                  _last_change(t, alt_target), thresholds)
    verdict, why = classify({**stability, "crashed": flight["crashed"],
                             "passed": criteria_passed,
                             "failed": [ch["metric"] for ch in checks if not ch["passed"]]},
                            thresholds, scoring.tilt_band_deg)
    return {"scenario": sc.name, "transport": result.transport,
            "controller": sc.companion.controller,
            "passed": verdict == "ok", "verdict": verdict, "verdict_reasons": why,
            "criteria_passed": criteria_passed, "criteria": checks, "stability": stability,
            "flight": flight, "segments": segs,
            "plant_events": [{"t": te, "kind": k, "text": x} for te, k, x in result.plant_events],
            "texts": [{"t": te, "severity": sev, "text": x} for te, sev, x in result.log.texts]}


def _tracking_errors(p: np.ndarray, q: np.ndarray, tilt: np.ndarray, refs) -> dict:
    """Per frame: position error vector (m), attitude angle to the reference (deg), Euler
    errors (deg, wrapped), tilt from level (deg)."""
    p_ref, e_ref, q_ref = refs
    dp = p - p_ref
    # angle of q_ref* ⊗ q: 2 acos |⟨q_ref, q⟩|
    dots = np.abs(np.sum(q * q_ref, axis=1))
    ang = np.degrees(2.0 * np.arccos(np.clip(dots, -1.0, 1.0)))
    eul = np.array([quat_to_euler(x) for x in q]).reshape(-1, 3)
    de = np.degrees((eul - e_ref + np.pi) % (2.0 * np.pi) - np.pi)
    return {"dp": dp, "angle": ang, "euler": de, "tilt": tilt}


def _tracking_metrics(track: dict, m: np.ndarray, tail: np.ndarray) -> dict:
    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))

    dp = track["dp"][m]
    dist = np.linalg.norm(dp, axis=1)
    de, ang, tilt = track["euler"][m], track["angle"][m], track["tilt"][m]
    return {
        "position": {"rms_error_m": rms(dist), "max_error_m": float(dist.max()),
                     "steady_state_error_m": float(dist[tail].mean()),
                     "rms_horizontal_m": rms(np.linalg.norm(dp[:, :2], axis=1)),
                     "rms_vertical_m": rms(dp[:, 2]),
                     "max_vertical_m": float(np.abs(dp[:, 2]).max())},
        "attitude": {"rms_deg": rms(ang), "max_deg": float(ang.max()),
                     "roll_rms_deg": rms(de[:, 0]), "pitch_rms_deg": rms(de[:, 1]),
                     "roll_max_deg": float(np.abs(de[:, 0]).max()),
                     "pitch_max_deg": float(np.abs(de[:, 1]).max()),
                     "yaw_max_deg": float(np.abs(de[:, 2]).max()),
                     "tilt_rms_deg": rms(tilt), "tilt_max_deg": float(tilt.max())},
    }


def _lookup(metric: str, flight: dict, segs: dict):
    parts = metric.split(".")
    if parts[0] == "flight":
        return flight.get(parts[1])
    return segs.get(parts[0], {}).get(parts[1], {}).get(parts[2])


def to_jsonable(obj):
    """NaN and infinities → None (JSON has none), tuples → lists, numpy scalars → Python."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def summary_table(report: dict) -> str:
    """The report as text: segments, flight figures, criteria and the verdict."""
    lines = [f"scenario {report['scenario']} ({report['transport']}"
             + (f", controller {report['controller']})" if report.get("controller") else ")"), ""]
    cols = [("tilt", "settling_time_s", "tilt settle s"), ("tilt", "rise_time_s", "tilt rise s"),
            ("tilt", "overshoot_pct", "tilt OS %"), ("tilt", "rms_deg", "tilt rms°"),
            ("tilt", "max_tilt_deg", "max tilt°"),
            ("altitude", "settling_time_s", "alt settle s"),
            ("altitude", "rise_time_s", "alt rise s"), ("altitude", "overshoot_pct", "alt OS %"),
            ("altitude", "steady_state_error_m", "alt ss m"),
            ("altitude", "rms_error_m", "alt rms m")]
    # each column one wider than its longest heading ("tilt settle s"), so headings never touch
    head = f"{'segment':<16}{'from s':>7}{'to s':>7}" + "".join(f"{c[2]:>14}" for c in cols)
    lines.append(head)
    lines.append("-" * len(head))
    for name, seg in report["segments"].items():
        row = f"{name[:15]:<16}{seg['t0_s']:>7.2f}{seg['t1_s']:>7.2f}"
        for sig, met, _ in cols:
            row += f"{_fmt(seg.get(sig, {}).get(met)):>14}"
        lines.append(row)
    if any("position" in seg for seg in report["segments"].values()):
        tcols = [("position", "rms_error_m", "pos rms m"), ("position", "max_error_m", "pos max m"),
                 ("position", "rms_vertical_m", "vert rms m"),
                 ("attitude", "rms_deg", "att rms°"), ("attitude", "max_deg", "att max°"),
                 ("attitude", "roll_max_deg", "roll max°"),
                 ("attitude", "pitch_max_deg", "pitch max°"),
                 ("attitude", "yaw_max_deg", "yaw max°"), ("attitude", "tilt_rms_deg", "tilt rms°"),
                 ("attitude", "tilt_max_deg", "tilt max°")]
        head = f"{'tracking':<16}{'from s':>7}{'to s':>7}" + "".join(f"{c[2]:>12}" for c in tcols)
        lines += ["", head, "-" * len(head)]
        for name, seg in report["segments"].items():
            row = f"{name[:15]:<16}{seg['t0_s']:>7.2f}{seg['t1_s']:>7.2f}"
            for sig, met, _ in tcols:
                row += f"{_fmt(seg.get(sig, {}).get(met)):>12}"
            lines.append(row)
    f = report["flight"]
    lines += ["", f"crashed {_fmt(f['crashed'])}; max tilt {_fmt(f['max_tilt_deg'])}°; "
              f"final altitude {_fmt(f['final_altitude_m'])} m",
              f"loop latency median {_fmt(f['latency_ms_p50'])} ms, p99 "
              f"{_fmt(f['latency_ms_p99'])} ms, max {_fmt(f['latency_ms_max'])} ms; frames lost "
              f"{f['frames_lost']} (up {f['up_lost']}, down {f['down_lost']}, lockstep "
              f"{f['lockstep_timeouts']})",
              f"companion compute median {_fmt(f['compute_us_p50'])} µs, p99 "
              f"{_fmt(f['compute_us_p99'])} µs; setpoints refused {f['commands_refused']}, "
              f"motor cuts {f['motor_cuts']}",
              f"{f['duration_s']:g} s of plant time in {f['wall_s']:.2f} s "
              f"({_fmt(f['realtime_factor'])}× real time)"]
    for ev in report["plant_events"]:
        lines.append(f"plant {ev['kind']} at {ev['t']:.2f} s: {ev['text']}")
    warned = [x for x in report.get("texts", []) if x.get("severity", 6) <= 4]
    for x in warned[:10]:
        lines.append(f"vehicle said at {x['t']:.2f} s: {x['text']}")
    if len(warned) > 10:
        lines.append(f"… and {len(warned) - 10} more warnings (--json has them all)")
    lines.append("")
    for c in report["criteria"]:
        mark = "PASS" if c["passed"] else "FAIL"
        lines.append(f"  {mark}  {c['metric']} = {_fmt(c['value'])}  (want {c['limit']})")
    if report.get("verdict") == "unstable":
        lines.append(f"  UNSTABLE  {'; '.join(report['verdict_reasons'])}")
    lines.append(f"{'PASSED' if report['passed'] else 'FAILED'}: {report['scenario']}")
    return "\n".join(lines)
