"""Array and summary writers. They read a finished run's records; they never steer it.

Every file is written to a temporary name beside its target and renamed into
place (``os.replace`` is atomic on POSIX), so an interrupted write never
leaves a half-written file where a good one was.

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

import json
import os
import tempfile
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
    columns: dict[str, np.ndarray] = {}
    for name, values in records.items():
        if name.startswith("particles_"):  # sampled at their own records: npz and .rrd only
            continue
        values = np.asarray(values)
        known = FIELDS.get(name)
        suffixes = known.components if known is not None else components_of(values.shape[1:])
        if values.ndim == 1:
            columns[name] = values
        elif suffixes:
            flat = values.reshape(len(values), -1)
            for j, suffix in enumerate(suffixes):
                columns[f"{name}_{suffix}"] = flat[:, j]
    return columns


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write) -> None:
    """Call ``write(tmp)`` on a temporary name beside ``path``, then rename it into place.

    An interrupted or failed ``write`` leaves nothing behind and ``path`` as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def json_default(value):
    """``json.dumps``'s ``default`` for NumPy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def write_json(path: str | Path, document: Mapping) -> None:
    """Write ``document`` as indented JSON, atomically."""
    text = json.dumps(document, indent=2, default=json_default, allow_nan=True)
    atomic_write(Path(path), lambda tmp: Path(tmp).write_text(text + "\n"))


def write_parquet(path: str | Path, records: Mapping[str, np.ndarray],
                  metadata: Mapping[str, Mapping] | None = None) -> None:
    """Write the records as a Parquet table (zstd-compressed), atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(flatten_records(records))
    if metadata:
        table = table.replace_schema_metadata(
            {k: json.dumps(v, default=json_default) for k, v in metadata.items()})
    atomic_write(Path(path), lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def write_npz(path: str | Path, records: Mapping[str, np.ndarray]) -> None:
    """Write the records unflattened as a compressed ``.npz``, atomically."""
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **{k: np.asarray(v) for k, v in records.items()})

    atomic_write(Path(path), write)


def read_parquet(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a records file as NumPy arrays (flat names)."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return {name: table.column(name).to_numpy() for name in table.column_names}


def check_output_dir(out: str | Path) -> Path:
    """Create ``out`` if needed and prove it writable, before any run starts."""
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".aosat-mj-probe.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"--out = {str(out)!r} is not allowed: expected a writable folder "
                          f"({exc.strerror or exc})") from None
    return path
