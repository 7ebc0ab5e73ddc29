"""Loading a scenario: a TOML file (or a shipped name), overrides, validation, once.

``load_scenario`` is the one entry point of the CLI and the batch runner. The file is
parsed, ``--set`` overrides applied, the named design laid under it, and each section
validated into its dataclass (``aosat_mj.config``); then what only building can check is
checked by building it, once: a user's controller factory (``controller.type =
"python"``), the shipped flight software with its derived gains. Every error is a one-line
``ConfigError`` naming ``section.key``, the value and what is allowed.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Mapping, Sequence

from aosat_mj.config import SECTIONS, Scenario, event_from_dict, section_from_dict
from aosat_mj.designs import lay_under
from aosat_mj.errors import ConfigError
from aosat_mj.errors import require as _require
from aosat_mj.flight_software import build_flight_software
from aosat_mj.keys import check_value
from aosat_mj.plugins import build_user_controller
from aosat_mj.resources import scenarios_dir
from aosat_mj.tomlfile import find_toml, read_toml


def validate_by_building(scenario: Scenario) -> Scenario:
    """Build what flies ``scenario`` once, so that what only building checks fails here, as a
    ConfigError: a user's factory, or the flight software's derived gains and its mode
    manager's spin target. Returns the scenario."""
    if scenario.controller.type == "python":
        build_user_controller(scenario)
    elif scenario.controller.type == "acs":
        try:
            build_flight_software(scenario)
        except ValueError as exc:
            raise ConfigError(" ".join(str(exc).split())) from None
    return scenario


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate a nested dict (a parsed TOML file) into a Scenario, built once to check it
    (``validate_by_building``).

    The design it names (``scenario.design``, ``aosat_mj.designs``) is laid under it first.
    """
    meta = data.get("scenario", {})
    design = meta.get("design", "paper") if isinstance(meta, Mapping) else "paper"
    check_value("scenario.design", design)
    data = lay_under(data, design)
    sections = {}
    for name, table in data.items():
        if name == "events":
            _require(isinstance(table, list), "events", table, "an array of tables [[events]]")
            sections["events"] = tuple(sorted((event_from_dict(i, e) for i, e in enumerate(table)),
                                              key=lambda e: e.t_s))
        elif name in SECTIONS:
            sections[name] = section_from_dict(name, SECTIONS[name].default_factory, table)
        else:
            raise ConfigError(f"unknown section [{name}]: allowed sections are "
                              + ", ".join(sorted([*SECTIONS, "events"])))
    return validate_by_building(Scenario(**sections))


def builtin_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenarios_dir().glob("*.toml"))


def load_scenario_dict(name_or_path: str) -> dict:
    """Parse a shipped scenario by name, or a TOML file by path, into a dict."""
    return read_toml(find_toml(name_or_path, "scenario", scenarios_dir()), "scenario")


def parse_override(item: str) -> tuple[str, str, Any]:
    """``(section, key, value)`` of a ``--set section.key=value``; ``value`` a TOML value, or a bare string."""
    path, sep, text = item.partition("=")
    section, dot, key = path.strip().partition(".")
    if not sep or not dot or not section or not key or "." in key:
        raise ConfigError(f"--set {item!r} is not allowed: expected section.key=value, "
                          "e.g. physics.timestep_s=0.005")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()  # a bare word: a string such as controller.type=off
    if section == "events":
        raise ConfigError(f"--set {item!r} is not allowed: events are set in the scenario file")
    return section, key, value


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """Apply ``section.key=value`` overrides (``parse_override``)."""
    data = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    for item in overrides:
        section, key, value = parse_override(item)
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"--set {item!r} is not allowed: [{section}] is not a table")
        table[key] = value
    return data


def load_scenario(name_or_path: str, overrides: Sequence[str] = (), *, duration_s: float | None = None,
                  seed: int | None = None, base: Mapping | None = None) -> Scenario:
    """Load, override and validate a scenario: the one entry point of the CLI and the batch runner.

    ``base``: the scenario file's parsed table, when the caller has read it
    already (a sweep validates each run from the one reading).
    """
    data = apply_overrides(load_scenario_dict(name_or_path) if base is None else base, overrides)
    scenario_table = data.setdefault("scenario", {})
    _require(isinstance(scenario_table, dict), "scenario", scenario_table, "a table")
    scenario_table.setdefault("name", Path(name_or_path).stem)
    flags = {}  # a value given by a flag is named as the user wrote it
    if duration_s is not None:
        scenario_table["duration_s"] = duration_s
        flags["scenario.duration_s"] = "--duration"
    if seed is not None:
        scenario_table["seed"] = seed
        flags["scenario.seed"] = "--seed"
    try:
        return scenario_from_dict(data)
    except ConfigError as exc:
        text = str(exc)
        for name, flag in flags.items():
            if text.startswith(f"{name} = "):
                raise ConfigError(flag + text[len(name):]) from None
        raise
