"""Numerical health in flight: the momentum books, a loose bed's energy books and the rotation per step.

A run that breaks them stops with a one-line error (exit 3 from the command line,
"diverged" in a batch) and keeps its records up to then.
"""

import numpy as np
import pytest

from aosat_mj.apps import cli
from aosat_mj.loading import load_scenario, load_scenario_dict, scenario_from_dict
from aosat_mj.errors import SimulationError
from aosat_mj.physics.health import ConservationWatch, check_step_rotation
from aosat_mj.simulator import Simulator

FAST_TUMBLE = "initial.omega_body_rpm=[30000,30000,30000]"


def test_books_pass_within_the_limit_and_stop_beyond_it():
    watch = ConservationWatch(max_momentum_drift=1e-2, max_energy_gain_rel=0.05)
    h0 = np.array([1.0, 0.0, 0.0])
    watch.check_momentum(0.0, h0, np.zeros(3), 1.0)
    # An impulse explains a change of H: no drift.
    watch.check_momentum(10.0, h0 + [0.0, 0.5, 0.0], np.array([0.0, 0.5, 0.0]), 1.0)
    assert watch.max_drift == 0.0
    # Scale: the largest of |H(0)| = 1, |impulse| = 0.5 and the parts' 1 N m s.
    watch.check_momentum(20.0, h0 + [0.0, 0.505, 0.0], np.array([0.0, 0.5, 0.0]), 1.0)
    assert watch.max_drift == pytest.approx(0.005, rel=1e-12)
    with pytest.raises(SimulationError, match=r"angular momentum diverged by t = 30\.000 s: it drifted by 0\.03 "):
        watch.check_momentum(30.0, h0 + [0.0, 0.53, 0.0], np.array([0.0, 0.5, 0.0]), 1.0)


def test_books_scale_with_the_parts_when_the_total_is_zero():
    # A spin-up from rest: H = 0 throughout, the wheel and bus carry +-0.01 N m s each.
    watch = ConservationWatch(max_momentum_drift=1e-2, max_energy_gain_rel=0.05)
    watch.check_momentum(0.0, np.zeros(3), np.zeros(3), 0.0)
    watch.check_momentum(10.0, np.array([1e-5, 0, 0]), np.zeros(3), 0.02)  # 5e-4 of the parts
    assert watch.max_drift == pytest.approx(5e-4)
    with pytest.raises(SimulationError):
        watch.check_momentum(20.0, np.array([1e-3, 0, 0]), np.zeros(3), 0.02)


def test_a_nan_state_breaks_the_books():
    watch = ConservationWatch(max_momentum_drift=1e-2, max_energy_gain_rel=0.05)
    watch.check_momentum(0.0, np.ones(3), np.zeros(3), 1.0)
    with pytest.raises(SimulationError, match="diverged"):
        watch.check_momentum(10.0, np.array([np.nan, 1.0, 1.0]), np.zeros(3), 1.0)


def test_energy_created_by_a_bed_beyond_the_limit_stops_it():
    watch = ConservationWatch(max_momentum_drift=1e-2, max_energy_gain_rel=0.05)
    watch.check_energy(1.0, -0.004, 0.1)  # 4 % of the kinetic energy: within 5 %
    with pytest.raises(SimulationError, match=r"created energy by t = 2\.000 s: 0\.006 J"):
        watch.check_energy(2.0, -0.006, 0.1)


def test_rotation_per_step_limit():
    check_step_rotation(0.0, 6.5, 0.01, 0.5)  # the converged 35 rpm tumble: 0.065 rad
    with pytest.raises(SimulationError, match=r"turns 0\.544 rad in one 0\.0001 s step"):
        check_step_rotation(0.0, 5441.0, 1e-4, 0.5)


def test_normal_runs_keep_their_books_far_inside_the_limits():
    # The 35 rpm tumble with every disturbance: RK4's drift, 1e-7 in 100 s (measured),
    # five orders of magnitude under the 1e-2 limit.
    s = Simulator(load_scenario("tumble", duration_s=100.0)).run().summary
    assert s["error"] is None and s["momentum_drift_max_rel"] < 1e-6


def test_a_30000_rpm_tumble_stops_on_the_rotation_per_step_and_keeps_its_records(tmp_path, capsys):
    code = cli.main(["run", "tumble", "--duration", "20", "--set", FAST_TUMBLE, "--quiet",
                     "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 3 and len(err.splitlines()) == 1
    assert "rotation per step diverged" in err and "0.544 rad" in err
    summary = (tmp_path / "summary.json").read_text()
    assert '"error": "the rotation per step diverged' in summary
    assert (tmp_path / "records.parquet").is_file()


def test_with_the_rotation_limit_lifted_the_momentum_books_stop_it():
    # The same tumble at 1e-4 s steps turns 0.54 rad a step: 17 % of H is lost by 10 s.
    scenario = load_scenario("tumble", [FAST_TUMBLE, "physics.max_rotation_per_step_rad=1"], duration_s=20.0)
    result = Simulator(scenario).run()
    assert result.error.startswith("the angular momentum diverged by t = 10.000 s")
    assert result.summary["momentum_drift_max_rel"] > 0.1
    assert result.summary["n_records"] == 101  # 0 to 10 s: kept up to the stop, the bad state last


def test_a_loose_bed_tumbling_at_5_rpm_drifts_at_the_contact_steps_first_order():
    # The bed released mid-tumble (5 rpm on each axis): implicitfast loses H in
    # proportion to the contact step (measured: 7.8e-3 in 80 s at 10 ms, 3.8e-3 at 5 ms).
    # A first-order method halves its drift when the step halves: the ratio lies
    # within [1.6, 2.5] (the bed's path differs between the two runs, so not exactly 2).
    drift = {}
    for step_s in (0.01, 0.005):
        data = load_scenario_dict("conops")
        data["scenario"].update(name="loose-tumble", duration_s=140.0)
        data["events"] = [{"t_s": 60.0, "action": "release"}]
        data["contacts"] = {"timestep_s": step_s}
        data["physics"] = {"max_momentum_drift": 0.1}  # its ceiling: measure it, do not stop on it
        result = Simulator(scenario_from_dict(data)).run()
        assert result.error is None and result.summary["release"]["t_s"] == 60.0
        drift[step_s] = result.summary["momentum_drift_max_rel"]
    assert drift[0.01] > 1e-3  # far above the rigid spacecraft's 1e-6: it is the bed's
    assert 1.6 <= drift[0.01] / drift[0.005] <= 2.5


def test_an_engine_error_in_flight_stops_the_run_with_its_records(monkeypatch):
    """MuJoCo raising in mj_step (here its arena made too small for a 300-grain bed) is a run
    that stops, exit 3 with the time and MuJoCo's reason, not a traceback."""
    from aosat_mj.physics import bed_spec
    from aosat_mj.loading import load_scenario
    from aosat_mj.simulator import Simulator

    monkeypatch.setattr(bed_spec, "ARENA_BASE_BYTES", 2**20)
    monkeypatch.setattr(bed_spec, "ARENA_PER_GRAIN_BYTES", 0)
    monkeypatch.setattr(bed_spec, "ARENA_PER_GRAIN_PAIR_BYTES", 0)
    scenario = load_scenario("tumble", ["regolith.count=300", "regolith.state=loose", "controller.type=off",
                                        "initial.omega_body_rpm=[4.0, 0.3, 0.2]"], duration_s=1.0)
    summary = Simulator(scenario).run().summary
    assert summary["error"].startswith("the simulation stopped by t = ")
    assert "mj_stackAlloc" in summary["error"] and summary["ended_by"] == "unstable"
