"""The Dask executor: the same runs as the process pool, and a scheduler that cannot hang a batch.

A scheduler that fails loudly (a closed port) is easy; these are the quiet ones: a port
that accepts and never answers, a plain HTTP server, and a scheduler that stops
answering (SIGSTOP) or dies (SIGKILL) in the middle of a batch. Each must end the
batch within its timeouts, exit 2 with the address on one line, keep the runs that
finished, and leave a folder that ``--resume`` completes. The timeouts are shortened
here (2 s to answer, a heartbeat every 1 s); the defaults are 10 s each.
"""

from __future__ import annotations

import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from aosat_mj.batch import executors, run_batch
from aosat_mj.apps.cli import main
from batch_helpers import TINY_SWEEP, one_error_line, same, untimed

BASE = TINY_SWEEP


def _dask():
    return pytest.importorskip("dask.distributed", reason="dask.distributed is an optional extra "
                               "(pip install 'aosat-mj[dask]'): Dask path not tested")


@pytest.fixture
def quick_timeouts(monkeypatch):
    monkeypatch.setattr(executors, "DASK_CONNECT_TIMEOUT_S", 2.0)
    monkeypatch.setattr(executors, "DASK_HEARTBEAT_S", 1.0)


def test_dask_executor_without_dask_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # an import of it raises ImportError
    (tmp_path / "ok.toml").write_text(BASE)
    out = tmp_path / "out"
    assert main(["batch", str(tmp_path / "ok.toml"), "--out", str(out), "--executor", "dask"]) == 2
    assert "[dask]" in one_error_line(capsys)
    assert not out.exists()


def test_dask_executor_on_a_local_cluster_matches_the_process_pool(tmp_path):
    _dask()
    sweep = {"sweep": {"scenario": "tumble", "runs": 3, "seed": 4, "duration_s": 1.0},
             "dispersions": {"initial.omega_body_rpm": {"dist": "uniform", "low": -35.0, "high": 35.0}}}
    stats = run_batch(sweep, tmp_path / "dask", workers=2, executor="dask", progress=False)
    assert stats["ok"] == 3
    run_batch(sweep, tmp_path / "local", workers=2, progress=False)
    for i in range(3):
        a, b = (json.loads((tmp_path / d / "runs" / f"run_{i:06d}.json").read_text()) for d in ("dask", "local"))
        assert a["command"] == b["command"] and same(untimed(a["summary"]), untimed(b["summary"]))


def test_dask_tasks_of_worlds_fly_the_process_pools_runs(tmp_path):
    # On a cluster the batch engine's task is a chunk of worlds, flown as one batch on a worker.
    _dask()
    sweep = {"sweep": {"scenario": "tumble", "runs": 5, "seed": 4, "duration_s": 1.0},
             "dispersions": {"initial.omega_body_rpm": {"dist": "uniform", "low": -35.0, "high": 35.0}}}
    stats = run_batch(sweep, tmp_path / "dask", workers=2, executor="dask", progress=False, engine="batch",
                      worlds_per_task=2)
    assert stats["ok"] == 5 and stats["engine"] == "batch"
    run_batch(sweep, tmp_path / "local", workers=2, progress=False)
    for i in range(5):
        a, b = (json.loads((tmp_path / d / "runs" / f"run_{i:06d}.json").read_text()) for d in ("dask", "local"))
        assert a["command"] == b["command"] and same(untimed(a["summary"]), untimed(b["summary"]))


def _silent_port() -> tuple[socket.socket, int]:
    """A listening socket whose connections are accepted by the kernel and never answered."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    return server, server.getsockname()[1]


def _http_port() -> tuple[http.server.HTTPServer, int]:
    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, server.server_address[1]


@pytest.mark.parametrize("what", ["closed", "silent", "http"])
def test_a_scheduler_that_does_not_answer_is_a_one_line_error(tmp_path, capsys, quick_timeouts, what):
    """A closed port, a port that accepts and never answers, and an HTTP server: exit 2 within
    the connect timeout, naming the address, before the folder is touched."""
    _dask()
    server, port = (None, 9) if what == "closed" else _silent_port() if what == "silent" else _http_port()
    (tmp_path / "ok.toml").write_text(BASE)
    out = tmp_path / "out"
    address = f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    try:
        assert main(["batch", str(tmp_path / "ok.toml"), "--out", str(out), "--executor", "dask",
                     "--scheduler", address]) == 2
    finally:
        if what == "http":
            server.shutdown()
        elif server is not None:
            server.close()
    assert time.monotonic() - t0 < 2.0 + 5.0  # the timeout, and time to give up on the client
    line = one_error_line(capsys)
    assert f"--scheduler = {address!r} is not allowed: expected a reachable Dask scheduler" in line
    assert not out.exists()


def _cluster(folder: Path):
    """A scheduler and one single-threaded worker, in processes of their own; (scheduler, worker, address)."""
    file = folder / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    common = dict(cwd=folder, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0",
                                  "--no-dashboard", "--scheduler-file", str(file)], **common)
    deadline = time.monotonic() + 60.0
    while not file.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)  # the file is written in one piece, but give it its flush
    address = json.loads(file.read_text())["address"]
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--nworkers", "1", "--no-dashboard"], **common)
    return scheduler, worker, address


SLOW = """
[sweep]
scenario = "tumble"
runs = 4
seed = 1
duration_s = 600.0
"""


@pytest.mark.parametrize("how", [signal.SIGSTOP, signal.SIGKILL], ids=["stopped", "killed"])
def test_a_scheduler_lost_in_the_batch_ends_it_and_resume_completes_it(tmp_path, capsys, quick_timeouts, how):
    """The scheduler stops answering (SIGSTOP) or dies (SIGKILL) once the first run is written:
    exit 2 naming it within the heartbeat and its timeout, the finished runs kept, and --resume
    on the local pool flies the rest to a table of four ok runs."""
    _dask()
    (tmp_path / "slow.toml").write_text(SLOW)
    out = tmp_path / "out"
    scheduler, worker, address = _cluster(tmp_path)
    lost_at = []

    def lose_the_scheduler():
        while not list((out / "runs").glob("run_*.json")):
            time.sleep(0.05)
        scheduler.send_signal(how)
        lost_at.append(time.monotonic())

    watcher = threading.Thread(target=lose_the_scheduler, daemon=True)
    watcher.start()
    try:
        code = main(["batch", str(tmp_path / "slow.toml"), "--out", str(out), "--executor", "dask",
                     "--scheduler", address, "--quiet"])
        ended_at = time.monotonic()
    finally:
        for process in (scheduler, worker):
            process.send_signal(signal.SIGCONT)
            process.kill()
            process.wait()
    assert code == 2
    assert ended_at - lost_at[0] < 1.0 + 2.0 + 5.0  # heartbeat, its timeout, and one run still in hand
    line = one_error_line(capsys)
    assert f"--scheduler = {address!r} stopped answering in the batch" in line and "--resume" in line
    kept = sorted(p.name for p in (out / "runs").glob("run_*.json"))
    assert 1 <= len(kept) < 4
    assert main(["batch", str(tmp_path / "slow.toml"), "--out", str(out), "--resume", "--workers", "2",
                 "--quiet"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["ok"] * 4
