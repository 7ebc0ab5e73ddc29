"""Table 1 written once (aosat_mj/table1.py): each rule judges one run and a batch alike.

The limits are the paper's (Table 1): a value at the limit passes and one just past it
fails; a null metric (the phase never came, or never settled) fails a batch's run and is
"not assessed" (None) for a single run's summary.
"""

import math

import numpy as np
import pytest

from aosat_mj.table1 import BY_ID, TABLE_1, UNAVAILABLE, met

# (requirement, metric, value at the limit, value just past it)
EDGES = [
    ("R1", "rate_error_p99_rad_s", 1e-3, 1.0001e-3),
    ("R2", "attitude_error_p99_rad", 1e-3, 1.0001e-3),
    ("R3", "detumble_time_orbits", 6.0, 6.0001),
    ("R6", "spin_settle_time_s", 60.0, 60.001),
    ("R6", "despin_settle_time_s", 60.0, 60.001),
]


def test_the_table_is_the_papers_six_in_order():
    assert [r.id for r in TABLE_1] == ["R1", "R2", "R3", "R4", "R5", "R6"]
    assert BY_ID["R5"].limit == 0.02 and BY_ID["R4"].limit == 5.0


@pytest.mark.parametrize("rid, metric, at, past", EDGES)
def test_a_value_at_the_limit_passes_and_one_past_it_fails(rid, metric, at, past):
    assert met(rid, {metric: at, UNAVAILABLE: 0.0}) is True
    assert met(rid, {metric: past, UNAVAILABLE: 0.0}) is False
    assert met(rid, {metric: None}) is None


def test_knowledge_needs_an_estimate_throughout():
    assert met("R1", {"rate_error_p99_rad_s": 1e-4, UNAVAILABLE: 0.01}) is False
    assert met("R2", {"attitude_error_p99_rad": 1e-4, UNAVAILABLE: 0.0}) is True


def test_the_spin_is_judged_against_its_target():
    assert met("R5", {"spin_rate_rpm": 1.0199, "spin_target_rpm": 1.0}) is True
    assert met("R5", {"spin_rate_rpm": 2.0399, "spin_target_rpm": 2.0}) is True
    assert met("R5", {"spin_rate_rpm": 1.03, "spin_target_rpm": 1.0}) is False


def test_the_cone_is_met_once_inside_for_good():
    assert met("R4", {"time_in_cone_5deg_orbits": 0.3}) is True
    assert met("R4", {"time_in_cone_5deg_orbits": None}) is None


def test_one_run_and_a_batch_get_the_same_verdicts():
    # The batch form (arrays over runs, NaN for null) against the single-run form, run by run.
    rng = np.random.default_rng(4)
    n = 200
    values = {
        "rate_error_p99_rad_s": rng.uniform(0, 2e-3, n), "attitude_error_p99_rad": rng.uniform(0, 2e-3, n),
        UNAVAILABLE: rng.choice([0.0, 0.1], n), "detumble_time_orbits": rng.uniform(3, 9, n),
        "time_in_cone_5deg_orbits": rng.uniform(0, 1, n), "spin_rate_rpm": rng.uniform(0.95, 1.05, n),
        "spin_target_rpm": np.ones(n), "spin_settle_time_s": rng.uniform(20, 90, n),
        "despin_settle_time_s": rng.uniform(20, 90, n),
    }
    for key in ("detumble_time_orbits", "time_in_cone_5deg_orbits", "spin_settle_time_s"):
        values[key][rng.random(n) < 0.1] = np.nan
    for r in TABLE_1:
        batch = r.verdict(values)
        for i in range(n):
            one = {k: (None if math.isnan(v[i]) else float(v[i])) for k, v in values.items()}
            single = met(r.id, one)
            assert (False if single is None else single) == bool(batch[i]), (r.id, i)
