"""Flying a sweep's runs: the process pool or Dask cluster, failures, resume.

Command line::

    aosat-mj batch SWEEP --out DIR [--workers N] [--executor local|dask]
                   [--scheduler ADDRESS] [--resume] [--quick] [--save-records] [--save-rrd] [--quiet]

``SWEEP`` is a shipped sweep (``aosat_mj/sweeps/``) or a ``.toml`` file
(``aosat_mj.batch.sweep``). Bad input (the sweep, a key, a distribution, a
drawn value no scenario allows, the folder, an unreachable scheduler, dask
missing) is one line on stderr and exit code 2 before any run starts and
before DIR is touched. A finished batch exits 0 whatever its runs did: a
failed run is data. From Python: ``run_batch(sweep, out, workers=...)``,
under ``if __name__ == "__main__":`` as any multiprocessing code (the
workers import the main module).

On a process pool or a Dask cluster (``aosat_mj.batch.executors``). A run that
raises is recorded as ``"failed"``, one that stops with an ``error`` in its summary
(unstable, a particle out of the chamber) as ``"diverged"``, and the batch
goes on. A worker process that dies (a crash, an OOM kill) breaks a local
pool: the pool is restarted and the runs that were in flight are redone one
at a time, so that only a run that kills its worker again is recorded as
failed.

Each run is flown by ``aosat_mj.apps.run.fly``, as ``aosat-mj run`` flies it. What
DIR holds is ``aosat_mj.batch.results``'s; ``results.parquet`` is rebuilt
from the run files every few completions and at the end, so an interrupted
batch still has a usable table. ``--resume`` redoes exactly the runs whose
JSON file is missing, unreadable, fails its checksum, is not this run's, or
records an I/O fault. With ``--save-records`` on a cluster, DIR must be on a
filesystem the workers share.

State that cannot go stale or double up:

- A batch holds ``DIR/.lock`` (``flock``) for its whole life; the kernel drops
  it when the batch ends, however it ends. A second batch on DIR is refused,
  one line, exit 2. Under the lock, and only then, the temporaries that
  interrupted writes left (``TEMPORARIES``) are removed.
- The local pool's forkserver and workers die with the batch, kill -9
  included (``aosat_mj.batch.lifeline``).
- An output that cannot be written (``recording.OutputError``: permission
  denied, a full or read-only disk) is that run's failure, never the batch's:
  in a worker, the run is recorded as failed with "cannot write PATH: [Errno N]
  reason"; for its run file, the run is counted as failed, named on stderr, and
  flown again by ``--resume``. Only a ``results.parquet`` that cannot be written
  at the end, after every run, stops the command: exit 4, with the run files kept.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import datetime
import errno
import os
import sys
import time
from collections import deque
from pathlib import Path
from typing import Callable, Mapping, Sequence

from aosat_mj import __version__, limits

from aosat_mj.outputs import recording
from aosat_mj.batch.executors import Executors
from aosat_mj.batch.results import (STATUSES, read_json_object, run_document, run_file_state,
                                    run_name, write_results)
from aosat_mj.batch.sweep import RunSpec, Sweep, load_sweep
from aosat_mj.batch.runners import (ENGINES, default_run_timeout_s, run_one, run_worlds, specs_of,
                                    tasks_of_worlds)
from aosat_mj.errors import ConfigError, one_line
from aosat_mj.errors import require as _require
from aosat_mj.plugins import code_digest

_SHOW_FAILED = 10  # failed runs whose error and command are printed; the rest are in the files


def _execute(todo: Sequence, executors: Executors, on_done: Callable[[dict], None],
             runner: Callable = run_one) -> None:
    """Run the tasks ``todo`` through the executor, calling ``on_done`` with each run's document.

    A task is a RunSpec, for ``runner`` = ``run_one``, or a tuple of them, for ``run_worlds``
    (which returns a list of documents). A dead worker breaks a process pool and every future
    in it: those runs are redone one at a time on a new pool, and one that breaks that pool
    alone is recorded as failed.
    """
    queue = deque(todo)
    suspects: deque = deque()  # in flight when a worker died: redone one run at a time
    in_flight: dict[cf.Future, object] = {}
    alone = None  # the suspect now running by itself
    executor = executors.make()
    finished = False
    try:
        while queue or suspects or in_flight:
            if alone is None and suspects:
                alone = suspects.popleft()
                in_flight[executors.submit(executor, runner, alone)] = alone
            window = executors.window  # once a round: a Dask cluster may grow or shrink
            while alone is None and queue and len(in_flight) < window:
                task = queue.popleft()
                in_flight[executors.submit(executor, runner, task)] = task
            done = executors.wait(in_flight)
            broken = False
            for future in done:
                task = in_flight.pop(future)
                try:
                    result = future.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    if task is alone:  # it died by itself: this run kills its worker
                        on_done(run_document(specs_of(task)[0], "failed", "the worker process running it died "
                                             "(killed or crashed)", 0.0, {}))
                    else:
                        suspects.extend(_one_by_one(task))
                    continue
                except Exception as exc:  # the executor's, not the run's: e.g. dask's KilledWorker
                    if isinstance(exc, cf.CancelledError):  # not by this batch: a Dask scheduler gone?
                        executors.cancelled()
                    result = [run_document(spec, "failed", one_line(f"{type(exc).__name__}: {exc}"), 0.0, {})
                              for spec in specs_of(task)]
                for doc in result if isinstance(result, list) else [result]:
                    on_done(doc)
                if task is alone:
                    alone = None
            if broken:  # every other future of a broken pool fails too: redo them all
                for task in in_flight.values():
                    suspects.extend(_one_by_one(task))
                in_flight.clear()
                alone = None
                executors.close(executor)
                executor = executors.make()
        finished = True
    finally:
        for future in in_flight:
            future.cancel()
        if not finished:  # interrupted: do not wait for the runs in flight
            executors.abort(executor)
        executors.close(executor)


def _one_by_one(task) -> list:
    """A task's runs as tasks of one run each (a batch of worlds as batches of one)."""
    return [(spec,) for spec in task] if isinstance(task, tuple) else [task]


# --------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------


LOCK_FILE = ".lock"
# What interrupted writes of a batch leave (recording.StagedFiles names them .NAME.XXXX.part).
TEMPORARIES = (".batch.json.*.part", ".results.parquet.*.part", "runs/.run_*.part")


def lock_out_dir(out: Path) -> int:
    """Lock ``out`` for this batch (``flock`` on ``out/.lock``); the open descriptor.

    The kernel drops the lock when the descriptor is closed or the process dies,
    however it dies. ConfigError (exit 2) when another batch holds it. Where
    ``fcntl`` is missing (not POSIX) no lock is taken.
    """
    path = out / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise recording.OutputError(path, exc) from None
    try:
        import fcntl
    except ImportError:
        return fd
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise ConfigError(f"--out = {str(out)!r} is not allowed: another batch is running in it "
                              f"(process {holder or '?'} holds {str(path)!r})") from None
        raise ConfigError(f"--out = {str(out)!r} is not allowed: {str(path)!r} cannot be locked "
                          f"({exc.strerror or exc})") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)  # who holds it, for the second batch's message
    return fd


def remove_temporaries(out: Path) -> int:
    """Remove the temporaries that interrupted writes left in ``out`` (``TEMPORARIES``); how many.

    Called only with the lock held: no other batch can be writing them.
    """
    return recording.remove_temporaries(out, TEMPORARIES)


def _check_out_dir(out: Path, sweep: Sweep, resume: bool) -> dict | None:
    """``out``'s batch.json if it holds this batch and ``resume``; None if none; else an error.

    Reads only: nothing is written before every check has passed.
    """
    meta_path = out / "batch.json"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out = {str(out)!r} is not allowed: expected a folder")
    if not meta_path.exists():
        if (out / "runs").exists() or (out / "results.parquet").exists():
            raise ConfigError(f"--out = {str(out)!r} holds batch results without a batch.json: "
                              "choose another folder")
        return None
    try:
        meta = read_json_object(meta_path, "a batch description")
        sha = meta["sweep_sha256"]
    except (ConfigError, KeyError):
        raise ConfigError(f"--out = {str(out)!r} holds an unreadable batch.json: "
                          "choose another folder") from None
    if sha != sweep.sha256:
        other = meta.get("sweep")
        name = other.get("name", "?") if isinstance(other, dict) else "?"
        raise ConfigError(f"--out = {str(out)!r} holds a different batch ({name!r}, sweep sha256 "
                          f"{str(sha)[:12]}, not {sweep.sha256[:12]}): choose another folder")
    if not resume:
        raise ConfigError(f"--out = {str(out)!r} already holds this batch: use --resume to continue it")
    then, now = meta.get("user_code", {}), user_code(sweep)
    changed = sorted(k for k in set(then) | set(now) if then.get(k) != now.get(k))
    if changed:
        key = changed[0]
        raise ConfigError(f"--resume refused: {key}'s code changed since the batch in {str(out)!r} began "
                          f"(then {then.get(key, 'none')!r}, now {now.get(key, 'none')!r}): one table would "
                          "hold two versions of the law; restore it or choose another folder")
    return meta


def user_code(sweep: Sweep) -> dict[str, str]:
    """The user code the sweep's runs fly, ``{factory field: "FILE sha256 ..."}`` (``plugins.code_digest``)."""
    out: dict[str, str] = {}
    for spec in sweep.runs:
        out.update(code_digest(spec.scenario))
    return out


def _check_options(executor, scheduler, engine, worlds_per_task, runner, workers, run_timeout_s) -> int:
    """``run_batch``'s options checked (ConfigError, one line); the number of workers."""
    if executor not in ("local", "dask"):
        raise ConfigError(f"--executor = {executor!r} is not allowed: expected 'local' or 'dask'")
    if scheduler and executor != "dask":
        raise ConfigError(f"--scheduler = {scheduler!r} is not allowed: expected --executor dask with it")
    _require(engine in ENGINES, "--engine", engine, " or ".join(map(repr, ENGINES)))
    _require(worlds_per_task is None or (isinstance(worlds_per_task, int) and not isinstance(worlds_per_task, bool)
                                         and worlds_per_task >= 1), "--worlds-per-task", worlds_per_task,
             "an integer >= 1")
    _require(engine == "batch" or worlds_per_task is None, "--worlds-per-task", worlds_per_task,
             "only with --engine batch")
    _require(engine == "pool" or runner is run_one, "runner", getattr(runner, "__name__", runner),
             "run_one with engine 'batch' (a batch flies its worlds itself)")
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    _require(isinstance(workers, int) and workers >= 1, "--workers", workers, "an integer >= 1")
    _require(run_timeout_s is None or (limits.is_number(run_timeout_s) and run_timeout_s > 0), "--run-timeout",
             run_timeout_s, "a wall-clock time > 0 s")
    return workers


def _prepare_out_dir(out: Path, plan: Sweep, resume: bool) -> None:
    """Under the batch's lock: ``batch.json`` (a new batch's), ``runs/``, no stale temporaries."""
    meta = _check_out_dir(out, plan, resume)  # again under the lock: another batch may have come and gone
    if meta is None:
        meta = {"sweep": plan.resolved, "sweep_sha256": plan.sha256, "n_runs": len(plan.runs),
                "master_seed": plan.resolved["seed"], "scenario": plan.scenario_ref,
                "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "aosat_mj_version": __version__, "user_code": user_code(plan)}
        recording.write_json(out / "batch.json", meta)
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise recording.OutputError(runs_dir, exc) from None
    remove_temporaries(out)


def _to_do(plan: Sweep, runs_dir: Path, resume: bool, run_timeout_s: float | None):
    """(the runs to fly, in round-robin order over the grid points; the documents of those done,
    by index; why each redone one is flown again)."""
    docs: dict[int, dict] = {}
    todo, redone = [], []
    for spec in plan.runs:
        spec = dataclasses.replace(spec, timeout_s=run_timeout_s if run_timeout_s is not None
                                   else default_run_timeout_s(spec.scenario.scenario.duration_s))
        doc, why = run_file_state(runs_dir / run_name(spec.index), spec) if resume else (None, None)
        if doc is None:
            todo.append(spec)
            if why:
                redone.append(f"run {spec.index} flown again: {why}")
        else:
            docs[spec.index] = doc
    # Round robin over the grid points: a batch stopped part-way (and resumed later) has
    # given every point its share. The order changes no run: each is its spec's alone.
    runs = plan.resolved["runs"]
    todo.sort(key=lambda spec: (spec.index % runs, spec.index // runs))
    return todo, docs, redone


def run_batch(sweep: str | os.PathLike | Mapping, out: str | os.PathLike, *, workers: int | None = None,
              executor: str = "local", scheduler: str | None = None, resume: bool = False,
              quick: bool = False, save_records: bool = False, save_rrd: bool = False, progress: bool = True,
              runner: Callable[[RunSpec], dict] = run_one, log: Callable[[str], None] | None = None,
              overrides: Sequence[str] = (), run_timeout_s: float | None = None, engine: str = "pool",
              worlds_per_task: int | None = None) -> dict:
    """Run a sweep into folder ``out``; statistics of what was done.

    Everything that can be wrong with the input (the sweep, its keys and
    distributions, every run's scenario, the folder, the executor) is a
    ConfigError before ``out`` is touched. ``runner`` flies one RunSpec in a
    worker (``run_one``; a module-level function, as the pool pickles it).
    ``log`` takes the lines about failed runs (default: stderr). ``overrides``:
    ``section.key=value`` items over the sweep's [set] (``load_sweep``). ``run_timeout_s``:
    each run's wall-clock budget [s], past which it is stopped and recorded as failed
    (default ``default_run_timeout_s`` of its simulated time). ``engine``: ``"pool"``, each run a
    task of its own (``runner``), or ``"batch"``, tasks of ``worlds_per_task`` runs (default: the
    runs shared among the workers, at most ``WORLDS_PER_TASK``) flown as batches of worlds
    (``run_worlds``), each run bit for bit what the pool flies.

    Returns ``{"name", "out", "n_runs", "n_done", "n_skipped", "ok", "failed",
    "diverged", "workers", "executor", "validate_s", "execute_s", "run_wall_s"}``
    (``run_wall_s``: the sum of the runs' own wall times this time).
    """
    t0 = time.perf_counter()
    workers = _check_options(executor, scheduler, engine, worlds_per_task, runner, workers, run_timeout_s)
    out = Path(out)
    runs_dir = out / "runs"
    plan = load_sweep(sweep, quick=quick, records_dir=runs_dir if save_records else None,
                      rrd_dir=runs_dir if save_rrd else None, overrides=overrides)
    _check_out_dir(out, plan, resume)  # before the executor: a folder that cannot be resumed is refused first
    executors = Executors(executor, workers, scheduler)  # dask connects here, before any write
    lock = None
    try:
        recording.check_output_dir(out)
        lock = lock_out_dir(out)
        _prepare_out_dir(out, plan, resume)
        todo, docs, redone = _to_do(plan, runs_dir, resume, run_timeout_s)
        n_skipped = len(docs)
        workers = executors.n_workers
        if engine == "batch":
            todo, runner = tasks_of_worlds(todo, workers, worlds_per_task), run_worlds
        validate_s = time.perf_counter() - t0
        stats = _run_todo(plan, out, todo, docs, executors, runner, progress, log, redone)
    except BaseException:
        executors.close(None)
        raise
    finally:
        if lock is not None:
            os.close(lock)  # the kernel drops the lock with it (or with the process)
    stats.update(name=plan.name, out=str(out), n_runs=len(plan.runs), n_skipped=n_skipped, workers=workers,
                 executor=executor, engine=engine, validate_s=validate_s)
    return stats


class _Progress:
    """A batch's books as its runs land: each run file written, the counts, the progress bar, the
    lines about failed runs, and ``results.parquet`` rebuilt every few runs."""

    def __init__(self, plan: Sweep, out: Path, docs: dict[int, dict], progress: bool, log):
        from tqdm import tqdm

        self.out, self.docs, self.log = out, docs, log
        self.counts = dict.fromkeys(STATUSES, 0)
        for doc in docs.values():
            self.counts[doc["status"]] += 1
        self.every = max(10, len(plan.runs) // 20)  # rebuild results.parquet this often
        self.bar = tqdm(total=len(plan.runs), initial=len(docs), unit="run", desc=plan.name, smoothing=0.1,
                        leave=False, disable=not progress or not sys.stderr.isatty(), dynamic_ncols=True)
        self.bar.set_postfix(failed=self.counts["failed"] + self.counts["diverged"])
        self.n_bad = self.n_done = self.since_write = 0
        self.run_wall_s = 0.0

    def say(self, line: str) -> None:
        if self.log is not None:
            self.log(line)
        elif not self.bar.disable:
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    def __call__(self, doc: dict) -> None:
        """One run's document: its file written (a write that fails is that run's failure)."""
        try:
            recording.write_json(self.out / "runs" / run_name(doc["index"]), doc)
            self.docs[doc["index"]] = doc
            status, error = doc["status"], doc["error"]
        except recording.OutputError as exc:  # this run's failure, not the batch's: --resume flies it
            status, error = "failed", f"{exc} (its run file; --resume flies it again)"
        self.counts[status] += 1
        self.run_wall_s += doc["wall_s"]
        self.n_done += 1
        if status != "ok":
            if self.n_bad < _SHOW_FAILED:
                self.say(f"run {doc['index']} {status}: {error}\n  reproduce: {doc['command']}")
            self.n_bad += 1
            self.bar.set_postfix(failed=self.counts["failed"] + self.counts["diverged"], refresh=False)
        self.bar.update(1)
        self.since_write += 1
        if self.since_write >= self.every:
            try:
                write_results(self.out, self.docs.values())
                self.since_write = 0
            except recording.OutputError:
                pass  # a convenience copy: tried again at the next few and at the end


def _run_todo(plan: Sweep, out: Path, todo: list, docs: dict[int, dict], executors: Executors,
              runner, progress: bool, log, redone: Sequence[str] = ()) -> dict:
    """Fly the tasks ``todo`` and keep the books (``_Progress``); ``results.parquet`` is rebuilt
    from the run files on disk at the end, however the batch ends."""
    books = _Progress(plan, out, docs, progress, log)
    for line in redone[:_SHOW_FAILED]:
        books.say(line)
    if len(redone) > _SHOW_FAILED:
        books.say(f"... and {len(redone) - _SHOW_FAILED} more run files flown again")
    t0 = time.perf_counter()
    try:
        if todo:
            _execute(todo, executors, books, runner)
        else:
            executors.close(None)
    finally:
        books.bar.close()
        # From the files on disk: the table is what the run files say.
        on_disk = [run_file_state(out / "runs" / run_name(s.index), s, redo_io_faults=False)[0]
                   for s in plan.runs]
        try:
            write_results(out, [d for d in on_disk if d is not None])
            table_error = None
        except recording.OutputError as exc:  # raised below, unless an interrupt is on its way
            table_error = exc
    if books.n_bad > _SHOW_FAILED:
        books.say(f"... and {books.n_bad - _SHOW_FAILED} more runs failed or diverged (see results.parquet)")
    if table_error is not None:
        raise table_error
    return {"n_done": books.n_done, **books.counts, "execute_s": time.perf_counter() - t0,
            "run_wall_s": books.run_wall_s}


def batch_line(stats: Mapping) -> str:
    """The one line ``aosat-mj batch`` prints at the end."""
    before = f", {stats['n_skipped']} done before" if stats["n_skipped"] else ""
    return (f"{stats['name']}: {stats['n_runs']} runs ({stats['ok']} ok, {stats['failed']} failed, "
            f"{stats['diverged']} diverged{before}); {stats['n_done']} flown in {stats['execute_s']:.1f} s "
            f"on {stats['workers']} {stats['executor']} workers -> {Path(stats['out']) / 'results.parquet'}")

