"""Flying a campaign on Dask (testbed/campaign/runner.py): on Dask's own LocalCluster and on
a real ``dask scheduler`` with ``dask worker`` processes on 127.0.0.1; resumed without flying
a recorded flight again; a worker killed mid-flight (SIGKILL) costs no flight; Ctrl-C keeps
every finished one."""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from campaign_files import write_campaign
from testbed.campaign.processes import dask_processes, executing
from testbed.campaign.runner import run_campaign
from testbed.campaign.spec import expand, load_campaign, sample
from testbed.campaign.table import ResultStore


def test_a_campaign_flies_on_a_local_cluster_and_resumes_where_it_stopped(tmp_path,
                                                                          local_client):
    spec = load_campaign(write_campaign(tmp_path))
    flights = expand(spec)
    store = ResultStore(tmp_path / "results")
    first = run_campaign(sample(flights, spec, 5), store, local_client, out=None)
    assert (first.flown, first.recorded_before, first.lost) == (5, 0, [])
    out = io.StringIO()
    rest = run_campaign(flights, store, local_client, out=out, batch_rows=2)
    assert (rest.total, rest.recorded_before, rest.flown) == (12, 5, 7)
    rows = store.read().to_pylist()
    assert sorted(r["scenario_hash"] for r in rows) == sorted(f.scenario_hash for f in flights)
    assert len(store.part_files()) >= 1 + 3  # the first run's part, then batches of ≤ 2
    assert sum(rest.counts.values()) == 7 and "7/7" in out.getvalue().splitlines()[-1]
    workers = {r["worker"] for r in rows}
    assert len(workers) == 2  # both worker processes flew
    again = run_campaign(flights, store, local_client, out=None)
    assert (again.flown, again.recorded_before) == (0, 12)


def test_a_worker_killed_mid_flight_has_its_flight_flown_elsewhere(tmp_path):
    """A real cluster's path: a `dask scheduler` and two `dask worker` processes; one worker
    is SIGKILLed while it flies, the scheduler gives that flight to the other, and every
    flight is recorded once."""
    from dask.distributed import Client

    spec = load_campaign(write_campaign(tmp_path, duration=6.0, seeds=1))
    flights = expand(spec)
    store = ResultStore(tmp_path / "results")
    with dask_processes(2) as cluster, Client(cluster.address) as client:
        pids = client.run(os.getpid)
        done: dict = {}
        runner = threading.Thread(target=lambda: done.setdefault(
            "summary", run_campaign(flights, store, client, out=None, batch_rows=1)))
        runner.start()
        try:
            victim, key = None, None
            deadline = time.monotonic() + 60.0
            while key is None and time.monotonic() < deadline:
                for addr, keys in client.run(executing).items():
                    if keys:
                        victim, key = addr, keys[0]
                        break
                else:
                    time.sleep(0.05)
            assert key is not None, "no flight started"
            os.kill(pids[victim], signal.SIGKILL)
        finally:
            runner.join(120.0)
        assert not runner.is_alive()
        summary = done["summary"]
    assert summary.lost == [] and summary.flown == len(flights)
    rows = store.read().to_pylist()
    assert sorted(r["scenario_hash"] for r in rows) == sorted(f.scenario_hash for f in flights)
    killed = next(r for r in rows if f"mavhil-flight-{r['flight_id']}" == key)
    assert killed["worker"].split(":")[-1] != str(pids[victim])  # flown again, elsewhere
    assert {r["worker"].split(":")[-1] for r in rows} - {str(p) for p in pids.values()} == set()


# ``python -m testbed.cli`` with SIGINT at Python's default, as a Ctrl-C at a terminal finds
# it: a test run started in the background by a shell (``pytest &``, CI scripts) has SIGINT
# ignored, and an ignored signal stays ignored in every child it starts
CLI_WITH_SIGINT = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)"
                   "; from testbed import cli; sys.exit(cli.main())")


def _campaign_cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CLI_WITH_SIGINT, "campaign", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


def test_ctrl_c_keeps_every_finished_flight_and_the_same_command_resumes(tmp_path):
    # 20 s flights (0.5–1 s each in-process): 3 s ones were all done 2 s in on a quiet
    # machine, before the Ctrl-C sent at the first one reached the campaign
    path = write_campaign(tmp_path, duration=20.0)
    results = tmp_path / "results"
    args = (str(path), "--out", str(results), "--workers", "2")
    proc = _campaign_cli(*args)  # batches of 25 > 12 flights: nothing written before Ctrl-C
    try:
        for line in proc.stderr:  # the first progress line with a flight finished (two
            # may finish together: the first line can be " 2/12 ")
            done = re.search(r" (\d+)/12 ", line)
            if done and int(done.group(1)) >= 1:
                break
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert proc.returncode == 130, err
    assert "interrupted; the same command resumes" in err
    done = int(err.split("flown now")[0].split()[-1])  # "N flown now (…)"
    recorded = ResultStore(results).read().num_rows
    assert 1 <= recorded == done < 12, err
    again = _campaign_cli(*args)
    try:
        out, err = again.communicate(timeout=120)
    finally:
        _end(again)
    assert again.returncode in (0, 1), err
    assert f"{12 - recorded} flown now ({recorded} recorded before)" in err
    rows = ResultStore(results).read().to_pylist()
    assert len(rows) == len({r["scenario_hash"] for r in rows}) == 12


def test_the_cli_flies_on_an_existing_scheduler_and_reports(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from testbed.cli import main

    # neither law here rises through its 12° tilt step in 0.1 s (both take 0.30–0.32 s): failures
    path = write_campaign(tmp_path, criteria="[[criteria]]\nmetric = 'tilt.tilt.rise_time_s'"
                                             "\nmax = 0.1\n")
    results = tmp_path / "results"
    with dask_processes(2) as cluster:
        proc = _campaign_cli(str(path), "--out", str(results), "--scheduler", cluster.address,
                             "--sample", "4")
        try:
            out, err = proc.communicate(timeout=120)
        finally:
            _end(proc)
    assert proc.returncode == 1, err  # some failed
    assert f"4 flights on {cluster.address}" in err and "4 flown now" in err
    png = tmp_path / "chart.png"
    assert main(["campaign", "report", str(results), "--png", str(png), "--x",
                 "latency_ms"]) == 0
    out = capsys.readouterr().out
    assert "campaign small: 4 flights" in out and "latency_ms" in out
    assert "FAIL hover" in out and "tilt.tilt.rise_time_s = " in out and "mavhil fly " in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # an axis the flights do not have: named, nothing drawn
    assert main(["campaign", "report", str(results), "--png", str(tmp_path / "no.png"),
                 "--x", "latncy_ms"]) == 2
    err = capsys.readouterr().err
    assert "--x: x: no such axis: 'latncy_ms'; choose one of family, controller, latency_ms" in err
    assert not (tmp_path / "no.png").exists()
    assert main(["campaign", "report", str(results), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["flights"] == 4 and sum(data["verdicts"].values()) == 4
    assert data["worst"][0]["command"].startswith("mavhil fly ")
