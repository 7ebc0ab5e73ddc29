"""Where a batch's runs fly: a local process pool, or a Dask cluster that is watched.

Both through ``concurrent.futures``. The process pool starts its workers from a
``forkserver`` with the simulator preloaded (a worker starts without re-importing
MuJoCo, and none is forked from a parent holding threads), and they die with the
batch (``aosat_mj.batch.lifeline``). ``dask.distributed`` (the ``[dask]`` extra) is
``Client(ADDRESS).get_executor()`` for a cluster, or a ``LocalCluster`` of
``--workers`` single-threaded processes.

A Dask scheduler can fail in ways a socket does not report: a port that accepts a
connection and never answers (a stopped process, a plain HTTP server), or a
scheduler that stops answering in the middle of a batch. Both are a one-line
``ConfigError`` (exit 2) naming the address, within ``DASK_CONNECT_TIMEOUT_S`` on
connecting and within ``DASK_HEARTBEAT_S`` plus ``DASK_CONNECT_TIMEOUT_S`` in a batch;
so are a scheduler that went away (its runs cancelled under the batch) and a cluster
left with no worker for ``DASK_NO_WORKERS_S``. The runs finished by then are kept, and
``--resume`` flies the rest. The client's own log lines are held back while it lives,
since that one line says what they would.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import threading
import time
from typing import Iterable

from aosat_mj.batch.lifeline import die_with_parent
from aosat_mj.errors import ConfigError, one_line

DASK_CONNECT_TIMEOUT_S = 10.0  # [s] for a scheduler to answer: on connecting, and to each heartbeat
DASK_HEARTBEAT_S = 10.0  # [s] without a finished run, after which the scheduler is asked if it lives
DASK_NO_WORKERS_S = 120.0  # [s] a cluster may have no worker (one restarting, one joining) before the batch ends
DASK_CLOSE_TIMEOUT_S = 5.0  # [s] to close the client of a scheduler that may not answer
_CLIENT_LOGGERS = ("distributed", "distributed.client")  # dask's config gives the second a level of its own


def mp_context():
    """The multiprocessing context of the local pool: forkserver with the simulator preloaded."""
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["aosat_mj.batch.lifeline", "aosat_mj.apps.run", "aosat_mj.batch.execution",
                                    "scipy.spatial.transform"])
        return ctx
    return multiprocessing.get_context("spawn")


class Executors:
    """Makes (and remakes, after a worker died) the executor; knows how many runs to keep queued,
    and waits for them while it watches the scheduler."""

    def __init__(self, kind: str, workers: int, scheduler: str | None):
        self.kind, self.workers, self.scheduler = kind, workers, scheduler
        self.client = self.cluster = None
        self._no_workers_since: float | None = None
        self._log_levels: dict[str, int] = {}
        if kind == "dask":
            self._connect()

    def _connect(self) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError("--executor dask needs dask.distributed, an optional extra: "
                              "pip install 'aosat-mj[dask]'") from None
        self._log_levels = {name: logging.getLogger(name).level for name in _CLIENT_LOGGERS}
        for name in _CLIENT_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)
        if self.scheduler:
            self.client = _client_within(self.scheduler, DASK_CONNECT_TIMEOUT_S)
        else:
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster, set_as_default=False)

    @property
    def n_workers(self) -> int:
        """Runs that can fly at once: the pool's processes, or the Dask cluster's threads."""
        if self.client is None:
            return self.workers
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception as exc:  # the client has lost its scheduler
            raise self._lost(exc) from None

    @property
    def window(self) -> int:
        """Runs kept submitted at once: enough that no worker waits, few enough to isolate a crash."""
        return 2 * self.n_workers

    def make(self) -> cf.Executor:
        if self.client is not None:
            return self.client.get_executor(pure=False)  # every run a task of its own, unhashed
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=mp_context(),
                                      initializer=die_with_parent)

    def submit(self, executor: cf.Executor, fn, *args) -> cf.Future:
        try:
            return executor.submit(fn, *args)
        except Exception as exc:
            if self.client is None:
                raise
            raise self._lost(exc) from None

    def cancelled(self) -> None:
        """A Dask run was cancelled, which this batch never does: the scheduler went away
        (ConfigError), unless it answers."""
        self._heartbeat()

    def wait(self, futures: Iterable[cf.Future]) -> set[cf.Future]:
        """The futures that are done, once one is; on Dask, the scheduler is asked between
        ``DASK_HEARTBEAT_S`` waits whether it still answers and has workers."""
        if self.client is None:
            return cf.wait(futures, return_when=cf.FIRST_COMPLETED)[0]
        while True:
            done = cf.wait(futures, timeout=DASK_HEARTBEAT_S, return_when=cf.FIRST_COMPLETED)[0]
            if done:
                return done
            self._heartbeat()

    @property
    def _where(self) -> str:
        return f"--scheduler = {self.scheduler!r}" if self.scheduler else "the local Dask scheduler"

    def _lost(self, exc: BaseException) -> ConfigError:
        return ConfigError(f"{self._where} stopped answering in the batch ({one_line(exc) or type(exc).__name__}); "
                           "the runs done are kept, and --resume flies the rest")

    def _heartbeat(self) -> None:
        try:
            identity = self.client.sync(self.client.scheduler.identity, callback_timeout=DASK_CONNECT_TIMEOUT_S)
        except Exception as exc:  # TimeoutError silent, OSError gone
            raise self._lost(exc) from None
        if identity.get("workers"):
            self._no_workers_since = None
            return
        now = time.monotonic()
        self._no_workers_since = self._no_workers_since or now
        if now - self._no_workers_since > DASK_NO_WORKERS_S:
            raise ConfigError(f"{self._where} has had no worker for {DASK_NO_WORKERS_S:g} s; the runs done are "
                              "kept, and --resume flies the rest")

    @staticmethod
    def abort(executor: cf.Executor) -> None:
        """Stop a process pool's workers now, whatever they are flying."""
        if isinstance(executor, cf.ProcessPoolExecutor):
            # Python 3.14 has terminate_workers(); before it, the pool's own process table.
            terminate = getattr(executor, "terminate_workers", None)
            if terminate is not None:
                terminate()
            else:
                for process in list(getattr(executor, "_processes", {}).values()):
                    process.terminate()

    def close(self, executor: cf.Executor | None) -> None:
        if executor is not None and self.client is None:
            executor.shutdown(wait=True, cancel_futures=True)
        try:
            if self.client is not None:
                self.client.close(timeout=DASK_CLOSE_TIMEOUT_S)
            if self.cluster is not None:
                self.cluster.close()
        except Exception:  # a scheduler already gone: nothing is left to close
            pass
        finally:
            self.client = self.cluster = None
            for name, level in self._log_levels.items():
                logging.getLogger(name).setLevel(level)
            self._log_levels = {}


def _client_within(address: str, timeout_s: float):
    """A ``dask.distributed.Client`` of the scheduler at ``address``, or a ConfigError naming it.

    The client's own timeout covers reaching the port, not the scheduler's first reply, for
    which it waits for ever: the client is made in a thread that is given up on after
    ``timeout_s`` (a daemon, left with its socket to end with the process).
    """
    from dask.distributed import Client

    made: dict = {}

    def connect():
        try:
            made["client"] = Client(address, timeout=timeout_s, set_as_default=False)
        except BaseException as exc:  # OSError/TimeoutError unreachable, ValueError malformed
            made["error"] = exc

    thread = threading.Thread(target=connect, name="dask-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + 1.0)
    if "client" in made:
        return made["client"]
    why = one_line(made["error"]) if "error" in made else \
        f"it accepted the connection but did not answer within {timeout_s:g} s"
    raise ConfigError(f"--scheduler = {address!r} is not allowed: expected a reachable Dask scheduler ({why})")
