"""The paper's Table 1, once: each requirement's words, the metrics that assess it, its limit
and its verdict rule.

Nallapu, Shah, Asphaug and Thangavelautham, "Attitude Control of the Asteroid Origins
Satellite 1 (AOSAT 1)", Table 1. The metrics are a run's summary keys
(computed by ``aosat_mj.metrics``), which a batch's results table carries as ``out.<key>``
columns. A verdict is written over arrays, so that the same rule judges one run (arrays
of one) and a whole batch: a null metric (NaN) fails it.

Read by the run summary (requirements 1 and 2), the batch report
(``aosat_mj.report.requirements``) and ``scripts/reproduce_paper.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

# The limits.
RATE_LIMIT_RAD_S = 0.01  # req. 3: de-tumbled below 0.01 rad/s (also the de-spin target)
DETUMBLE_LIMIT_ORBITS = 6.0  # req. 3: ... within 6 orbits
CONE_HALF_ANGLE_DEG = 5.0  # req. 4: body z within 5 deg of its target
SPIN_TOLERANCE = 0.02  # req. 5: the spin held within 2 % of its target
SETTLE_LIMIT_S = 60.0  # req. 6: the spin steady within 1 minute
RATE_KNOWLEDGE_RAD_S = 1e-3  # req. 1: rates known to 1e-3 rad/s
ATTITUDE_KNOWLEDGE_RAD = 1e-3  # req. 2: attitude known to 1e-3 rad (0.057 deg)
KNOWLEDGE_PHASES = ("nominal", "spin")  # where requirements 1 and 2 are assessed

UNAVAILABLE = "estimate_unavailable_fraction"  # R1 and R2 need an estimate throughout
DEFAULT_SPIN_RATE_RPM = 1.0  # Table 1 req. 5: 1 rpm about body x


@dataclass(frozen=True)
class Requirement:
    """One row of Table 1.

    ``metrics`` are the summary keys it is assessed on (every one a phase's: a run that
    never flies the phase cannot be assessed on it); ``phases`` the phase of each metric
    (None: assessed wherever the metric has a value); ``rule`` the verdict in words, with
    ``{m}`` for a metric's name, said of each metric in turn and followed by ``rule_end``; ``verdict(values)`` is met per run, from ``values``
    (metric name to array, NaN for null; R5 also takes ``spin_target_rpm``) restricted to
    the metrics present.
    """

    id: str
    title: str
    metrics: tuple[str, ...]
    phases: tuple[str | None, ...]
    limit: float
    unit: str
    rule: str
    verdict: Callable[[Mapping[str, np.ndarray]], np.ndarray]
    rule_end: str = ""


def _available(values: Mapping[str, np.ndarray], like: np.ndarray) -> np.ndarray:
    gap = values.get(UNAVAILABLE)
    return np.ones(np.shape(like), dtype=bool) if gap is None else np.asarray(gap) == 0


def _within(name: str, limit: float) -> Callable[[Mapping[str, np.ndarray]], np.ndarray]:
    return lambda v: np.asarray(v[name], dtype=float) <= limit


def _known(name: str, limit: float) -> Callable[[Mapping[str, np.ndarray]], np.ndarray]:
    def verdict(v):
        value = np.asarray(v[name], dtype=float)
        return (value <= limit) & _available(v, value)
    return verdict


def _spin(v: Mapping[str, np.ndarray]) -> np.ndarray:
    target = np.asarray(v.get("spin_target_rpm", DEFAULT_SPIN_RATE_RPM), dtype=float)
    return np.abs(np.asarray(v["spin_rate_rpm"], dtype=float) - target) <= SPIN_TOLERANCE * np.abs(target)


def _settled(v: Mapping[str, np.ndarray]) -> np.ndarray:
    present = [np.asarray(v[m], dtype=float) <= SETTLE_LIMIT_S for m in ("spin_settle_time_s", "despin_settle_time_s")
               if m in v]
    return np.logical_and.reduce(present)


TABLE_1 = (
    Requirement("R1", f"rates known to {RATE_KNOWLEDGE_RAD_S:g} rad/s in nominal and spin", ("rate_error_p99_rad_s",),
                (None,), RATE_KNOWLEDGE_RAD_S, "rad/s",
                f"{{m}} <= {RATE_KNOWLEDGE_RAD_S:g} (99th percentile of the estimate's error) and {{gap}} == 0",
                _known("rate_error_p99_rad_s", RATE_KNOWLEDGE_RAD_S)),
    Requirement("R2", f"attitude known to {ATTITUDE_KNOWLEDGE_RAD:g} rad in nominal and spin",
                ("attitude_error_p99_rad",), (None,), ATTITUDE_KNOWLEDGE_RAD, "rad",
                f"{{m}} <= {ATTITUDE_KNOWLEDGE_RAD:g} (99th percentile of the estimate's error) and {{gap}} == 0",
                _known("attitude_error_p99_rad", ATTITUDE_KNOWLEDGE_RAD)),
    Requirement("R3", "de-tumble below 0.01 rad/s within 6 orbits", ("detumble_time_orbits",), ("detumble",),
                DETUMBLE_LIMIT_ORBITS, "orbits", f"{{m}} <= {DETUMBLE_LIMIT_ORBITS:g} (null: fail)",
                _within("detumble_time_orbits", DETUMBLE_LIMIT_ORBITS)),
    Requirement("R4", f"point body z within a {CONE_HALF_ANGLE_DEG:g} deg half cone", ("time_in_cone_5deg_orbits",),
                (None,), CONE_HALF_ANGLE_DEG, "deg", "{m} not null",
                lambda v: np.isfinite(np.asarray(v["time_in_cone_5deg_orbits"], dtype=float))),
    Requirement("R5", "spin at the target rate about body x", ("spin_rate_rpm",), ("spin",), SPIN_TOLERANCE, "-",
                f"abs({{m}} - target) <= {SPIN_TOLERANCE:.0%} of target, target {{target}} (null: fail)", _spin),
    Requirement("R6", "spin and de-spin to steady state within 1 minute",
                ("spin_settle_time_s", "despin_settle_time_s"), ("spin", "despin"), SETTLE_LIMIT_S, "s",
                f"{{m}} <= {SETTLE_LIMIT_S:g}", _settled, " (null: fail)"),
)
BY_ID = {r.id: r for r in TABLE_1}


def rule_text(requirement: Requirement, names: list[str], **fill: str) -> str:
    """The requirement's rule in words for the metric names given (``out.x`` in a batch)."""
    return " and ".join(requirement.rule.format(m=n, **fill) for n in names) + requirement.rule_end


def met(requirement_id: str, values: Mapping[str, float | None]) -> bool | None:
    """One run's verdict from its summary ``values`` (the requirement's metrics it has, and
    ``estimate_unavailable_fraction`` or ``spin_target_rpm`` where the rule takes them); None
    where it has none of the metrics, or one is null (the phase never came, or never settled)."""
    r = BY_ID[requirement_id]
    given = [m for m in r.metrics if m in values]
    if not given or any(values[m] is None for m in given):
        return None
    arrays = {k: np.array([np.nan if v is None else v], dtype=float) for k, v in values.items()
              if k in (*given, UNAVAILABLE, "spin_target_rpm")}
    return bool(r.verdict(arrays)[0])
