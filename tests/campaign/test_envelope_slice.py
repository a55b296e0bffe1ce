"""The envelope campaign's CI slice (campaigns/envelope.toml ``[slices.ci]``): a spread of 30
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

#: flight id → what fails in it (issue 16 item 4 fixed the flights this list held before: LQR
#: on quad-650, the nav EKF's GPS height, the π/4 recovery, ALT_HOLD at 100 ms, the weak motor)
#: The last one, c6b43eee587b1f49 (tilt-steps, pid, quad-650, nav: the 12° forward step not
#: within 2° by the end of its 1.5 s segment), passes since the nav EKF's drag measurement is
#: the airframe's own drag (companion/estimators/ekf_nav.py airframe_drag), and guards it.
KNOWN_FAILING: dict[str, str] = {}


def test_the_envelope_ci_slice_flies_and_fails_only_where_it_is_known_to(tmp_path,
                                                                         local_client):
    spec = load_campaign(ENVELOPE)
    flights = choose_flights(spec, expand(spec), "ci", None)
    assert 30 <= len(flights) <= 40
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
    flown = {r["flight_id"] for r in rows}
    fixed = sorted((set(KNOWN_FAILING) & flown) - set(failing))
    if fixed:
        warnings.warn(f"known failing flights that pass now: {', '.join(fixed)}")
