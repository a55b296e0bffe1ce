"""The verdict on a scored flight: one rule for ``mavhil fly`` and ``mavhil latency`` alike.

- **unstable** when any of
  (a) the plant reports a crash;
  (b) the tilt error RMS over the *hold window* exceeds ``Thresholds.unstable_rms_deg``
      (default 5°: a sustained ±7° limit cycle, or a vehicle that did not come back), and the
      error is sustained: its peak over the window's last third is at least ``sustain``
      (default 0.5) of the first third's (a return to level still under way when the flight
      ends is not a limit cycle: quad-1250-pid's last 0.5 s, 9.9° → 2.8°);
  (c) a diverging tilt oscillation: the last segment cut in three equal parts with peak
      errors ``p1, p2, p3``, ``p3 > growth · p2``, ``p2 ≥ p1`` and ``p3 > scoring.tilt_band_deg``
      (the peaks grow, beyond the settling band; default ``growth`` 1.25);
  (d) an altitude oscillation: over the *altitude window*, the RMS of the height error about
      its straight-line trend exceeds ``Thresholds.unstable_alt_m`` (default 0.2 m: a sustained
      ±0.3 m cycle; a steady climb or descent is a trend, not an oscillation), the height
      turns back at least twice by more than that (a climb settling onto its target, or one
      overshoot, is not a cycle), and it is sustained: the RMS over the window's second half at
      least ``sustain`` of the first's;
- **degraded** when not unstable but the scenario's criteria fail (the loop still holds, it no
  longer meets its specification);
- **ok** otherwise (``mavhil fly`` passes only these); **error** when the flight could not run.

The windows look at the end of the flight, once its last event has had time to act: the *hold
window* is the second half of the last segment (at least ``TAIL_S``), so the step that opens
a short last segment (pilot-tilt-hover's 1 s ``level-2``: 12° back to level) is not counted
as a limit cycle; the *altitude window* is the last ``alt_window_s`` (default 3 s, ALT_HOLD's
cycles are slower than the tilt's), at least the hold window, and none of it before the
altitude target last changed (a take-off, a landing).

The metrics (:func:`stability_metrics`, from per-frame signals) and the rule (:func:`classify`)
are pure; testbed/score.py computes the one from a flight and applies the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Thresholds", "VERDICTS", "TAIL_S", "classify", "stability_metrics"]

VERDICTS = ("ok", "degraded", "unstable", "error")
TAIL_S = 0.5  # s, the shortest hold window


@dataclass(frozen=True)
class Thresholds:
    """Where a flight counts as unstable (see the module docstring)."""

    unstable_rms_deg: float = 5.0
    growth: float = 1.25
    unstable_alt_m: float = 0.2
    alt_window_s: float = 3.0
    sustain: float = 0.5


def stability_metrics(t: np.ndarray, tilt_err: np.ndarray, alt_err: np.ndarray,
                      last: tuple[str, float, float], alt_target_since: float = 0.0,
                      thresholds: Thresholds = Thresholds()) -> dict:
    """The figures :func:`classify` judges: per frame ``t`` (s), tilt error (deg), altitude
    error (m, NaN where there is no target), the last segment ``(name, t0, t1)`` and when the
    altitude target last changed (s). ``last_kept`` and ``alt_kept``: how much of the tilt
    error's peak, and of the altitude oscillation, the end of its window keeps (1: all)."""
    name, t0, t1 = last
    in_last = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    e_last = tilt_err[in_last]
    peaks = [float(np.max(part)) for part in np.array_split(e_last, 3)] \
        if len(e_last) >= 3 else [math.nan] * 3
    t_end = float(t[-1]) if len(t) else t1
    hold_from = min(t0 + 0.5 * (t1 - t0), t1 - TAIL_S)
    hold = in_last & (t >= hold_from - 1e-9)
    e_hold = tilt_err[hold]
    thirds = np.array_split(e_hold, 3) if len(e_hold) >= 3 else []
    osc, osc_kept, turns = _alt_oscillation(t, alt_err, alt_target_since,
                                            min(hold_from, t_end - thresholds.alt_window_s),
                                            thresholds.unstable_alt_m)
    return {
        "last_segment": name,
        "hold_from_s": hold_from,
        "last_rms_deg": float(np.sqrt(np.mean(e_hold * e_hold))) if len(e_hold) else math.nan,
        "last_kept": float(np.max(thirds[2]) / max(np.max(thirds[0]), 1e-9))
        if thirds else math.nan,
        "last_peaks_deg": peaks,
        "alt_oscillation_m": osc,
        "alt_kept": osc_kept,
        "alt_turns": turns,
    }


def _alt_oscillation(t: np.ndarray, alt_err: np.ndarray, since: float,
                     t_from: float, turn_m: float) -> tuple[float, float, int]:
    """Over the window from ``t_from`` (not before ``since``, when the target last changed) to
    the end: the RMS of the altitude error about its least-squares line, the RMS of the second
    half of that over the first's, and how often the error turned back by more than
    ``turn_m``; NaNs (and 0) without a target at the end."""
    if not len(alt_err) or not np.isfinite(alt_err[-1]):
        return math.nan, math.nan, 0
    start = int(np.searchsorted(t, max(t_from, since) - 1e-9))
    tw, ew = t[start:], alt_err[start:]
    if len(ew) < 6:
        return math.nan, math.nan, 0
    a = np.vstack([tw - tw[0], np.ones(len(tw))]).T
    coef, *_ = np.linalg.lstsq(a, ew, rcond=None)
    r = ew - a @ coef
    first, second = np.array_split(r, 2)
    rms = float(np.sqrt(np.mean(r * r)))
    kept = float(np.sqrt(np.mean(second * second)) / max(np.sqrt(np.mean(first * first)), 1e-9))
    return rms, kept, _turns(ew, turn_m)


def _turns(x: np.ndarray, h: float) -> int:
    """How many times ``x`` reverses by more than ``h`` from its running extreme."""
    turns, up, extreme = 0, None, float(x[0])
    for v in x[1:]:
        v = float(v)
        if up is None:
            if abs(v - extreme) > h:
                up, extreme = v > extreme, v
            continue
        if (v > extreme) == up:
            extreme = v
        elif abs(v - extreme) > h:
            turns, up, extreme = turns + 1, not up, v
    return turns


def classify(metrics: dict, thresholds: Thresholds = Thresholds(),
             band_deg: float = 2.0) -> tuple[str, list[str]]:
    """(verdict, reasons): ``unstable`` | ``degraded`` | ``ok`` by the rules of the module
    docstring; ``band_deg`` is the scenario's tilt settling band. ``metrics`` has
    ``crashed``, ``passed`` (the criteria) and ``failed`` (their metrics) and those of
    :func:`stability_metrics`."""
    why: list[str] = []
    if metrics.get("crashed"):
        why.append("crash")
    rms = metrics.get("last_rms_deg", math.nan)
    if _finite(rms) and rms > thresholds.unstable_rms_deg and \
            _kept(metrics.get("last_kept"), thresholds):
        why.append(f"{metrics.get('last_segment', 'last')} tilt rms {rms:.1f}° > "
                   f"{thresholds.unstable_rms_deg:g}°")
    p1, p2, p3 = metrics.get("last_peaks_deg", (math.nan,) * 3)
    if all(x is not None and math.isfinite(x) for x in (p1, p2, p3)) and \
            p3 > thresholds.growth * p2 and p2 >= p1 and p3 > band_deg:
        why.append(f"diverging oscillation (peaks {p1:.1f}°, {p2:.1f}°, {p3:.1f}°)")
    alt = metrics.get("alt_oscillation_m", math.nan)
    if _finite(alt) and alt > thresholds.unstable_alt_m and \
            _kept(metrics.get("alt_kept"), thresholds) and metrics.get("alt_turns", 2) >= 2:
        why.append(f"altitude oscillation {alt:.2f} m rms > {thresholds.unstable_alt_m:g} m")
    if why:
        return "unstable", why
    if not metrics.get("passed", False):
        return "degraded", [f"fails {m}" for m in metrics.get("failed", [])] or ["fails criteria"]
    return "ok", []


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def _kept(kept, thresholds: Thresholds) -> bool:
    """Sustained: kept at least ``sustain`` (unknown counts as sustained)."""
    return not _finite(kept) or kept >= thresholds.sustain
