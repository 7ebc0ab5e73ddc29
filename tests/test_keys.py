"""The table of scenario keys (aosat_mj.keys, aosat_mj.scenario_keys), and every bound in it tried.

For every key with a declared range, the values at each closed bound (just inside an open
one) must load for every seed tried, or be refused by a rule that names that key: a
value inside the documented range is never refused in the name of a key nobody wrote.
Just past each bound, and at +-1e300 where a bound is finite, the key is refused, named.
Seeds matter where the flight software draws from them (the ground's upload error, the
sensors' mounting), so each value is loaded for SEEDS seeds (SLOW_SEEDS under -m slow).

Every time key (unit s) is given a stated meaning, so that a new one cannot be quantised
by the loop without a decision: on the control grid (refused off it, with the nearest
allowed values), a divisor of the control period, a threshold on elapsed time (met at the
first control step at or after it), or a time that enters a formula as it is.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from aosat_mj import keys as key_rules
from aosat_mj.loading import load_scenario, load_scenario_dict
from aosat_mj.errors import ConfigError, SimulationError, shown
from aosat_mj.scenario_keys import keys, markdown
from aosat_mj.simulator import Simulator
from controllers.checks import Bound

ROOT = Path(__file__).resolve().parents[1]
SEEDS, SLOW_SEEDS, FLOWN_SEEDS = 50, 500, 3
# Where each section's keys matter: a base scenario that flies them.
BASE = {"star_tracker": "knowledge", "star_tracker_2": "knowledge", "star_tracker_3": "knowledge",
        "estimator": "knowledge", "spin": "spin", "despin": "despin"}
# Set beside a key so that it is read at all: a tracker's keys when it is fitted, a bed's when it flies.
LOOSE = ["regolith.state=loose", "regolith.count=20"]
WITH = {"star_tracker": ["star_tracker.enabled=true"], "star_tracker_2": ["star_tracker_2.enabled=true"],
        "star_tracker_3": ["star_tracker_3.enabled=true"],
        "regolith": LOOSE, "contacts": LOOSE}


def test_docs_keys_md_is_the_table():
    assert (ROOT / "docs" / "keys.md").read_text() == markdown(), \
        "docs/keys.md is stale: python -m aosat_mj.scenario_keys > docs/keys.md"


def test_every_rule_names_a_key_and_every_key_has_a_type_and_unit():
    table = keys()
    assert set(key_rules.rules()) <= set(table)
    assert len(table) > 150
    for key in table.values():
        assert key.type and key.unit, key.path
        assert key.check(key.default) is None  # every default is allowed by its own rule


def _just(x: float, toward: float, integer: bool) -> float:
    if integer:
        return x + (1 if toward > x else -1)
    return math.nextafter(x, toward)


def _inside_and_outside(rule: Bound) -> tuple[list, list]:
    """Values at (or just inside) each bound, and just past each bound and at +-1e300."""
    inside, outside = [], []
    for bound, is_open, inward in ((rule.low, rule.low_open, math.inf), (rule.high, rule.high_open, -math.inf)):
        if bound is None:
            continue
        inside.append(_just(bound, inward, rule.integer) if is_open else bound)
        outside.append(bound if is_open else _just(bound, -inward, rule.integer))
    if not rule.integer:
        outside += [v for v, b in ((1e300, rule.high), (-1e300, rule.low)) if b is not None]
    return inside, outside


def _ranged():
    for key in keys().values():
        if key.range is not None:
            yield key


RANGED = list(_ranged())


def _literal(key, x) -> str:
    value = [x] * len(key.default) if isinstance(key.default, tuple) and key.default else \
        [x] if "list" in key.type else x
    return shown(value).replace("'", '"')


def _load(key, x, seed: int, duration_s: float | None = None):
    base = BASE.get(key.section, "nominal")
    return load_scenario(base, [*WITH.get(key.section, []), f"{key.path}={_literal(key, x)}"],
                         seed=None if key.path == "scenario.seed" else seed, duration_s=duration_s)


def _written(key) -> set[str]:
    """The keys this case writes: the one under test, and what its base scenario sets."""
    base = load_scenario_dict(BASE.get(key.section, "nominal"))
    given = {f"{section}.{name}" for section, table in base.items() if isinstance(table, dict) for name in table}
    return given | {item.partition("=")[0] for item in WITH.get(key.section, [])} | {key.path}


def _accepted_or_named(key, x, seeds) -> None:
    """``key = x`` loads for every seed, or is refused by a rule whose message leads with a key
    this case wrote (a rule over two keys may lead with the other, if it was written too)."""
    written = _written(key)
    for seed in seeds:
        try:
            _load(key, x, seed)
        except ConfigError as exc:
            lead = str(exc).split(" ", 1)[0].rstrip(":")
            assert lead in written, \
                f"{key.path} = {x!r} (inside its range) refused, seed {seed}, naming a key not written: {exc}"


@pytest.mark.parametrize("key", RANGED, ids=[k.path for k in RANGED])
def test_every_bound_is_accepted_for_every_seed_and_past_it_refused(key):
    inside, outside = _inside_and_outside(key.range)
    for x in inside:
        _accepted_or_named(key, x, range(SEEDS))
    for x in outside:
        with pytest.raises(ConfigError) as refused:
            _load(key, x, 0)
        assert str(refused.value).startswith(f"{key.path} = "), str(refused.value)


@pytest.mark.slow
@pytest.mark.parametrize("key", RANGED, ids=[k.path for k in RANGED])
def test_every_bound_is_accepted_for_five_hundred_seeds(key):
    for x in _inside_and_outside(key.range)[0]:
        _accepted_or_named(key, x, range(SEEDS, SLOW_SEEDS))


@pytest.mark.parametrize("key", RANGED, ids=[k.path for k in RANGED])
def test_every_bound_flies_or_stops_cleanly(key):
    """What the simulator draws from the seed when it is built (the sensors' mounting, the bed's
    layout) is inside the loader's promise too: a bound flies one control period, or the run
    stops as a run may (SimulationError), or a rule refuses it naming a key this case wrote."""
    written = _written(key)
    seeds = range(1) if key.path == "regolith.count" else range(FLOWN_SEEDS)  # 10,000 grains take 10 s a seed
    for x in _inside_and_outside(key.range)[0]:
        for seed in seeds:
            try:
                Simulator(_load(key, x, seed, duration_s=0.1)).run()
            except ConfigError as exc:
                assert str(exc).split(" ", 1)[0].rstrip(":") in written, f"{key.path} = {x!r}, seed {seed}: {exc}"
            except SimulationError:
                pass


CEILINGS = [k for k in RANGED if k.range.ceiling]


def test_the_safety_limits_have_ceilings():
    assert {k.path for k in CEILINGS} == {"physics.max_momentum_drift", "physics.max_rotation_per_step_rad"}


# What each time key means to the loop. A new one fails test_every_time_key_has_a_meaning
# until it is given one here (and, if "grid", a rule that refuses it off the grid).
TIME_KEYS = {
    "scenario.duration_s": "grid",
    "estimator.period_s": "grid",
    "estimator.magnetometer_correlation_time_s": "formula",  # a Gauss-Markov model's time constant
    "estimator.coil_calibration_time_s": "formula",  # a Gauss-Markov model's time constant
    "star_tracker.update_period_s": "grid",
    "star_tracker_2.update_period_s": "grid",
    "star_tracker_3.update_period_s": "grid",
    "physics.timestep_s": "divisor",
    "physics.control_period_s": "multiple of the step",
    "contacts.timestep_s": "divisor",
    "recording.output_period_s": "threshold",  # a row at the first kept step at or after each multiple
    "bdot.max_sample_gap_s": "threshold",
    "mode_manager.detumble_hold_s": "threshold",
    "mode_manager.despin_hold_s": "threshold",
    "mode_manager.handover_wait_s": "threshold",
    "mode_manager.spin_max_duration_s": "threshold",
    "mode_manager.spin_settle_grace_s": "threshold",
    "mode_manager.coning_hold_s": "threshold",
    "mode_manager.divergence_window_s": "threshold",
    "regolith.solref_timeconst_s": "formula",  # MuJoCo's contact time constant
    "controller.law_budget_s": "formula",  # wall-clock time
}


def test_every_time_key_has_a_meaning():
    assert {k.path for k in keys().values() if k.unit == "s"} == set(TIME_KEYS)


@pytest.mark.parametrize("path", [p for p, m in TIME_KEYS.items() if m == "grid"])
def test_a_time_on_the_control_grid_is_refused_off_it_with_the_nearest_values(path):
    key = keys()[path]
    with pytest.raises(ConfigError) as refused:
        _load(key, 0.25, 0)
    message = str(refused.value)
    assert message.startswith(f"{path} = 0.25 is not allowed") and "0.2 or 0.3" in message, message
    _load(key, 0.3, 0)  # on the grid: flown as given
