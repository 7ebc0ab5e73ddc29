"""What a worker runs: one run (``run_one``, the process pool's task) or many as one batch of
worlds (``run_worlds``, the batch engine's), each turned into the document its run file holds.

Neither raises for a run's sake: a run that fails, diverges, overruns its wall-clock budget
or cannot write its outputs is recorded as such, and the batch goes on.
"""

from __future__ import annotations

import math
import time
from typing import Sequence

from aosat_mj.outputs import recording
from aosat_mj.batch.results import flatten_summary, run_document
from aosat_mj.batch.sweep import RunSpec
from aosat_mj.budget import wall_clock_alarm
from aosat_mj.errors import RunOverBudget, one_line

ENGINES = ("pool", "batch")
# Runs in a task of the batch engine by default: enough worlds that their physics is one call,
# few enough that a task stopped part-way loses little (its runs are written when it ends).
WORLDS_PER_TASK = 64


def default_run_timeout_s(duration_s: float) -> float:
    """The wall-clock budget of a run that simulates ``duration_s`` [s]: 10 minutes, plus twice the
    simulated time (the slowest shipped case, 3000 loose grains, flies at about real time)."""
    return 600.0 + 2.0 * duration_s


def run_one(spec: RunSpec) -> dict:
    """Fly one run; the document its ``runs/run_XXXXXX.json`` holds. Never raises for the run's sake."""
    t0 = time.perf_counter()
    try:
        from aosat_mj.apps.run import fly

        with wall_clock_alarm(spec.timeout_s, RunOverBudget):
            summary = fly(spec.scenario, records_path=spec.records_path, rrd=spec.rrd_path,
                          recording_name=f"run {spec.index} seed {spec.seed}")
    except RunOverBudget:
        return run_document(spec, "failed", f"the run took longer than --run-timeout = {spec.timeout_s:g} s of "
                            "wall-clock time, and was stopped", time.perf_counter() - t0, {})
    except recording.OutputError as exc:  # "cannot write PATH: [Errno N] ...": redone on --resume
        return run_document(spec, "failed", one_line(exc), time.perf_counter() - t0, {})
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a run's failure is data (sys.exit in user code too): record it, go on
        return run_document(spec, "failed", one_line(f"{type(exc).__name__}: {exc}"),
                            time.perf_counter() - t0, {})
    return _document(spec, summary, time.perf_counter() - t0)


def run_worlds(specs: Sequence[RunSpec]) -> list[dict]:
    """Fly ``specs`` as one batch of worlds (``aosat_mj.apps.run.fly_together``); their documents, in order.

    Never raises for a run's sake. A run that cannot be built or written is that run's failure;
    an error that stops the batch itself (a bug, the budget: the sum of the runs' ``timeout_s``)
    has each run flown again alone (``run_one``), so that only its own run fails.
    """
    t0 = time.perf_counter()
    try:
        from aosat_mj.apps.run import fly_together

        with wall_clock_alarm(sum(spec.timeout_s for spec in specs), RunOverBudget):
            outcomes = fly_together([s.scenario for s in specs], records_paths=[s.records_path for s in specs],
                                    rrds=[s.rrd_path for s in specs],
                                    recording_names=[f"run {s.index} seed {s.seed}" for s in specs])
    except KeyboardInterrupt:
        raise
    except BaseException:
        return [run_one(spec) for spec in specs]
    wall_s = (time.perf_counter() - t0) / len(specs)  # the worlds shared the wall clock
    docs = []
    for spec, outcome in zip(specs, outcomes):
        if isinstance(outcome, recording.OutputError):
            docs.append(run_document(spec, "failed", one_line(outcome), wall_s, {}))
        elif isinstance(outcome, BaseException):
            docs.append(run_document(spec, "failed", one_line(f"{type(outcome).__name__}: {outcome}"), wall_s, {}))
        else:
            docs.append(_document(spec, outcome, wall_s))
    return docs


def _document(spec: RunSpec, summary: dict, wall_s: float) -> dict:
    """The document of a run that flew: ok, failed (the user's code) or diverged (its ``error``)."""
    error = summary.get("error")
    status = "ok" if not error else "failed" if summary.get("ended_by") == "user_code" else "diverged"
    return run_document(spec, status, error, wall_s, flatten_summary(summary))


def specs_of(task) -> tuple[RunSpec, ...]:
    """The runs of an executor task: one RunSpec, or a tuple of them (a batch of worlds)."""
    return task if isinstance(task, tuple) else (task,)


def tasks_of_worlds(todo: list[RunSpec], workers: int, worlds_per_task: int | None) -> list[tuple[RunSpec, ...]]:
    """``todo``, in its order, as batches of worlds: ``worlds_per_task`` runs each, or by default
    the runs shared evenly among the workers, at most ``WORLDS_PER_TASK`` a task."""
    size = worlds_per_task or min(WORLDS_PER_TASK, max(1, math.ceil(len(todo) / workers)))
    return [tuple(todo[i:i + size]) for i in range(0, len(todo), size)]
