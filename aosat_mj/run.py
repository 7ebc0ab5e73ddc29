"""The one way to fly a scenario and write its outputs: the CLI, the batch worker and the scripts call ``fly``."""

from __future__ import annotations

import os
from pathlib import Path

from aosat_mj import recording
from aosat_mj.config import MODES, Scenario
from aosat_mj.model import rerun_geometry
from aosat_mj.simulator import RunResult, Simulator

RECORDS_FORMATS = ("parquet", "npz")


def fly(scenario: Scenario, out_dir: str | os.PathLike | None = None, rrd: str | os.PathLike | None = None,
        *, records_path: str | os.PathLike | None = None, records_format: str = "parquet",
        progress: bool = False, recording_name: str | None = None) -> dict:
    """Fly ``scenario`` once and write what is asked for; the run's summary.

    Parameters
    ----------
    scenario
        The validated configuration; with its seed it fixes the run.
    out_dir
        If given, ``records.<records_format>``, ``scenario.json`` and
        ``summary.json`` are written here.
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

    Every file is written atomically: an interrupted run never leaves a
    half-written file. A run that stops early (``summary["error"]`` set) still
    writes its records up to the stop.
    """
    if records_format not in RECORDS_FORMATS:
        raise ValueError(f"records_format = {records_format!r} is not allowed: expected one of "
                         + ", ".join(RECORDS_FORMATS))
    sim = Simulator(scenario)
    result = sim.run(progress=progress)
    write_outputs(sim, result, out_dir, rrd, records_path=records_path, records_format=records_format,
                  recording_name=recording_name)
    return result.summary


def write_outputs(sim: Simulator, result: RunResult, out_dir=None, rrd=None, *, records_path=None,
                  records_format: str = "parquet", recording_name: str | None = None) -> None:
    """Write a flown run's records, scenario, summary and Rerun recording where asked."""
    scenario = sim.scenario
    if out_dir is not None:
        out = Path(out_dir)
        _write_records(out / f"records.{records_format}", result, scenario)
        recording.write_json(out / "scenario.json", scenario.to_dict())
        recording.write_json(out / "summary.json", result.summary)
    if records_path is not None:
        _write_records(Path(records_path), result, scenario)
    if rrd is not None:
        from aosat_mj.rerun_writer import write_rrd

        name = recording_name or f"{scenario.scenario.name} seed {scenario.scenario.seed}"
        write_rrd(rrd, result.records, {**rerun_geometry(sim.aosat), "mode_names": list(MODES)},
                  recording_name=name)


def _write_records(path: Path, result: RunResult, scenario: Scenario) -> None:
    if path.suffix == ".npz":
        recording.write_npz(path, result.records)
    else:
        recording.write_parquet(path, result.records, {"summary": result.summary,
                                                       "scenario": scenario.to_dict()})
