"""The envelope campaign's CI slice (campaigns/envelope.toml ``[slices.ci]``): a spread of 40
flights over every family, law, airframe and estimator, and the flights of the defects issue
16 lists, flown on an embedded LocalCluster as ``mavhil campaign campaigns/envelope.toml
--slice ci`` flies them (under a minute on 2 cores).

Every flight must fly (no error, none lost), and no flight may fail that is not listed in
:data:`KNOWN_FAILING` with why: a new failure is a regression, named with the command that
flies it alone. A listed flight that passes now is said (a warning): strike it from the list
in the commit that fixed it.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from testbed.campaign.runner import run_campaign
from testbed.campaign.spec import expand, load_campaign
from testbed.campaign.table import ResultStore
from testbed.campaign_cli import choose_flights

ENVELOPE = Path(__file__).resolve().parents[2] / "campaigns" / "envelope.toml"

#: flight id → what fails in it (issue 16 item 4 is to fix these)
KNOWN_FAILING: dict[str, str] = {
    # LQR's fixed weights on the 0.65 kg quad (11x less inertia): tipped over, motors running
    "8455aaca00405976": "crash: takeoff-hover lqr quad-650 complementary",
    "208a0a4d129e30af": "crash: loss lqr quad-650 complementary",
    # the navigation EKF's height led by GPS (its random walk): 1.3-2.4 m off the target
    "c987df39e1828dc3": "fail: takeoff-hover pid quad-1250 nav: hover.altitude.max_error_m",
    "adae63544701ee63": "fail: gusts pid quad-1250 nav: hold tilt rms, hold altitude",
    # pi/4 from an airborne start: the estimators start level, not knowing the tilt
    "0ba5bc31b2444aac": "fail: pi4-recovery quaternion quad-650 ekf: start.tilt",
    "ab124e3054272e26": "fail: pi4-recovery quaternion quad-1250 nav: start.tilt",
    "9c65f94a0fe7f211": "fail: pi4-recovery pid quad-650 complementary: start.tilt",
    "f08daceb1465617d": "fail: pi4-recovery lqr quad-offboard ekf: start.tilt",
    "ff94fa87c39f7c25": "fail: pi4-recovery backstepping quad-x-px4 complementary: start.tilt",
    # 100 ms each way: ALT_HOLD swings > 1 m (quad-650), tilt steps slow
    "beab369eb0990c30": "fail: latency 100 ms quaternion quad-650 nav: altitude, tilt settling",
    "4a8754c24cbe0f2b": "fail: latency quaternion quad-1250 nav: tilt-right rise time",
}


def test_the_envelope_ci_slice_flies_and_fails_only_where_it_is_known_to(tmp_path,
                                                                         local_client):
    spec = load_campaign(ENVELOPE)
    flights = choose_flights(spec, expand(spec), "ci", None)
    assert 40 <= len(flights) <= 48
    store = ResultStore(tmp_path)
    summary = run_campaign(flights, store, local_client, out=None)
    assert summary.lost == [] and summary.flown == len(flights)
    rows = store.read().to_pylist()
    errors = [f"{r['command']}: {r['error']}" for r in rows if r["verdict"] == "error"]
    assert not errors, "\n".join(errors)
    failing = {r["flight_id"]: r for r in rows if r["verdict"] != "pass"}
    new = [f"{r['verdict']} {r['family']} ({r['failed']}): {r['command']}"
           for fid, r in failing.items() if fid not in KNOWN_FAILING]
    assert not new, "flights that fail and are not known to:\n" + "\n".join(new)
    fixed = sorted(set(KNOWN_FAILING) - set(failing))
    if fixed:
        warnings.warn(f"known failing flights that pass now: {', '.join(fixed)}")
