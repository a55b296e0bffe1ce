"""The results table (testbed/campaign/table.py): parts written whole, read back as one table
with every column, a flight once."""

from __future__ import annotations

from testbed.campaign.table import ResultStore


def test_a_column_that_only_a_later_row_of_a_batch_has_is_kept(tmp_path):
    """Rows of different families have different metrics: a batch whose first row lacks a
    column must still write it (Table.from_pylist would keep the first row's keys only)."""
    store = ResultStore(tmp_path)
    store.write([{"scenario_hash": "a", "x": 1.0},
                 {"scenario_hash": "b", "x": 2.0, "wind.mean": "[3.0, 0.0, 0.0]"}])
    rows = store.read().to_pylist()
    assert rows[1]["wind.mean"] == "[3.0, 0.0, 0.0]" and rows[0]["wind.mean"] is None


def test_parts_are_one_table_and_a_flight_written_twice_counts_once(tmp_path):
    store = ResultStore(tmp_path)
    assert store.read().num_rows == 0 and store.done() == set()
    store.write([{"scenario_hash": "a", "metric": 1.0, "verdict": "pass"}])
    store.write([{"scenario_hash": "b", "other": True, "verdict": "fail"},
                 {"scenario_hash": "a", "metric": 2.0, "verdict": "pass"}])
    assert store.write([]) is None
    assert len(store.part_files()) == 2
    rows = {r["scenario_hash"]: r for r in store.read().to_pylist()}
    assert rows["a"]["metric"] == 2.0 and rows["b"]["other"] is True
    assert rows["b"]["metric"] is None and store.done() == {"a", "b"}
    store.compact()
    assert len(store.part_files()) == 1
    assert {r["scenario_hash"]: r["metric"] for r in store.read().to_pylist()} == {
        "a": 2.0, "b": None}


def test_a_column_of_different_kinds_across_parts_is_read_as_text(tmp_path):
    store = ResultStore(tmp_path)
    store.write([{"scenario_hash": "a", "axis": 1.5}])
    store.write([{"scenario_hash": "b", "axis": "lqr"}, {"scenario_hash": "c", "axis": 2.0}])
    assert sorted(r["axis"] for r in store.read().to_pylist()) == ["1.5", "2.0", "lqr"]


def test_no_temporary_file_is_left_and_an_unfinished_one_is_not_read(tmp_path):
    store = ResultStore(tmp_path)
    store.write([{"scenario_hash": "a"}])
    (store.parts / ".part-0.parquet.tmp").write_bytes(b"half a file")
    assert [p.name.startswith("part-") for p in store.parts.iterdir()].count(True) == 1
    assert store.done() == {"a"}
