"""The names of the metrics a scored flight has (testbed/score.py), so a scenario's criteria
are checked before it flies (testbed/scenario.py): a typo (``flight.crashd``) is a ConfigError
naming the criterion, never a flight that "fails" on a metric nobody computes.

A segment metric is ``SEGMENT.SIGNAL.METRIC`` with SIGNAL one of :data:`SEGMENT_METRICS`;
some are computed only where they mean something (``rise_time_s`` on a step of the target),
and a criterion on one that a flight did not compute fails. A flight metric is
``flight.METRIC`` with METRIC one of :data:`FLIGHT_METRICS`.
"""

from __future__ import annotations

__all__ = ["FLIGHT_METRICS", "SEGMENT_METRICS", "metric_problem"]

FLIGHT_METRICS: frozenset[str] = frozenset({
    "crashed", "took_off", "max_tilt_deg", "latency_ms_p50", "latency_ms_p99", "latency_ms_max",
    "frames_lost", "up_lost", "down_lost", "lockstep_timeouts", "compute_us_p50",
    "compute_us_p99", "commands_refused", "motor_cuts", "final_altitude_m", "duration_s",
    "wall_s", "realtime_factor", "frames", "arming_refused",
})

SEGMENT_METRICS: dict[str, frozenset[str]] = {
    "tilt": frozenset({"settling_time_s", "rms_deg", "max_deg", "steady_state_deg",
                       "steady_state_change_deg", "max_tilt_deg", "rise_time_s",
                       "overshoot_pct", "target_deg"}),
    "altitude": frozenset({"target_m", "start_m", "settling_time_s", "steady_state_error_m",
                           "rms_error_m", "max_error_m", "rise_time_s", "overshoot_pct"}),
    "position": frozenset({"rms_error_m", "max_error_m", "steady_state_error_m",
                           "rms_horizontal_m", "rms_vertical_m", "max_vertical_m"}),
    "attitude": frozenset({"rms_deg", "max_deg", "roll_rms_deg", "pitch_rms_deg",
                           "roll_max_deg", "pitch_max_deg", "yaw_max_deg", "tilt_rms_deg",
                           "tilt_max_deg"}),
}


def _close(name: str, names) -> str:
    import difflib

    near = difflib.get_close_matches(name, sorted(names), n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""


def metric_problem(metric: str) -> str:
    """Why ``metric`` (already split into the right number of parts) names nothing a flight
    computes, or "" when it does. The segment name is the scenario's to check."""
    parts = metric.split(".")
    if parts[0] == "flight":
        if parts[1] not in FLIGHT_METRICS:
            return (f"no flight metric {parts[1]!r}{_close(parts[1], FLIGHT_METRICS)}; "
                    f"flight metrics: {', '.join(sorted(FLIGHT_METRICS))}")
        return ""
    signal, name = parts[1], parts[2]
    if signal not in SEGMENT_METRICS:
        return (f"no signal {signal!r}{_close(signal, SEGMENT_METRICS)}; signals: "
                f"{', '.join(SEGMENT_METRICS)}")
    if name not in SEGMENT_METRICS[signal]:
        return (f"no {signal} metric {name!r}{_close(name, SEGMENT_METRICS[signal])}; "
                f"{signal} metrics: {', '.join(sorted(SEGMENT_METRICS[signal]))}")
    return ""
