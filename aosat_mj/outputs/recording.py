"""Array and summary writers. They read a finished run's records; they never steer it.

Every file is written to a temporary name beside its target and renamed into
place (``os.replace`` is atomic on POSIX), so an interrupted write never
leaves a half-written file where a good one was; ``StagedFiles`` does the same
for several files that belong together. A write that fails (permission denied,
a read-only or full disk) raises ``OutputError``, "cannot write PATH: [Errno N]
reason", and leaves the target as it was.

Parquet layout: one row per record, one column per scalar component, named
by the record schema (``aosat_mj.records``): vectors get ``_x``/``_y``/``_z``
suffixes (``omega_bi_body_rad_s_x``), quaternions ``_w``/``_x``/``_y``/``_z``
(``q_bi_wxyz_w``, scalar first as in MuJoCo), the inertia tensor ``_xx`` ...
``_zz``. The file's
metadata holds the summary and the resolved scenario as JSON. The loose bed's
particles, sampled at their own records (``particles_record_index``), go to the
npz and the Rerun recording only.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import tempfile
import threading
from pathlib import Path
from typing import Mapping

import numpy as np

from aosat_mj.errors import ConfigError
from aosat_mj.records import FIELDS, components_of


def flatten_records(records: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One 1-D column per scalar component, named by ``aosat_mj.records`` (module docstring).

    A key the schema does not know is flattened by its shape alike. Per-particle
    arrays (n, P, ...) have no flat columns: they go to the npz and the Rerun recording.
    """
    # Per-particle arrays are sampled at their own records: npz and .rrd only.
    return {column: data for name, values in records.items() for column, _, data in _components(name, values)}


def unflatten_records(columns: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The records of a flat table (``flatten_records``) as arrays of their schema's shapes.

    A column the schema does not know is kept as it is.
    """
    out, used = {}, set()
    for name, known in FIELDS.items():
        if name in columns:
            out[name] = np.asarray(columns[name])
            used.add(name)
        elif known.components and all(f"{name}_{c}" in columns for c in known.components):
            names = [f"{name}_{c}" for c in known.components]
            out[name] = np.stack([columns[n] for n in names], axis=-1).reshape(-1, *known.shape)
            used.update(names)
    out.update({k: np.asarray(v) for k, v in columns.items() if k not in used})
    return out


class OutputError(OSError):
    """A file could not be written: ``cannot write PATH: [Errno N] reason``, one line.

    Raised by every writer here for any ``OSError`` (permission denied, a read-only
    or full disk, a path under a file), with ``errno`` and ``filename`` kept. It is
    an I/O fault, not bad input: the command line exits 4 on it.
    """

    def __init__(self, path: str | os.PathLike, cause: OSError):
        super().__init__(cause.errno, cause.strerror or str(cause), os.fspath(path))

    def __str__(self) -> str:
        reason = f"[Errno {self.errno}] {self.strerror}" if self.errno is not None else self.strerror
        return f"cannot write {self.filename}: {reason}"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM until the block ends, so that a few renames happen together.

    A signal that arrives in the block is handed to the handler it would have
    met (Ctrl-C raises KeyboardInterrupt, SIGTERM's default ends the process) as
    soon as the block ends. Python runs signal handlers in the main thread only,
    so in any other thread there is nothing to hold. (A thread signal mask
    would not do: the kernel hands a process signal to any thread that does not
    block it, pyarrow's and rerun's included, and Python raises it in the main
    thread all the same.)
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {}
    # SIGALRM too: a run's wall-clock budget (aosat_mj.batch) expires after the renames, not between.
    for signum in (signal.SIGINT, signal.SIGTERM, *((signal.SIGALRM,) if hasattr(signal, "SIGALRM") else ())):
        handler = signal.getsignal(signum)
        if handler is not None:  # None: installed outside Python, left alone
            previous[signum] = signal.signal(signum, lambda n, frame: caught.append(n))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in dict.fromkeys(caught):
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


class StagedFiles:
    """Files written to temporaries beside their targets, then renamed into place together.

    ``stage(path, write)`` calls ``write(tmp)`` on ``.NAME.XXXX.part`` beside ``path``;
    ``commit()`` renames every staged file into place with SIGINT and SIGTERM held
    (``signals_deferred``). Used as a context manager, an exception (or Ctrl-C)
    before the commit removes every temporary and leaves every target as it was.
    Any ``OSError`` becomes an ``OutputError`` naming the target.
    """

    def __init__(self):
        self.staged: list[tuple[Path, Path]] = []  # (temporary, target)

    def stage(self, path: str | os.PathLike, write) -> Path:
        """Write ``path``'s content with ``write(tmp)`` to a temporary beside it; the temporary."""
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        except OSError as exc:
            raise OutputError(path, exc) from None
        os.close(fd)
        tmp = Path(name)
        self.staged.append((tmp, path))  # before write: discard() removes it whatever happens
        try:
            write(name)
            os.chmod(name, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        except OutputError:
            raise
        except OSError as exc:
            raise OutputError(path, exc) from None
        return tmp

    def commit(self, remove_first: tuple[Path, ...] = ()) -> None:
        """Remove ``remove_first`` (a manifest about to be wrong), then rename every file into place.

        If the first rename fails, ``remove_first`` is put back: every target is
        as it was. A later failure leaves it removed, since files have changed.
        """
        with signals_deferred():
            aside = []
            for path in map(Path, remove_first):
                if path.exists():
                    moved = path.with_name(f".{path.name}.{os.getpid()}.old.part")
                    try:
                        os.replace(path, moved)
                    except OSError as exc:
                        raise OutputError(path, exc) from None
                    aside.append((moved, path))
            renamed = 0
            try:
                while self.staged:
                    tmp, path = self.staged[0]
                    try:
                        os.replace(tmp, path)
                    except OSError as exc:
                        raise OutputError(path, exc) from None
                    self.staged.pop(0)
                    renamed += 1
            finally:
                for moved, path in aside:
                    if renamed:
                        moved.unlink(missing_ok=True)
                    else:
                        os.replace(moved, path)

    def discard(self) -> None:
        """Remove the temporaries not yet renamed into place."""
        for tmp, _ in self.staged:
            tmp.unlink(missing_ok=True)
        self.staged.clear()

    def __enter__(self) -> "StagedFiles":
        return self

    def __exit__(self, *exc) -> None:
        self.discard()


def remove_temporaries(folder: Path, patterns, older_than: float | None = None) -> int:
    """Remove the temporaries (``StagedFiles``' ``.NAME.XXXX.part``) that interrupted writes left in
    ``folder``, those matching the glob ``patterns`` (and written before ``older_than``, a
    ``time.time()``, if given); how many. One gone already is skipped; any other OSError is raised.
    """
    n = 0
    for pattern in patterns:
        for stale in folder.glob(pattern):
            try:
                if older_than is None or stale.stat().st_mtime < older_than:
                    stale.unlink()
                    n += 1
            except FileNotFoundError:
                continue
    return n


def atomic_write(path: str | Path, write) -> None:
    """Call ``write(tmp)`` on a temporary name beside ``path``, then rename it into place.

    An interrupted or failed ``write`` leaves nothing behind and ``path`` as it was;
    an ``OSError`` is raised as an ``OutputError`` naming ``path``.
    """
    with StagedFiles() as files:
        files.stage(path, write)
        files.commit()


def _write(path: str | Path, write, files: StagedFiles | None) -> None:
    """Write ``path`` atomically now, or stage it in ``files`` to be committed with others."""
    if files is None:
        atomic_write(path, write)
    else:
        files.stage(path, write)


def write_text(path: str | Path, text: str, *, files: StagedFiles | None = None) -> None:
    """Write ``text`` to ``path`` atomically (or stage it in ``files``)."""
    _write(path, lambda tmp: Path(tmp).write_text(text), files)


def json_default(value):
    """``json.dumps``'s ``default`` for NumPy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def canonical_json(document, default=json_default) -> str:
    """Sorted keys, no spaces: the one text of a document, whose sha256 names it."""
    return json.dumps(document, sort_keys=True, separators=(",", ":"), default=default, allow_nan=True)


def canonical_sha256(document, default=json_default) -> str:
    """The sha256 of a document's canonical JSON (``canonical_json``), in hex."""
    return hashlib.sha256(canonical_json(document, default).encode()).hexdigest()


def write_json(path: str | Path, document: Mapping, *, files: StagedFiles | None = None) -> None:
    """Write ``document`` as indented JSON, atomically (or stage it in ``files``)."""
    text = json.dumps(document, indent=2, default=json_default, allow_nan=True)
    _write(path, lambda tmp: Path(tmp).write_text(text + "\n"), files)


def write_parquet(path: str | Path, records: Mapping[str, np.ndarray],
                  metadata: Mapping[str, Mapping] | None = None, *, files: StagedFiles | None = None) -> None:
    """Write the records as a Parquet table, atomically (or stage it in ``files``).

    zstd, with the float columns byte-stream split (their exponent bytes
    together, which zstd then finds alike): 29 % smaller than zstd alone on a
    de-tumble's records, and written faster; lossless (docs/performance.md).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = records_table(records)
    if metadata:
        table = table.replace_schema_metadata(
            {k: json.dumps(v, default=json_default) for k, v in metadata.items()})
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    others = [f.name for f in table.schema if not pa.types.is_floating(f.type)]
    _write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd", use_byte_stream_split=floats,
                                            use_dictionary=others), files)


def records_table(records: Mapping[str, np.ndarray]):
    """The flat columns (``flatten_records``) as an Arrow table that explains itself.

    Each field's metadata holds its ``unit`` ("1": dimensionless) and ``description``
    from the records schema (``aosat_mj.records.FIELDS``), the record it is a
    component of and which component; an enumerated record (``mode``,
    ``ad_status``) is a dictionary-encoded string column of its names, with the
    names in value order under ``values`` (``read_parquet`` turns it back into
    the numbers).
    """
    import pyarrow as pa

    columns, fields = [], []
    for name, values in records.items():
        known = FIELDS.get(name)
        for column, component, data in _components(name, values):
            meta = {"unit": known.unit if known else "1", "description": known.doc if known else "",
                    "record": name, "component": component}
            if known is not None and known.names is not None:
                data = pa.DictionaryArray.from_arrays(pa.array(data.astype(np.int32)), pa.array(known.names))
                meta["values"] = json.dumps(list(known.names))
            else:
                data = pa.array(data)
            columns.append(data)
            fields.append(pa.field(column, data.type, metadata=meta))
    return pa.Table.from_arrays(columns, schema=pa.schema(fields))


def _components(name: str, values) -> list[tuple[str, str, np.ndarray]]:
    """(column, component, 1-D values) of one record, as ``flatten_records`` names them."""
    if name.startswith("particles_"):
        return []
    values = np.asarray(values)
    known = FIELDS.get(name)
    suffixes = known.components if known is not None else components_of(values.shape[1:])
    if values.ndim == 1:
        return [(name, "", values)]
    flat = values.reshape(len(values), int(np.prod(values.shape[1:])))  # -1 fails on 0 rows
    return [(f"{name}_{suffix}", suffix, flat[:, j]) for j, suffix in enumerate(suffixes)]


def write_npz(path: str | Path, records: Mapping[str, np.ndarray], *, files: StagedFiles | None = None) -> None:
    """Write the records unflattened as a compressed ``.npz``, atomically (or stage it in ``files``)."""
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **{k: np.asarray(v) for k, v in records.items()})

    _write(path, write, files)


def read_parquet(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a records file as NumPy arrays (flat names)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    out = {}
    for field in table.schema:
        column = table.column(field.name)
        if pa.types.is_dictionary(field.type):  # an enumerated record: its names back to its values
            names = json.loads((field.metadata or {}).get(b"values", b"[]"))
            text = column.cast(pa.string()).to_numpy(zero_copy_only=False)
            codes = {n: k for k, n in enumerate(names)}
            known = FIELDS.get((field.metadata or {}).get(b"record", b"").decode())
            out[field.name] = np.array([codes[t] for t in text], dtype=known.dtype if known else np.int16)
        else:
            out[field.name] = column.to_numpy()
    return out


def check_output_dir(out: str | Path, flag: str = "--out") -> Path:
    """Create ``out`` if needed and prove it writable, before any run starts; errors name ``flag``."""
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".aosat-mj-probe.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{flag} = {str(out)!r} is not allowed: expected a writable folder "
                          f"({exc.strerror or exc})") from None
    return path
