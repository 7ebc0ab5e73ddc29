"""A batch folder as the report reads it: ``batch.json`` and the results table."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aosat_mj.batch import results
from aosat_mj.errors import ConfigError


@dataclass(frozen=True)
class Batch:
    """A batch folder as read: its ``batch.json`` and its table, one list per column."""

    directory: Path
    meta: dict
    columns: dict[str, list]  # column name -> one value per run (None where null), by index
    source: str  # "results.parquet" or "runs/run_*.json (...)"

    @property
    def n_rows(self) -> int:
        return len(self.columns["index"])

    def has(self, name: str) -> bool:
        return name in self.columns

    def numeric(self, name: str) -> np.ndarray:
        """A column as floats, NaN where null (or not a number)."""
        return np.array([as_float(v) for v in self.columns[name]], dtype=float)

    def text(self, name: str) -> list:
        return self.columns.get(name, [None] * self.n_rows)


def as_float(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    return float(value)


def is_numeric_column(values: list) -> bool:
    present = [v for v in values if v is not None]
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present)


def _table_note(table_path: Path, n_files: int) -> str:
    """What ``results.parquet`` is beside ``n_files`` run files, for ``Batch.source``."""
    if not table_path.exists():
        return "results.parquet is missing, rebuilt in memory"
    try:
        import pyarrow.parquet as pq

        n_rows = pq.ParquetFile(table_path).metadata.num_rows
    except Exception:  # ArrowInvalid, OSError, ...: unreadable, and not needed
        return "results.parquet is unreadable, rebuilt in memory"
    if n_rows != n_files:
        return f"results.parquet is stale ({n_rows} rows), rebuilt in memory"
    return "rebuilt in memory"


def load_batch(directory: str | Path) -> Batch:
    """Read a batch folder; ConfigError (one line, naming the path) if it is not one.

    The run files are the truth: whenever ``runs/run_*.json`` exist, the table is
    rebuilt in memory from them by the batch's own ``results_table``, and
    ``results.parquet`` (a copy the batch refreshes every few runs, stale after a
    kill) is only compared with them, its row count said in ``source`` when it
    differs. ``results.parquet`` is read only where there are no run files. A
    run file that cannot be read, or fails its checksum, is an error naming it.
    """
    path = Path(directory)
    if not path.is_dir():
        raise ConfigError(f"report: {str(directory)!r} is not a folder")
    meta_path = path / "batch.json"
    if not meta_path.is_file():
        raise ConfigError(f"report: {str(path)!r} is not a batch folder (no batch.json)")
    try:
        meta = results.read_json_object(meta_path, "a batch description")
        table_path = path / "results.parquet"
        run_files = sorted((path / "runs").glob("run_*.json")) if (path / "runs").is_dir() else []
        if run_files:
            columns = results.table_columns(results.results_table(results.read_runs(path)))
            source = f"runs/run_*.json ({len(run_files)} files; {_table_note(table_path, len(run_files))})"
        elif table_path.exists():
            columns = results.read_results(table_path)
            source = "results.parquet"
        else:
            raise ConfigError(f"{str(path)!r} has no results.parquet and no runs/run_*.json "
                              "(has the batch run yet?)")
    except ConfigError as exc:
        raise ConfigError(f"report: {exc}") from None
    for required in ("index", "status"):
        if required not in columns:
            raise ConfigError(f"report: {source.split()[0]} in {str(path)!r} has no {required!r} column: "
                              "not a batch results table")
    n = len(columns["index"])
    if any(not isinstance(i, int) or isinstance(i, bool) for i in columns["index"]):
        raise ConfigError(f"report: the 'index' column in {str(path)!r} holds a value that is not an integer")
    order = sorted(range(n), key=lambda i: columns["index"][i])
    columns = {name: [values[i] for i in order] for name, values in columns.items()}
    return Batch(path, meta, columns, source)
