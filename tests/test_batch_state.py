"""Batch state that cannot go stale or double up: the lock, workers that die with the batch,
run-file checksums, temporaries, kill -9 then ``--resume``, and write faults in one member.

The runs are short tumbles (400 s simulated, about 1 s of wall time each
for the kill test, so that the kill lands mid-batch; 0.5 s simulated
elsewhere): what is tested is the batch's bookkeeping. Process checks read ``/proc`` (Linux), and allow
``GONE_S`` for the kernel to deliver the parent-death signals (measured: well
under 0.1 s).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from aosat_mj.outputs import recording
from aosat_mj.batch import execution, run_batch, run_one
from aosat_mj.apps.cli import main
from aosat_mj.errors import ConfigError
from aosat_mj.report import load_batch

GONE_S = 5.0  # [s] allowed for a killed batch's processes to go
TIMING = {"wall_s", "out.wall_time_s", "out.real_time_factor"}  # all a rerun may change

linux_only = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads /proc (Linux)")

KILL_SWEEP = """
[sweep]
name = "kill-resume"
scenario = "tumble"
runs = 6
seed = 11
duration_s = 400.0
[dispersions]
"initial.omega_body_rpm" = { dist = "uniform", low = -35.0, high = 35.0 }
"""


def untimed_rows(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING}
            for r in pq.read_table(out / "results.parquet").to_pylist()]


def descendants(pid: int) -> list[int]:
    """Every process under ``pid``, from ``/proc/PID/task/TID/children``."""
    found, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(c) for c in (task / "children").read_text().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


def alive(pid: int) -> bool:
    """Running (a zombie waiting to be reaped is dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("aosat-mj: error: "), err
    return err.strip()


@linux_only
def test_kill_9_then_resume_equals_an_uninterrupted_batch(tmp_path, capsys):
    sweep = tmp_path / "kill.toml"
    sweep.write_text(KILL_SWEEP)
    reference, out = tmp_path / "reference", tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(reference), "--workers", "2", "--quiet"]) == 0

    batch = subprocess.Popen([sys.executable, "-m", "aosat_mj", "batch", str(sweep), "--out", str(out),
                              "--workers", "2", "--quiet"], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob("runs/run_*.json")) and time.monotonic() < deadline:
            time.sleep(0.02)
        tree = descendants(batch.pid)
        # While it runs, a second batch on the folder is refused and touches nothing.
        capsys.readouterr()
        assert main(["batch", str(sweep), "--out", str(out), "--resume", "--quiet"]) == 2
        line = one_error_line(capsys)
        assert f"another batch is running in it (process {batch.pid} holds" in line
        batch.send_signal(signal.SIGKILL)
        batch.wait()
    finally:
        if batch.poll() is None:
            batch.kill()
    done = len(list(out.glob("runs/run_*.json")))
    assert 1 <= done < 6, done  # killed mid-batch
    # The forkserver, its workers and the resource tracker (4 processes) go with it.
    assert len(tree) >= 3, tree
    t0 = time.monotonic()
    while any(map(alive, tree)) and time.monotonic() - t0 < GONE_S:
        time.sleep(0.02)
    assert not [p for p in tree if alive(p)], f"left behind after {GONE_S} s"
    # The report reads the run files, not a stale or missing table.
    assert load_batch(out).n_rows == done
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "2", "--resume", "--quiet"]) == 0
    assert untimed_rows(out) == untimed_rows(reference)
    assert not list(out.rglob("*.part"))


def test_a_second_batch_is_refused_and_never_removes_the_firsts_temporaries(tmp_path, capsys):
    sweep = {"sweep": {"scenario": "tumble", "runs": 2, "seed": 4, "duration_s": 0.5}}
    out = tmp_path / "out"
    run_batch(sweep, out, workers=1, progress=False)
    (out / "runs" / "run_000001.json").unlink()
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != execution.LOCK_FILE}
    lock = execution.lock_out_dir(out)  # a batch that is running, writing these
    in_flight = [out / "runs" / ".run_000001.json.abc123.part", out / ".results.parquet.def456.part"]
    try:
        for path in in_flight:
            path.write_text("being written\n")
        with pytest.raises(ConfigError, match=f"another batch is running in it \\(process {os.getpid()}"):
            run_batch(sweep, out, workers=1, progress=False, resume=True)
        assert all(p.read_text() == "being written\n" for p in in_flight)
        assert {p: p.read_bytes() for p in before} == before
        assert not (out / "runs" / "run_000001.json").exists()
    finally:
        os.close(lock)
    # The lock released (as the kernel releases it when a batch dies): the next batch
    # removes the temporaries of every kind, and runs.
    (out / "runs" / ".run_000000.rrd.x.part").write_text("")
    (out / ".batch.json.y.part").write_text("")
    stats = run_batch(sweep, out, workers=1, progress=False, resume=True)
    assert (stats["n_skipped"], stats["n_done"], stats["ok"]) == (1, 1, 2)
    assert not list(out.rglob("*.part"))
    assert (out / execution.LOCK_FILE).read_text().strip() == str(os.getpid())


@pytest.fixture
def small_batch(tmp_path):
    sweep = tmp_path / "small.toml"
    sweep.write_text('[sweep]\nscenario = "tumble"\nruns = 3\nseed = 6\nduration_s = 0.5\n')
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return sweep, out


@pytest.mark.parametrize("damage", ["edited", "no checksum"])
def test_an_edited_run_file_is_reported_and_flown_again(small_batch, capsys, damage):
    sweep, out = small_batch
    path = out / "runs" / "run_000001.json"
    original = json.loads(path.read_text())
    doc = dict(original)
    if damage == "edited":
        doc["summary"] = {**doc["summary"], "final_rate_rad_s": 0.0}  # parsable, plausible, wrong
    else:
        del doc["sha256"]
    path.write_text(json.dumps(doc, indent=2))
    intact = {i: (out / "runs" / f"run_{i:06d}.json").read_bytes() for i in (0, 2)}
    capsys.readouterr()
    # The report names the file in one line (exit 2) when the checksum is wrong; a file without
    # one is taken as written by hand (as the report's own tests write them).
    expected = 2 if damage == "edited" else 0
    assert main(["report", str(out), "--quiet"]) == expected
    if expected == 2:
        line = one_error_line(capsys)
        assert f"{str(path)!r} fails its checksum" in line
    assert main(["batch", str(sweep), "--out", str(out), "--resume"]) == 0
    captured = capsys.readouterr()
    assert "3 done before" not in captured.out and "2 done before" in captured.out
    assert f"run 1 flown again: {str(path)!r}" in captured.err
    again = json.loads(path.read_text())
    assert {k: v for k, v in again.items() if k not in ("wall_s", "summary", "sha256")} == \
        {k: v for k, v in original.items() if k not in ("wall_s", "summary", "sha256")}
    assert again["summary"]["final_rate_rad_s"] == original["summary"]["final_rate_rad_s"]
    assert {i: (out / "runs" / f"run_{i:06d}.json").read_bytes() for i in (0, 2)} == intact
    assert main(["report", str(out), "--quiet"]) == 0


def _faulty_member(spec):
    """Run 1's records go under a regular file (ENOTDIR); run 2's disk is full (ENOSPC)."""
    if spec.index == 1:
        blocker = Path(spec.records_path).parent / "blocker"
        blocker.write_text("a file, not a folder\n")
        spec = replace(spec, records_path=str(blocker / "run_000001.parquet"))
    if spec.index != 2:
        return run_one(spec)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    real, pq.write_table = pq.write_table, full  # in this worker, for this run only
    try:
        return run_one(spec)
    finally:
        pq.write_table = real


def test_a_write_fault_in_one_member_leaves_the_others_finishing(tmp_path, monkeypatch):
    sweep = {"sweep": {"scenario": "tumble", "runs": 5, "seed": 8, "duration_s": 0.5}}
    out = tmp_path / "out"
    real = recording.write_json

    def no_room_for_run_3(path, document, **kwargs):  # the parent's run file (DIR/runs refuses it)
        if Path(path).name == "run_000003.json":
            raise recording.OutputError(path, OSError(errno.EACCES, os.strerror(errno.EACCES)))
        return real(path, document, **kwargs)

    monkeypatch.setattr(recording, "write_json", no_room_for_run_3)
    lines = []
    stats = run_batch(sweep, out, workers=1, progress=False, save_records=True, runner=_faulty_member,
                      log=lines.append)
    monkeypatch.undo()
    assert (stats["n_done"], stats["ok"], stats["failed"]) == (5, 2, 3)
    rows = {r["index"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    assert sorted(rows) == [0, 1, 2, 4]  # run 3 has no run file: flown again on --resume
    # mkdir(exist_ok=True) on a file: EEXIST (Linux), or ENOTDIR further down.
    assert rows[1]["error"] in {f"cannot write {out / 'runs' / 'blocker' / 'run_000001.parquet'}: "
                                f"[Errno {e}] {os.strerror(e)}" for e in (errno.EEXIST, errno.ENOTDIR)}
    assert rows[2]["error"] == (f"cannot write {out / 'runs' / 'run_000002.parquet'}: "
                                f"[Errno {errno.ENOSPC}] No space left on device")
    assert [rows[i]["status"] for i in (0, 1, 2, 4)] == ["ok", "failed", "failed", "ok"]
    assert any(f"run 3 failed: cannot write {out / 'runs' / 'run_000003.json'}: [Errno 13]" in line
               for line in lines)
    assert not list(out.rglob("*.part"))
    # The faults gone, --resume flies exactly the three runs that met one.
    stats = run_batch(sweep, out, workers=1, progress=False, save_records=True, resume=True,
                      log=lambda line: None)
    assert (stats["n_skipped"], stats["n_done"], stats["ok"]) == (2, 3, 5)


def _rrd_on_a_full_disk(spec):
    """Every run but run 0 meets Rerun's file writer stopping on a full disk, as it does
    (a bare RuntimeError), in this worker."""
    if spec.index == 0:
        return run_one(spec)
    import types

    import rerun as rr

    from aosat_mj.outputs import rerun_writer

    def stopped(self, *args, **kwargs):
        raise RuntimeError("File-writer thread shut down prematurely")

    real_flush, real_statvfs = rr.RecordingStream.flush, rerun_writer.os.statvfs
    rr.RecordingStream.flush = stopped
    rerun_writer.os.statvfs = lambda path: types.SimpleNamespace(f_bavail=0, f_frsize=1)
    try:
        return run_one(spec)
    finally:
        rr.RecordingStream.flush, rerun_writer.os.statvfs = real_flush, real_statvfs


def test_save_rrd_on_a_full_disk_is_retried_by_resume(tmp_path):
    """--save-rrd onto a full disk: the runs that could not write their recording are failed
    with the path and ENOSPC, not a bare RuntimeError, and once there is room --resume flies
    exactly them, to the table and recordings of a clean batch."""
    sweep = {"sweep": {"scenario": "tumble", "runs": 4, "seed": 5, "duration_s": 0.5}}
    out, clean = tmp_path / "out", tmp_path / "clean"
    stats = run_batch(sweep, out, workers=1, progress=False, save_rrd=True, runner=_rrd_on_a_full_disk,
                      log=lambda line: None)
    assert (stats["ok"], stats["failed"]) == (1, 3)
    rows = {r["index"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    for i in (1, 2, 3):
        assert rows[i]["error"] == (f"cannot write {out / 'runs' / f'run_{i:06d}.rrd'}: "
                                    f"[Errno {errno.ENOSPC}] No space left on device")
    assert sorted(p.name for p in (out / "runs").glob("*.rrd")) == ["run_000000.rrd"]
    assert not list(out.rglob("*.part"))
    stats = run_batch(sweep, out, workers=1, progress=False, save_rrd=True, resume=True, log=lambda line: None)
    assert (stats["n_skipped"], stats["n_done"], stats["ok"]) == (1, 3, 4)
    run_batch(sweep, clean, workers=1, progress=False, save_rrd=True)
    assert sorted(p.name for p in (out / "runs").glob("*.rrd")) == [f"run_{i:06d}.rrd" for i in range(4)]
    assert untimed_rows(out) == untimed_rows(clean)


def test_a_results_table_that_cannot_be_written_is_exit_4_with_the_runs_kept(tmp_path, monkeypatch, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('[sweep]\nscenario = "tumble"\nruns = 2\nseed = 2\nduration_s = 0.5\n')
    out = tmp_path / "out"

    def full(out_dir, documents):
        raise recording.OutputError(Path(out_dir) / "results.parquet",
                                    OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))

    monkeypatch.setattr(execution, "write_results", full)
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) == 4
    assert capsys.readouterr().err == (f"aosat-mj: cannot write {out / 'results.parquet'}: "
                                       "[Errno 28] No space left on device\n")
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["run_000000.json", "run_000001.json"]
    assert load_batch(out).n_rows == 2


LIFELINE = """
import subprocess, sys, time
from aosat_mj.batch import lifeline
if sys.argv[1] == "fallback":
    lifeline._set_pdeathsig = lambda: False
child = subprocess.Popen([sys.executable, "-c",
    "import sys, time; from aosat_mj.batch import lifeline\\n"
    "if sys.argv[1] == 'fallback': lifeline._set_pdeathsig = lambda: False\\n"
    "lifeline.die_with_parent(); print('ready', flush=True); time.sleep(60)", sys.argv[1]],
    stdout=subprocess.PIPE, text=True)
child.stdout.readline()
print(child.pid, flush=True)
time.sleep(60)
"""


@linux_only
@pytest.mark.parametrize("how", ["prctl", "fallback"])
def test_a_worker_dies_with_its_parent(how):
    parent = subprocess.Popen([sys.executable, "-c", LIFELINE, how], stdout=subprocess.PIPE, text=True)
    child = None
    try:
        child = int(parent.stdout.readline())
        assert alive(child)
        parent.kill()
        parent.wait()
        t0 = time.monotonic()
        while alive(child) and time.monotonic() - t0 < GONE_S:
            time.sleep(0.02)
        assert not alive(child), f"{how}: the worker outlived its parent by {GONE_S} s"
    finally:
        if parent.poll() is None:
            parent.kill()
        if child is not None and alive(child):
            os.kill(child, signal.SIGKILL)
        parent.stdout.close()


def test_the_report_reads_the_run_files_not_a_stale_table(small_batch):
    _, out = small_batch
    table = pq.read_table(out / "results.parquet")
    pq.write_table(table.slice(0, 1), out / "results.parquet")  # as a kill between two refreshes leaves it
    batch = load_batch(out)
    assert batch.n_rows == 3 and batch.columns["index"] == [0, 1, 2]
    assert "results.parquet is stale (1 rows), rebuilt in memory" in batch.source
