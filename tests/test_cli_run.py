"""``aosat-mj run`` as a user runs it: in a subprocess, files on disk, exit codes.

Bad input must end in exit code 2 and one line on stderr,
``aosat-mj: error: ...``, naming the field, before anything is written.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from aosat_mj.outputs import recording
from batch_helpers import untimed

SUMMARY_KEYS = {"scenario", "seed", "duration_s", "final_rate_rad_s", "final_wheel_speed_rpm",
                "angular_momentum_drift_rel", "wall_time_s"}


def aosat_mj(*args, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "aosat_mj", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


@pytest.fixture(scope="module")
def tumble_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    proc = aosat_mj("run", "tumble", "--duration", 20, "--out", out, "--rerun", out / "t.rrd")
    return proc, out


def test_run_writes_records_summary_and_recording(tumble_run):
    proc, out = tumble_run
    assert proc.returncode == 0, proc.stderr
    for name in ("records.parquet", "summary.json", "scenario.json", "t.rrd"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == "tumble" and summary["seed"] == 0
    assert summary["duration_s"] == pytest.approx(20.0, abs=1e-9)
    # 35 rpm on all axes is 6.35 rad/s; drag, SRP and gravity gradient (~1e-7 N m)
    # cannot change it by more than ~1e-4 in 20 s.
    assert summary["final_rate_rad_s"] == pytest.approx(35 * np.pi / 30 * np.sqrt(3), rel=0.01)
    # Over 20 s at the default step the momentum drift is ~1e-7 (external
    # torques are in the impulse); 1e-5 would catch a broken ledger.
    assert 0 <= summary["angular_momentum_drift_rel"] < 1e-5
    assert summary["wall_time_s"] > 0
    # The one summary line on stdout.
    assert proc.stdout.count("\n") == 1 and proc.stdout.startswith("tumble:")

    columns = recording.read_parquet(out / "records.parquet")
    # One row a second (recording.output_period_s), the summary from every 0.1 s step.
    assert len(columns["t_s"]) == 21
    np.testing.assert_allclose(columns["t_s"], np.arange(21.0), rtol=0, atol=1e-12)
    for name in ("q_bi_wxyz_w", "omega_bi_body_rad_s_x", "h_total_eci_nms_z", "euler321_bo_rad_y",
                 "inertia_body_kgm2_zz", "eclipse", "mode"):
        assert name in columns, name
    np.testing.assert_allclose(
        np.linalg.norm([columns[f"omega_bi_body_rad_s_{c}"][-1] for c in "xyz"]),
        summary["final_rate_rad_s"], rtol=1e-15)


def test_full_rate_writes_every_step_and_the_same_summary(tumble_run, tmp_path):
    # The summary is computed from every kept step before the outputs are thinned, so it
    # is the same at both rates, bit for bit (timing aside); every mode change is kept.
    _, out = tumble_run
    full = tmp_path / "full"
    proc = aosat_mj("run", "tumble", "--duration", 20, "--out", full, "--full-rate")
    assert proc.returncode == 0, proc.stderr
    columns = recording.read_parquet(full / "records.parquet")
    np.testing.assert_allclose(columns["t_s"], 0.1 * np.arange(201), rtol=0, atol=1e-12)
    thin = recording.read_parquet(out / "records.parquet")
    rows = np.arange(0, 201, 10)
    for name in ("q_bi_wxyz_w", "omega_bi_body_rad_s_x", "h_total_eci_nms_z"):
        np.testing.assert_array_equal(thin[name], columns[name][rows])
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, full))
    assert untimed(a) == untimed(b)


def test_run_recording_opens_with_rerun(tumble_run):
    from rerun.chunk import RrdReader

    _, out = tumble_run
    entities = {chunk.entity_path.lstrip("/")
                for chunk in RrdReader(out / "t.rrd").stream().collect().stream()}
    assert {"world/body", "world/body/bus", "world/body/b_field", "world/body/sun",
            "world/body/nadir", "timeseries/rates/omega_bi",
            "timeseries/momentum/total"} <= entities


def _bad(tmp_path, *args):
    """Run with bad input and an --out that must stay untouched; return (stderr line, out)."""
    out = tmp_path / "out"
    proc = aosat_mj("run", *args, "--out", out, "--quiet")
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("aosat-mj: error: ")
    assert proc.stdout == ""
    return lines[0], out


@pytest.mark.parametrize("args, field", [
    (["no-such-scenario"], "no-such-scenario"),
    (["tumble", "--set", "physics.timestep=0.01"], "physics.timestep"),
    (["tumble", "--set", "phyiscs.timestep_s=0.01"], "phyiscs"),
    (["tumble", "--set", "physics.timestep_s=-0.01"], "physics.timestep_s"),
    (["tumble", "--set", "physics.timestep_s=0"], "physics.timestep_s"),
    (["tumble", "--set", "physics.timestep_s=fast"], "physics.timestep_s"),
    (["tumble", "--set", "physics.control_period_s=0.015"], "physics.control_period_s"),
    (["tumble", "--set", "physics.timestep_s"], "--set"),
    (["tumble", "--set", "timestep_s=0.01"], "--set"),
    (["tumble", "--duration", "-5"], "--duration"),
], ids=["unknown-scenario", "unknown-key", "unknown-section", "negative-timestep", "zero-timestep",
        "timestep-not-a-number", "period-not-a-multiple", "set-without-equals", "set-without-dot",
        "negative-duration"])
def test_bad_input_is_one_line_naming_the_field(tmp_path, args, field):
    line, out = _bad(tmp_path, *args)
    assert field in line
    assert not out.exists()  # nothing written, not even the folder


def test_unwritable_out_is_refused(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder\n")
    proc = aosat_mj("run", "tumble", "--duration", 1, "--quiet", "--out", blocker / "sub")
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("aosat-mj: error: ") and "--out" in lines[0]
    assert blocker.read_text() == "not a folder\n"


def test_bad_rerun_name_writes_nothing(tmp_path):
    line, out = _bad(tmp_path, "tumble", "--duration", "1", "--rerun", str(tmp_path / "t.txt"))
    assert "--rerun" in line
    # All input is checked before anything is created.
    assert not out.exists()


def test_unknown_key_in_scenario_file(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[physics]\ntime_step = 0.01\n")
    line, out = _bad(tmp_path, path)
    assert "physics.time_step" in line
    assert not out.exists()


def test_malformed_scenario_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[physics\ntimestep_s = 0.01\n")
    line, out = _bad(tmp_path, path)
    assert "broken.toml" in line and "TOML" in line
    assert not out.exists()


@pytest.mark.slow
def test_the_quickstart_writes_at_most_50_mb_with_the_full_rate_summary(tmp_path):
    # The README's quickstart (3 minutes for both runs): records, summary and recording
    # in at most 50 MB (35 MB measured; 492 MB at full rate), with the same summary.
    out, full = tmp_path / "out", tmp_path / "full"
    for d, extra in ((out, ("--rerun", out / "detumble.rrd")), (full, ("--full-rate",))):
        proc = aosat_mj("run", "detumble", "--out", d, "--quiet", *extra, timeout=900)
        assert proc.returncode == 0, proc.stderr
    assert sum(p.stat().st_size for p in out.iterdir()) <= 50e6
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, full))
    assert untimed(a) == untimed(b)
    assert a["final_mode"] == "nominal" and a["detumble_time_orbits"] < 6
