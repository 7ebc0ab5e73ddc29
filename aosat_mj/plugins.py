"""Your own controller in a scenario: ``controller.type = "python"`` and a factory.

``controller.factory`` names a callable as ``"package.module:name"`` (imported
as Python imports it: installed, or on ``PYTHONPATH``) or as
``"path/to/file.py:name"`` (a file, relative to the working directory). The
simulator calls it as ``name(scenario)`` with the validated
``aosat_mj.config.Scenario`` and flies what it returns:

- a ``controllers.base.Controller``, any callable ``(navigation, mode) ->
  ActuatorCommand``: it flies under a manager that takes every commanded mode
  (``initial.mode`` and the scenario's mode events), on the onboard estimate
  of ``[estimator]`` and through the coil driver of ``[flight]``;
- or a whole ``controllers.flight.FlightSoftware``, which flies as it is.

The factory reads its own numbers from ``controller.parameters`` (a list, in
the order it documents), so that a batch can sweep them like any other key.
Loading a scenario calls the factory once to check it, as the shipped flight
software is built once at load: keep it free of side effects. A run is then a
pure function of the scenario and its seed as long as the controller's is.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from aosat_mj.errors import ConfigError, one_line

if TYPE_CHECKING:
    from aosat_mj.config import Scenario
    from controllers.base import Controller

_NAME = r"[A-Za-z_]\w*"
#: "package.module:name" or "some/file.py:name".
FACTORY_PATTERN = re.compile(rf"^(?:{_NAME}(?:\.{_NAME})*|[^:]+\.py):{_NAME}$")
ALLOWED = '"package.module:name" or "path/to/file.py:name"'


def check_factory_text(spec: str) -> None:
    """Raise ConfigError unless ``spec`` has the factory's form (nothing is imported)."""
    if not FACTORY_PATTERN.match(spec):
        raise ConfigError(f"controller.factory = {spec!r} is not allowed: expected {ALLOWED}")


def _module(spec: str, where: str):
    if where.endswith(".py"):
        path = Path(where).resolve()
        if not path.is_file():
            raise ConfigError(f"controller.factory = {spec!r} is not allowed: no file {str(path)!r}")
        name = "aosat_mj_plugin_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]  # once per file
        if name in sys.modules:
            return sys.modules[name]
        loader_spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module
        try:
            loader_spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
        return module
    try:
        return importlib.import_module(where)
    except ModuleNotFoundError as exc:
        if exc.name and where.startswith(exc.name):  # the named module itself, not one it imports
            raise ConfigError(f"controller.factory = {spec!r} is not allowed: no module {exc.name!r} "
                              "(install the package or put it on PYTHONPATH)") from None
        raise


def load_factory(spec: str) -> Callable:
    """The callable that ``spec`` names (``FACTORY_PATTERN``); ConfigError if it is not there."""
    check_factory_text(spec)
    where, _, attr = spec.rpartition(":")
    factory = getattr(_module(spec, where), attr, None)
    if not callable(factory):
        raise ConfigError(f"controller.factory = {spec!r} is not allowed: {where!r} has no callable {attr!r}")
    return factory


def build_user_controller(scenario: Scenario) -> Controller:
    """Call the scenario's factory and check that what it returns can fly."""
    spec = scenario.controller.factory
    factory = load_factory(spec)
    try:
        controller = factory(scenario)
    except (ValueError, TypeError) as exc:  # the factory refusing its parameters
        raise ConfigError(f"controller.factory = {spec!r} refused the scenario: {one_line(exc)}") from None
    if not callable(controller):
        raise ConfigError(f"controller.factory = {spec!r} is not allowed: it returned "
                          f"{type(controller).__name__}, not a controller (a callable (navigation, mode) "
                          "-> ActuatorCommand)")
    return controller
