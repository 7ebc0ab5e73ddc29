"""aosat-mj: a MuJoCo simulator of the AOSAT-1 CubeSat centrifuge's attitude-control system.

The entry points a script needs, imported on first use (``import aosat_mj`` stays cheap)::

    from aosat_mj import Simulator, fly, load_scenario

A module that moved into a folder (``aosat_mj.environment`` is now
``aosat_mj.truth.environment``) fails to import with an error that names its new path.
"""

import importlib.abc
import sys

__version__ = "0.1.0"

# name -> the module that defines it
_ENTRY_POINTS = {"Simulator": "aosat_mj.simulator", "load_scenario": "aosat_mj.loading",
                 "fly": "aosat_mj.apps.run"}

# old module -> where it lives now
MOVED_MODULES = {
    **{f"aosat_mj.{m}": f"aosat_mj.truth.{m}" for m in ("orbit", "environment", "geomagnetic", "orbit_environment",
                                                         "disturbances", "actuators")},
    **{f"aosat_mj.{m}": f"aosat_mj.outputs.{m}" for m in ("recording", "rerun_writer", "rerun_style",
                                                           "rerun_scene", "rerun_estimation")},
    **{f"aosat_mj.{m}": f"aosat_mj.apps.{m}" for m in ("run", "cli", "repose", "grain_lab", "detumble_limit")},
    **{f"aosat_mj.{m}": f"aosat_mj.physics.{m}" for m in ("model", "bed", "bed_spec", "state", "ledger",
                                                           "loose_ledger", "health", "coils")},
}

__all__ = ["Simulator", "__version__", "fly", "load_scenario"]


class _MovedModules(importlib.abc.MetaPathFinder):
    """Refuses an old module path with the new one named, instead of "No module named ..."."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED_MODULES:
            raise ModuleNotFoundError(f"{fullname} has moved: import {MOVED_MODULES[fullname]}", name=fullname)
        return None


if not any(isinstance(finder, _MovedModules) for finder in sys.meta_path):
    sys.meta_path.append(_MovedModules())


def __getattr__(name: str):
    if name in _ENTRY_POINTS:
        import importlib

        return getattr(importlib.import_module(_ENTRY_POINTS[name]), name)
    if f"aosat_mj.{name}" in MOVED_MODULES:  # from aosat_mj import environment
        new = MOVED_MODULES[f"aosat_mj.{name}"]
        package, _, module = new.rpartition(".")
        raise ImportError(f"aosat_mj.{name} has moved: from {package} import {module}")
    raise AttributeError(f"module 'aosat_mj' has no attribute {name!r}")
