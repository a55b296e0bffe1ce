"""Campaigns: thousands of scripted flights over axes of the flight envelope, on Dask.

- spec.py: the campaign file (families of base scenarios, grid and random axes, slices) and
  its expansion into flights, each a scenario with overrides (testbed/overrides.py);
- fly.py: one flight on a worker (in-process, lockstep) and its result row;
- runner.py: the Dask cluster (embedded LocalCluster or an existing scheduler) and the run,
  written batch by batch so an interrupted campaign resumes;
- table.py: the results, Parquet part files, one row per flight;
- progress.py: the progress line;
- report.py: pass rates per axis value, the worst flights and their commands, the chart;
- processes.py: a Dask cluster of real processes on loopback (``dask scheduler`` and
  ``dask worker``), for the tests and bench/campaign.py.

``mavhil campaign`` is testbed/campaign_cli.py; ``mavhil tune`` (testbed/tune.py) flies its
cost campaigns through the same pieces.
"""
