"""The validation layer: every bad input the command line, a scenario or a sweep can hold is
refused on load, with exit 2 and one line naming the field as the user wrote it.

Each case is run in-process through ``aosat_mj.apps.cli.main`` (what the ``aosat-mj``
entry point calls); ``test_cli_run.py`` runs a few of them as a subprocess too.
A case passes only if the exit code is exactly 2, stderr is exactly one line
starting ``aosat-mj: error: `` and that line names the field: a traceback, a
crash in flight (exit 1 or 3) or a message naming a derived field all fail.
"""

from __future__ import annotations

import json

import pytest

from aosat_mj import limits, records
from aosat_mj.batch.sweep import load_sweep
from aosat_mj.apps.cli import main
from aosat_mj.loading import load_scenario
from aosat_mj.errors import ConfigError


def refused(capsys, *argv) -> str:
    """Run the CLI; assert exit 2 with one error line on stderr, and return that line."""
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, (rc, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("aosat-mj: error: "), err
    return lines[0]


RUN = ("run", "tumble", "--duration", "0.2", "--quiet")

# (argv after RUN, text the line must contain): the examples and their classes.
SCENARIO_CASES = {
    # non-finite floats, in a vector, a scalar and an orbit element
    "omega-nan": (["--set", "initial.omega_body_rpm=[nan,0,0]"], "initial.omega_body_rpm = [nan, 0, 0]"),
    "omega-inf": (["--set", "initial.omega_body_rpm=[0,inf,0]"], "initial.omega_body_rpm = [0, inf, 0]"),
    "wheel-nan": (["--set", "initial.wheel_speed_rpm=nan"], "initial.wheel_speed_rpm = nan"),
    "inclination-nan": (["--set", "orbit.inclination_deg=nan"], "orbit.inclination_deg = nan"),
    "raan-inf": (["--set", "orbit.raan_deg=inf"], "orbit.raan_deg = inf"),
    "friction-inf": (["--set", "regolith.friction=inf"], "regolith.friction = inf"),
    "gain-nan": (["--set", "detumble.kd=nan"], "detumble.kd = nan"),
    "optional-inf": (["--set", "bdot.k=-inf"], "bdot.k = -inf"),
    "huge-int-as-float": (["--set", "orbit.altitude_km=" + "9" * 400], "orbit.altitude_km"),
    # physical ranges
    "inclination-range": (["--set", "orbit.inclination_deg=181"], "orbit.inclination_deg = 181.0"),
    "perigee-underground": (["--set", "orbit.eccentricity=0.5"], "orbit.eccentricity = 0.5"),
    "altitude-huge": (["--set", "orbit.altitude_km=1e12"], "orbit.altitude_km"),
    "angle-huge": (["--set", "orbit.arg_latitude_deg=1e300"], "orbit.arg_latitude_deg"),
    "friction-range": (["--set", "regolith.friction=50"], "regolith.friction = 50.0"),
    "rolling-friction-range": (["--set", "regolith.rolling_friction=-0.2"], "regolith.rolling_friction = -0.2"),
    "wall-friction-text": (["--set", "regolith.wall_friction=rough"], "regolith.wall_friction"),
    "rate-huge": (["--set", "initial.omega_body_rpm=[1e300,0,0]"], "initial.omega_body_rpm"),
    "wheel-over-limit": (["--set", "initial.wheel_speed_rpm=7000"], "initial.wheel_speed_rpm = 7000.0"),
    "epoch-out-of-model": (["--set", "orbit.epoch_utc=2035-01-01T00:00:00Z"], "orbit.epoch_utc"),
    "epoch-local-time": (["--set", "orbit.epoch_utc=2027-01-01T12:00:00"], "orbit.epoch_utc"),
    "epoch-overflow": (["--set", 'orbit.epoch_utc="9999-12-31T23:59:59-01:00"'], "orbit.epoch_utc"),
    # integers
    "seed-negative": (["--seed", "-1"], "--seed"),
    "seed-huge": (["--seed", str(2**64)], "--seed"),
    "seed-set-negative": (["--set", "scenario.seed=-1"], "scenario.seed = -1"),
    "count-huge": (["--set", "regolith.count=" + str(2**70)], "regolith.count"),
    "iterations-huge": (["--set", "contacts.iterations=1000000000"], "contacts.iterations"),
    "decimation-zero": (["--set", "recording.decimation=0"], "recording.decimation = 0"),
    # step counts that overflow, named as set
    "timestep-tiny": (["--set", "physics.timestep_s=1e-300"], "physics.timestep_s = 1e-300"),
    "period-huge": (["--set", "physics.control_period_s=1e9"], "physics.control_period_s = 1000000000.0"),
    "period-inf-ratio": (["--set", "physics.control_period_s=1e300", "--set", "physics.timestep_s=1e-300"],
                         "physics.timestep_s"),
    "contacts-step-tiny": (["--set", "regolith.state=loose", "--set", "contacts.timestep_s=1e-300"],
                           "contacts.timestep_s"),
    "reference-rate-tiny": (["--set", "physics.adaptive_reference_rate_rad_s=5e-324"],
                            "physics.adaptive_reference_rate_rad_s"),
    # the bed: named as the user set it
    "radius-tiny": (["--set", "regolith.radius_m=1e-9"], "regolith.radius_m = 1e-09"),
    "mass-huge": (["--set", "regolith.mass_kg=1e6"], "regolith.mass_kg = 1000000.0"),
    "mass-too-big-for-bed": (["--set", "regolith.mass_kg=5", "--set", "regolith.state=loose"],
                             "regolith.mass_kg = 5.0"),
    "density-tiny": (["--set", "regolith.grain_density_kg_m3=1e-3", "--set", "regolith.state=loose"],
                     "regolith.grain_density_kg_m3 = 0.001 is not allowed"),
    # wrong types, and odd text
    "string-for-number": (["--set", "physics.timestep_s=fast"], "physics.timestep_s = 'fast'"),
    "bool-for-number": (["--set", "physics.timestep_s=true"], "physics.timestep_s = true"),
    "table-for-vector": (["--set", "initial.omega_body_rpm={a=1}"], "initial.omega_body_rpm"),
    "list-for-string": (["--set", "controller.type=[1]"], "controller.type = [1]"),
    "newline-in-key": (["--set", "physics.time\nstep=1"], "physics.time"),
    # a safety limit has a ceiling: past it the run is not physics
    "drift-limit-lifted": (["--set", "physics.max_momentum_drift=1e300"],
                           "physics.max_momentum_drift = 1e+300 is not allowed: expected a number in (0, 0.1]"),
    "rotation-limit-lifted": (["--set", "physics.max_rotation_per_step_rad=1e300"],
                              "physics.max_rotation_per_step_rad = 1e+300 is not allowed: expected a number in "
                              "(0, 1] rad"),
    # the flight software's periods tick on the control grid: refused with the nearest, never rounded
    "estimator-period-tiny": (["--set", "estimator.period_s=1e-9"],
                              "estimator.period_s = 1e-09 is not allowed: expected a multiple of "
                              "physics.control_period_s = 0.1 s (the control grid), e.g. 0.1"),
    "estimator-period-between": (["--set", "estimator.period_s=0.25"], "e.g. 0.2 or 0.3"),
    "tracker-period-between": (["--set", "star_tracker.enabled=true", "--set", "star_tracker.update_period_s=0.15"],
                               "star_tracker.update_period_s = 0.15 is not allowed"),
    # messages speak TOML
    "toml-date-for-datetime": (["--set", "orbit.epoch_utc=2027-01-01"],
                               "orbit.epoch_utc = 2027-01-01 is not allowed: expected a date and a time of day"),
    "toml-time-for-datetime": (["--set", "orbit.epoch_utc=12:00:00"], "orbit.epoch_utc = 12:00:00 is not allowed"),
    "scalar-for-list": (["--set", "controller.type=python", "--set", 'controller.factory="x.py:make"',
                         "--set", "controller.parameters=3"],
                        "controller.parameters = 3 is not allowed: expected a list of finite numbers"),
    "unicode-value": (["--set", "controller.type=\u00e9\u00e8\u2603"], "controller.type"),
}


@pytest.mark.parametrize("extra, named", SCENARIO_CASES.values(), ids=SCENARIO_CASES.keys())
def test_bad_scenario_value_is_one_line_naming_it(capsys, extra, named):
    assert named in refused(capsys, *RUN, *extra)


def test_duration_off_the_control_grid_gives_the_nearest_allowed(capsys):
    line = refused(capsys, "run", "tumble", "--duration", "0.26", "--quiet")
    assert "--duration = 0.26" in line and "0.2 or 0.3" in line
    line = refused(capsys, "run", "tumble", "--duration", "0.05", "--quiet")
    assert "--duration = 0.05" in line and "e.g. 0.1" in line


def test_event_off_the_control_grid_is_refused(capsys, tmp_path):
    path = tmp_path / "events.toml"
    path.write_text('[scenario]\nduration_s = 1.0\n[controller]\ntype = "acs"\n[initial]\nmode = "detumble"\n'
                    '[[events]]\nt_s = 0.45\naction = "mode"\nvalue = "nominal"\n')
    line = refused(capsys, "run", path, "--quiet")
    assert "events.t_s = 0.45" in line and "0.4 or 0.5" in line


def test_duration_on_the_grid_flies_exactly(tmp_path):
    # 0.3 s is three control periods: four records at 0, 0.1, 0.2, 0.3 s.
    out = tmp_path / "out"
    assert main(["run", "tumble", "--duration", "0.3", "--quiet", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(0.3, abs=1e-12)


def test_record_memory_is_bounded_before_anything_is_allocated(capsys):
    line = refused(capsys, "run", "tumble", "--duration", "1e8", "--quiet")
    assert "--duration = 100000000.0" in line and "recording.decimation" in line and "GiB" in line
    # The cap is computed from the record schema: 1e8 s at 10 Hz, every step recorded.
    step, _ = limits.field_bytes(records.STEP_FIELDS)
    assert limits.record_bytes(10**9 + 1, 0) > (10**9 + 1) * step > limits.MAX_RECORD_BYTES
    # With the decimation the message suggests, the same duration loads.
    needed = int(line.rsplit(">= ", 1)[1].rstrip(")"))
    load_scenario("tumble", [f"recording.decimation={needed}", "orbit.epoch_utc=2025-01-01T00:00:00Z"],
                  duration_s=1e8)


def test_epoch_as_a_toml_datetime_is_accepted(tmp_path):
    s = load_scenario("tumble", ["orbit.epoch_utc=2027-01-01T12:00:00Z"], duration_s=0.2)
    assert s.orbit.epoch_utc == "2027-01-01T12:00:00Z"
    # An offset is turned into UTC; the run is the same as with the text.
    s = load_scenario("tumble", ["orbit.epoch_utc=2027-01-01T13:00:00+01:00"], duration_s=0.2)
    assert s.orbit.epoch_utc == "2027-01-01T12:00:00Z"
    assert main(["run", "tumble", "--duration", "0.2", "--quiet", "--set",
                 "orbit.epoch_utc=2027-01-01T12:00:00Z"]) == 0


def test_scenario_file_not_utf8(capsys, tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[scenario]\ndescription = "d\u00e9tumble"\n'.encode("latin-1"))
    line = refused(capsys, "run", path, "--quiet")
    assert "latin1.toml" in line and "UTF-8" in line


# ---------------------------------------------------------------- outputs and flags


def test_rerun_in_an_unwritable_folder_names_rerun(capsys, tmp_path):
    blocker = tmp_path / "ro"
    blocker.write_text("a file, not a folder\n")
    out = tmp_path / "out"
    line = refused(capsys, *RUN, "--out", out, "--rerun", blocker / "x.rrd")
    assert "--rerun" in line and "--out" not in line
    assert not out.exists()  # checked before --out was made


def test_rerun_that_is_a_folder_is_refused(capsys, tmp_path):
    folder = tmp_path / "x.rrd"
    folder.mkdir()
    assert "--rerun" in refused(capsys, *RUN, "--rerun", folder)


@pytest.mark.parametrize("argv, named", [
    (["info", "--particles", "10", "--seed", "-1"], "--seed"),
    (["info", "--particles", "10", "--radius-mm", "1e-6"], "--radius-mm"),
    (["info", "--particles", "10", "--radius-mm", "nan"], "--radius-mm"),
    (["info", "--particles", "10", "--regolith-mass-kg", "1e6"], "--regolith-mass-kg"),
    (["info", "--regolith-mass-kg", "inf"], "--regolith-mass-kg"),
    (["info", "--particles", "100000"], "--particles"),
    (["info", "--particles", "-3"], "--particles"),
    (["run", "tumble", "--duration", "nan"], "--duration"),
    (["run", "tumble", "--duration", "inf"], "--duration"),
    (["batch", "detumble-mc", "--out", "unused", "--workers", "0"], "--workers"),
], ids=["info-seed", "info-radius-tiny", "info-radius-nan", "info-mass-huge", "info-mass-inf",
        "info-particles-huge", "info-particles-negative", "duration-nan", "duration-inf", "workers-zero"])
def test_bad_flag_is_one_line_naming_it(capsys, argv, named):
    assert named in refused(capsys, *argv)


# ---------------------------------------------------------------- sweeps


def _sweep(tmp_path, text: str):
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nscenario = "tumble"\nseed = 1\nduration_s = 0.2\n' + text)
    return path


@pytest.mark.parametrize("text, named", [
    ("runs = 100000000\n", "sweep.runs = 100000000"),
    ('runs = 1000\n[grid]\n"orbit.raan_deg" = ' + str(list(range(200))) + "\n", "sweep.runs = 1000"),
    ('runs = 4\n[dispersions]\n"regolith.friction" = {dist = "lognormal", mean = 1000.0, sigma = 1.0}\n',
     "dispersions.regolith.friction: run 0"),
    ('runs = 4\n[dispersions]\n"regolith.friction" = {dist = "lognormal", mean = 3.0, sigma = 0.1}\n',
     "regolith.friction = "),
    ('runs = 2\n[dispersions]\n"orbit.raan_deg" = {dist = "uniform", low = -1e308, high = 1e308}\n',
     "dispersions.orbit.raan_deg.high"),
    ('runs = 2\n[dispersions]\n"regolith.count" = {dist = "integers", low = 0, high = 99999999999999999999}\n',
     "dispersions.regolith.count.high"),
    ('runs = 2\n[dispersions]\n"regolith.friction" = {dist = "choice", values = [0.5, 0.6], '
     'weights = [1e308, 1e308]}\n', "dispersions.regolith.friction.weights"),
    ('runs = 2\n[dispersions]\n"regolith.friction" = {dist = "choice", values = [{a = 1}]}\n',
     "dispersions.regolith.friction (run 0)"),
    ('runs = 2\n[dispersions]\n"regolith.friction" = {dist = "truncnormal", mean = 0.5, sigma = 1e-320, '
     'low = 0.1, high = 0.2}\n', "dispersions.regolith.friction"),
    ("runs = 1\nseed = 99999999999999999999\n", "sweep.seed"),
], ids=["runs-huge", "runs-times-grid-huge", "lognormal-inf", "lognormal-out-of-range", "uniform-range-inf",
        "integers-huge", "weights-sum-inf", "choice-of-a-table", "truncnormal-tiny-sigma", "seed-huge"])
def test_bad_sweep_is_one_line_before_any_run(capsys, tmp_path, text, named):
    if text.startswith("runs = 1\nseed"):
        path = tmp_path / "sweep.toml"
        path.write_text('[sweep]\nscenario = "tumble"\nruns = 1\nseed = 99999999999999999999\n')
    else:
        path = _sweep(tmp_path, text)
    out = tmp_path / "batch"
    assert named in refused(capsys, "batch", path, "--out", out, "--quiet")
    assert not (out / "runs").exists()  # refused before any run was flown


def test_sweep_cap_is_checked_before_expanding():
    # A 1e8-run sweep would take minutes and gigabytes to expand; refused at once.
    with pytest.raises(ConfigError, match="sweep.runs"):
        load_sweep({"sweep": {"scenario": "tumble", "runs": 100_000_000}})


def test_sweep_runs_at_the_cap_are_allowed_in_the_head():
    from aosat_mj.batch import sweep

    head: dict = {}
    sweep._check_runs_and_duration(head, limits.MAX_SWEEP_RUNS, None, "sweep")
    assert head["runs"] == limits.MAX_SWEEP_RUNS



def test_the_ceilings_themselves_fly(tmp_path):
    """A limit at its ceiling is a choice the run can still honour."""
    assert main(["run", "tumble", "--duration", "0.2", "--quiet", "--set", "physics.max_momentum_drift=0.1",
                 "--set", "physics.max_rotation_per_step_rad=1"]) == 0


def test_a_period_that_does_not_fly_is_not_checked():
    """The truth estimator has no period, a tracker not fitted none either: neither is refused."""
    assert main(["run", "tumble", "--duration", "0.2", "--quiet", "--set", "estimator.type=truth",
                 "--set", "estimator.period_s=0.25", "--set", "star_tracker.update_period_s=0.15"]) == 0


@pytest.mark.parametrize("state", ["stowed", "lumped"])
def test_the_grain_size_rule_applies_only_where_grains_fly(state):
    """12.8 kg, the documented maximum, is a payload a block or a point mass can be; as 200 grains
    of 3300 kg/m^3 they would not fit the chamber, which matters only if the bed goes loose."""
    scenario = load_scenario("detumble", [f"regolith.state={state}", "regolith.mass_kg=12.8"], duration_s=1.0)
    assert scenario.regolith.mass_kg == 12.8
    with pytest.raises(ConfigError, match="regolith.mass_kg = 12.8 is not allowed with regolith.count = 200"):
        load_scenario("detumble", ["regolith.state=loose", "regolith.mass_kg=12.8"], duration_s=1.0)
    data_events = [f"regolith.state={state}", "regolith.mass_kg=12.8"]
    if state == "stowed":  # a release would let the grains go: the rule applies again
        with pytest.raises(ConfigError, match="its particles would be up to"):
            load_scenario("spin-loose", data_events, duration_s=20.0)


def test_the_largest_upload_errors_fly_for_every_seed():
    """At their documented maxima the ground's upload errors give an orbit for every seed, down to
    the lowest allowed orbit: nothing is refused in the name of a field nobody wrote."""
    top = [f"flight.orbit_position_error_m={limits.MAX_UPLOAD_POSITION_ERROR_M}",
           f"flight.orbit_velocity_error_m_s={limits.MAX_UPLOAD_VELOCITY_ERROR_M_S}",
           "orbit.altitude_km=100.5", "flight.altitude_km=100.5"]
    for seed in range(50):
        load_scenario("nominal", top, duration_s=1.0, seed=seed)
    with pytest.raises(ConfigError, match=r"flight.orbit_position_error_m = 1000000.0 is not allowed"):
        load_scenario("nominal", ["flight.orbit_position_error_m=1e6"], duration_s=1.0)
