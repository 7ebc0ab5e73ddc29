"""Wall-clock budgets (aosat_mj.budget) in the main thread (a timer signal) and in any other
thread (raised into it asynchronously), as a Dask worker's runs need.

Times are generous bounds on a shared machine: a budget of 0.2 s must stop a busy block
within 2 s, and nothing may arrive after a block has ended.
"""

from __future__ import annotations

import threading
import time

import pytest

from aosat_mj.budget import wall_clock_alarm


class Outer(BaseException):
    pass


class Inner(BaseException):
    pass


def _in_thread(fn):
    """``fn()``'s return or exception, called in a thread of its own."""
    box = {}

    def call():
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            box["error"] = exc

    thread = threading.Thread(target=call)
    thread.start()
    thread.join(30.0)
    assert not thread.is_alive()
    if "error" in box:
        raise box["error"]
    return box["value"]


def _spin_until_stopped(budget_s: float, expired: type[BaseException]) -> float:
    start = time.monotonic()
    with pytest.raises(expired):
        with wall_clock_alarm(budget_s, expired):
            while True:
                pass
    return time.monotonic() - start


@pytest.mark.parametrize("where", ["main thread", "other thread"])
def test_a_busy_block_is_stopped_after_its_budget(where):
    run = (lambda fn: fn()) if where == "main thread" else _in_thread
    took = run(lambda: _spin_until_stopped(0.2, Inner))
    assert 0.2 <= took < 2.0


@pytest.mark.parametrize("where", ["main thread", "other thread"])
def test_an_outer_budget_fires_inside_an_inner_one(where):
    def nested():
        start = time.monotonic()
        with pytest.raises(Outer):
            with wall_clock_alarm(0.2, Outer):
                with wall_clock_alarm(10.0, Inner):
                    while True:
                        pass
        return time.monotonic() - start

    run = (lambda fn: fn()) if where == "main thread" else _in_thread
    assert run(nested) < 2.0


@pytest.mark.parametrize("where", ["main thread", "other thread"])
def test_a_block_that_ends_in_time_gets_nothing_later(where):
    def quick():
        with wall_clock_alarm(0.1, Inner):
            pass
        with wall_clock_alarm(0.2, Outer):
            with wall_clock_alarm(0.05, Inner):
                pass
        deadline = time.monotonic() + 0.6  # past both budgets, and a repeat of the thread's
        while time.monotonic() < deadline:
            pass
        return "clean"

    run = (lambda fn: fn()) if where == "main thread" else _in_thread
    assert run(quick) == "clean"


def test_a_thread_that_catches_the_budget_once_gets_it_again():
    def stubborn():
        caught = 0
        with pytest.raises(Inner):
            with wall_clock_alarm(0.1, Inner):
                try:
                    while True:
                        pass
                except Inner:
                    caught += 1
                while True:  # and carries on: it is raised again
                    pass
        return caught

    assert _in_thread(stubborn) == 1
