"""Every script in scripts/ runs, with tiny settings."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd, check=True)


def test_bench_prints_json():
    report = json.loads(run(str(SCRIPTS / "bench.py"), "--orbits", "0.002", "--particles", "20",
                            "--settle", "1", "--loose-s", "2", "--engine-worlds", "2", "--engine-s", "2",
                            "--engine-repeats", "1").stdout)
    t = report["tumble"]
    assert t["physics_steps"] == t["control_steps"] * 10
    assert t["a_simulator_wall_s"] > 0 and t["b_bare_mj_step_wall_s"] > 0
    (loose,) = report["loose_hold_1rpm"]
    # The settled-bed hold and its bare floor take the same physics steps on the same model.
    assert loose["particles"] == 20 and loose["physics_steps"] == round(2.0 / loose["contacts_timestep_s"])
    assert loose["final_mode"] == "spin" and loose["c_simulator_wall_s"] > 0 < loose["d_bare_mj_step_wall_s"]
    # The physics stage is timed inside the timed run: a part of it.
    assert 0 < loose["c_physics_wall_s"] < loose["c_simulator_wall_s"]
    assert loose["ratio_c_over_own_physics"] > 1
    engines = report["engines"]  # (f): the same worlds on both engines, and the batch's split
    assert engines["repeats"][0]["pool_world_s_per_s"] > 0 < engines["repeats"][0]["batch_world_s_per_s"]
    assert engines["in_one_process"]["world_control_steps"] == 2 * 20
    assert engines["in_one_process"]["physics_us_per_world_step"] > 0


def test_profile_step_times_every_stage_and_changes_nothing():
    report = json.loads(run(str(SCRIPTS / "profile_step.py"), "--duration", "2").stdout)
    stages = report["us_per_control_step"]
    assert {"physics_step", "flight_software", "sense", "disturb", "record", "loop"} <= set(stages)
    assert all(v > 0 for v in stages.values()) and report["control_steps"] == 21
    # The timers wrap the stages; the run they time must be the run flown without them.
    sys.path.insert(0, str(SCRIPTS))
    try:
        from profile_step import timed_simulator
    finally:
        sys.path.remove(str(SCRIPTS))
    from aosat_mj.loading import load_scenario
    from aosat_mj.simulator import Simulator

    scenario = load_scenario("detumble", duration_s=3.0)
    timed = timed_simulator(scenario)[0].run().records
    plain = Simulator(scenario).run().records
    assert timed.keys() == plain.keys()
    assert all(np.array_equal(timed[k], plain[k], equal_nan=True) for k in plain)


def test_profile_step_profiles_the_hold_cold_and_times_first_calls():
    report = json.loads(run(str(SCRIPTS / "profile_step.py"), "--particles", "20", "--duration", "1").stdout)
    assert report["scenario"] == "1 rpm hold, 20 grains loose" and report["control_steps"] == 11
    assert report["us_per_control_step"]["physics_step"] > 0
    cold = json.loads(run(str(SCRIPTS / "profile_step.py"), "--particles", "0", "--duration", "1",
                          "--cold", "20").stdout)
    assert cold["cold_from_grains"] == 20 and cold["us_per_control_step"]["other_bed_physics"] > 0
    calls = json.loads(run(str(SCRIPTS / "profile_step.py"), "--particles", "20", "--first-calls").stdout)
    assert calls["particles"] == 20 and calls["after_physics_steps"] == 10
    assert all(c["first_us"] > 0 < c["again_us"] for c in calls["calls"].values())
    for script, args, named in (("profile_step.py", ["--first-calls"], "--particles"),
                                ("profile_step.py", ["--particles", "-3"], "--particles -3"),
                                ("profile_step.py", ["--cold", "-1"], "--cold -1"),
                                ("profile_step.py", ["--duration", "0"], "--duration 0"),
                                ("bench.py", ["--loose-repeats", "0"], "--loose-repeats 0")):
        bad = subprocess.run([sys.executable, str(SCRIPTS / script), *args], capture_output=True, text=True,
                             timeout=60)
        assert bad.returncode == 2 and named in bad.stderr.splitlines()[-1]


def test_filter_consistency_prints_json():
    report = json.loads(run(str(SCRIPTS / "filter_consistency.py"), "knowledge", "--seeds", "2",
                            "--duration", "900", "--settle", "300", "--workers", "1").stdout)
    out = report["knowledge"]
    assert out["n_runs"] == 2 and out["band"][0] < 3.0 < out["band"][1]
    group = next(iter(out["groups"].values()))
    assert group["n_samples"] > 0 and len(group["attitude"]["outside_3sigma"]) == 3


def test_field_error_budget_is_rounding_where_every_field_error_is_off():
    # A perfect magnetometer, no coils' field subtracted, the onboard table of the truth's
    # degree and the true state uploaded: the reference turned by the true attitude is the
    # reading, to rounding (1e-10 deg, against 1e-14 seen); the shipped suite's error is degrees.
    perfect = ("--set", "magnetometer.perfect=true", "--set", "flight.field_degree=13",
               "--set", 'flight.coil_interference="none"', "--set", "flight.orbit_position_error_m=0",
               "--set", "flight.orbit_velocity_error_m_s=0")
    clean = json.loads(run(str(SCRIPTS / "field_error_budget.py"), "nominal", "--duration", "300", *perfect).stdout)
    assert clean["n_samples"] > 2000 and max(clean["rms_deg"]) < 1e-10
    shipped = json.loads(run(str(SCRIPTS / "field_error_budget.py"), "nominal", "--duration", "300").stdout)
    assert max(shipped["rms_deg"]) > 0.1 and set(shipped["autocorrelation"]) == {"60"}


def test_repose_prints_json():
    report = json.loads(run(str(SCRIPTS / "repose.py"), "--count", "60", "--rolling", "0", "0.2", "--settle", "1",
                            "--rate", "10", "--max-tilt", "20").stdout)
    assert [c["rolling_friction"] for c in report["cases"]] == [0.0, 0.2]
    assert all(c["tilt_deg"][-1] >= 20.0 and len(c["slope_deg"]) == len(c["tilt_deg"]) for c in report["cases"])


def test_the_grain_figures_draw(tmp_path):
    pytest.importorskip("matplotlib", reason="matplotlib is the optional [plot] extra")
    sys.path.insert(0, str(SCRIPTS))
    try:
        import repose
    finally:
        sys.path.remove(str(SCRIPTS))
    case = {"count": 60, "rolling_friction": 0.2, "repose_angle_deg": 40.0, "tilt_deg": [0.0, 10.0, 20.0],
            "slope_deg": [-3.0, 7.0, 16.0]}
    repose.plot([case], str(tmp_path / "repose.png"), 0.25)
    assert (tmp_path / "repose.png").stat().st_size > 10_000
    docs = SCRIPTS.parent / "docs" / "grain_convergence.json"
    run(str(SCRIPTS / "grain_convergence.py"), "--input", str(docs), "--plot", str(tmp_path / "c.png"))
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_grain_convergence_prints_json():
    report = json.loads(run(str(SCRIPTS / "grain_convergence.py"), "--counts", "20", "30").stdout)
    assert [r["count"] for r in report["rows"]] == [20, 30] and all(r["error"] is None for r in report["rows"])
    # Two counts: the largest is the reference, so each observable converged at 20 or is not
    # shown converged (None).
    converged = report["converged_at"]
    assert set(converged) == {"com_shift_mm", "jxx_change_rel", "peak_coning_deg", "energy_dissipated_bed_j",
                              "spinup_energy_dissipated_bed_j", "bed_gravity_milli_g"}
    assert set(converged.values()) <= {20, None}
    assert all(r["bed_gravity_milli_g"] > 0.1 for r in report["rows"])


def test_convergence_prints_json():
    report = json.loads(run(str(SCRIPTS / "convergence.py"), "--duration", "5", "--timesteps", "0.01",
                            "0.005", "--integrators", "RK4").stdout)
    rows = report["rows"]
    assert [r["timestep_s"] for r in rows] == [0.01, 0.005]
    # Halving the step must cut the error (RK4, fourth order): the study can tell.
    assert rows[1]["attitude_error_rad"] < rows[0]["attitude_error_rad"] / 8


def test_reproduce_paper_quick(tmp_path):
    run(str(SCRIPTS / "reproduce_paper.py"), "--quick", "--out", str(tmp_path / "paper"))
    out = tmp_path / "paper"
    for name in ("table3.md", "table3.json", "requirements.md"):
        assert (out / name).is_file()
    for fig in ("fig5_detumble", "fig6_spin", "fig7_despin", "fig8_nominal", "fig8_nominal_pd"):
        assert (out / f"{fig}.parquet").is_file() and (out / f"{fig}.rrd").is_file()
    report = (out / "requirements.md").read_text()
    # Requirement 3 for each of the three de-tumble laws, 4 for each of the two pointing laws.
    assert report.count("| 3 |") == 3 and report.count("| 4 |") == 2 and "| 5 |" in report
    assert "bound" in (out / "table3.md").read_text()


def test_plot_run(tmp_path):
    pytest.importorskip("matplotlib", reason="matplotlib is the optional [plot] extra")
    subprocess.run([sys.executable, "-m", "aosat_mj", "run", "wheel-step", "--duration", "2",
                    "--out", str(tmp_path), "--quiet"], check=True, timeout=120)
    run(str(SCRIPTS / "plot_run.py"), str(tmp_path / "records.parquet"), "-o", str(tmp_path / "r.png"))
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_spin_profiles_quick_prints_json():
    report = json.loads(run(str(SCRIPTS / "spin_profiles.py"), "--quick").stdout)
    by_profile = {case["profile"]: case for case in report["cases"]}
    assert set(by_profile) == {"step", "ramp"}
    assert all(case["error"] is None for case in by_profile.values())
    # The ramp caps the shove at 0.5 of the held centrifugal acceleration with the
    # flight software's nominal J_xx; loose grains that lag let the bus run up to
    # ~20 % faster at first (docs/regolith.md, "A regolith-safe spin-up"). The step shoves ~2x.
    assert by_profile["ramp"]["spinup_tangential_to_centrifugal"] < 0.65
    assert by_profile["step"]["spinup_tangential_to_centrifugal"] > 3 * by_profile["ramp"][
        "spinup_tangential_to_centrifugal"]


def test_plot_coil_size_finds_the_smallest_coil(tmp_path):
    # A report with two laws over three coil sizes: the smallest coil whose P(R3) reaches
    # 0.95, and the smallest that also has its Wilson lower bound above 0.9.
    def point(law, size, p, low, high):
        return {"grid": {"grid.controller.detumble_law": law, "grid.flight.max_dipole_am2": size},
                "n": 40, "requirements": {"R3": {"met": None, "n": 40, "probability": p, "ci95": [low, high]}}}

    report = {"grid_axes": ["grid.controller.detumble_law", "grid.flight.max_dipole_am2"], "n_rows": 240,
              "by_grid_point": [point("momentum", 0.1, 0.5, 0.35, 0.65), point("momentum", 0.2, 0.975, 0.87, 0.99),
                                point("momentum", 0.3, 1.0, 0.91, 1.0), point("bdot_gyro", 0.1, 0.1, 0.04, 0.23),
                                point("bdot_gyro", 0.2, 0.6, 0.45, 0.74), point("bdot_gyro", 0.3, 0.9, 0.77, 0.96)]}
    path = tmp_path / "report.json"
    path.write_text(json.dumps(report))
    out = json.loads(run(str(SCRIPTS / "plot_coil_size.py"), str(path), "-o", str(tmp_path / "c.png")).stdout)
    assert out["momentum"]["smallest_coil_p95_am2"] == 0.2
    assert out["momentum"]["smallest_coil_p95_low90_am2"] == 0.3
    assert out["bdot_gyro"]["smallest_coil_p95_am2"] is None


@pytest.mark.slow
def test_viewer_screenshot_draws_the_default_layout(tmp_path):
    """The web viewer in headless Chromium (where Debian's chromium is installed): a PNG of the layout."""
    import shutil

    if shutil.which("chromium") is None:
        pytest.skip("needs Debian's chromium on the PATH")
    from aosat_mj.loading import load_scenario
    from aosat_mj.apps.run import fly

    fly(load_scenario("spin", duration_s=30.0), rrd=tmp_path / "s.rrd")
    run(str(SCRIPTS / "viewer_screenshot.py"), str(tmp_path / "s.rrd"), str(tmp_path / "s.png"), "--wait", "30")
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_forms_measures_the_forms_it_has_on_the_same_arithmetic():
    report = json.loads(run(str(SCRIPTS / "bench_forms.py"), "--worlds", "1,4", "--repeats", "1").stdout)
    measured = set(report["per_world_step_us"])
    assert {"reference", "numpy"} <= measured
    # Each form is timed only where its package is installed, and then on the shipped arithmetic.
    assert measured | set(report["unavailable"]) == {"reference", "numpy", "numba", "jax"}
    assert all(0 <= diff < 1e-12 for diff in report["agreement"].values())
    assert all(v > 0 for form in report["per_world_step_us"].values() for v in form.values())


def test_spin_axis_study_quick_prints_json(tmp_path):
    figure = ["--figure", str(tmp_path / "n.png")] if importlib.util.find_spec("matplotlib") else []
    report = json.loads(run(str(SCRIPTS / "spin_axis_study.py"), "--quick", *figure).stdout)
    assert [c["axis"] for c in report["cases"]] == ["x", "y", "z"]
    assert (tmp_path / "n.png").exists() == bool(figure)
    assert all(c["error"] is None and c["final_axis"] == c["axis"] for c in report["cases"])
    # A 2 % transverse rate nutates z by about 0.02 x 5.3 rad (J_t / J_z = 5.3): 6 deg.
    z = report["cases"][2]
    assert 5.0 < z["nutation_deg"][0] < 6.5
    # A payload 2 cm off centre along x hands the major axis to y.
    off = next(p for p in report["placement"] if p["position_body_m"][:2] == [0.02, 0.0])
    assert off["jxx_minus_jyy_kgm2"] < 0.0 and off["major_axis_tilt_deg"] == 90.0
    bad = subprocess.run([sys.executable, str(SCRIPTS / "spin_axis_study.py"), "--duration", "-1"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--duration = -1.0" in bad.stderr.splitlines()[-1]
