"""Your own controller: ``controller.type = "python"`` with a factory, in runs and batches.

The example package (examples/rate_damper) is flown through ``aosat-mj batch``
on the local pool and each run compared with the same run flown alone, bit
for bit; the example law is checked by hand; every way a factory can be
wrong is a one-line error with exit code 2, before anything is written.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from aosat_mj.apps.cli import main
from aosat_mj.loading import load_scenario
from aosat_mj.errors import ConfigError
from aosat_mj.simulator import Simulator
from examples.rate_damper.laws import RateDamper
from batch_helpers import one_error_line, rerun_command, same, untimed
from law_inputs import OMEGA_OI_BODY, readings

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "rate_damper"
FACTORY_FILE = "examples/rate_damper/laws.py:make"


@pytest.fixture
def at_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # the example's factory names its file relative to the root


def test_the_example_flies_through_a_batch_as_it_flies_alone(at_root, tmp_path):
    out = tmp_path / "out"
    assert main(["batch", str(EXAMPLE / "gains.toml"), "--out", str(out), "--workers", "2", "--quiet",
                 "--quick"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)
    finals, inputs = [], []
    for i, row in enumerate(rows):
        doc = json.loads((out / "runs" / f"run_{i:06d}.json").read_text())
        inputs.append(doc["inputs"])
        scenario, summary = rerun_command(doc["command"])
        assert scenario.controller.type == "python"
        assert list(scenario.controller.parameters) == doc["grid"]["controller.parameters"]
        assert same(untimed(summary), untimed(doc["summary"]))
        finals.append(row["out.final_rate_rad_s"])
    # One tumble at each gain, and each damps it (at 5 rpm every gain asks for more than
    # the coils' ~1e-5 N m, so in a minute they differ by little).
    assert inputs[0] == inputs[1] == inputs[2]
    initial = np.linalg.norm([3.0, -4.0, 2.0]) * np.pi / 30.0  # [rad/s] the [quick.set] tumble
    assert all(f < initial for f in finals) and len(set(finals)) == 3


def test_the_example_flies_on_dask_as_on_the_process_pool(at_root, tmp_path):
    pytest.importorskip("dask.distributed", reason="dask.distributed is an optional extra "
                                                   "(pip install 'aosat-mj[dask]'): Dask path not tested")
    sweep = str(EXAMPLE / "gains.toml")
    for executor in ("dask", "local"):
        assert main(["batch", sweep, "--out", str(tmp_path / executor), "--workers", "2", "--quiet", "--quick",
                     "--executor", executor]) == 0
    for i in range(3):
        a, b = (json.loads((tmp_path / d / "runs" / f"run_{i:06d}.json").read_text()) for d in ("dask", "local"))
        assert a["command"] == b["command"] and same(untimed(a["summary"]), untimed(b["summary"]))


def test_the_example_law_by_hand():
    # tau = -k_d (omega - omega_OI): omega = (0.1, -0.2, 0.05), omega_OI = (0, -1.13e-3, 0).
    nav = readings(omega=(0.1, -0.2, 0.05), omega_oi=OMEGA_OI_BODY)
    cmd = RateDamper(2e-4)(nav, "detumble")
    np.testing.assert_array_equal(cmd.torque_body_nm, -2e-4 * (np.array([0.1, -0.2, 0.05]) - OMEGA_OI_BODY))
    assert cmd.wheel_torque_bus_nm == 0.0 and cmd.dipole_body_am2 is None
    with pytest.raises(ValueError, match="expected k_d > 0"):
        RateDamper(0.0)


def test_a_factory_by_module_path_and_the_python_api():
    # Importable by name (the test's path has the root), and as Simulator(controller=...).
    by_name = load_scenario(str(EXAMPLE / "detumble.toml"),
                            ['controller.factory="examples.rate_damper.laws:make"'], duration_s=5.0)
    a = Simulator(by_name).run().summary
    plain = load_scenario(str(EXAMPLE / "detumble.toml"), ["controller.type=off", 'controller.factory=""'],
                          duration_s=5.0)
    b = Simulator(plain, controller=RateDamper(2e-4)).run().summary
    assert a["final_rate_rad_s"] == b["final_rate_rad_s"]


@pytest.mark.parametrize("overrides, says", [
    (['controller.factory=""'], "controller.factory = '' is not allowed"),
    (['controller.factory="no colon"'], "expected \"package.module:name\""),
    (['controller.factory="1bad.name:make"'], "is not allowed"),
    (['controller.factory="no_such_package_x.laws:make"'], "no module 'no_such_package_x'"),
    (['controller.factory="missing/file.py:make"'], "no file"),
    (['controller.factory="examples.rate_damper.laws:absent"'], "has no callable 'absent'"),
    (['controller.factory="examples.rate_damper.laws:DEFAULT_KD_NMS"'], "has no callable"),
    (['controller.factory="examples.rate_damper:__doc__"'], "has no callable"),
    (["controller.parameters=[1.0, 2.0]"], "refused the scenario: controller.parameters = [1.0, 2.0]"),
    (["controller.parameters=[-1.0]"], "expected k_d > 0"),
    (["controller.parameters=['a']"], "controller.parameters = ['a'] is not allowed"),
])
def test_a_bad_factory_is_one_line_and_exit_2(at_root, overrides, says, capsys, tmp_path):
    with pytest.raises(ConfigError, match=None) as info:
        load_scenario(str(EXAMPLE / "detumble.toml"), overrides)
    assert says in str(info.value) and "\n" not in str(info.value)
    out = tmp_path / "out"
    argv = ["run", str(EXAMPLE / "detumble.toml"), "--out", str(out), "--quiet"]
    for o in overrides:
        argv += ["--set", o]
    assert main(argv) == 2
    assert says in one_error_line(capsys)
    assert not out.exists()  # refused before anything is written


def test_a_factory_that_returns_no_controller(tmp_path, monkeypatch):
    (tmp_path / "bad_laws.py").write_text("def make(scenario):\n    return 42\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match="it returned int, not a controller"):
        load_scenario(str(EXAMPLE / "detumble.toml"), ['controller.factory="bad_laws.py:make"'])
