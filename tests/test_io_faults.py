"""Faults in a run's I/O: a failed write keeps what was written, and a run's outputs are all or nothing.

Faults are injected (the tests run as root, so a read-only folder cannot be
made by chmod): ``os.replace``, ``pyarrow.parquet.write_table`` and
``Path.write_text`` raise the ``OSError`` a full, read-only or forbidden disk
gives, and a path under a regular file makes ``mkdir`` fail for real. Runs are
0.5 s of the tumble: what is tested is the file handling, and every check is
exact (bytes, sha256, errno), with no tolerance.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from aosat_mj.outputs import recording
from aosat_mj.apps.cli import main
from aosat_mj.loading import load_scenario
from aosat_mj.apps.run import MANIFEST, check_outputs, fly


def tumble(seed: int):
    return load_scenario("tumble", duration_s=0.5, seed=seed)


def snapshot(*folders: Path) -> dict[str, bytes]:
    """Every file under ``folders``, by path: what a fault must leave as it was."""
    return {str(p): p.read_bytes() for folder in folders for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def previous_run(tmp_path):
    """A finished run in ``out``, its recording elsewhere (``--rerun`` outside ``--out``)."""
    out, elsewhere = tmp_path / "out", tmp_path / "recordings"
    fly(tumble(1), out, rrd=elsewhere / "run.rrd")
    assert check_outputs(out) == []
    return out, elsewhere


def _raise_for(target_name: str, err: int, real):
    """A stand-in for ``real`` that raises ``OSError(err)`` when its path argument names ``target_name``."""
    def fake(*args, **kwargs):
        if any(target_name in os.fspath(a) for a in args if isinstance(a, (str, os.PathLike))):
            raise OSError(err, os.strerror(err))
        return real(*args, **kwargs)
    return fake


FAULTS = {
    # where it strikes: the rename of the first file into place (after every output was staged)
    "EACCES on os.replace": (os, "replace", "records.parquet", errno.EACCES, "records.parquet"),
    # while the records are written (the disk fills up)
    "ENOSPC in pq.write_table": (pq, "write_table", ".records.parquet.", errno.ENOSPC, "records.parquet"),
    # while the summary is written (the disk turned read-only)
    "EROFS in Path.write_text": (Path, "write_text", ".summary.json.", errno.EROFS, "summary.json"),
}


@pytest.mark.parametrize("fault", FAULTS, ids=list(FAULTS))
def test_a_write_fault_keeps_the_previous_run_whole(previous_run, monkeypatch, fault):
    out, elsewhere = previous_run
    before = snapshot(out, elsewhere)
    owner, name, target, err, named = FAULTS[fault]
    monkeypatch.setattr(owner, name, _raise_for(target, err, getattr(owner, name)))
    with pytest.raises(recording.OutputError) as info:
        fly(tumble(2), out, rrd=elsewhere / "run.rrd")
    assert info.value.errno == err
    assert str(info.value) == f"cannot write {out / named}: [Errno {err}] {os.strerror(err)}"
    monkeypatch.undo()
    assert snapshot(out, elsewhere) == before  # every byte, no temporary left behind
    assert check_outputs(out) == []


def test_a_write_fault_on_the_command_line_is_one_line_and_exit_4(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    monkeypatch.setattr(os, "replace", _raise_for("summary.json", errno.EACCES, os.replace))
    assert main(["run", "tumble", "--duration", "0.5", "--out", str(out), "--quiet"]) == 4
    captured = capsys.readouterr()
    assert captured.err == f"aosat-mj: cannot write {out / 'summary.json'}: [Errno 13] Permission denied\n"
    assert captured.out == ""
    # records.parquet and scenario.json were renamed into place before the fault; with no
    # manifest the folder says that it is not one complete run.
    assert check_outputs(out) == [f"{str(out / MANIFEST)!r} is missing or unreadable: "
                                  "the folder is not one complete run"]
    assert not list(out.glob(".*.part"))


def test_a_folder_under_a_file_fails_with_its_errno(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("kept\n")
    with pytest.raises(recording.OutputError) as info:
        fly(tumble(1), blocker / "out")
    assert info.value.errno in (errno.ENOTDIR, errno.EEXIST)
    assert str(info.value).startswith(f"cannot write {blocker / 'out' / 'records.parquet'}: [Errno ")
    assert blocker.read_text() == "kept\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.parametrize("inside", [True, False], ids=["rrd-in-out", "rrd-outside-out"])
def test_ctrl_c_while_the_recording_is_written_leaves_the_previous_run(tmp_path, monkeypatch, inside):
    out = tmp_path / "out"
    rrd = (out if inside else tmp_path / "recordings") / "run.rrd"
    fly(tumble(1), out, rrd=rrd)
    before = snapshot(tmp_path)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    from aosat_mj.outputs import rerun_writer

    monkeypatch.setattr(rerun_writer, "_log_series", interrupted)  # mid-recording, records staged
    with pytest.raises(KeyboardInterrupt):
        fly(tumble(2), out, rrd=rrd)
    assert snapshot(tmp_path) == before
    assert check_outputs(out) == []


def test_a_signal_during_the_renames_waits_until_they_are_done(tmp_path, monkeypatch):
    out = tmp_path / "out"
    real = os.replace
    sent = []

    def replace_and_interrupt(src, dst):
        if not sent:
            sent.append(dst)
            signal.raise_signal(signal.SIGINT)  # now, in this thread; held until the last rename
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace_and_interrupt)
    # Ctrl-C's own handler: a shell starts a background job with SIGINT ignored.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            fly(tumble(2), out, rrd=out / "run.rrd")
    finally:
        signal.signal(signal.SIGINT, previous)
    monkeypatch.undo()
    assert sent and check_outputs(out) == []  # every file and the manifest in place
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "records.parquet", "run.rrd", "scenario.json",
                                                     "summary.json"]


KILL_MID_COMMIT = textwrap.dedent("""
    import os, signal, sys
    from aosat_mj.loading import load_scenario
    from aosat_mj.apps.run import fly
    out = sys.argv[1]
    fly(load_scenario("tumble", duration_s=0.5, seed=1), out)
    real, calls = os.replace, []
    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 3:  # manifest set aside, records.parquet the new run's, the rest the old's
            os.kill(os.getpid(), signal.SIGKILL)
        return real(src, dst)
    os.replace = replace
    fly(load_scenario("tumble", duration_s=0.5, seed=2), out)
""")


def test_a_kill_during_the_renames_leaves_a_folder_marked_incomplete(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-c", KILL_MID_COMMIT, str(out)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    # Two runs' files side by side, and no manifest over them: the folder says so.
    assert not (out / MANIFEST).exists()
    assert check_outputs(out)[0].endswith("the folder is not one complete run")
    import json

    meta = pq.read_schema(out / "records.parquet").metadata
    assert json.loads(meta[b"summary"])["seed"] == 2
    assert json.loads((out / "summary.json").read_text())["seed"] == 1


def test_outputs_of_the_previous_run_that_are_not_rewritten_go(tmp_path):
    out = tmp_path / "out"
    fly(tumble(1), out, rrd=out / "run.rrd")
    (out / "notes.txt").write_text("mine\n")  # not the run's: never touched
    fly(tumble(2), out, records_format="npz")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "notes.txt", "records.npz", "scenario.json",
                                                     "summary.json"]
    assert check_outputs(out) == []
    (out / "summary.json").write_text("{}\n")
    assert check_outputs(out) == [f"{str(out / 'summary.json')!r} is not the file the manifest lists "
                                  "(sha256 differs)"]


@pytest.mark.parametrize("free_bytes, errno_name", [(0, "28"), (1 << 30, "5")], ids=["full", "other"])
def test_the_rerun_writer_failing_is_an_output_error_naming_the_path(tmp_path, monkeypatch, capsys, free_bytes,
                                                                     errno_name):
    """Rerun's file writer raises a bare RuntimeError when its thread stops (a full disk, say):
    the run ends as any write fault does, exit 4 with the path and an errno, nothing of it left,
    and a batch would fly it again on --resume (its error starts "cannot write ")."""
    import types

    import rerun as rr

    from aosat_mj.outputs import rerun_writer
    from aosat_mj.apps.cli import main

    def stopped(self, *args, **kwargs):
        raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rr.RecordingStream, "flush", stopped)
    monkeypatch.setattr(rerun_writer.os, "statvfs", lambda path: types.SimpleNamespace(
        f_bavail=free_bytes, f_frsize=1), raising=False)
    out = tmp_path / "out"
    assert main(["run", "tumble", "--duration", "1", "--quiet", "--out", str(out),
                 "--rerun", str(out / "run.rrd")]) == 4
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"aosat-mj: cannot write {out / 'run.rrd'}: [Errno {errno_name}]"), err
    assert len(err.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == []  # all or nothing: no record, no recording, no temporary


def test_a_killed_runs_temporaries_are_removed_by_the_next_run(tmp_path):
    """A run killed while it wrote leaves .NAME.XXXX.part files: the next run into the folder removes
    those written before it began, and keeps any newer one (another writer's, staging now)."""
    out = tmp_path / "out"
    out.mkdir()
    stale = [out / ".records.parquet.k1ll3d.part", out / ".run.rrd.abc123.part"]
    for path in stale:
        path.write_bytes(b"half a file")
        os.utime(path, (time.time() - 3600, time.time() - 3600))
    newer = out / ".summary.json.n0w.part"
    newer.write_bytes(b"{")
    os.utime(newer, (time.time() + 3600, time.time() + 3600))
    fly(tumble(1), out)
    assert not any(p.exists() for p in stale)
    assert newer.exists()
    assert (out / MANIFEST).exists()
