"""The layering contract over the whole import graph, ``TYPE_CHECKING`` imports included.

Each module's imports are read from its source (those inside functions and under ``if
TYPE_CHECKING:`` count: the first run when the function does, the second are a
dependency of the code's meaning). The contract, lowest layer first; a module may import
from its own layer and the layers below, never from one above, and nothing imports in a
circle:

- ``controllers``: the flight software, importable alone: it imports nothing from
  ``aosat_mj`` (nor MuJoCo or Rerun);
- foundation: constants, errors, limits, keys and the record schema, rotations and time;
- truth: the world the spacecraft flies in: orbit, environment, field, disturbances,
  actuators, sensors;
- physics: the MuJoCo side: the model, the bed, the state, the ledgers, the physics objects;
- configuration: the scenario's sections, validated;
- composition: what flies a scenario: the flight software built from it, user plug-ins,
  the oracle, loading;
- loop: the simulator and what a run leaves (its summary);
- outputs: the writers (Parquet, npz, JSON, Rerun);
- applications: run, the CLI, batches and their reports, the grain lab, the studies.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aosat_mj", "controllers")

LAYERS = {
    "foundation": ("constants", "errors", "limits", "budget", "rotations", "timescales", "resources", "tomlfile",
                   "keys", "designs", "records", "metrics", "table1"),
    "truth": ("truth", "sensors"),
    "physics": ("physics",),
    "configuration": ("config", "flight_config", "scenario_keys"),
    "composition": ("plugins", "oracle", "flight_software", "loading"),
    "loop": ("simulator", "worlds", "summary", "consistency", "science"),
    "outputs": ("outputs",),
    "applications": ("apps", "__main__", "batch", "report", "reference", ""),
}
ORDER = ("controllers", *LAYERS)


def _modules() -> dict[str, Path]:
    mods = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in mods)
        elif isinstance(node, ast.ImportFrom) and node.module:
            base = node.module if node.level == 0 else f"{package}.{node.module}"
            for alias in node.names:
                target = f"{base}.{alias.name}"
                found.add(target if target in mods else base)
    return {m for m in found if m in mods and m != name}


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, mods) for name, path in mods.items()}


def layer(module: str) -> str:
    """The layer of a module of either package (``LAYERS``, by its first name below ``aosat_mj``)."""
    if module.split(".")[0] == "controllers":
        return "controllers"
    first = module.split(".")[1] if "." in module else ""
    for name, members in LAYERS.items():
        if first in members:
            return name
    raise KeyError(f"{module} is in no layer: add it to LAYERS in tests/test_import_graph.py")


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle, as the list of modules around it, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        state[m] = 2
        path.pop()
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_no_module_imports_in_a_circle():
    graph = _graph()
    assert len(graph) > 30  # the walk found the packages
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_every_import_goes_down_the_layers():
    graph = _graph()
    upward = [f"{m} ({layer(m)}) imports {n} ({layer(n)})" for m, targets in sorted(graph.items())
              for n in sorted(targets) if ORDER.index(layer(n)) > ORDER.index(layer(m))]
    assert not upward, "; ".join(upward)


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_layer_check_sees_an_upward_import():
    assert ORDER.index(layer("aosat_mj.simulator")) > ORDER.index(layer("aosat_mj.config"))
    assert layer("controllers.mode_manager.manager") == "controllers"
    assert layer("aosat_mj.physics.rigid") == "physics"
