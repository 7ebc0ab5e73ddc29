"""What a batch folder holds, and the one reader and writer of its run documents and table.

``aosat-mj batch`` writes these files and ``aosat-mj report`` reads them, both
through this module:

- ``DIR/batch.json``: ``{"sweep": the resolved sweep, "sweep_sha256",
  "n_runs", "master_seed", "scenario", "created_utc", "aosat_mj_version"}``,
  written first (``aosat_mj.batch.sweep`` says what the resolved sweep holds).
- ``DIR/runs/run_000042.json``, one per finished run: ``{"index", "seed",
  "grid": {key: value}, "inputs": {key: drawn value}, "status": "ok" |
  "failed" | "diverged", "error", "wall_s", "command", "summary", "sha256"}``.
  Vectors are lists. ``sha256`` is the checksum of the rest (``run_checksum``). ``summary`` is the run's summary flattened (``flatten_summary``):
  scalars as they are, a dict one level down as ``release.t_s``, a list as a
  JSON string (``mode_transitions_json``), plus ``n_fail_safes``
  (``fail_safe_transitions``, counted again from the transitions when the table is
  built, so that a run file of an earlier definition reads as a new one does); ``{}``
  for a failed run.
- ``DIR/results.parquet``: one row per finished run, sorted by index:
  ``index, seed, status, error, wall_s, command``, then ``in.KEY`` (vectors
  split as ``in.initial.omega_body_rpm[0]``), ``grid.KEY`` and
  ``out.METRIC`` (``results_table``).
- ``DIR/runs/run_000042.parquet`` (``--save-records``) and ``.rrd``
  (``--save-rrd``): the run's records and Rerun recording.

Every file is written atomically (temporary file, then ``os.replace``), so a
run file that cannot be read, or whose ``sha256`` is not its content's, was
damaged or edited after it was written: ``read_run`` says which and why in one
line; the batch's ``--resume`` redoes such a run (``finished_run``), and the
report refuses to guess at it. ``--resume`` also redoes a run file without a
checksum, and a run that failed because an output could not be written
(its error starts with "cannot write "): an I/O fault, not the run's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from aosat_mj.outputs import recording
from aosat_mj.errors import ConfigError, one_line

STATUSES = ("ok", "failed", "diverged")
BASE_COLUMNS = ("index", "seed", "status", "error", "wall_s", "command")
_SECTIONS = (("inputs", "in."), ("grid", "grid."), ("summary", "out."))


def run_name(index: int, suffix: str = ".json") -> str:
    """The file name of run ``index`` in ``DIR/runs``: ``run_000042.json``."""
    return f"run_{index:06d}{suffix}"


def read_json_object(path: Path, what: str) -> dict:
    """The JSON object in ``path``; ConfigError naming ``path`` (one line) if it is not one.

    ``what`` says what the object should have been ("a batch description").
    """
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise ConfigError(f"{str(path)!r} cannot be read: {one_line(reason)}") from None
    if not isinstance(document, dict):
        raise ConfigError(f"{str(path)!r} is not {what} (expected a JSON object)")
    return document


# --------------------------------------------------------------------------
# Run documents
# --------------------------------------------------------------------------


#: Summary keys that explain others and are left out of the results table.
NOT_TABULATED = ("null_because",)


def flatten_summary(summary: Mapping) -> dict:
    """A run's summary as flat scalars (module docstring)."""
    def plain(v):
        return v.item() if isinstance(v, np.generic) else v.tolist() if isinstance(v, np.ndarray) else v

    def scalar(v):
        return v is None or isinstance(v, (bool, int, float, str))

    out: dict[str, Any] = {}
    for key, value in summary.items():
        if key in NOT_TABULATED:
            continue
        value = plain(value)
        if scalar(value):
            out[key] = value
        elif isinstance(value, Mapping):
            for k, v in value.items():
                v = plain(v)
                if scalar(v):
                    out[f"{key}.{k}"] = v
                else:
                    out[f"{key}.{k}_json"] = json.dumps(v, default=recording.json_default)
        else:
            out[f"{key}_json"] = json.dumps(value, default=recording.json_default)
    out["n_fail_safes"] = len(fail_safe_transitions(summary.get("mode_transitions", ())))
    return out


def fail_safe_transitions(transitions) -> list[dict]:
    """The mode manager's fail-safes among a run's transitions: automatic ones into despin or safe
    (a wheel trip, a coning limit, a sensor fault, a diverged attitude determination).

    Its other automatic transitions, detumble -> nominal and despin -> nominal, are the
    normal hand-overs once the rate has stayed low (controllers/mode_manager.py).
    """
    return [tr for tr in transitions
            if tr.get("reason") != "commanded" and tr.get("to") in ("despin", "safe")]


IO_FAULT_PREFIX = "cannot write "  # a failed run's error that is an I/O fault (recording.OutputError)


def run_document(spec, status: str, error: str | None, wall_s: float, summary: dict) -> dict:
    """The document of run ``spec`` (a ``RunSpec``), as ``runs/run_XXXXXX.json`` holds it, checksum last."""
    doc = {"index": spec.index, "seed": spec.seed, "grid": spec.grid, "inputs": spec.inputs,
           "status": status, "error": error, "wall_s": wall_s, "command": spec.command,
           "summary": summary}
    # As JSON will give it back (lists, plain numbers), so that the checksum reads the same.
    doc = json.loads(json.dumps(doc, default=recording.json_default, allow_nan=True))
    doc["sha256"] = run_checksum(doc)
    return doc


def run_checksum(doc: Mapping) -> str:
    """The sha256 of a run document's canonical JSON (sorted keys, no spaces), its ``sha256`` left out."""
    return recording.canonical_sha256({k: v for k, v in doc.items() if k != "sha256"})


def read_run(path: Path, *, require_checksum: bool = False) -> dict:
    """A run document; ConfigError naming ``path`` (one line) if it is unreadable or not one.

    A document with a ``sha256`` must match it; one without is accepted (a run
    file written by hand, or before checksums) unless ``require_checksum``.
    """
    doc = read_json_object(path, "a run document")
    if "sha256" in doc or require_checksum:
        if doc.get("sha256") != run_checksum(doc):
            what = "has no checksum" if "sha256" not in doc else "fails its checksum"
            raise ConfigError(f"{str(path)!r} {what}: it was edited or damaged after it was written "
                              "(aosat-mj batch --resume flies it again)")
    if not isinstance(doc.get("index"), int) or isinstance(doc.get("index"), bool):
        raise ConfigError(f"{str(path)!r} is not a run document: its index is {doc.get('index')!r}, "
                          "expected an integer")
    if doc.get("status") not in STATUSES:
        raise ConfigError(f"{str(path)!r} is not a run document: its status is {doc.get('status')!r}, "
                          "expected " + " or ".join(map(repr, STATUSES)))
    for key in ("summary", "inputs", "grid"):
        if not isinstance(doc.get(key), dict):
            raise ConfigError(f"{str(path)!r} is not a run document: its {key} is "
                              f"{type(doc.get(key)).__name__}, expected a JSON object")
    return doc


def finished_run(path: Path, spec) -> dict | None:
    """Run ``spec``'s document in ``path``, or None when it must be flown (again).

    None when the file is missing, unreadable or fails (or lacks) its checksum
    (``read_run``), holds another run (index, seed or command differ), or
    records an I/O fault (``IO_FAULT_PREFIX``).
    """
    return run_file_state(path, spec)[0]


def run_file_state(path: Path, spec, *, redo_io_faults: bool = True) -> tuple[dict | None, str | None]:
    """``(document, None)`` for a finished run; ``(None, why)`` when it must be flown (again).

    ``why`` is None for a missing file, else one line naming ``path``. With
    ``redo_io_faults=False`` a run that failed on an I/O fault counts as finished
    (as the results table records it).
    """
    if not Path(path).exists():
        return None, None
    try:
        doc = read_run(path, require_checksum=True)
    except ConfigError as exc:
        return None, str(exc)
    if doc["index"] != spec.index or doc.get("seed") != spec.seed or doc.get("command") != spec.command:
        return None, f"{str(path)!r} holds another run (index, seed or command differ)"
    if redo_io_faults and doc["status"] == "failed" and str(doc.get("error") or "").startswith(IO_FAULT_PREFIX):
        return None, f"{str(path)!r} records an I/O fault: {doc['error']}"
    return doc, None


def read_runs(out_dir: str | Path) -> list[dict]:
    """Every run document of a batch folder, sorted by index; ConfigError on an unreadable one."""
    docs = [read_run(p) for p in sorted((Path(out_dir) / "runs").glob("run_*.json"))]
    return sorted(docs, key=lambda d: d["index"])


# --------------------------------------------------------------------------
# The results table
# --------------------------------------------------------------------------


def _is_scalar(value: Any) -> bool:
    return not isinstance(value, (Mapping, list, tuple))


def _columns(prefix: str, values: Mapping) -> dict:
    """Flat columns of one section: nested keys dotted, vectors split as ``[j]``.

    A list of records (not scalars) is no column: the run document keeps it.
    """
    out = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            out.update(_columns(f"{prefix}{key}.", value))
        elif isinstance(value, (list, tuple)):
            if all(map(_is_scalar, value)):
                out.update((f"{prefix}{key}[{j}]", v) for j, v in enumerate(value))
        else:
            out[f"{prefix}{key}"] = value
    return out


def results_table(documents: Iterable[Mapping]):
    """The results table (a ``pyarrow.Table``) of run documents, one row each, sorted by index."""
    import pyarrow as pa

    rows = []
    for doc in sorted(documents, key=lambda d: d["index"]):
        row = {k: doc.get(k) for k in BASE_COLUMNS}
        for section, prefix in _SECTIONS:
            row.update(_columns(prefix, doc.get(section) or {}))
        transitions = (doc.get("summary") or {}).get("mode_transitions_json")
        if transitions is not None:
            row["out.n_fail_safes"] = len(fail_safe_transitions(json.loads(transitions)))
        rows.append(row)
    names: dict[str, None] = dict.fromkeys(BASE_COLUMNS)
    for _, prefix in _SECTIONS:  # in order of first appearance, by prefix
        for row in rows:
            names.update((k, None) for k in row if k.startswith(prefix))
    base = {"index": pa.int64(), "seed": pa.int64(), "status": pa.string(), "error": pa.string(),
            "wall_s": pa.float64(), "command": pa.string()}
    columns = {}
    for name in names:
        values = [row.get(name) for row in rows]
        if name in base:
            columns[name] = pa.array(values, type=base[name])
            continue
        try:
            column = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types (a choice of str and numbers)
            column = pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())
        if pa.types.is_null(column.type):  # None in every run (a metric that never applies): numbers
            column = pa.array(values, type=pa.string() if name.endswith("error") else pa.float64())
        columns[name] = column
    return pa.table(columns)


def write_results(out_dir: str | Path, documents: Iterable[Mapping]) -> Path:
    """Write ``results.parquet`` atomically; its path."""
    import pyarrow.parquet as pq

    table = results_table(documents)
    path = Path(out_dir) / "results.parquet"
    recording.atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
    return path


def read_results(path: Path) -> dict[str, list]:
    """``results.parquet`` as ``{column: one value per row}``; ConfigError naming ``path`` if unreadable."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as exc:  # ArrowInvalid, OSError, ...: whatever it is, the file cannot be read
        raise ConfigError(f"{str(path)!r} cannot be read as Parquet: {one_line(exc)}") from None
    return table_columns(table)


def table_columns(table) -> dict[str, list]:
    """A results table (``pyarrow.Table``) as ``{column: one value per row}``, None where null."""
    return {name: table.column(name).to_pylist() for name in table.column_names}
