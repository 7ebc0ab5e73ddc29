"""A batch of worlds flies each run bit for bit as the run flies alone, and keeps its failures its own."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aosat_mj.batch import run_batch
from aosat_mj.loading import load_scenario
from aosat_mj.simulator import Simulator
from aosat_mj.worlds import batchable, fly_worlds

# The summary's wall-clock figures are the machine's, not the run's.
WALL = {"wall_time_s", "real_time_factor"}


def same_run(a, b) -> bool:
    """Every record bit for bit (NaN where NaN), and the summary but its wall-clock figures."""
    records = a.records.keys() == b.records.keys() and all(
        np.array_equal(a.records[k], b.records[k], equal_nan=True) for k in a.records)
    summary = {k: v for k, v in a.summary.items() if k not in WALL} == \
        {k: v for k, v in b.summary.items() if k not in WALL}
    return records and summary


def tumble(seed: int, duration_s: float = 20.0, rpm=(20.0, -12.0, 9.0), **sections):
    """The de-tumble scenario from its own rates: the worlds' adaptive steps differ."""
    return load_scenario("detumble", duration_s=duration_s, seed=seed,
                         overrides=[f"initial.omega_body_rpm={list(rpm)}"], **sections)


def test_a_world_flies_the_same_run_alone_and_among_63_others():
    rng = np.random.default_rng(1)
    scenarios = [tumble(seed, rpm=rng.uniform(-35.0, 35.0, 3).tolist()) for seed in range(64)]
    together = fly_worlds([Simulator(s) for s in scenarios])
    for i in (0, 17, 63):  # a few, against their runs alone
        assert same_run(Simulator(scenarios[i]).run(), together[i]), i
    # The worlds were different runs (their rates and hence their steps), not one run 64 times.
    assert len({r.summary["final_rate_rad_s"] for r in together}) == 64


def test_the_batch_flies_the_same_runs_on_any_number_of_threads():
    # MuJoCo's batch steps each simulation as mj_step would, whichever thread takes it.
    rng = np.random.default_rng(2)
    scenarios = [tumble(seed, 10.0, rpm=rng.uniform(-35.0, 35.0, 3).tolist()) for seed in range(6)]
    one = fly_worlds([Simulator(s) for s in scenarios], nthread=1)
    two = fly_worlds([Simulator(s) for s in scenarios], nthread=2)
    assert all(same_run(a, b) for a, b in zip(one, two))


def test_worlds_that_end_at_different_times_each_end_as_alone():
    scenarios = [tumble(1, 3.0), tumble(2, 11.0), tumble(3, 20.0),
                 load_scenario("detumble", duration_s=800.0, seed=4,
                               overrides=["scenario.stop_on_mode=\"nominal\"", "initial.omega_body_rpm=[0.05, 0.05, 0.05]"])]
    together = fly_worlds([Simulator(s) for s in scenarios])
    assert [len(r.records["t_s"]) for r in together[:3]] == [31, 111, 201]
    assert together[3].summary["ended_by"] == "stop_on_mode"
    for scenario, result in zip(scenarios, together):
        assert same_run(Simulator(scenario).run(), result)


def test_a_world_gone_unstable_ends_alone_with_its_own_error():
    scenarios = [tumble(seed, 10.0) for seed in range(3)]
    sims = [Simulator(s) for s in scenarios]
    bad = sims[1]
    advance = bad.advance

    def poisoned():  # a non-finite rate, as a blow-up leaves it: MuJoCo warns for this world alone
        if bad._flight_state.k == 50:
            bad.physics.data.qvel[0] = np.nan
        return advance()

    bad.advance = poisoned
    together = fly_worlds(sims)
    assert together[1].summary["ended_by"] == "unstable"
    assert together[1].error.startswith("the simulation went unstable by t = 5.100 s: Nan, Inf or huge value in QVEL")
    assert len(together[1].records["t_s"]) == 51  # its records up to the stop are kept
    for i in (0, 2):
        assert together[i].error is None and same_run(Simulator(scenarios[i]).run(), together[i])


def test_a_loose_bed_flies_alone_beside_the_batch():
    loose = load_scenario("detumble", ['regolith.state="loose"', "regolith.count=20"], duration_s=1.0)
    sims = [Simulator(tumble(5, 5.0)), Simulator(loose)]
    assert batchable(sims[0]) and not batchable(sims[1])
    together = fly_worlds(sims)
    assert same_run(Simulator(loose).run(), together[1])
    assert same_run(Simulator(tumble(5, 5.0)).run(), together[0])


def _docs(out):
    """The run files' documents by index, their wall-clock figures left out."""
    docs = {}
    for path in sorted((out / "runs").glob("run_*.json")):
        doc = json.loads(path.read_text())
        docs[doc["index"]] = (doc["status"], doc["seed"], doc["inputs"],
                              {k: v for k, v in doc["summary"].items() if k not in WALL})
    return docs


SWEEP = {"sweep": {"name": "tiny-mc", "scenario": "detumble", "runs": 6, "seed": 11, "duration_s": 30.0},
         "dispersions": {"initial.omega_body_rpm": {"dist": "uniform", "low": -35.0, "high": 35.0}}}


def test_the_batch_engine_writes_the_pools_runs_and_resumes(tmp_path):
    pool, batch = tmp_path / "pool", tmp_path / "batch"
    stats_pool = run_batch(SWEEP, pool, workers=1, progress=False)
    stats_batch = run_batch(SWEEP, batch, workers=1, progress=False, engine="batch", worlds_per_task=4)
    assert stats_pool["ok"] == stats_batch["ok"] == 6 and stats_batch["engine"] == "batch"
    assert _docs(batch) == _docs(pool)
    # A batch stopped part-way: two run files gone, one cut short. --resume flies those three again.
    (batch / "runs" / "run_000001.json").unlink()
    (batch / "runs" / "run_000004.json").unlink()
    text = (batch / "runs" / "run_000002.json").read_text()
    (batch / "runs" / "run_000002.json").write_text(text[: len(text) // 2])
    again = run_batch(SWEEP, batch, workers=1, progress=False, engine="batch", resume=True, log=lambda line: None)
    assert again["n_done"] == 3 and again["n_skipped"] == 3
    assert _docs(batch) == _docs(pool)


@pytest.mark.parametrize("kwargs, message", [
    ({"engine": "warp"}, "--engine = 'warp' is not allowed"),
    ({"engine": "batch", "worlds_per_task": 0}, "--worlds-per-task = 0 is not allowed"),
    ({"worlds_per_task": 4}, "--worlds-per-task = 4 is not allowed: expected only with --engine batch"),
])
def test_bad_engine_settings_are_one_line_before_anything_is_written(tmp_path, kwargs, message):
    from aosat_mj.errors import ConfigError

    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        run_batch(SWEEP, tmp_path / "out", workers=1, progress=False, **kwargs)
    assert not (tmp_path / "out").exists()
