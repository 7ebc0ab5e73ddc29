"""The modes, which commands each accepts, where it may go on its own, and the check of a
commanded timeline before a run (tables and reasons: the package docstring)."""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

MODES = ("off", "detumble", "nominal", "spin", "despin", "safe")

# The modes whose laws act on the estimated attitude or the orbit frame it places:
# a diverged estimate sends them to safe. De-tumble flies on the rates alone.
ATTITUDE_MODES = frozenset(("nominal", "spin", "despin"))

# Commanded transitions: ALLOWED_COMMANDS[from] = the modes a command may switch to.
ALLOWED_COMMANDS: dict[str, tuple[str, ...]] = {
    "off": ("detumble", "nominal", "safe"),
    "detumble": ("off", "nominal", "safe"),
    "nominal": ("off", "detumble", "spin", "safe"),
    "spin": ("despin", "safe"),
    "despin": ("nominal", "safe"),
    "safe": ("off", "detumble", "nominal"),
}

# What update() may do on its own: AUTOMATIC_TRANSITIONS[from] = possible destinations.
AUTOMATIC_TRANSITIONS: dict[str, tuple[str, ...]] = {
    "off": ("safe",),
    "detumble": ("nominal", "safe"),
    "nominal": ("safe",),
    "spin": ("despin", "safe"),
    "despin": ("nominal", "safe"),
    "safe": (),
}


def _modes_list() -> str:
    return ", ".join(map(repr, MODES))


def check_mode(mode, name: str) -> str:
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"{name} = {mode!r} is not allowed: expected one of {_modes_list()}")
    return mode


def is_time(t) -> bool:
    return (isinstance(t, (int, float, np.integer, np.floating))
            and not isinstance(t, (bool, np.bool_)) and math.isfinite(t))


def check_sequence(initial_mode: str, commands: Iterable[tuple[float, str]]) -> None:
    """Validate a commanded timeline before a run (the scenario validator's check).

    Raises ValueError (one line) for a sequence that can never be valid:
    an unknown mode (initial or commanded), a time that is not finite,
    two different modes commanded at the same time, or a command that
    would be refused whatever the automatic transitions (including the
    fault path to safe) do before it, e.g. ``despin`` while nominal.
    Commands are taken in time order (stable for equal times). A command
    that is valid only if an automatic transition happens first (``spin``
    while de-tumbling, once the de-tumble has ended) passes.
    """
    check_mode(initial_mode, "mode_manager.initial_mode")
    timeline = []
    for item in commands:
        try:
            t, mode = item
        except (TypeError, ValueError):
            raise ValueError(f"mode_manager.commands item = {item!r} is not allowed: "
                             "expected a (t_s, mode) pair") from None
        if not is_time(t):
            raise ValueError(f"mode_manager.commands t_s = {t!r} is not allowed: "
                             "expected a finite time [s]")
        check_mode(mode, f"mode_manager.commands at t = {t:g} s")
        timeline.append((float(t), mode))
    timeline.sort(key=lambda item: item[0])
    for (t0, m0), (t1, m1) in zip(timeline, timeline[1:]):
        if t1 - t0 <= 1e-9 and m0 != m1:
            raise ValueError(f"mode_manager.commands at t = {t1:g} s = {m0!r} and {m1!r} "
                             "is not allowed: expected one mode per time")

    possible = {initial_mode}
    for t, mode in timeline:
        possible = automatic_closure(possible)
        if mode not in possible and not any(mode in ALLOWED_COMMANDS[m] for m in possible):
            sources = ", ".join(m for m in MODES if mode in ALLOWED_COMMANDS[m])
            then = ", ".join(sorted(possible, key=MODES.index))
            raise ValueError(
                f"mode_manager.commands at t = {t:g} s = {mode!r} is not allowed: expected "
                f"it only from {sources}, but the mode then can only be {then}")
        # Where the command is refused the mode stays; keep those branches.
        possible = {mode} | {m for m in possible if mode not in ALLOWED_COMMANDS[m]}


def automatic_closure(modes: set[str]) -> set[str]:
    """Every mode reachable from ``modes`` through automatic transitions."""
    out = set(modes)
    todo = list(modes)
    while todo:
        for nxt in AUTOMATIC_TRANSITIONS[todo.pop()]:
            if nxt not in out:
                out.add(nxt)
                todo.append(nxt)
    return out
