"""The one way to fly a scenario and write its outputs: the CLI, the batch worker and the scripts call ``fly``.

What a run leaves is all or nothing. Every output of a run (records, scenario,
summary, Rerun recording, wherever it goes) is first written whole to a
temporary file beside its target (``.NAME.XXXX.part``); only then, with SIGINT
and SIGTERM held, is the folder's previous ``manifest.json`` removed, every
temporary renamed into place, and a new ``manifest.json`` renamed in last:

- interrupted (Ctrl-C, SIGTERM, an exception) or failed (permission denied, a
  full or read-only disk) while the outputs are written, the run leaves no
  file behind and every previous file, manifest included, as it was;
- killed (SIGKILL, power loss) during the few renames, the folder has no
  ``manifest.json``: it says that the folder is not one complete run. No
  folder ever holds a manifest over files of two runs. The temporaries a killed
  run left are removed by the next run into the folder, once its outputs are in
  place (those older than its start).

``manifest.json`` is ``{"run_id", "scenario", "seed", "files": {path: sha256}}``:
``run_id`` is the sha256 of the resolved scenario (which holds the seed), a
path is relative to the folder when inside it (a ``--rerun`` file elsewhere is
listed by its absolute path). ``check_outputs(folder)`` says whether a folder
is one complete run. Outputs of the previous run that this run does not write
(``records.parquet`` after a ``--format npz`` run) are removed when the new
manifest is in place. A write that fails raises ``recording.OutputError``
("cannot write PATH: [Errno N] reason"; exit code 4 on the command line).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from pathlib import Path

from aosat_mj.outputs import recording
from aosat_mj.config import MODES, Scenario
from aosat_mj.physics.model import rerun_geometry
from aosat_mj.records import thinned
from aosat_mj.simulator import RunResult, Simulator
from aosat_mj.worlds import fly_worlds

RECORDS_FORMATS = ("parquet", "npz")
MANIFEST = "manifest.json"


def fly(scenario: Scenario, out_dir: str | os.PathLike | None = None, rrd: str | os.PathLike | None = None,
        *, records_path: str | os.PathLike | None = None, records_format: str = "parquet",
        progress: bool = False, recording_name: str | None = None, full_rate: bool = False) -> dict:
    """Fly ``scenario`` once and write what is asked for; the run's summary.

    Parameters
    ----------
    scenario
        The validated configuration; with its seed it fixes the run.
    out_dir
        If given, ``records.<records_format>``, ``scenario.json``,
        ``summary.json`` and, last, ``manifest.json`` are written here.
    rrd
        If given, a Rerun recording is written to this ``.rrd`` file.
    records_path
        If given, the records alone are written to this file (its suffix picks
        the format), as the batch keeps each run's records beside its document.
    records_format
        ``"parquet"`` (default) or ``"npz"`` for the records in ``out_dir``.
    progress
        Show a progress bar on long runs.
    recording_name
        Name of the Rerun recording (default: the scenario's name and seed).
    full_rate
        Every recorded step in the records files (``recording.decimation``)
        and in the Rerun recording, time series and 3D frames. By default the
        records files keep a row per ``recording.output_period_s`` and the
        recording what a viewer shows well (``aosat_mj.outputs.rerun_writer.rrd_writer``),
        both with every mode change; the summary is the same either way.

    The outputs are written all or nothing (module docstring). A run that
    stops early (``summary["error"]`` set) still writes its records up to the
    stop. Raises ``recording.OutputError`` if an output cannot be written.
    """
    if records_format not in RECORDS_FORMATS:
        raise ValueError(f"records_format = {records_format!r} is not allowed: expected one of "
                         + ", ".join(RECORDS_FORMATS))
    started = time.time()
    sim = Simulator(scenario)
    result = sim.run(progress=progress)
    write_outputs(sim, result, out_dir, rrd, records_path=records_path, records_format=records_format,
                  recording_name=recording_name, full_rate=full_rate)
    if out_dir is not None:
        # A killed run's temporaries; only those older than this run: a writer staging into
        # the same folder now writes its own after it began. One that cannot go waits for the next run.
        with contextlib.suppress(OSError):
            recording.remove_temporaries(Path(out_dir), (".*.part",), older_than=started)
    return result.summary


def fly_together(scenarios, *, records_paths=None, rrds=None, recording_names=None,
                 nthread: int = 1) -> list:
    """Fly ``scenarios`` as one batch of worlds (``aosat_mj.worlds``) and write each run's records
    and Rerun recording where asked (``fly``'s ``records_path`` and ``rrd``, one per scenario, None:
    not written); each run's summary, in order, or the exception that stopped it.

    A scenario that cannot be built, or whose outputs cannot be written, is that run's exception
    alone; the others fly and write as they would by ``fly``, bit for bit. A world's
    ``wall_time_s`` is the batch's until that world ended: the worlds shared the wall clock.
    """
    n = len(scenarios)
    records_paths, rrds, names = (list(v) if v is not None else [None] * n
                                  for v in (records_paths, rrds, recording_names))
    out: list = [None] * n
    built = []
    for i, scenario in enumerate(scenarios):
        try:
            built.append((i, Simulator(scenario)))
        except Exception as exc:  # this run's failure, as fly's would be
            out[i] = exc
    for (i, sim), result in zip(built, fly_worlds([sim for _, sim in built], nthread)):
        try:
            write_outputs(sim, result, None, rrds[i], records_path=records_paths[i], recording_name=names[i])
            out[i] = result.summary
        except Exception as exc:
            out[i] = exc
    return out


def write_outputs(sim: Simulator, result: RunResult, out_dir=None, rrd=None, *, records_path=None,
                  records_format: str = "parquet", recording_name: str | None = None,
                  full_rate: bool = False) -> None:
    """Write a flown run's records, scenario, summary and Rerun recording where asked, all or nothing."""
    scenario = sim.scenario
    with recording.StagedFiles() as files:
        if out_dir is not None:
            out = Path(out_dir)
            _write_records(out / f"records.{records_format}", result, scenario, files, full_rate)
            recording.write_json(out / "scenario.json", scenario.to_dict(), files=files)
            recording.write_json(out / "summary.json", result.summary, files=files)
        if records_path is not None:
            _write_records(Path(records_path), result, scenario, files, full_rate)
        if rrd is not None:
            from aosat_mj.outputs.rerun_writer import rrd_writer

            name = recording_name or f"{scenario.scenario.name} seed {scenario.scenario.seed}"
            caps = {"max_frames_3d": None, "max_series_points": None} if full_rate else {}
            files.stage(rrd, rrd_writer(result.records, {**rerun_geometry(sim.aosat), "mode_names": list(MODES)},
                                        recording_name=name, **caps))
        if out_dir is None:
            files.commit()
            return
        previous = _manifest_files(out)
        manifest = _manifest(scenario, out, files.staged)
        recording.write_json(out / MANIFEST, manifest, files=files)
        files.commit(remove_first=(out / MANIFEST,))
    for name in set(previous) - set(manifest["files"]) - {MANIFEST}:
        # The previous run's outputs that this one did not replace (only inside out).
        if not Path(name).is_absolute() and ".." not in Path(name).parts:
            (out / name).unlink(missing_ok=True)


def _write_records(path: Path, result: RunResult, scenario: Scenario, files: recording.StagedFiles,
                   full_rate: bool) -> None:
    """The records at ``recording.output_period_s`` (every kept step if ``full_rate``)."""
    records = result.records if full_rate else thinned(result.records, scenario.recording.output_period_s)
    if path.suffix == ".npz":
        recording.write_npz(path, records, files=files)
    else:
        recording.write_parquet(path, records, {"summary": result.summary, "scenario": scenario.to_dict()},
                                files=files)


def run_id(scenario: Scenario) -> str:
    """The sha256 of a resolved scenario (its seed included): what names a run."""
    return recording.canonical_sha256(scenario.to_dict())


def file_sha256(path: str | os.PathLike) -> str:
    """The sha256 of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _listed(out: Path, path: Path) -> str:
    """``path`` as the manifest names it: relative to ``out`` when inside it, else absolute."""
    path = Path(os.path.abspath(path))
    try:
        return path.relative_to(Path(os.path.abspath(out))).as_posix()
    except ValueError:
        return str(path)


def _manifest(scenario: Scenario, out: Path, staged) -> dict:
    return {"run_id": run_id(scenario), "scenario": scenario.scenario.name, "seed": scenario.scenario.seed,
            "files": {_listed(out, target): file_sha256(tmp) for tmp, target in staged}}


def _manifest_files(out: Path) -> list[str]:
    """The files the manifest in ``out`` lists; none if it is missing or unreadable."""
    try:
        files = json.loads((out / MANIFEST).read_text(encoding="utf-8")).get("files", {})
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return []
    return list(files) if isinstance(files, dict) else []


def check_outputs(out_dir: str | os.PathLike) -> list[str]:
    """What is wrong with a run's output folder: ``[]`` when it holds one complete run.

    Each problem is one line: no (or an unreadable) ``manifest.json``, or a
    listed file that is missing or whose sha256 differs.
    """
    out = Path(out_dir)
    try:
        manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        files = manifest["files"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return [f"{str(out / MANIFEST)!r} is missing or unreadable: the folder is not one complete run"]
    problems = []
    for name, sha in files.items():
        path = Path(name) if Path(name).is_absolute() else out / name
        try:
            if file_sha256(path) != sha:
                problems.append(f"{str(path)!r} is not the file the manifest lists (sha256 differs)")
        except OSError as exc:
            problems.append(f"{str(path)!r} cannot be read: {exc.strerror or exc}")
    return problems
