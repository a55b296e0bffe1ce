"""A campaign's results: a folder of Parquet part files, one row per flight (pyarrow).

``RESULTS/flights/part-*.parquet``: each batch of finished flights is written as a part of
its own, first under a temporary name and then renamed (``os.replace``, atomic on one file
system), so a run stopped at any moment (Ctrl-C, a killed process) leaves whole parts only
and loses at most the batch it was collecting. Read back, the parts are one table (columns
missing from a part are null there); a flight in more than one part (a compaction cut
short) counts once, the newest. :meth:`ResultStore.compact` rewrites every part as one.
A flight is known by its ``scenario_hash`` (testbed/campaign/spec.py): resuming a campaign
flies only the flights whose hash is not in the table.
"""

from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

__all__ = ["ResultStore", "rows_table"]

PARTS = "flights"
_counter = itertools.count()


class ResultStore:
    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.parts = self.folder / PARTS

    def part_files(self) -> list[Path]:
        """The finished parts, oldest first (their names sort by time of writing)."""
        if not self.parts.is_dir():
            return []
        return sorted(self.parts.glob("part-*.parquet"))

    def write(self, rows: list[dict]) -> Path | None:
        """One part of ``rows`` (none written for no rows); returns its path."""
        if not rows:
            return None
        return self._write(rows_table(rows))

    def _write(self, table: pa.Table) -> Path:
        self.parts.mkdir(parents=True, exist_ok=True)
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{next(_counter):06d}.parquet"
        tmp = self.parts / f".{name}.tmp"
        pq.write_table(table, tmp)
        final = self.parts / name
        os.replace(tmp, final)
        return final

    def read(self) -> pa.Table:
        """Every flight recorded, one row each (the newest part's when repeated)."""
        files = self.part_files()
        if not files:
            return pa.table({"scenario_hash": pa.array([], pa.string())})
        tables = [pq.read_table(f) for f in files]
        try:
            table = pa.concat_tables(tables, promote_options="permissive")
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            table = pa.concat_tables(_as_text_where_types_differ(tables),
                                     promote_options="permissive")
        return _newest_per_flight(table)

    def done(self) -> set[str]:
        """The scenario hashes of the flights recorded."""
        hashes: set[str] = set()
        for f in self.part_files():
            hashes.update(pq.read_table(f, columns=["scenario_hash"])
                          .column("scenario_hash").to_pylist())
        return hashes

    def compact(self) -> Path | None:
        """Every part rewritten as one (written first, then the old parts removed)."""
        files = self.part_files()
        if len(files) < 2:
            return files[0] if files else None
        merged = self._write(self.read())
        for f in files:
            f.unlink(missing_ok=True)
        return merged


def rows_table(rows: list[dict]) -> pa.Table:
    """The rows as a table with every key any row has as a column (null where a row has
    none; ``Table.from_pylist`` would take the first row's keys only), each column's type
    inferred from all its values."""
    names: dict[str, None] = {}
    for r in rows:
        names.update(dict.fromkeys(r))
    return pa.table({name: _column([r.get(name) for r in rows]) for name in names})


def _column(values: list) -> pa.Array:
    """One column; values of more than one kind (a number in one family's axis, a string in
    another's) as their text."""
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in values], pa.string())


def _as_text_where_types_differ(tables: list[pa.Table]) -> list[pa.Table]:
    """The tables with every column that has different types in different tables (null
    aside) cast to text."""
    kinds: dict[str, set] = {}
    for t in tables:
        for f in t.schema:
            if not pa.types.is_null(f.type):
                kinds.setdefault(f.name, set()).add(f.type)
    mixed = {name for name, types in kinds.items() if len(types) > 1}
    out = []
    for t in tables:
        for name in mixed & set(t.column_names):
            i = t.column_names.index(name)
            t = t.set_column(i, name, t.column(name).cast(pa.string()))
        out.append(t)
    return out


def _newest_per_flight(table: pa.Table) -> pa.Table:
    hashes = table.column("scenario_hash").to_pylist()
    last = {h: i for i, h in enumerate(hashes)}
    if len(last) == len(hashes):
        return table
    keep = sorted(last.values())
    return table.take(pa.array(keep, pa.int64()))
