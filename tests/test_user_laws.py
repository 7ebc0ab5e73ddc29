"""A user's law in one mode under the shipped mode manager, and every way user code can misbehave.

A law that raises (``SystemExit`` included), returns a non-finite or wrongly
shaped command or something that is no command, or runs past its wall-clock
budget ends the run: exit code 3, one line naming the time, the mode, the law and
what it did, and the records up to that step written as for a finished run, with
the summary's ``error`` saying why it ended. Code that fails while it loads is a
one-line error with exit code 2, before anything is written. What the law is
given is its own copy: changing it changes nothing in the simulation.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from aosat_mj.apps.cli import main
from aosat_mj.loading import load_scenario
from aosat_mj.errors import ConfigError
from aosat_mj.simulator import Simulator
from batch_helpers import one_error_line

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_MODE = ROOT / "examples" / "rate_damper" / "detumble_mode.toml"

SCENARIO = """
[scenario]
duration_s = 5.0
[initial]
omega_body_rpm = [2.0, 2.0, 2.0]
mode = "detumble"
[controller]
type = "acs"
detumble_law = "python"
detumble_factory = "law.py:make"
[regolith]
state = "lumped"
"""

LAW = """
import math, sys, time
import numpy as np
from controllers.base import ActuatorCommand

def make(scenario):
    def law(nav):
        if nav.t_s >= 2.0:
            {action}
        return ActuatorCommand(torque_body_nm=-2e-4 * nav.omega_body_rad_s)
    return law
"""


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    return tmp_path


def _law(folder: Path, action: str) -> None:
    (folder / "law.py").write_text(LAW.replace("{action}", action))


def test_a_law_of_ones_own_flies_under_the_mode_manager(monkeypatch):
    """The example rate damper as the de-tumble law: the mode manager hands over to nominal
    once the rate has held below 0.01 rad/s, and stop_on_mode ends the run there."""
    monkeypatch.chdir(ROOT)
    summary = Simulator(load_scenario(str(EXAMPLE_MODE))).run().summary
    assert summary["final_mode"] == "nominal"
    (handover,) = summary["mode_transitions"]
    assert (handover["from"], handover["to"]) == ("detumble", "nominal")
    assert "below 0.01 rad/s for 600 s" in handover["reason"]
    assert summary["duration_s"] == pytest.approx(handover["t_s"], abs=0.11)  # stopped at the hand-over
    assert summary["ended_by"] == "stop_on_mode"
    assert summary["flight_software"]["laws"]["detumble"] == "python examples/rate_damper/laws.py:make"


@pytest.mark.parametrize("action, says", [
    ("raise ZeroDivisionError('boom')", "raised ZeroDivisionError: boom"),
    ("sys.exit(0)", "raised SystemExit"),
    ("return ActuatorCommand(dipole_body_am2=np.array([math.nan, 0.0, 0.0]))",
     "returned a non-finite dipole_body_am2 = [nan, 0.0, 0.0]"),
    ("return ActuatorCommand(wheel_torque_bus_nm=math.inf)", "returned a non-finite wheel_torque_bus_nm"),
    ("return ActuatorCommand(dipole_body_am2=np.zeros(2))",
     "raised ValueError: ActuatorCommand.dipole_body_am2 = array([0., 0.]) is not allowed"),
    ("return np.zeros(3)", "returned ndarray, not an ActuatorCommand"),
    ("return None", "returned NoneType, not an ActuatorCommand"),
    ("time.sleep(0.5)", "took longer than controller.law_budget_s = 0.2 s"),
])
def test_a_law_that_misbehaves_ends_the_run_with_exit_3_and_its_records(in_tmp, capsys, action, says):
    _law(in_tmp, action)
    out = in_tmp / "out"
    code = main(["run", "scenario.toml", "--out", str(out), "--quiet", "--set", "controller.law_budget_s=0.2"])
    err = capsys.readouterr().err.strip()
    assert code == 3
    assert len(err.splitlines()) == 1, err
    assert err.startswith("aosat-mj: run stopped: t = 2.000 s, mode detumble: the detumble law "
                          "(controller.detumble_factory = 'law.py:make') "), err
    assert says in err
    t = pq.read_table(out / "records.parquet").column("t_s").to_pylist()
    assert t[0] == 0.0 and 1.0 <= t[-1] < 2.0  # every step before the failing one
    summary = json.loads((out / "summary.json").read_text())
    assert says in summary["error"] and summary["duration_s"] == t[-1]
    assert (out / "manifest.json").exists()  # written as a finished run is


def test_the_whole_controller_plugin_is_guarded_too(in_tmp, capsys):
    (in_tmp / "ctl.py").write_text("import sys\ndef make(scenario):\n    return lambda nav, mode: sys.exit(0)\n")
    code = main(["run", "scenario.toml", "--out", str(in_tmp / "out"), "--quiet", "--set", "controller.type=python",
                 "--set", 'controller.factory="ctl.py:make"', "--set", "controller.detumble_law=momentum",
                 "--set", 'controller.detumble_factory=""'])
    err = capsys.readouterr().err
    assert code == 3
    assert "t = 0.000 s, mode detumble: the controller (controller.factory = 'ctl.py:make') raised SystemExit" in err
    assert (in_tmp / "out" / "records.parquet").exists()


VANDAL = """
import numpy as np
from controllers.base import ActuatorCommand

def make(scenario):
    def law(nav):
        omega = nav.omega_body_rad_s.copy()
        nav.b_body_t[:] = nav.b_body_t / np.linalg.norm(nav.b_body_t)
        nav.q_bi_wxyz[:] = 0.0
        nav.omega_body_rad_s[:] = 0.0
        return ActuatorCommand(torque_body_nm=-2e-4 * omega)
    return law
"""


def test_what_the_law_is_given_is_its_own(in_tmp):
    """A law that normalises the field in place and zeroes the estimate flies as one that does not."""
    _law(in_tmp, "pass")
    clean = Simulator(load_scenario("scenario.toml")).run().records
    (in_tmp / "vandal.py").write_text(VANDAL)
    vandalised = Simulator(load_scenario("scenario.toml", ['controller.detumble_factory="vandal.py:make"'])).run()
    assert vandalised.error is None
    for key in ("b_meas_body_t", "q_bi_est_wxyz", "omega_bi_est_body_rad_s", "q_bi_wxyz"):
        assert vandalised.records[key].tobytes() == clean[key].tobytes(), key


@pytest.mark.parametrize("source, says", [
    ("def make(scenario)\n    pass\n", "loading 'law.py' failed: SyntaxError: expected ':' (law.py, line 1)"),
    ("raise RuntimeError('no licence')\n", "loading 'law.py' failed: RuntimeError: no licence"),
    ("import no_such_dependency_x\n", "loading 'law.py' failed: ModuleNotFoundError: No module named "
                                      "'no_such_dependency_x'"),
    ("import sys\nsys.exit(3)\n", "loading 'law.py' failed: SystemExit: 3"),
    ("def make(scenario):\n    raise KeyError('gain')\n", "failed: KeyError: 'gain'"),
    ("import sys\ndef make(scenario):\n    sys.exit(0)\n", "failed: SystemExit: 0"),
    ("def make(scenario):\n    return lambda nav, mode: None\n", "it returned function, not a law of one mode"),
    ("def make(scenario):\n    return 42\n", "it returned int, not a law of one mode"),
])
def test_code_that_fails_to_load_is_one_line_and_exit_2(in_tmp, capsys, source, says):
    (in_tmp / "law.py").write_text(source)
    out = in_tmp / "out"
    assert main(["run", "scenario.toml", "--out", str(out), "--quiet"]) == 2
    line = one_error_line(capsys)
    assert "controller.detumble_factory = 'law.py:make'" in line and says in line, line
    assert not out.exists()


@pytest.mark.parametrize("overrides, says", [
    (['controller.type=off', 'controller.factory="law.py:make"', "controller.detumble_law=momentum",
      'controller.detumble_factory=""'],
     "controller.factory = 'law.py:make' is not allowed: expected \"\" unless controller.type = \"python\""),
    (["controller.detumble_law=momentum"],
     "controller.detumble_factory = 'law.py:make' is not allowed: expected \"\" unless "
     "controller.detumble_law = \"python\""),
    (['controller.detumble_factory=""'], "controller.detumble_factory = '' is not allowed"),
    (["controller.type=off"], "controller.detumble_law = 'python' is not allowed: expected a shipped law unless "
                              "controller.type = \"acs\""),
    (["controller.spin_law=pd"], "controller.spin_law = 'pd' is not allowed: expected 'wheel_rate' or 'python'"),
    (["controller.law_budget_s=0"], "controller.law_budget_s = 0.0 is not allowed"),
])
def test_a_factory_where_it_does_not_fit_is_refused(in_tmp, capsys, overrides, says):
    _law(in_tmp, "pass")
    argv = ["run", "scenario.toml", "--out", str(in_tmp / "out"), "--quiet"]
    for o in overrides:
        argv += ["--set", o]
    assert main(argv) == 2
    assert says in one_error_line(capsys)


SWEEP = """
[sweep]
name = "user-law"
scenario = "scenario.toml"
runs = 2
seed = 3
duration_s = 4.0
"""


def test_a_batch_records_a_failing_law_and_goes_on_and_refuses_to_resume_on_other_code(in_tmp, capsys):
    _law(in_tmp, "sys.exit(0)")
    (in_tmp / "sweep.toml").write_text(SWEEP)
    out = in_tmp / "batch"
    assert main(["batch", "sweep.toml", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("raised SystemExit" in r["error"] for r in rows)
    capsys.readouterr()
    _law(in_tmp, "pass")  # the law is edited before the batch is resumed
    assert main(["batch", "sweep.toml", "--out", str(out), "--workers", "1", "--quiet", "--resume"]) == 2
    line = one_error_line(capsys)
    assert "--resume refused: controller.detumble_factory's code changed" in line and "law.py sha256" in line


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_a_run_past_its_budget_is_stopped_and_the_batch_goes_on(in_tmp, capsys, executor):
    """A law that stalls a little at every call, within its own budget: the whole run runs past
    --run-timeout, is stopped and recorded as failed, and the batch finishes; on the process pool
    (a timer signal in the worker) and on Dask (raised into the worker's thread)."""
    if executor == "dask":
        pytest.importorskip("dask.distributed", reason="dask.distributed is an optional extra "
                            "(pip install 'aosat-mj[dask]'): Dask path not tested")
    _law(in_tmp, "time.sleep(0.05)")  # 0.05 s a call from t = 2 s: the 4 s run takes about 1 s more
    (in_tmp / "sweep.toml").write_text(SWEEP)
    out = in_tmp / "batch"
    assert main(["batch", "sweep.toml", "--out", str(out), "--workers", "1", "--quiet", "--run-timeout", "0.5",
                 "--executor", executor]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("took longer than --run-timeout = 0.5 s" in r["error"] for r in rows)


def test_a_bad_run_timeout_is_refused(in_tmp, capsys):
    _law(in_tmp, "pass")
    (in_tmp / "sweep.toml").write_text(SWEEP)
    assert main(["batch", "sweep.toml", "--out", str(in_tmp / "b"), "--run-timeout", "0"]) == 2
    assert "--run-timeout = 0.0 is not allowed" in capsys.readouterr().err
