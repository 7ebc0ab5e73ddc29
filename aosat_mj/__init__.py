"""aosat-mj: a MuJoCo simulator of the AOSAT-1 CubeSat centrifuge's attitude-control system.

The entry points a script needs, imported on first use (``import aosat_mj`` stays cheap)::

    from aosat_mj import Simulator, fly, load_scenario
"""

__version__ = "0.1.0"

# name -> the module that defines it
_ENTRY_POINTS = {"Simulator": "aosat_mj.simulator", "load_scenario": "aosat_mj.loading", "fly": "aosat_mj.run"}

__all__ = ["Simulator", "__version__", "fly", "load_scenario"]


def __getattr__(name: str):
    if name in _ENTRY_POINTS:
        import importlib

        return getattr(importlib.import_module(_ENTRY_POINTS[name]), name)
    raise AttributeError(f"module 'aosat_mj' has no attribute {name!r}")
