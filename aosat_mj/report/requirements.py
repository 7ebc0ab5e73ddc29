"""The paper's Table 1 requirements (``aosat_mj.table1``), pass or fail per run, and the worst runs on each."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from aosat_mj.table1 import DEFAULT_SPIN_RATE_RPM, TABLE_1, UNAVAILABLE, rule_text
from aosat_mj.report.folder import Batch, as_float
from aosat_mj.report.statistics import wilson_interval

N_WORST = 3


@dataclass(frozen=True)
class WorstSpec:
    """How to rank the runs on one metric: larger ``key`` is worse, NaN worst of all."""

    column: str
    ranked_by: str
    key: Callable[[Batch], np.ndarray]


@dataclass(frozen=True)
class Requirement:
    """One requirement's pass/fail per run (``met`` is None when not assessed)."""

    id: str
    title: str
    rule: str
    met: np.ndarray | None  # (n_rows,) bool
    note: str | None
    worst: tuple[WorstSpec, ...]


def _null_in_every_ok_run(batch: Batch, ok: np.ndarray, column: str) -> bool:
    return bool(ok.any()) and not np.isfinite(batch.numeric(column)[ok]).any()


def _no_phase_note(columns: list[str]) -> str:
    names = " and ".join(columns)
    return f"{names}: the scenario has no such phase (not assessed)"


def scenario_phases(batch: Batch) -> dict[str, bool] | None:
    """Which phases the batch's base scenario flies, from ``batch.json``; None if unknown.

    A phase is flown when the scenario starts in that mode or an event commands it
    before the runs end (``[set]`` may override the initial mode). Where it is flown, a null metric is a
    run that never met the requirement (e.g. never de-tumbled): a fail, never "not
    assessed", even if every run fails.
    """
    sweep = batch.meta.get("sweep") if isinstance(batch.meta, dict) else None
    base = sweep.get("base_scenario") if isinstance(sweep, dict) else None
    if not isinstance(base, dict):
        return None
    initial = (base.get("initial") or {}).get("mode", "off")
    initial = (sweep.get("set") or {}).get("initial.mode", initial)
    # Commands after the runs' end (a --quick duration) are not flown.
    duration = sweep.get("duration_s") or (base.get("scenario") or {}).get("duration_s", math.inf)
    commanded = {e.get("value") for e in base.get("events") or []
                 if isinstance(e, dict) and as_float(e.get("t_s")) < duration}
    flown = {initial} | commanded
    return {"detumble": "detumble" in flown, "spin": "spin" in flown, "despin": "despin" in flown}


def requirements(batch: Batch) -> list[Requirement]:
    """The requirements this batch's columns define, in Table 1 order (``aosat_mj.table1``), then
    the joint row, the fail-safes and whether each run finished."""
    ok = np.array([s == "ok" for s in batch.text("status")], dtype=bool)
    reqs: list[Requirement] = []
    phases = scenario_phases(batch)

    def no_phase(column: str, phase: str | None) -> bool:
        if phases is not None and phase is not None:
            return not phases[phase]
        return _null_in_every_ok_run(batch, ok, column)

    target, source = _spin_target_rpm(batch)
    for row in TABLE_1:
        columns = {f"out.{m}": phase for m, phase in zip(row.metrics, row.phases) if batch.has(f"out.{m}")}
        if not columns:
            continue
        absent = [c for c, phase in columns.items() if no_phase(c, phase)]
        present = [c for c in columns if c not in absent]
        rule = rule_text(row, list(columns), gap=f"out.{UNAVAILABLE}", target=source)
        if not present:
            reqs.append(Requirement(row.id, row.title, rule, None, _no_phase_note(absent), ()))
            continue
        values = {c.removeprefix("out."): batch.numeric(c) for c in present}
        if batch.has(f"out.{UNAVAILABLE}"):
            values[UNAVAILABLE] = batch.numeric(f"out.{UNAVAILABLE}")
        values["spin_target_rpm"] = target
        note = None if not absent else f"{' and '.join(absent)}: the scenario has no such phase, that part not assessed"
        reqs.append(Requirement(row.id, row.title, rule, ok & row.verdict(values), note,
                                tuple(_worst(c, target) for c in present)))
    reqs.extend(_joint(reqs))
    c = "out.n_fail_safes"
    if batch.has(c):
        met = ok & (batch.numeric(c) == 0)
        if no_phase(c, None):
            reqs.append(Requirement("no-fs", "no fail-safe tripped", f"{c} == 0 (null: fail)", None,
                                    _no_phase_note([c]), ()))
        else:
            reqs.append(Requirement("no-fs", "no fail-safe tripped", f"{c} == 0 (null: fail)", met, None,
                                    (_worst(c, None),)))
    reqs.append(Requirement("ran", "the run finished", 'status == "ok"', ok, None, ()))
    return reqs


def _worst(column: str, target: np.ndarray | None) -> WorstSpec:
    """How the worst runs on a column are ranked: the spin rate by its error against the target,
    the rest by their value."""
    if column == "out.spin_rate_rpm":
        def spin_error(b: Batch, target=target) -> np.ndarray:
            # Relative error; absolute where the target is 0 rpm (no division by zero).
            scale = np.where(target != 0, np.abs(target), 1.0)
            return np.abs(b.numeric(column) - target) / scale
        return WorstSpec(column, "abs(spin rate - target) / target", spin_error)
    return WorstSpec(column, column.removeprefix("out."), lambda b: b.numeric(column))


def _joint(reqs: list[Requirement]) -> list[Requirement]:
    """"R1-R6": every Table 1 requirement the batch assesses, met in the same run (none if fewer than two)."""
    table1 = [r for r in reqs if r.id.startswith("R") and r.met is not None]
    if len(table1) < 2:
        return []
    ids = [r.id for r in table1]
    missing = [f"R{i}" for i in range(1, 7) if f"R{i}" not in ids]
    note = None if not missing else f"{', '.join(missing)} not assessed: the joint row is over {', '.join(ids)}"
    return [Requirement("R1-R6", "all of them in one run", " and ".join(ids),
                        np.logical_and.reduce([r.met for r in table1]), note, ())]


def _spin_target_rpm(batch: Batch) -> tuple[np.ndarray, str]:
    """Each run's spin target [rpm] and where it came from.

    ``spin.spin_rate_rpm`` from the run's inputs, or its grid axis; else Table 1's
    1 rpm. (``mode_manager.spin_rate_rpm`` is a copy of it: the scenario refuses
    the two to differ.)
    """
    for column in ("in.spin.spin_rate_rpm", "grid.spin.spin_rate_rpm"):
        if batch.has(column):
            target = batch.numeric(column)
            return np.where(np.isfinite(target), target, DEFAULT_SPIN_RATE_RPM), column
    return np.full(batch.n_rows, DEFAULT_SPIN_RATE_RPM), f"{DEFAULT_SPIN_RATE_RPM:g} rpm"


def probability(met: np.ndarray | None, rows: np.ndarray) -> dict:
    n = int(rows.sum())
    if met is None:
        return {"met": None, "n": n, "probability": None, "ci95": None}
    k = int((met & rows).sum())
    return {"met": k, "n": n, "probability": k / n if n else None, "ci95": list(wilson_interval(k, n))}


def worst_cases(batch: Batch, spec: WorstSpec, met: np.ndarray, n: int = N_WORST) -> list[dict]:
    """The ``n`` worst ok runs on ``spec``: nulls first (by index), then the largest key."""
    ok = np.array([s == "ok" for s in batch.text("status")], dtype=bool)
    key = spec.key(batch)
    rows = np.flatnonzero(ok)
    never = [int(i) for i in rows if not np.isfinite(key[i])]
    valued = sorted((int(i) for i in rows if np.isfinite(key[i])), key=lambda i: -key[i])
    values = batch.numeric(spec.column)
    out = []
    for i in (never + valued)[:n]:
        out.append({"index": batch.columns["index"][i], "seed": batch.text("seed")[i],
                    "value": None if not np.isfinite(values[i]) else float(values[i]),
                    "ranked_by": None if not np.isfinite(key[i]) else float(key[i]),
                    "meets": bool(met[i]), "command": batch.text("command")[i]})
    return out
