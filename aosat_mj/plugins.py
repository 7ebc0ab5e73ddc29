"""Your own code in the flight software: the law of one mode, or a whole controller.

A factory is named as ``"package.module:name"`` (imported as Python imports it:
installed, or on ``PYTHONPATH``) or as ``"path/to/file.py:name"`` (a file,
relative to the working directory). It is called once, as ``name(scenario)``,
with the validated ``aosat_mj.config.Scenario``; it reads its own numbers from
``controller.parameters`` (a list, in the order it documents), so that a batch
can sweep them like any other key. What it returns:

- for one mode (``controller.type = "acs"``, ``controller.<mode>_law = "python"``
  and ``controller.<mode>_factory``, mode one of ``USER_LAW_MODES``): a law,
  ``law(nav) -> ActuatorCommand``, which flies in that mode under the shipped
  mode manager, with its transitions, holds and fail-safes; a ``reset()``
  method, if it has one, is called each time the mode is entered;
- for the whole controller (``controller.type = "python"``, ``controller.factory``):
  a ``controllers.base.Controller``, ``controller(nav, mode) -> ActuatorCommand``,
  which flies under a manager that takes every commanded mode and changes none
  itself (no automatic transition, no fail-safe), or a whole
  ``controllers.flight.FlightSoftware``, which flies as it is.

What a law receives is its own: a copy of the ``Navigation`` (changing it changes
nothing in the simulation). What it returns is checked every call: an
``ActuatorCommand`` with finite values. A law that raises (``SystemExit``
included), returns anything else, or takes longer than ``controller.law_budget_s``
of wall-clock time ends the run with a ``LawError``, which the simulator reports
with the time and the mode, keeping the records up to that step.

Loading the scenario calls the factory, so that a factory that is missing, fails
to import or refuses its parameters is a one-line ``ConfigError``; keep it free
of side effects. A run is a pure function of the scenario and its seed as long as
the user's code is; ``code_digest`` fingerprints that code for a batch's identity.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from aosat_mj.budget import wall_clock_alarm
from aosat_mj.errors import ConfigError, RunOverBudget, one_line
from aosat_mj.flight_config import USER_LAW_MODES, check_factory_text
from controllers.base import ActuatorCommand, Navigation

if TYPE_CHECKING:
    from aosat_mj.config import Scenario

class LawError(RuntimeError):
    """A user's law or controller misbehaved in flight; the message names it and what it did."""


def _refuse(field: str, spec: str, why: str) -> ConfigError:
    return ConfigError(f"{field} = {spec!r} is not allowed: {why}")


def _module(spec: str, where: str, field: str):
    """The module the factory lives in; whatever goes wrong importing it is a ConfigError."""
    if where.endswith(".py"):
        path = Path(where).resolve()
        if not path.is_file():
            raise _refuse(field, spec, f"no file {str(path)!r}")
        name = "aosat_mj_plugin_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]  # once per file
        if name in sys.modules:
            return sys.modules[name]
        loader_spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module
        try:
            loader_spec.loader.exec_module(module)
        except KeyboardInterrupt:
            del sys.modules[name]
            raise
        except BaseException as exc:  # a syntax error, a failing import, sys.exit at import
            del sys.modules[name]
            raise _refuse(field, spec, f"loading {where!r} failed: {_what(exc)}") from None
        return module
    try:
        return importlib.import_module(where)
    except KeyboardInterrupt:
        raise
    except ModuleNotFoundError as exc:
        if exc.name and where.startswith(exc.name):  # the named module itself, not one it imports
            raise _refuse(field, spec, f"no module {exc.name!r} (install the package or put it on "
                                       "PYTHONPATH)") from None
        raise _refuse(field, spec, f"importing {where!r} failed: {_what(exc)}") from None
    except BaseException as exc:
        raise _refuse(field, spec, f"importing {where!r} failed: {_what(exc)}") from None


def _what(exc: BaseException) -> str:
    """``Type: message`` on one line (a syntax error with its file and line)."""
    if isinstance(exc, SyntaxError) and exc.lineno:
        return f"SyntaxError: {exc.msg} ({Path(exc.filename or '?').name}, line {exc.lineno})"
    text = one_line(exc)
    return type(exc).__name__ if text == type(exc).__name__ else f"{type(exc).__name__}: {text}"


def load_factory(spec: str, field: str = "controller.factory") -> Callable:
    """The callable that ``spec`` names (``flight_config.FACTORY_PATTERN``); ConfigError if it is not there."""
    check_factory_text(spec, field)
    where, _, attr = spec.rpartition(":")
    factory = getattr(_module(spec, where, field), attr, None)
    if not callable(factory):
        raise _refuse(field, spec, f"{where!r} has no callable {attr!r}")
    return factory


def _made(spec: str, field: str, scenario: Scenario):
    """What the factory returns for ``scenario``; its failures (sys.exit included) are ConfigErrors."""
    factory = load_factory(spec, field)
    try:
        return factory(scenario)
    except KeyboardInterrupt:
        raise
    except (ValueError, TypeError) as exc:  # the factory refusing its parameters
        raise ConfigError(f"{field} = {spec!r} refused the scenario: {one_line(exc)}") from None
    except BaseException as exc:
        raise ConfigError(f"{field} = {spec!r} failed: {_what(exc)}") from None


def _fits(made, n_args: int) -> bool:
    """Whether ``made`` can be called with ``n_args`` positional arguments (True if unknowable)."""
    try:
        inspect.signature(made).bind(*([None] * n_args))
    except TypeError:
        return False
    except ValueError:  # no signature to read (some builtins)
        return True
    return True


def build_user_controller(scenario: Scenario):
    """The whole controller ``controller.factory`` makes, guarded (a ``FlightSoftware`` has its laws guarded)."""
    from controllers.flight import FlightSoftware

    c = scenario.controller
    made = _made(c.factory, "controller.factory", scenario)
    who = f"the controller (controller.factory = {c.factory!r})"
    if isinstance(made, FlightSoftware):
        made.laws = GuardedLaw(made.laws, who, c.law_budget_s, takes_mode=True)
        return made
    if not callable(made) or not _fits(made, 2):
        raise _refuse("controller.factory", c.factory,
                      f"it returned {type(made).__name__}, not a controller (a callable (navigation, mode) "
                      "-> ActuatorCommand)")
    return GuardedLaw(made, who, c.law_budget_s, takes_mode=True)


def build_user_law(scenario: Scenario, mode: str) -> GuardedLaw:
    """The law of ``mode`` that ``controller.<mode>_factory`` makes, guarded."""
    c = scenario.controller
    field = f"controller.{mode}_factory"
    spec = getattr(c, f"{mode}_factory")
    made = _made(spec, field, scenario)
    if not callable(made) or not _fits(made, 1):
        raise _refuse(field, spec, f"it returned {type(made).__name__}, not a law of one mode (a callable "
                                   "law(navigation) -> ActuatorCommand; a whole controller, called with "
                                   "the mode too, is controller.type = \"python\")")
    return GuardedLaw(made, f"the {mode} law ({field} = {spec!r})", c.law_budget_s, takes_mode=False)


class GuardedLaw:
    """A user's law or controller, called on its own copy of the navigation and checked each call.

    ``GuardedLaw(law, who, budget_s, takes_mode)(nav, mode)`` returns the law's
    ``ActuatorCommand`` or raises ``LawError`` naming ``who`` and what went wrong.
    ``reset()`` is the law's own, if it has one.
    """

    def __init__(self, law: Callable, who: str, budget_s: float, takes_mode: bool):
        self.law, self.who, self.budget_s, self.takes_mode = law, who, float(budget_s), takes_mode

    def reset(self) -> None:
        reset = getattr(self.law, "reset", None)
        if reset is not None:
            self._guarded(reset)

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        own = _own_copy(nav)
        cmd = self._guarded(lambda: self.law(own, mode) if self.takes_mode else self.law(own))
        problem = command_problem(cmd)
        if problem is not None:
            raise LawError(f"{self.who} {problem}")
        return cmd

    def _guarded(self, call: Callable):
        start = time.perf_counter()
        try:
            with wall_clock_alarm(self.budget_s, _OverBudget):
                result = call()
        except _OverBudget:
            raise LawError(f"{self.who} took longer than controller.law_budget_s = {self.budget_s:g} s "
                           "of wall-clock time in one call") from None
        except (KeyboardInterrupt, RunOverBudget):  # the user's, or the whole run's budget: not the law's
            raise
        except BaseException as exc:  # SystemExit included: a law cannot end the process
            raise LawError(f"{self.who} raised {_what(exc)}") from None
        elapsed = time.perf_counter() - start
        if elapsed > self.budget_s:
            raise LawError(f"{self.who} took {elapsed:.3g} s of wall-clock time in one call, over "
                           f"controller.law_budget_s = {self.budget_s:g} s")
        return result


def _own_copy(nav: Navigation) -> Navigation:
    """``nav`` with every array copied: what the law does to it stays with the law."""
    return nav._replace(**{name: value.copy() for name, value in zip(nav._fields, nav)
                           if type(value) is np.ndarray})


def command_problem(cmd) -> str | None:
    """What is wrong with a law's return value, in words, or None if it can fly."""
    if type(cmd) is not ActuatorCommand:
        return f"returned {type(cmd).__name__}, not an ActuatorCommand"
    for name in ("dipole_body_am2", "torque_body_nm"):
        value = getattr(cmd, name)
        if value is not None and not all(map(math.isfinite, value.tolist())):
            return f"returned a non-finite {name} = {value.tolist()}"
    if not math.isfinite(cmd.wheel_torque_bus_nm):
        return f"returned a non-finite wheel_torque_bus_nm = {cmd.wheel_torque_bus_nm!r}"
    return None


class _OverBudget(BaseException):
    """Raised into a law that runs past its wall-clock budget (not an Exception: a law's
    ``except Exception`` must not swallow it)."""


def code_digest(scenario: Scenario) -> dict[str, str]:
    """``{factory field: "FILE sha256"}`` of the file each factory's module was loaded from, for the
    user code a scenario flies (empty when it flies none): what a batch's identity adds to its scenarios."""
    c = scenario.controller
    specs = {f"controller.{mode}_factory": getattr(c, f"{mode}_factory") for mode in USER_LAW_MODES
             if getattr(c, f"{mode}_law") == "python"}
    if c.type == "python":
        specs["controller.factory"] = c.factory
    out = {}
    for field, spec in sorted(specs.items()):
        source = getattr(_module(spec, spec.rpartition(":")[0], field), "__file__", None)
        out[field] = _file_digest(str(Path(source).resolve())) if source else "no file"
    return out


def _file_digest(path: str) -> str:
    stat = Path(path).stat()
    return _file_digest_of(path, stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=64)
def _file_digest_of(path: str, mtime_ns: int, size: int) -> str:
    return f"{Path(path).name} sha256 {hashlib.sha256(Path(path).read_bytes()).hexdigest()}"
