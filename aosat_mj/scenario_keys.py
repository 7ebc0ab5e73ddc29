"""The table of every scenario key: its type, unit and default from its section's dataclass,
and what it may be from ``aosat_mj.keys`` or, for the flight software's own sections, from
the ``BOUNDS`` their classes declare (``controllers.checks.Bound``).

``keys()`` is what the fuzzer enumerates; ``python -m aosat_mj.scenario_keys`` writes it
as docs/keys.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from aosat_mj.config import Scenario
from aosat_mj.keys import check_value, rules
from controllers.checks import Bound, unit_of


@dataclass(frozen=True)
class Key:
    """One scenario key, ``section.name``."""

    path: str
    type: str  # as TOML says it: "float", "integer", "boolean", "string", "list of 3 floats", ...
    unit: str
    default: Any
    owner: str  # the dataclass that holds it
    range: Bound | None = None
    choices: tuple[str, ...] | None = None

    @property
    def section(self) -> str:
        return self.path.partition(".")[0]

    @property
    def name(self) -> str:
        return self.path.partition(".")[2]

    def check(self, value: Any) -> None:
        """ConfigError "PATH = VALUE is not allowed: expected ..." unless ``value`` is allowed here."""
        check_value(self.path, value)


def _type_of(name: str, default: Any, annotation: str) -> str:
    if isinstance(default, bool):
        return "boolean"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, str):
        return "string (date and time)" if name.endswith("_utc") else "string"
    if isinstance(default, tuple) and default and "..." not in annotation:
        return f"list of {len(default)} floats"
    if "tuple" in annotation:
        return "list of floats" + (" or none" if "None" in annotation else "")
    return "float" + (" or none" if default is None else "")


def _build() -> dict[str, Key]:
    left = dict(rules())
    keys: dict[str, Key] = {}
    for section in dataclasses.fields(Scenario):
        if section.name == "events":
            continue
        cls = section.default_factory
        for f in dataclasses.fields(cls):  # the defaults from the fields: building a section checks it here
            path = f"{section.name}.{f.name}"
            # The loader's rule, or the bound the section's own class declares (controllers/).
            rule = left.pop(path, None) or getattr(cls, "BOUNDS", {}).get(f.name)
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            kind = _type_of(f.name, default, str(f.type))
            unit = (rule.unit if isinstance(rule, Bound) else "") or unit_of(f.name)
            keys[path] = Key(path, kind, unit, default, f"{cls.__module__}.{cls.__qualname__}",
                             range=rule if isinstance(rule, Bound) else None,
                             choices=tuple(rule) if isinstance(rule, tuple) else None)
    if left:  # a rule for a key that no section has: a renamed field left behind
        raise RuntimeError(f"rules for unknown keys: {sorted(left)}")
    return keys


_KEYS: dict[str, Key] | None = None


def keys() -> dict[str, Key]:
    """Every scenario key, ``{"section.name": Key}``, in the order of the sections and their fields."""
    global _KEYS
    if _KEYS is None:
        _KEYS = _build()
    return _KEYS


def markdown() -> str:
    """docs/keys.md: every key, its type, unit, default and what it may be."""
    lines = ["# Scenario keys", "",
             "Every key a scenario file or `--set section.key=value` may give, with its type, unit, default",
             "and what it may be. Written by `python -m aosat_mj.scenario_keys > docs/keys.md` from the",
             "rules the loader checks (`aosat_mj/keys.py`, and the `BOUNDS` of the flight software's own",
             "sections), enumerated by `aosat_mj/scenario_keys.py`; a test keeps this page equal to it. A",
             "rule that joins two keys (a perigee above 100 km, a period on the control grid, a bed that fits",
             "the chamber) is given in `docs/reliability.md`. Where no rule is declared, the class that holds",
             "the key checks what it needs; every float is finite and every integer fits 64 bits.", ""]
    section = None
    for key in keys().values():
        if key.section != section:
            section = key.section
            lines += ["", f"## [{section}]", "", "| key | type | unit | default | allowed |", "|---|---|---|---|---|"]
        if key.choices is not None:
            allowed = " or ".join(f"`{c!r}`" for c in key.choices)
        elif key.range is not None:
            allowed = key.range.text(key.unit).replace("a value", "", 1).strip()
            allowed += " (safety limit's ceiling)" if key.range.ceiling else ""
        elif key.type == "boolean":
            allowed = "true or false"
        else:
            allowed = f"`{key.owner.rpartition('.')[2]}`'s own rule"
        lines.append(f"| `{key.name}` | {key.type} | {key.unit} | `{_shown_default(key.default)}` | {allowed} |")
    return "\n".join(lines).replace("\n\n\n", "\n\n") + "\n"


def _shown_default(value: Any) -> str:
    from aosat_mj.errors import shown

    if isinstance(value, float) and math.isfinite(value):
        return f"{value:g}"
    return "none" if value is None else shown(value).replace("'", '"')


if __name__ == "__main__":
    print(markdown(), end="")
