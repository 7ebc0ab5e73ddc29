"""Wall-clock budgets: an exception raised into a block that runs too long.

In the main thread of a Unix process (a single run, a process pool's worker) a timer
signal (SIGALRM) raises it. In any other thread (a Dask worker's) a timer thread raises it
asynchronously into the block's thread (CPython's ``PyThreadState_SetAsyncExc``), and
raises it again every ``REPEAT_S`` until the block has ended, so that a block which
catches it once is stopped at its next chance. Either way it lands between two Python bytecodes:
a block stuck inside one C call (a long ``time.sleep``, a blocking read) is stopped when
that call returns. Budgets nest: the user's law's budget per call inside a batch run's.
"""

from __future__ import annotations

import contextlib
import ctypes
import signal
import threading
import time

REPEAT_S = 0.5  # [s] between async raises into a thread that has not left its block


@contextlib.contextmanager
def wall_clock_alarm(budget_s: float | None, expired: type[BaseException]):
    """Raise ``expired`` into the block after ``budget_s`` [s] of wall-clock time (None: no budget).

    ``expired`` should be a BaseException, not an Exception, so that no ``except
    Exception`` in the block can swallow it.
    """
    if budget_s is None:
        yield
    elif threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer"):
        with _signal_alarm(budget_s, expired):
            yield
    else:
        with _thread_alarm(budget_s, expired):
            yield


@contextlib.contextmanager
def _signal_alarm(budget_s: float, expired: type[BaseException]):
    """The main thread's budget by SIGALRM. A timer already running (an outer budget) that ends
    first is left to fire with its own handler; otherwise it is set going again when the block
    ends, less the time the block took (at once if that has run out)."""
    outer_s = signal.getitimer(signal.ITIMER_REAL)[0]
    if 0.0 < outer_s <= budget_s:
        yield
        return

    def expire(signum, frame):
        raise expired

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, budget_s)
    start = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
        if outer_s > 0.0:
            signal.setitimer(signal.ITIMER_REAL, max(outer_s - (time.monotonic() - start), 1e-6))


@contextlib.contextmanager
def _thread_alarm(budget_s: float, expired: type[BaseException]):
    """Any thread's budget: a timer thread raises ``expired`` into this one while the block runs.
    Each budget has its own timer, so an outer one fires into an inner block as it should."""
    target = ctypes.c_ulong(threading.get_ident())
    lock = threading.Lock()
    inside = True
    finished = threading.Event()

    def watch():
        if finished.wait(budget_s):
            return
        while True:
            with lock:
                if not inside:
                    return
                ctypes.pythonapi.PyThreadState_SetAsyncExc(target, ctypes.py_object(expired))
            if finished.wait(REPEAT_S):
                return

    watcher = threading.Thread(target=watch, name="wall-clock-alarm", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        with lock:
            inside = False
            finished.set()
            # Cancels a raise not yet delivered (another budget's too: that one raises again).
            ctypes.pythonapi.PyThreadState_SetAsyncExc(target, None)
