"""``aosat-mj report``: statistics of a batch, on hand-built batch folders (no simulation)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from aosat_mj import report as rp
from aosat_mj.errors import ConfigError

Z = 1.959963984540054  # two-sided 95 % normal quantile


def write_batch(directory, rows, n_runs=None, parquet=True):
    """A batch folder as the batch runner writes it: batch.json and results.parquet."""
    directory.mkdir(parents=True, exist_ok=True)
    meta = {"sweep": {"base": "detumble"}, "sweep_sha256": "ab" * 32, "n_runs": n_runs or len(rows),
            "master_seed": 7, "scenario": "detumble", "created_utc": "2025-01-01T00:00:00Z",
            "aosat_mj_version": "0.1.0"}
    (directory / "batch.json").write_text(json.dumps(meta))
    if parquet:
        pq.write_table(pa.Table.from_pylist(rows), directory / "results.parquet")
    return directory


def row(index, status="ok", **out):
    """One results row; ``out`` keys become ``out.*`` columns, ``in_*``/``grid_*`` keys inputs."""
    r = {"index": index, "seed": 1000 + index, "status": status,
         "error": None if status == "ok" else "SimulationError: NaN in qvel at t = 3 s",
         "wall_s": 1.5, "command": f"aosat-mj run detumble --seed {1000 + index}"}
    for key, value in out.items():
        if key.startswith("in_"):
            r["in." + key[3:].replace("__", ".")] = value
        elif key.startswith("grid_"):
            r["grid." + key[5:].replace("__", ".")] = value
        else:
            r["out." + key] = value
    return r


# Hand-built rows for the requirement logic. Values chosen at and around each limit.
METRICS = ("detumble_time_orbits", "time_in_cone_5deg_orbits", "spin_rate_rpm",
           "spin_settle_time_s", "despin_settle_time_s", "n_fail_safes")
HAND_ROWS = [
    # index 0: meets everything.
    row(0, detumble_time_orbits=5.0, time_in_cone_5deg_orbits=0.5, spin_rate_rpm=1.01,
        spin_settle_time_s=30.0, despin_settle_time_s=40.0, n_fail_safes=0, in_spin__spin_rate_rpm=1.0),
    # index 1: 6 orbits exactly (meets R3); never in the cone; 3 % off 1 rpm; settles in 61 s; a fail-safe.
    row(1, detumble_time_orbits=6.0, time_in_cone_5deg_orbits=None, spin_rate_rpm=1.03,
        spin_settle_time_s=61.0, despin_settle_time_s=10.0, n_fail_safes=1, in_spin__spin_rate_rpm=1.0),
    # index 2: never de-tumbles, never spins (nulls fail).
    row(2, detumble_time_orbits=None, time_in_cone_5deg_orbits=1.0, spin_rate_rpm=None,
        spin_settle_time_s=None, despin_settle_time_s=10.0, n_fail_safes=0, in_spin__spin_rate_rpm=1.0),
    # index 3: diverged; its metrics are null and it meets nothing.
    row(3, status="diverged", **dict.fromkeys(METRICS), in_spin__spin_rate_rpm=1.0),
    # index 4: 7 orbits; 2.03 rpm against a 2 rpm target (1.5 %: meets R5); de-spin 70 s.
    row(4, detumble_time_orbits=7.0, time_in_cone_5deg_orbits=2.0, spin_rate_rpm=2.03,
        spin_settle_time_s=10.0, despin_settle_time_s=70.0, n_fail_safes=0, in_spin__spin_rate_rpm=2.0),
    # index 5: failed (bad config in the worker), metrics null.
    row(5, status="failed", **dict.fromkeys(METRICS), in_spin__spin_rate_rpm=1.0),
]
EXPECTED_MET = {  # index:  0      1      2      3      4      5
    "R3":    [True,  True,  False, False, False, False],
    "R4":    [True,  False, True,  False, True,  False],
    "R5":    [True,  False, False, False, True,  False],
    "R6":    [True,  False, False, False, False, False],
    "R1-R6": [True,  False, False, False, False, False],  # R3 to R6 met in the same run
    "no-fs": [True,  False, True,  False, True,  False],
    "ran":   [True,  True,  True,  False, True,  False],
}


@pytest.fixture
def hand_batch(tmp_path):
    # Shuffled on disk: the report orders runs by index.
    return write_batch(tmp_path / "b", [HAND_ROWS[i] for i in (4, 0, 3, 1, 5, 2)])


# --------------------------------------------------------------------------
# Wilson score interval
# --------------------------------------------------------------------------


@pytest.mark.parametrize("k, n, low, high", [
    # Newcombe (1998), "Two-sided confidence intervals for the single proportion: comparison
    # of seven methods", Statist. Med. 17, 857-872: the worked examples, score method without
    # continuity correction (method 3), to the 4 decimals printed there. Recomputed here from
    # the formula: 81/263 -> 0.255289, 0.366210; 15/148 -> 0.062386, 0.160487;
    # 0/20 -> 0, 0.161125; 1/29 -> 0.006113, 0.171755.
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0000, 0.1611),
    (1, 29, 0.0061, 0.1718),
])
def test_wilson_interval_matches_published_examples(k, n, low, high):
    lo, hi = rp.wilson_interval(k, n)
    # Half a unit in the 4th decimal: the published values are rounded to 4 decimals.
    assert lo == pytest.approx(low, abs=5e-5)
    assert hi == pytest.approx(high, abs=5e-5)


def test_wilson_interval_edge_cases():
    for n in (1, 10, 1000):
        # 0 of n: [0, z^2 / (n + z^2)]; n of n: its mirror image [n / (n + z^2), 1].
        assert rp.wilson_interval(0, n) == (0.0, pytest.approx(Z**2 / (n + Z**2), rel=1e-12))
        assert rp.wilson_interval(n, n) == (pytest.approx(n / (n + Z**2), rel=1e-12), 1.0)
    # Symmetry: k of n mirrors n - k of n.
    lo, hi = rp.wilson_interval(3, 17)
    lo2, hi2 = rp.wilson_interval(14, 17)
    assert (lo, hi) == (pytest.approx(1 - hi2, abs=1e-15), pytest.approx(1 - lo2, abs=1e-15))
    assert rp.wilson_interval(0, 0) == (0.0, 1.0)  # nothing known
    for bad in ((-1, 5), (6, 5)):
        with pytest.raises(ValueError, match="successes"):
            rp.wilson_interval(*bad)
    with pytest.raises(ValueError, match="confidence"):
        rp.wilson_interval(1, 2, confidence=1.0)


# --------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------


def test_metric_stats_match_numpy():
    rng = np.random.default_rng(3)
    values = rng.lognormal(size=101)
    values[[4, 50, 77]] = np.nan  # three runs that never got there
    s = rp.metric_stats(values)
    finite = values[np.isfinite(values)]
    assert (s["count"], s["never"]) == (101, 3)
    # numpy's default method is "linear"; the report must be that, exactly.
    assert [s["p5"], s["p50"], s["p95"]] == np.percentile(finite, [5, 50, 95]).tolist()
    assert (s["min"], s["max"], s["mean"]) == (finite.min(), finite.max(), np.mean(finite))
    # No values (no ok run, or never in any): None, and no numpy warning (warnings are errors).
    for empty in (np.array([]), np.full(4, np.nan)):
        s = rp.metric_stats(empty)
        assert s["never"] == len(empty) and s["p50"] is None and s["mean"] is None


def test_report_metrics_over_ok_runs_only(tmp_path):
    rng = np.random.default_rng(0)
    times = rng.uniform(1, 9, size=40)
    rows = [row(i, detumble_time_orbits=None if i % 10 == 3 else float(t), max_wheel_speed_rpm=float(t * 100),
                n_fail_safes=int(i % 2), final_mode="nominal", adaptive_step=False)
            for i, t in enumerate(times)]
    rows[7] = row(7, status="failed", detumble_time_orbits=1e9, max_wheel_speed_rpm=None,
                  n_fail_safes=None, final_mode=None, adaptive_step=None)
    report = rp.build_report(rp.load_batch(write_batch(tmp_path / "b", rows)))
    ok = np.array([i != 7 for i in range(40)])
    t = np.where([i % 10 == 3 for i in range(40)], np.nan, times)[ok]
    m = report["metrics"]["out.detumble_time_orbits"]
    assert (m["count"], m["never"]) == (39, 4)
    assert m["p95"] == np.percentile(t[np.isfinite(t)], 95)  # the failed run's 1e9 is left out
    assert m["max"] < 9
    assert report["metrics"]["out.n_fail_safes"]["mean"] == pytest.approx(19 / 39)
    # Strings and booleans are not metrics.
    assert "out.final_mode" not in report["metrics"] and "out.adaptive_step" not in report["metrics"]


# --------------------------------------------------------------------------
# Requirements
# --------------------------------------------------------------------------


def test_requirement_logic_on_hand_built_rows(hand_batch):
    batch = rp.load_batch(hand_batch)
    assert batch.columns["index"] == [0, 1, 2, 3, 4, 5]
    reqs = {r.id: r for r in rp.requirements(batch)}
    assert list(reqs) == list(EXPECTED_MET)
    for rid, expected in EXPECTED_MET.items():
        assert reqs[rid].met.tolist() == expected, rid
    assert reqs["R1-R6"].note == "R1, R2 not assessed: the joint row is over R3, R4, R5, R6"

    report = rp.build_report(batch)
    by_id = {r["id"]: r for r in report["requirements"]}
    # Over all 6 runs, the failed and diverged ones included.
    assert by_id["R3"]["met"] == 2 and by_id["R3"]["n"] == 6
    assert by_id["R3"]["probability"] == pytest.approx(2 / 6)
    assert by_id["R3"]["ci95"] == list(rp.wilson_interval(2, 6))
    assert by_id["ran"]["met"] == 4
    assert report["n_failed"] == 2
    assert [f["index"] for f in report["failed_runs"]] == [3, 5]
    assert report["failed_runs"][0]["error"].startswith("SimulationError")
    assert report["status_counts"] == {"ok": 4, "diverged": 1, "failed": 1}


def test_spin_target_defaults_to_one_rpm(tmp_path):
    rows = [row(0, spin_rate_rpm=1.019), row(1, spin_rate_rpm=0.979), row(2, spin_rate_rpm=2.0)]
    reqs = {r.id: r for r in rp.requirements(rp.load_batch(write_batch(tmp_path / "b", rows)))}
    assert reqs["R5"].met.tolist() == [True, False, False]
    assert "1 rpm" in reqs["R5"].rule
    # Only the columns present define requirements.
    assert set(reqs) == {"R5", "ran"}


def test_metric_null_in_every_ok_run_is_not_assessed(tmp_path):
    # A spin batch: no de-tumble phase and no de-spin phase, so those metrics are null everywhere.
    rows = [row(i, detumble_time_orbits=None, spin_rate_rpm=1.0, spin_settle_time_s=20.0 + 30 * i,
                despin_settle_time_s=None) for i in range(3)]
    rows.append(row(3, status="failed", detumble_time_orbits=None, spin_rate_rpm=None,
                    spin_settle_time_s=None, despin_settle_time_s=None))
    report = rp.build_report(rp.load_batch(write_batch(tmp_path / "b", rows)))
    by_id = {r["id"]: r for r in report["requirements"]}
    assert by_id["R3"]["met"] is None and by_id["R3"]["probability"] is None
    assert "no such phase" in by_id["R3"]["note"]
    # R6 keeps its spin-up part (20, 50 s meet it; 80 s does not) and says what it dropped.
    assert by_id["R6"]["met"] == 2 and "despin_settle_time_s" in by_id["R6"]["note"]
    assert by_id["R5"]["met"] == 3
    assert "R3" not in report["worst_cases"]
    assert "not assessed" in rp.render_markdown(report)


def test_zero_ok_runs_still_reports(tmp_path, capsys):
    rows = [row(i, status="failed", detumble_time_orbits=None, n_fail_safes=None) for i in range(5)]
    assert rp.report_command(str(write_batch(tmp_path / "b", rows))) == 0
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    for r in report["requirements"]:
        assert (r["met"], r["n"], r["probability"]) == (0, 5, 0.0), r["id"]
        assert r["ci95"] == [0.0, pytest.approx(Z**2 / (5 + Z**2))]
    assert report["metrics"]["out.detumble_time_orbits"]["count"] == 0
    assert "Failed runs (5)" in capsys.readouterr().out


def test_probabilities_per_grid_point(tmp_path):
    rows = [row(i, grid_gain=g, detumble_time_orbits=t)
            for i, (g, t) in enumerate([(1.0, 5.0), (2.0, 7.0), (1.0, 5.5), (2.0, 3.0), (1.0, None)])]
    report = rp.build_report(rp.load_batch(write_batch(tmp_path / "b", rows)))
    assert report["grid_axes"] == ["grid.gain"]
    points = {g["grid"]["grid.gain"]: g for g in report["by_grid_point"]}
    assert points[1.0]["n"] == 3 and points[1.0]["requirements"]["R3"]["met"] == 2
    assert points[2.0]["n"] == 2 and points[2.0]["requirements"]["R3"]["met"] == 1
    assert points[2.0]["requirements"]["R3"]["ci95"] == list(rp.wilson_interval(1, 2))
    # The median of what ranks R3, over each point's finite values: (5.0, 5.5) and (7.0, 3.0).
    assert points[1.0]["medians"]["out.detumble_time_orbits"] == 5.25
    assert points[2.0]["medians"]["out.detumble_time_orbits"] == 5.0
    text = rp.render_markdown(report)
    assert "By grid point" in text and "Medians over each point's ok runs" in text


# --------------------------------------------------------------------------
# Worst cases
# --------------------------------------------------------------------------


def test_worst_cases_pick_the_right_rows_and_carry_the_command(hand_batch):
    worst = rp.build_report(rp.load_batch(hand_batch))["worst_cases"]
    r3 = worst["R3"][0]["runs"]
    # Never de-tumbled first, then the largest times; the failed runs are not ranked.
    assert [w["index"] for w in r3] == [2, 4, 1]
    assert [w["value"] for w in r3] == [None, 7.0, 6.0]
    assert [w["meets"] for w in r3] == [False, False, True]
    assert r3[1]["command"] == "aosat-mj run detumble --seed 1004" and r3[1]["seed"] == 1004
    # R5 ranks by the relative error against each run's own target: 3 % (index 1) before 1.5 % (index 4).
    assert [w["index"] for w in worst["R5"][0]["runs"]] == [2, 1, 4]
    assert worst["R5"][0]["runs"][1]["ranked_by"] == pytest.approx(0.03)
    assert [w["column"] for w in worst["R6"]] == ["out.spin_settle_time_s", "out.despin_settle_time_s"]
    assert [w["index"] for w in worst["R6"][1]["runs"]] == [4, 0, 1]  # 70 s, 40 s, 10 s (tie by index)
    assert [w["index"] for w in worst["no-fs"][0]["runs"]][0] == 1


# --------------------------------------------------------------------------
# The command: files, stdout, bad input
# --------------------------------------------------------------------------


def test_written_files_match_stdout(hand_batch, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # the text report needs no matplotlib
    assert rp.report_command(str(hand_batch)) == 0
    out = capsys.readouterr().out
    md = (hand_batch / "report.md").read_text()
    assert out == md
    report = json.loads((hand_batch / "report.json").read_text())
    assert report["n_rows"] == 6 and report["figures"] == []
    assert "matplotlib is not installed" in md
    for r in report["requirements"]:
        if r["met"] is not None:
            lo, hi = r["ci95"]
            assert f"{r['probability']:.3f} [{lo:.3f}, {hi:.3f}]" in out, r["id"]
    assert "`aosat-mj run detumble --seed 1002`" in out  # a worst case's reproduce command
    assert "method='linear'" in out
    assert not list(hand_batch.glob("*.part")) and not list(hand_batch.glob(".*"))  # temp files renamed


def test_quiet_and_out_folder(hand_batch, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert rp.report_command(str(hand_batch), out=str(tmp_path / "rep"), quiet=True) == 0
    assert capsys.readouterr().out == ""
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "report.json").is_file()
    assert not (hand_batch / "report.md").exists()


def test_incomplete_batch_is_flagged(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    d = write_batch(tmp_path / "b", HAND_ROWS[:3], n_runs=10)
    assert "3 of 10 planned runs" in rp.render_markdown(rp.build_report(rp.load_batch(d)))


def _bad_dirs(tmp_path):
    (tmp_path / "empty").mkdir()
    corrupt = write_batch(tmp_path / "corrupt", [], parquet=False)
    (corrupt / "results.parquet").write_bytes(b"PAR1 this is not parquet")
    nostatus = write_batch(tmp_path / "nostatus", [], parquet=False)
    pq.write_table(pa.table({"index": [0], "seed": [1]}), nostatus / "results.parquet")
    badmeta = tmp_path / "badmeta"
    badmeta.mkdir()
    (badmeta / "batch.json").write_text("{not json")
    notrun = write_batch(tmp_path / "notrun", [], parquet=False)
    # A run file damaged after it was written (every write is atomic): named, not skipped.
    badrun = write_batch(tmp_path / "badrun", [], parquet=False)
    (badrun / "runs").mkdir()
    (badrun / "runs" / "run_000000.json").write_text('{"index": 0, "status": "ok", "summ')
    return {"missing": (tmp_path / "nope", "is not a folder"),
            "no batch.json": (tmp_path / "empty", "no batch.json"),
            "corrupt parquet": (corrupt, "cannot be read as Parquet"),
            "no status column": (nostatus, "no 'status' column"),
            "bad batch.json": (badmeta, "batch.json"),
            "no results": (notrun, "no results.parquet and no runs/run_*.json"),
            "corrupt run file": (badrun, "run_000000.json' cannot be read")}


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    for case, (directory, message) in _bad_dirs(tmp_path).items():
        assert rp.report_command(str(directory)) == 2, case
        captured = capsys.readouterr()
        assert captured.out == "", case
        lines = captured.err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("aosat-mj: error: report: "), (case, captured.err)
        assert message in lines[0] and str(directory) in lines[0], (case, lines[0])
        assert "Traceback" not in captured.err


def test_rebuilds_the_table_from_run_files(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    d = write_batch(tmp_path / "b", [], parquet=False)
    (d / "runs").mkdir()
    for i, t in enumerate([4.0, None]):
        doc = {"index": i, "seed": 50 + i, "grid": {}, "status": "ok", "error": None, "wall_s": 2.0,
               "inputs": {"initial": {"omega_body_rpm": [35.0, -35.0 + i, 35.0]}},
               "command": f"aosat-mj run detumble --seed {50 + i}",
               "summary": {"detumble_time_orbits": t, "final_mode": "nominal",
                           "mode_transitions": [{"t_s": 1.0, "to": "nominal"}]}}
        (d / "runs" / f"run_{i:04d}.json").write_text(json.dumps(doc))
    batch = rp.load_batch(d)
    assert "results.parquet is missing" in batch.source
    assert batch.columns["in.initial.omega_body_rpm[1]"] == [-35.0, -34.0]
    assert "out.mode_transitions" not in batch.columns
    assert rp.report_command(str(d)) == 0
    report = json.loads((d / "report.json").read_text())
    assert report["requirements"][0]["id"] == "R3" and report["requirements"][0]["met"] == 1
    assert "rebuilt in memory" in capsys.readouterr().out
    assert not (d / "results.parquet").exists()  # the batch runner's file; never written here


def test_cli_report_command(hand_batch, capsys, monkeypatch):
    """``aosat-mj report DIR --quiet`` writes the files and prints nothing; a usage error is exit 2."""
    from aosat_mj.apps.cli import main

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["report", str(hand_batch), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert (hand_batch / "report.md").is_file() and (hand_batch / "report.json").is_file()
    assert main(["report"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("aosat-mj: error: ")


# --------------------------------------------------------------------------
# Figures (optional)
# --------------------------------------------------------------------------


def test_figures_with_one_dispersed_input(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    rng = np.random.default_rng(1)
    rows = []
    for i in range(30):
        omega = rng.uniform(-35, 35, size=3)
        rows.append(row(i, detumble_time_orbits=float(np.linalg.norm(omega) / 10),
                        max_wheel_speed_rpm=3000.0, spin_rate_rpm=None))
        rows[-1].update({f"in.initial.omega_body_rpm[{k}]": float(omega[k]) for k in range(3)})
        rows[-1]["in.physics.timestep_s"] = 0.01  # not dispersed
    d = write_batch(tmp_path / "b", rows)
    assert rp.report_command(str(d), quiet=True) == 0
    report = json.loads((d / "report.json").read_text())
    expected = {"report_hist_detumble_time_orbits.png", "report_hist_max_wheel_speed_rpm.png",
                "report_detumble_time_orbits_vs_initial_omega_body_rpm.png",
                "report_max_wheel_speed_rpm_vs_initial_omega_body_rpm.png"}
    assert set(report["figures"]) == expected  # spin_rate_rpm is null everywhere: no figure
    for name in expected:
        assert (d / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "![report_hist_detumble_time_orbits](report_hist_detumble_time_orbits.png)" in \
        (d / "report.md").read_text()


def test_spin_target_and_figure_from_a_grid_axis(tmp_path):
    pytest.importorskip("matplotlib")
    # The grid sweeps the spin target; no in.* copy of it. 1 % off each target meets R5.
    rows = [row(i, grid_spin__spin_rate_rpm=r, spin_rate_rpm=r * 1.01)
            for i, r in enumerate([1.0, 2.0, 3.0, 1.0, 2.0, 3.0])]
    d = write_batch(tmp_path / "b", rows)
    assert rp.report_command(str(d), quiet=True) == 0
    report = json.loads((d / "report.json").read_text())
    r5 = next(r for r in report["requirements"] if r["id"] == "R5")
    assert r5["met"] == 6 and "grid.spin.spin_rate_rpm" in r5["rule"]
    assert "report_spin_rate_rpm_vs_spin_spin_rate_rpm.png" in report["figures"]


def test_a_phase_the_scenario_flies_is_assessed_even_when_every_run_fails(tmp_path):
    # batch.json's base scenario starts in de-tumble: a null de-tumble time is a run
    # that never de-tumbled, a fail, so R3 reads 0 of 3, not "not assessed". It has no
    # spin command: R5 and R6 are not assessed.
    rows = [row(i, detumble_time_orbits=None, spin_rate_rpm=None, spin_settle_time_s=None,
                despin_settle_time_s=None) for i in range(3)]
    directory = write_batch(tmp_path / "b", rows)
    meta = json.loads((directory / "batch.json").read_text())
    meta["sweep"]["base_scenario"] = {"initial": {"mode": "detumble"}}
    (directory / "batch.json").write_text(json.dumps(meta))
    by_id = {r["id"]: r for r in rp.build_report(rp.load_batch(directory))["requirements"]}
    assert (by_id["R3"]["met"], by_id["R3"]["n"], by_id["R3"]["probability"]) == (0, 3, 0.0)
    assert by_id["R5"]["met"] is None and by_id["R6"]["met"] is None


def test_batch_then_report_from_the_command_line(tmp_path, capsys):
    # The whole path a user takes: a shipped sweep in quick mode, then its report.
    from aosat_mj.apps.cli import main

    out = tmp_path / "mc"
    assert main(["batch", "detumble-mc", "--out", str(out), "--quick", "--workers", "2", "--quiet"]) == 0
    assert main(["report", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    by_id = {r["id"]: r for r in report["requirements"]}
    # 600 s quick runs never de-tumble from up to 35 rpm: R3 is flown and failed, 0 of 4.
    assert (by_id["R3"]["met"], by_id["R3"]["n"]) == (0, 4)
    assert by_id["ran"]["met"] == 4
    assert (out / "report.md").read_text().startswith("# Batch report")
    assert capsys.readouterr().out == ""
