"""Sweep files: reading and checking them, and expanding a sweep into its runs.

A sweep is one base scenario flown many times: over a grid of fixed values,
each point with ``runs`` random draws of the dispersed values. Every run is
exactly one ``aosat-mj run`` command, printed and stored with its result, so
any run can be reproduced alone, bit for bit (STYLE.md section 9).

Sweep file
----------
A TOML file (shipped ones in ``aosat_mj/sweeps/``, found by name as the
scenarios are)::

    [sweep]
    name = "detumble-mc"        # default: the file's stem
    description = "..."         # optional
    scenario = "detumble"       # a shipped scenario, or a .toml path relative to this file
    runs = 200                  # random draws per grid point (>= 1)
    seed = 2027                 # master seed (>= 0)
    duration_s = 70000.0        # optional: the run's --duration [s]

    [set]                       # optional: fixed overrides, as --set section.key=value
    "controller.detumble_law" = "bdot_gyro"

    [grid]                      # optional: every combination, each with `runs` draws
    "spin.spin_rate_rpm" = [1.0, 2.0]

    [dispersions."magnetorquer.max_dipole_am2"]      # a scalar field
    dist = "uniform"
    low = 0.15
    high = 0.25

    [dispersions."initial.omega_body_rpm"]   # a vector field: one distribution,
    dist = "uniform"                         # drawn per component independently
    low = -35.0
    high = 35.0

    [dispersions."disturbances.residual_dipole_am2"]  # or one per component
    components = [{dist = "normal", mean = 0.0, sigma = 1e-3}, 0.0, 0.0]

    [quick]                     # what --quick changes
    scenario = "quick.toml"     # optional: another base scenario (events cannot be set)
    runs = 4
    duration_s = 600.0
    [quick.set]                 # merged over [set]; a key here also replaces
    "regolith.count" = 20       # that key's grid axis or dispersion
    [quick.grid]                # replaces those grid axes
    "spin.spin_rate_rpm" = [1.0]

Keys are ``section.key`` paths of the scenario (quoted, as above); the
nested form ``[set.controller] detumble_law = ...`` means the same. Every key
of [set], [grid] and [dispersions] is checked against the scenario's real
dataclass fields (``aosat_mj.config``) before anything runs: an unknown
section or key is an error, never silently ignored (Basilisk's Monte Carlo
once skipped dispersions on nested attributes without a word).
A key may appear in one of the three tables only. ``scenario.seed`` is the
batch's to set, and events cannot be swept (they are set in the scenario file).

Distributions (``dist``; parameters checked, each an error naming
``dispersions.KEY.PARAM``):

- ``normal``: ``mean``, ``sigma`` (>= 0);
- ``uniform``: ``low``, ``high`` (low <= high);
- ``lognormal``: ``mean``, ``sigma`` (>= 0) of ln(x), as ``numpy``'s
  ``Generator.lognormal``: the median is exp(mean);
- ``truncnormal``: ``mean``, ``sigma`` (>= 0), ``low``, ``high`` (low <= high):
  the normal cut to [low, high], drawn by its inverse CDF;
- ``integers``: ``low``, ``high``, integers, both ends included;
- ``choice``: ``values`` (a non-empty list), optional ``weights`` (as many,
  >= 0, sum > 0). For a vector field, ``values`` may be whole vectors.

An integer field (``regolith.count``) takes ``integers`` or ``choice`` only,
a string or boolean field ``choice`` only: a value is never rounded or
converted on the quiet. A vector field takes one distribution (per component)
or ``components``, a list as long as the vector of distributions or fixed
numbers. Each run's Scenario is built and validated before the first run
starts; a drawn value that no scenario allows (e.g. a negative mass) is an
error naming the run and the key.

Runs, seeds and reproducibility
-------------------------------
``n_runs = runs x (grid points)``. Run ``i`` is draw ``i % runs`` of grid point
``i // runs``; grid points are the combinations of the axes in sorted key
order, the last key varying fastest. Run ``i``'s randomness comes from
``ss = numpy.random.SeedSequence([master_seed, i])``:

- its scenario seed (sensor noise, particle layout) is
  ``int(ss.generate_state(1)[0])`` (uint32);
- its dispersions are drawn from ``default_rng(SeedSequence([master_seed, i],
  spawn_key=(0,)))`` (``ss.spawn(1)[0]``, a stream independent of the
  seed's), key by key in sorted order, components in order.

A run depends on its index alone, never on the number of runs or workers.
Its command is ``aosat-mj run SCENARIO --seed S [--duration D] --set k=v ...``
with every value written as a TOML literal that reads back to the same
number (``repr`` of a float), and the batch flies exactly the Scenario that
command builds (``loading.load_scenario``).

The resolved sweep (``Sweep.resolved``, kept in ``batch.json``) has the
[quick] changes applied, keys in ``section.key`` form, the scenario reference
as the commands give it and the base scenario's parsed table
(``base_scenario``); the batch is named by the sha256 of its canonical JSON
(sorted keys, no spaces).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import shlex
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from aosat_mj import config as _config
from aosat_mj import limits
from aosat_mj.outputs import recording
from aosat_mj.batch.dispersions import check_dispersion, is_dist, is_int64, is_number, sample_checked
from aosat_mj.batch.results import run_name
from aosat_mj.config import Scenario
from aosat_mj.loading import load_scenario, load_scenario_dict, parse_override
from aosat_mj.errors import ConfigError
from aosat_mj.errors import require as _require
from aosat_mj.tomlfile import find_toml, read_toml

_SWEEP_KEYS = {"name", "description", "scenario", "runs", "seed", "duration_s"}
_QUICK_KEYS = {"scenario", "runs", "duration_s", "set", "grid"}
_TABLES = {"sweep", "set", "grid", "dispersions", "quick"}



def sweeps_dir() -> Path:
    """The folder of shipped sweep TOML files (inside the package, as the scenarios)."""
    return Path(str(resources.files("aosat_mj") / "sweeps"))


def builtin_sweeps() -> list[str]:
    """Names of the shipped sweeps."""
    return sorted(p.stem for p in sweeps_dir().glob("*.toml"))


# --------------------------------------------------------------------------
# Reading and checking a sweep
# --------------------------------------------------------------------------


def _field_default(key: str, where: str) -> Any:
    """The default of scenario field ``key`` ("section.name"), or a ConfigError naming it."""
    section, dot, name = key.partition(".")
    if not dot or not section or not name or "." in name:
        raise ConfigError(f"[{where}] key {key!r} is not allowed: expected section.key, "
                          "e.g. \"initial.omega_body_rpm\"")
    if section == "events":
        raise ConfigError(f"[{where}] key {key!r} is not allowed: events are set in the scenario file")
    if section not in _config.SECTIONS:
        raise ConfigError(f"unknown section [{section}] in [{where}] key {key!r}: allowed sections are "
                          + ", ".join(sorted(_config.SECTIONS)))
    cls = _config.SECTIONS[section].default_factory
    names = [f.name for f in dataclasses.fields(cls)]
    if name not in names:
        raise ConfigError(f"unknown key {key} in [{where}]: allowed keys of [{section}] are "
                          + ", ".join(sorted(names)))
    if key == "scenario.seed":
        raise ConfigError(f"[{where}] key {key!r} is not allowed: the batch sets each run's seed "
                          "from [sweep] seed and the run's index")
    return getattr(cls(), name)


def _flat_keys(table: Any, where: str, is_leaf: Callable[[Any], bool]) -> dict[str, Any]:
    """``{"section.key": value}`` from a table written flat ("a.b" = v) or nested ([t.a] b = v)."""
    _require(isinstance(table, Mapping), where, table, "a table")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if "." not in key and isinstance(value, Mapping) and not is_leaf(value):
            items = [(f"{key}.{k}", v) for k, v in value.items()]
        else:
            items = [(key, value)]
        for k, v in items:
            if k in out:
                raise ConfigError(f"[{where}] key {k!r} is given twice")
            out[k] = v
    return out


def toml_literal(value: Any) -> str:
    """``value`` as a TOML literal that reads back to the same value, bit for bit."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, int):
        text = str(value)
    elif isinstance(value, float):
        text = repr(value)  # shortest round-tripping repr: '0.1', '1e-05', 'inf', 'nan'
    elif isinstance(value, str):
        text = json.dumps(value, ensure_ascii=False)
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(toml_literal(v) for v in value) + "]"
    else:
        raise ConfigError(f"{value!r} is not allowed: expected a TOML number, string, boolean or list")
    try:
        back = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        back = None
    if repr(back) != repr(value if not isinstance(value, tuple) else list(value)):
        raise ConfigError(f"{value!r} is not allowed: it cannot be written as a --set value")
    return text


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch: what it flies and the command that flies it alone."""

    index: int
    seed: int  # the scenario's seed, from (master seed, index)
    grid: dict  # {key: value} of its grid point
    inputs: dict  # {key: drawn value} of its dispersions (lists for vectors)
    overrides: tuple[str, ...]  # "section.key=literal", as --set takes them
    command: str
    scenario: Scenario
    records_path: str | None = None  # where to write its records (--save-records)
    rrd_path: str | None = None  # where to write its Rerun recording (--save-rrd)
    timeout_s: float | None = None  # [s] its wall-clock budget (--run-timeout); None: none


@dataclass(frozen=True)
class Sweep:
    """A resolved, checked sweep: what batch.json holds, and its runs."""

    resolved: dict
    sha256: str
    scenario_ref: str  # as load_scenario and the command take it
    runs: tuple[RunSpec, ...]

    @property
    def name(self) -> str:
        return self.resolved["name"]


def run_seed(master_seed: int, index: int) -> int:
    """The scenario seed of run ``index``: uint32 from SeedSequence([master_seed, index])."""
    return int(np.random.SeedSequence([master_seed, index]).generate_state(1)[0])


def _dispersion_rng(master_seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([master_seed, index], spawn_key=(0,)))


def _read_sweep(ref: str | os.PathLike | Mapping) -> tuple[dict, Path, str]:
    """The parsed sweep, the folder its relative paths start from, and its default name."""
    if isinstance(ref, Mapping):
        return dict(ref), Path.cwd(), "sweep"
    path = find_toml(ref, "sweep", sweeps_dir())
    data = read_toml(path, "sweep")
    return data, path.resolve().parent, path.stem


def load_sweep(ref: str | os.PathLike | Mapping, quick: bool = False,
               records_dir: str | os.PathLike | None = None,
               rrd_dir: str | os.PathLike | None = None, overrides: Sequence[str] = ()) -> Sweep:
    """Read, check and expand a sweep into its runs, each a validated Scenario.

    Parameters
    ----------
    ref
        A shipped sweep name, a ``.toml`` path, or an already parsed sweep
        (relative scenario paths then start from the current folder).
    quick
        Apply the sweep's [quick] table.
    records_dir
        Where each run writes ``run_XXXXXX.parquet`` of its records (None: nowhere).
    rrd_dir
        Where each run writes ``run_XXXXXX.rrd``, its Rerun recording (None: nowhere).
    overrides
        ``section.key=value`` items (``aosat-mj batch --set``), merged over [set] after
        [quick]; a key that is a grid axis or a dispersion is fixed instead.

    Raises ConfigError (one line) for anything wrong, before any run.
    """
    data, base_dir, default_name = _read_sweep(ref)
    for table in sorted(set(data) - _TABLES):
        raise ConfigError(f"unknown table [{table}] in the sweep: allowed tables are "
                          + ", ".join(sorted(_TABLES)))
    head = _read_head(data.get("sweep"), default_name)
    tables = {"set": _flat_keys(data.get("set", {}), "set", lambda v: False),
              "grid": _flat_keys(data.get("grid", {}), "grid", lambda v: False),
              "dispersions": _flat_keys(data.get("dispersions", {}), "dispersions", is_dist)}
    _apply_quick(data.get("quick"), quick, head, tables)
    for item in overrides:
        section, key, value = parse_override(item)
        if (section, key) == ("scenario", "seed"):
            raise ConfigError(f"--set {item!r} is not allowed in a batch: each run's seed is drawn from "
                              "the sweep's [sweep] seed")
        if (section, key) == ("scenario", "duration_s"):  # the sweep's own duration, which each run flies
            _check_runs_and_duration(head, head["runs"], value, "--set scenario")
            continue
        for table in ("grid", "dispersions"):
            tables[table].pop(f"{section}.{key}", None)
        tables["set"][f"{section}.{key}"] = value
    set_values, grid, dispersions = tables["set"], tables["grid"], tables["dispersions"]

    # Every key against the scenario's real fields, each in one table only.
    defaults: dict[str, Any] = {}
    for where, table in tables.items():
        for key in table:
            if key in defaults:
                raise ConfigError(f"[{where}] key {key!r} is also in another table: give it once, in "
                                  "[set], [grid] or [dispersions]")
            defaults[key] = _field_default(key, where)
    for key, values in grid.items():
        _require(isinstance(values, list) and len(values) > 0, f"grid.{key}", values,
                 "a non-empty list of values")
    n_runs = head["runs"] * math.prod(len(v) for v in grid.values())
    _require(n_runs <= limits.MAX_SWEEP_RUNS, "sweep.runs", head["runs"],
             f"at most {limits.MAX_SWEEP_RUNS} runs in all (runs x grid points), not {n_runs}: split the sweep")
    dispersions = {key: check_dispersion(key, dispersions[key], defaults[key]) for key in sorted(dispersions)}

    scenario_ref = head["scenario"]
    if scenario_ref.endswith(".toml"):
        path = Path(scenario_ref)
        scenario_ref = str(path if path.is_absolute() else (base_dir / path).resolve())
    resolved = {
        "name": head["name"], "description": head["description"], "scenario": scenario_ref,
        "runs": head["runs"], "seed": head["seed"], "duration_s": head["duration_s"], "quick": bool(quick),
        "set": {k: set_values[k] for k in sorted(set_values)},
        "grid": {k: grid[k] for k in sorted(grid)},
        "dispersions": dispersions,
        "base_scenario": load_scenario_dict(scenario_ref),
    }
    sha = recording.canonical_sha256(resolved, default=str)
    specs = _expand(resolved, defaults, records_dir, rrd_dir)
    return Sweep(resolved, sha, scenario_ref, tuple(specs))


def _read_head(head: Any, default_name: str) -> dict:
    """The checked [sweep] table: name, description, scenario, runs, seed, duration_s."""
    _require(isinstance(head, Mapping), "sweep", head, "a [sweep] table with scenario, runs and seed")
    for key in sorted(set(head) - _SWEEP_KEYS):
        raise ConfigError(f"unknown key sweep.{key}: allowed keys of [sweep] are "
                          + ", ".join(sorted(_SWEEP_KEYS)))
    name = head.get("name", default_name)
    _require(isinstance(name, str) and name, "sweep.name", name, "a non-empty string")
    description = head.get("description", "")
    _require(isinstance(description, str), "sweep.description", description, "a string")
    _require("scenario" in head and isinstance(head["scenario"], str), "sweep.scenario",
             head.get("scenario"), "a shipped scenario name or a .toml file")
    seed = head.get("seed", 0)
    _require(is_int64(seed) and seed >= 0, "sweep.seed", seed, "an integer in [0, 2^63 - 1]")
    out = {"name": name, "description": description, "scenario": head["scenario"], "seed": seed}
    _check_runs_and_duration(out, head.get("runs", 1), head.get("duration_s"), "sweep")
    return out


def _check_runs_and_duration(head: dict, runs: Any, duration_s: Any, where: str) -> None:
    """Put checked ``runs`` and ``duration_s`` (None or a float) into ``head``; names ``where.runs``."""
    _require(isinstance(runs, int) and not isinstance(runs, bool) and 1 <= runs <= limits.MAX_SWEEP_RUNS,
             f"{where}.runs", runs, f"an integer in [1, {limits.MAX_SWEEP_RUNS}] (split a larger sweep)")
    if duration_s is not None:
        _require(is_number(duration_s) and duration_s > 0 and math.isfinite(duration_s),
                 f"{where}.duration_s", duration_s, "a time > 0 s")
        duration_s = float(duration_s)
    head.update(runs=runs, duration_s=duration_s)


def _apply_quick(q: Any, quick: bool, head: dict, tables: dict[str, dict]) -> None:
    """Check the [quick] table (whether or not ``quick``); with ``quick``, apply it in place.

    A key of [quick.set] replaces that key's grid axis or dispersion; one of
    [quick.grid] replaces its [set] value or dispersion.
    """
    if q is None:
        if quick:
            raise ConfigError(f"--quick is not allowed: sweep {head['name']!r} has no [quick] table")
        return
    _require(isinstance(q, Mapping), "quick", q, "a table")
    for key in sorted(set(q) - _QUICK_KEYS):
        raise ConfigError(f"unknown key quick.{key}: allowed keys of [quick] are "
                          + ", ".join(sorted(_QUICK_KEYS)))
    quick_set = _flat_keys(q.get("set", {}), "quick.set", lambda v: False)
    quick_grid = _flat_keys(q.get("grid", {}), "quick.grid", lambda v: False)
    for where, table in (("quick.set", quick_set), ("quick.grid", quick_grid)):
        for key in table:
            _field_default(key, where)
    if "scenario" in q:
        _require(isinstance(q["scenario"], str), "quick.scenario", q["scenario"],
                 "a shipped scenario name or a .toml file")
    if not quick:
        return
    head["scenario"] = q.get("scenario", head["scenario"])
    _check_runs_and_duration(head, q.get("runs", head["runs"]), q.get("duration_s", head["duration_s"]),
                             "quick")
    for key, value in quick_set.items():
        tables["grid"].pop(key, None)
        tables["dispersions"].pop(key, None)
        tables["set"][key] = value
    for key, value in quick_grid.items():
        tables["set"].pop(key, None)
        tables["dispersions"].pop(key, None)
        tables["grid"][key] = value


def _expand(resolved: dict, defaults: dict, records_dir, rrd_dir) -> list[RunSpec]:
    """Every run of a resolved sweep, its scenario built and validated (module docstring)."""
    scenario_ref, seed, runs, duration_s = (resolved[k] for k in ("scenario", "seed", "runs", "duration_s"))
    grid, dispersions = resolved["grid"], resolved["dispersions"]
    literals = {k: _literal(f"set.{k}", v) for k, v in resolved["set"].items()}
    grid_keys = sorted(grid)
    grid_literals = {k: [_literal(f"grid.{k}", v) for v in grid[k]] for k in grid_keys}
    points = list(itertools.product(*(range(len(grid[k])) for k in grid_keys)))
    base = resolved["base_scenario"]
    specs = []
    for g, point in enumerate(points):
        for j in range(runs):
            i = g * runs + j
            s = run_seed(seed, i)
            rng = _dispersion_rng(seed, i)
            inputs = {key: sample_checked(key, spec, defaults[key], rng, i) for key, spec in dispersions.items()}
            overrides = [f"{k}={literals[k]}" for k in sorted(literals)]
            overrides += [f"{k}={grid_literals[k][p]}" for k, p in zip(grid_keys, point)]
            overrides += [f"{k}={_literal(f'dispersions.{k} (run {i})', v)}" for k, v in inputs.items()]
            argv = ["aosat-mj", "run", scenario_ref, "--seed", str(s)]
            if duration_s is not None:
                argv += ["--duration", repr(duration_s)]
            for o in overrides:
                argv += ["--set", o]
            try:
                scenario = load_scenario(scenario_ref, overrides, duration_s=duration_s, seed=s, base=base)
            except ConfigError as exc:
                raise ConfigError(f"run {i} (seed {s}) is not a valid scenario: {exc}") from None
            specs.append(RunSpec(
                index=i, seed=s, grid={k: grid[k][p] for k, p in zip(grid_keys, point)}, inputs=inputs,
                overrides=tuple(overrides), command=shlex.join(argv), scenario=scenario,
                records_path=None if records_dir is None else str(Path(records_dir) / run_name(i, ".parquet")),
                rrd_path=None if rrd_dir is None else str(Path(rrd_dir) / run_name(i, ".rrd"))))
    return specs


def _literal(name: str, value: Any) -> str:
    try:
        return toml_literal(value)
    except ConfigError as exc:
        raise ConfigError(f"{name}: {exc}") from None


def canonical_json(document: Any) -> str:
    """Sorted keys, no spaces, anything else as its ``str``: the text whose sha256 names a batch."""
    return recording.canonical_json(document, default=str)


