"""Wall-clock budgets: an exception raised into a block that runs too long.

A timer signal (SIGALRM) does it, which only the main thread of a Unix process can
take: a process pool's workers and a single run have it; a thread (a Dask worker's)
does not, and there the block runs unbudgeted and its caller measures afterwards.
Budgets nest: the user's law's budget per call inside a batch run's budget.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time


@contextlib.contextmanager
def wall_clock_alarm(budget_s: float | None, expired: type[BaseException]):
    """Raise ``expired`` into the block after ``budget_s`` [s] of wall-clock time (None: no budget).

    A timer already running (an outer budget) that ends first is left to fire with its own
    handler; otherwise it is set going again when the block ends, less the time the block
    took (at once if that has run out). ``expired`` should be a BaseException, not an
    Exception, so that no ``except Exception`` in the block can swallow it.
    """
    if budget_s is None or not hasattr(signal, "setitimer") \
            or threading.current_thread() is not threading.main_thread():
        yield
        return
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
