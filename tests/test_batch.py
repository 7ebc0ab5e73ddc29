"""``aosat-mj batch``: sweeps, seeds, the process pool, failures, resume and bad input.

The runs are tiny (a few seconds of the 35 rpm tumble or de-tumble, 20 loose
particles): what is tested is the batch machinery, and that a batch run is
the same run as its printed ``aosat-mj run`` command, bit for bit
(STYLE.md section 9).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import uuid
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aosat_mj.batch import execution
from aosat_mj.batch import flatten_summary, load_sweep, run_batch, run_one, run_seed, toml_literal
from aosat_mj.batch.results import results_table
from aosat_mj.apps.cli import main
from aosat_mj.flight_software import build_flight_software
from aosat_mj.records import output_rows
from batch_helpers import TINY_SWEEP, one_error_line, rerun_command, same, untimed

def write_sweep(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


DETUMBLE_SWEEP = """
[sweep]
name = "tiny-detumble"
scenario = "detumble"
runs = 2
seed = 7
duration_s = 3.0

[grid]
"controller.detumble_law" = ["pd", "bdot_gyro"]

[dispersions]
"initial.omega_body_rpm" = { dist = "uniform", low = -35.0, high = 35.0 }
"magnetometer.noise_sigma_t" = { dist = "lognormal", mean = -18.0, sigma = 0.3 }
"regolith.mass_kg" = { dist = "truncnormal", mean = 0.25, sigma = 0.05, low = 0.2, high = 0.3 }
"""


@pytest.fixture(scope="module")
def detumble_batch(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("batch")
    sweep = write_sweep(tmp / "tiny.toml", DETUMBLE_SWEEP)
    out = tmp / "out"
    code = main(["batch", str(sweep), "--out", str(out), "--workers", "2", "--quiet"])
    return code, sweep, out


def test_batch_equals_the_runs_done_one_by_one(detumble_batch):
    code, sweep, out = detumble_batch
    assert code == 0
    meta = json.loads((out / "batch.json").read_text())
    assert meta["n_runs"] == 4 and meta["master_seed"] == 7 and meta["scenario"] == "detumble"
    assert meta["sweep_sha256"] == load_sweep(sweep).sha256
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [row["index"] for row in table] == [0, 1, 2, 3]
    for i, row in enumerate(table):
        doc = json.loads((out / "runs" / f"run_{i:06d}.json").read_text())
        assert doc["status"] == "ok" and doc["error"] is None, doc["error"]
        assert doc["seed"] == run_seed(7, i) == doc["summary"]["seed"]
        # Grid points in order, each with `runs` draws.
        assert doc["grid"] == {"controller.detumble_law": ["pd", "bdot_gyro"][i // 2]}
        assert all(-35 <= w <= 35 for w in doc["inputs"]["initial.omega_body_rpm"])
        assert 0.2 <= doc["inputs"]["regolith.mass_kg"] <= 0.3
        # The stored command, flown here in-process, gives the same numbers bit for bit.
        scenario, summary = rerun_command(doc["command"])
        assert scenario.initial.omega_body_rpm == tuple(doc["inputs"]["initial.omega_body_rpm"])
        assert scenario.controller.detumble_law == doc["grid"]["controller.detumble_law"]
        assert same(untimed(summary), untimed(doc["summary"]))
        # The table row is the run file.
        assert row["seed"] == doc["seed"] and row["status"] == "ok" and row["command"] == doc["command"]
        assert row["in.initial.omega_body_rpm[2]"] == doc["inputs"]["initial.omega_body_rpm"][2]
        assert row["grid.controller.detumble_law"] == doc["grid"]["controller.detumble_law"]
        assert row["out.final_rate_rad_s"] == doc["summary"]["final_rate_rad_s"]
        assert row["out.n_fail_safes"] == 0
        assert json.loads(row["out.mode_transitions_json"]) == json.loads(doc["summary"]["mode_transitions_json"])


def test_the_same_batch_again_needs_resume_and_another_batch_is_refused(detumble_batch, capsys):
    code, sweep, out = detumble_batch
    before = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    assert main(["batch", str(sweep), "--out", str(out)]) == 2
    assert "use --resume" in one_error_line(capsys)
    other = write_sweep(sweep.parent / "other.toml", DETUMBLE_SWEEP.replace("seed = 7", "seed = 8"))
    assert main(["batch", str(other), "--out", str(out), "--resume"]) == 2
    assert "holds a different batch" in one_error_line(capsys)
    # --quick is part of what a batch is.
    assert load_sweep("spin-mc", quick=True).sha256 != load_sweep("spin-mc").sha256
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == before


def test_seeds_and_draws_depend_on_the_run_index_only(tmp_path):
    sweep = {"sweep": {"scenario": "tumble", "runs": 3, "seed": 11, "duration_s": 1.0},
             "dispersions": {"initial.omega_body_rpm": {"dist": "normal", "mean": 0.0, "sigma": 10.0}}}
    three = load_sweep(sweep)
    sweep["sweep"]["runs"] = 5
    five = load_sweep(sweep)
    assert [r.command for r in three.runs] == [r.command for r in five.runs[:3]]
    assert len({r.seed for r in five.runs}) == 5
    # The documented derivation.
    ss = np.random.SeedSequence([11, 4])
    assert five.runs[4].seed == int(ss.generate_state(1)[0])
    rng = np.random.default_rng(ss.spawn(1)[0])
    assert five.runs[4].inputs["initial.omega_body_rpm"] == [float(rng.normal(0.0, 10.0)) for _ in range(3)]


def test_nested_keys_mean_the_same_as_quoted_keys():
    quoted = {"sweep": {"scenario": "tumble", "runs": 2, "duration_s": 1.0},
              "set": {"physics.integrator": "RK4"},
              "dispersions": {"initial.omega_body_rpm": {"dist": "uniform", "low": -1.0, "high": 1.0}}}
    nested = {"sweep": quoted["sweep"], "set": {"physics": {"integrator": "RK4"}},
              "dispersions": {"initial": {"omega_body_rpm": {"dist": "uniform", "low": -1.0, "high": 1.0}}}}
    a, b = load_sweep(quoted), load_sweep(nested)
    assert a.sha256 == b.sha256 and [r.command for r in a.runs] == [r.command for r in b.runs]


def test_distributions_draw_within_their_parameters():
    sweep = {
        "sweep": {"scenario": "tumble", "runs": 200, "seed": 3, "duration_s": 1.0},
        "dispersions": {
            "orbit.raan_deg": {"dist": "uniform", "low": 10.0, "high": 20.0},
            "orbit.altitude_km": {"dist": "truncnormal", "mean": 400.0, "sigma": 50.0, "low": 390.0, "high": 420.0},
            "recording.decimation": {"dist": "integers", "low": 1, "high": 3},
            "physics.integrator": {"dist": "choice", "values": ["RK4", "implicitfast"], "weights": [3, 1]},
            "initial.omega_body_rpm": {"components": [{"dist": "normal", "mean": 5.0, "sigma": 0.0}, 1.5,
                                                      {"dist": "lognormal", "mean": 0.0, "sigma": 0.5}]},
            "initial.euler321_bo_deg": {"dist": "choice", "values": [[0, 0, 0], [90, 0, 0]]},
        },
    }
    runs = load_sweep(sweep).runs
    draws = {key: [r.inputs[key] for r in runs] for key in runs[0].inputs}
    assert all(10 <= x <= 20 for x in draws["orbit.raan_deg"])
    assert all(390 <= x <= 420 for x in draws["orbit.altitude_km"])
    assert set(draws["recording.decimation"]) == {1, 2, 3}
    # Weights 3:1 over 200 draws: 0.75 within 4 binomial sigmas (0.03 each).
    assert abs(np.mean([x == "RK4" for x in draws["physics.integrator"]]) - 0.75) < 0.12
    omega = np.array(draws["initial.omega_body_rpm"])
    assert np.all(omega[:, 0] == 5.0) and np.all(omega[:, 1] == 1.5) and np.all(omega[:, 2] > 0)
    assert {tuple(v) for v in draws["initial.euler321_bo_deg"]} == {(0.0, 0.0, 0.0), (90.0, 0.0, 0.0)}
    # Each run's scenario holds what was drawn.
    assert runs[5].scenario.recording.decimation == draws["recording.decimation"][5]
    assert runs[5].scenario.orbit.raan_deg == draws["orbit.raan_deg"][5]


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.floats(allow_nan=False), st.integers(-2**63, 2**63 - 1), st.booleans(),
                 st.text(alphabet=st.characters(exclude_categories=("Cs", "Cc")), max_size=20),
                 st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=3)))
def test_override_values_round_trip_bit_for_bit(value):
    from aosat_mj.loading import apply_overrides

    back = apply_overrides({}, [f"orbit.x={toml_literal(value)}"])["orbit"]["x"]
    assert repr(back) == repr(value)


def test_a_diverging_run_is_recorded_and_the_others_finish(tmp_path, capsys):
    # Fixed 0.1 s RK4 steps: followed at 20 rpm (0.36 rad per step), not at 3000 rpm
    # (38 rad per step), which the rotation-per-step limit stops at once.
    sweep = write_sweep(tmp_path / "diverge.toml", """
[sweep]
scenario = "tumble"
runs = 2
seed = 5
duration_s = 2.0
[set]
"physics.adaptive_step" = false
"physics.timestep_s" = 0.1
[grid]
"initial.omega_body_rpm" = [[20.0, 20.0, 20.0], [3000.0, 2000.0, 1000.0]]
""")
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "2", "--save-records",
                 "--save-rrd"]) == 0
    captured = capsys.readouterr()
    assert "2 ok, 0 failed, 2 diverged" in captured.out
    assert captured.err.count("reproduce: aosat-mj run tumble") == 2
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["ok", "ok", "diverged", "diverged"]
    assert all("rotation per step diverged" in r["error"] for r in rows[2:])
    assert rows[2]["grid.initial.omega_body_rpm[0]"] == 3000.0
    # --save-records: every run's records, the diverged ones up to the divergence, a row
    # a second as `aosat-mj run` writes them (no mode or eclipse change in these 2 s).
    for r in rows:
        t_saved = pq.read_table(out / "runs" / f"run_{r['index']:06d}.parquet").column("t_s").to_numpy()
        t_kept = 0.1 * np.arange(r["out.n_records"])
        assert r["out.n_records"] > 0
        np.testing.assert_allclose(t_saved, t_kept[output_rows(t_kept, 1.0)], rtol=0, atol=1e-9)
    # --save-rrd: a Rerun recording of every run, renamed into place whole (no partial left).
    assert sorted(p.name for p in (out / "runs").glob("*.rrd")) == [f"run_{i:06d}.rrd" for i in range(4)]
    assert not list((out / "runs").glob(".*.part"))


def _identity(path: Path):
    st_ = path.stat()
    return st_.st_ino, st_.st_mtime_ns, path.read_bytes()


def test_resume_redoes_missing_and_partial_runs_only(tmp_path, capsys):
    sweep = write_sweep(tmp_path / "resume.toml", """
[sweep]
scenario = "tumble"
runs = 6
seed = 9
duration_s = 1.0
[dispersions]
"initial.omega_body_rpm" = { dist = "uniform", low = -35.0, high = 35.0 }
""")
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    runs = out / "runs"
    first = {i: json.loads((runs / f"run_{i:06d}.json").read_text()) for i in range(6)}
    # An interrupted batch: two runs never written, one half written, no table.
    (runs / "run_000001.json").unlink()
    (runs / "run_000004.json").unlink()
    text = (runs / "run_000002.json").read_text()
    (runs / "run_000002.json").write_text(text[: len(text) // 2])
    (out / "results.parquet").unlink()
    intact = {i: _identity(runs / f"run_{i:06d}.json") for i in (0, 3, 5)}

    assert main(["batch", str(sweep), "--out", str(out), "--workers", "2", "--resume"]) == 0
    assert "6 runs (6 ok, 0 failed, 0 diverged, 3 done before); 3 flown" in capsys.readouterr().out
    assert {i: _identity(runs / f"run_{i:06d}.json") for i in (0, 3, 5)} == intact  # not redone
    for i in (1, 2, 4):
        again = json.loads((runs / f"run_{i:06d}.json").read_text())
        assert again["command"] == first[i]["command"]
        assert same(untimed(again["summary"]), untimed(first[i]["summary"]))
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(6))
    assert sorted(p.name for p in runs.iterdir()) == [f"run_{i:06d}.json" for i in range(6)]


def _marker(spec) -> Path:
    return Path(tempfile.gettempdir()) / f"aosat-mj-test-crash-{spec.seed}"


def _crash_run_1_once(spec):
    """Kills its worker process the first time it flies run 1."""
    if spec.index == 1 and not _marker(spec).exists():
        _marker(spec).touch()
        os._exit(1)
    return run_one(spec)


def _crash_run_3_always(spec):
    """Kills its worker process whenever it flies run 3."""
    if spec.index == 3:
        os._exit(1)
    return run_one(spec)


@pytest.mark.parametrize("runner, statuses", [
    # The pool breaks; the runs in flight are redone one at a time and all fly.
    (_crash_run_1_once, ["ok"] * 5),
    # A run that kills its worker even alone is recorded as failed; no other run is lost.
    (_crash_run_3_always, ["ok", "ok", "ok", "failed", "ok"]),
])
def test_a_dead_worker_loses_no_run(tmp_path, runner, statuses):
    seed = uuid.uuid4().int % 2**31  # markers unique to this test run
    sweep = {"sweep": {"scenario": "tumble", "runs": 5, "seed": seed, "duration_s": 0.5}}
    try:
        stats = run_batch(sweep, tmp_path / "out", workers=2, progress=False, runner=runner,
                          log=lambda line: None)
        if runner is _crash_run_1_once:
            assert _marker(load_sweep(sweep).runs[1]).exists()  # it did crash once
    finally:
        for spec in load_sweep(sweep).runs:
            _marker(spec).unlink(missing_ok=True)
    assert stats["n_done"] == 5
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert [r["status"] for r in rows] == statuses
    assert all("worker process running it died" in r["error"] for r in rows if r["status"] == "failed")


BASE = TINY_SWEEP


@pytest.mark.parametrize("text, message", [
    (BASE + '[dispersions]\n"initial.omega_rpm" = { dist = "uniform", low = 0.0, high = 1.0 }\n',
     "unknown key initial.omega_rpm"),
    (BASE + '[dispersions]\n"nosuch.rate" = { dist = "uniform", low = 0.0, high = 1.0 }\n',
     "unknown section [nosuch]"),
    (BASE + '[dispersions.initial.omega_rpm]\ndist = "normal"\nmean = 0.0\nsigma = 1.0\n',
     "unknown key initial.omega_rpm"),
    (BASE + '[grid]\n"physics.step_s" = [0.01]\n', "unknown key physics.step_s"),
    (BASE + '[set]\n"gyro.nosie" = 0.0\n', "unknown key gyro.nosie"),
    (BASE + '[set]\n"scenario.seed" = 3\n', "the batch sets each run's seed"),
    (BASE + '[set]\n"orbit.raan_deg" = 1.0\n[grid]\n"orbit.raan_deg" = [1.0]\n', "also in another table"),
    (BASE + '[dispersions]\n"orbit.raan_deg" = { dist = "normal", mean = 0.0, sigma = -1.0 }\n',
     "dispersions.orbit.raan_deg.sigma = -1.0 is not allowed"),
    (BASE + '[dispersions]\n"orbit.raan_deg" = { dist = "uniform", low = 2.0, high = 1.0 }\n',
     "dispersions.orbit.raan_deg.low = 2.0 is not allowed"),
    (BASE + '[dispersions]\n"orbit.raan_deg" = { dist = "uniform", low = 2.0 }\n',
     "dispersions.orbit.raan_deg.high is missing"),
    (BASE + '[dispersions]\n"orbit.raan_deg" = { dist = "normal", mean = 0.0, sigma = 1.0, sd = 2.0 }\n',
     "unknown parameter dispersions.orbit.raan_deg.sd"),
    (BASE + '[dispersions]\n"orbit.raan_deg" = { dist = "gamma", k = 1.0 }\n', "dispersions.orbit.raan_deg.dist"),
    (BASE + '[dispersions]\n"physics.integrator" = { dist = "choice", values = [] }\n', "a non-empty list"),
    (BASE + '[dispersions]\n"physics.integrator" = { dist = "uniform", low = 0.0, high = 1.0 }\n',
     "not allowed for a string field"),
    (BASE + '[dispersions]\n"regolith.count" = { dist = "normal", mean = 20.0, sigma = 1.0 }\n',
     "not allowed for an integer field"),
    (BASE + '[dispersions]\n"initial.omega_body_rpm" = { components = [1.0, 2.0] }\n', "a list of 3"),
    (BASE.replace("runs = 2", "runs = 0"), "sweep.runs = 0 is not allowed"),
    (BASE + "[sweep.extra]\n", "unknown key sweep.extra"),
    (BASE + "[quick]\nruns = 1\nrnus = 2\n", "unknown key quick.rnus"),
    (BASE + '[quick.set]\n"regolith.cuont" = 20\n', "unknown key regolith.cuont in [quick.set]"),
    (BASE + "[sweeps]\n", "unknown table [sweeps]"),
    (BASE + "[set\n", "is not valid TOML"),
    (BASE.replace('"tumble"', '"tumbel"'), "scenario = 'tumbel' is not allowed"),
    # A drawn value that no scenario allows names the run and the key.
    (BASE + '[dispersions]\n"regolith.mass_kg" = { dist = "normal", mean = 0.0, sigma = 1.0 }\n',
     "is not a valid scenario: regolith.mass_kg = "),
])
def test_bad_sweeps_are_one_line_errors_before_anything_is_written(tmp_path, capsys, text, message):
    sweep = write_sweep(tmp_path / "bad.toml", text)
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out)]) == 2
    assert message in one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("args, message", [
    (["--quick"], "has no [quick] table"),
    (["--workers", "0"], "argument --workers: '0' is not allowed"),
    (["--scheduler", "tcp://127.0.0.1:1"], "expected --executor dask"),
])
def test_bad_options_are_one_line_errors(tmp_path, capsys, args, message):
    sweep = write_sweep(tmp_path / "ok.toml", BASE)
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), *args]) == 2
    assert message in one_error_line(capsys)
    assert not out.exists()


def test_shipped_sweeps_resolve_in_full_and_quick():
    for name, n_full in (("detumble-mc", 200), ("spin-mc", 100)):
        assert len(load_sweep(name).runs) == n_full
        quick = load_sweep(name, quick=True)
        assert len(quick.runs) == 4 and quick.resolved["quick"]
    spin = load_sweep("spin-mc", quick=True).runs[0].scenario
    assert spin.regolith.count == 20
    # The mode manager's spin target is the spin law's (aosat_mj.flight_software).
    assert build_flight_software(spin).manager.spin_rate_rpm == spin.spin.spin_rate_rpm != 1.0


def test_mission_and_sensor_trade_fly_each_design_they_name():
    # The mission: 40 runs on each of the paper's suite and the recommended design, every run's
    # scenario built (a design's values under the run's own) and all six phases in one run.
    mission = load_sweep("mission")
    designs = [r.scenario.scenario.design for r in mission.runs]
    assert designs == ["paper"] * 40 + ["recommended"] * 40
    recommended = mission.runs[40].scenario
    assert recommended.star_tracker.enabled and recommended.star_tracker_2.enabled
    assert recommended.star_tracker_3.enabled and recommended.star_tracker.boresight_body == (0.0, 0.0, -1.0)
    assert recommended.estimator.gyro_scale_factor_sigma > 0.0
    assert not mission.runs[0].scenario.star_tracker.enabled
    assert [e.action for e in recommended.events] == ["release", "mode", "mode"]
    trade = load_sweep("sensor-trade")
    assert len(trade.runs) == 40 * len(trade.resolved["grid"]["scenario.design"])
    assert len(load_sweep("mission", quick=True).runs) == 2


def test_runs_are_flown_round_robin_over_the_grid_points(tmp_path, monkeypatch):
    # A batch stopped part-way has given each grid point its share; each run is still its index's.
    order = []

    class Stop(Exception):
        pass

    def record(todo, *args, **kwargs):
        order.extend(spec.index for spec in todo)
        raise Stop

    monkeypatch.setattr(execution, "_execute", record)
    sweep = {"sweep": {"scenario": "tumble", "runs": 3, "seed": 1, "duration_s": 1.0},
             "grid": {"orbit.raan_deg": [0.0, 90.0]}}
    with pytest.raises(Stop):
        run_batch(sweep, tmp_path / "out", workers=1, progress=False)
    assert order == [0, 3, 1, 4, 2, 5]


def test_spin_mc_quick_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "spin"
    assert main(["batch", "spin-mc", "--quick", "--out", str(out), "--workers", "2"]) == 0
    assert "4 runs (4 ok, 0 failed, 0 diverged)" in capsys.readouterr().out
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert all(r["out.release.n_particles"] == 20 for r in rows)
    assert all(1.0 <= r["in.spin.spin_rate_rpm"] <= 4.0 for r in rows)


def test_flatten_summary_keeps_scalars_and_counts_fail_safes():
    summary = {"a": 1.5, "b": None, "mode": "spin", "release": {"t_s": 10.0, "n": 3},
               "mode_transitions": [{"t_s": 1.0, "from": "nominal", "to": "spin", "reason": "commanded"},
                                    {"t_s": 2.0, "from": "spin", "to": "despin",
                                     "reason": "fail-safe: coning 12 deg"},
                                    {"t_s": 3.0, "from": "despin", "to": "nominal", "reason": "rate below"},
                                    {"t_s": 4.0, "from": "nominal", "to": "safe",
                                     "reason": "attitude determination diverged"}],
               "v": np.float64(2.0)}
    flat = flatten_summary(summary)
    assert flat["release.t_s"] == 10.0 and flat["release.n"] == 3 and flat["v"] == 2.0
    assert json.loads(flat["mode_transitions_json"])[1]["reason"].startswith("fail-safe")
    # The coning trip and the divergence are fail-safes; the commanded spin and the hand-over not.
    assert flat["n_fail_safes"] == 2 and flat["b"] is None and not math.isnan(flat["a"])


def test_the_results_table_counts_the_fail_safes_again_from_the_transitions():
    # A run file written when only reasons starting "fail-safe" were counted reads as a new one.
    transitions = [{"t_s": 4.0, "from": "spin", "to": "safe", "reason": "attitude determination diverged"}]
    doc = {"index": 0, "seed": 1, "status": "ok", "error": None, "wall_s": 1.0, "command": "c",
           "summary": {"n_fail_safes": 0, "mode_transitions_json": json.dumps(transitions)}}
    assert results_table([doc]).column("out.n_fail_safes").to_pylist() == [1]
