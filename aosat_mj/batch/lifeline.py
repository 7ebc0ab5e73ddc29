"""A local pool's processes die with the batch that started them, even after kill -9.

A pool worker holds the write ends of its forkserver's "alive" pipe and of the
resource tracker's pipe, so while one worker lives, the server and the tracker
live too: a batch killed with SIGKILL used to leave all of them running,
flying runs nobody would collect. So:

- on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills a process
  when the thread that forked it exits. It is set in the forkserver (whose
  parent is the batch) when the server imports this module as its preload
  (``executors.mp_context``), and in every worker (whose parent is the server,
  or the batch with the spawn start method) by the pool's initializer,
  ``die_with_parent``. The batch dies, then the server, then the workers; the
  resource tracker sees its pipe close and exits by itself.
- elsewhere (no ``prctl``), a daemon thread in each worker polls
  ``os.getppid()`` every ``POLL_S`` and ends the worker when its parent has
  changed (it was re-parented because the parent died).

The parent death signal fires when the forking *thread* exits: a batch must
start its pool from a thread that outlives it (the main thread does).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_S = 0.5  # [s] between parent checks of the portable fallback


def _set_pdeathsig() -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(ppid: int) -> None:
    while os.getppid() == ppid:
        time.sleep(POLL_S)
    os._exit(1)  # the parent is gone: nobody will collect this run


def die_with_parent() -> None:
    """End this process when its parent dies: the pool's worker initializer."""
    ppid = os.getppid()
    if not _set_pdeathsig():
        threading.Thread(target=_watch_parent, args=(ppid,), daemon=True, name="aosat-mj-lifeline").start()
    elif os.getppid() != ppid:  # the parent died before the signal was asked for
        os._exit(1)


def _imported_by_forkserver() -> bool:
    """Whether this import runs inside ``multiprocessing.forkserver.main`` (the server's preload)."""
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "main" and frame.f_globals.get("__name__") == "multiprocessing.forkserver":
            return True
        frame = frame.f_back
    return False


if _imported_by_forkserver():
    # No thread here: the server forks the workers, and a forked thread would not run.
    _set_pdeathsig()
    if os.getppid() == 1:  # the batch died while the server started
        os._exit(1)
