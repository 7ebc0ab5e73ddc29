"""``aosat-mj info`` and its bad-input handling, run as a user would."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from aosat_mj.apps.cli import main


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m aosat_mj`` in a clean environment (the installed package when cwd is elsewhere)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-m", "aosat_mj", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


def test_info_json_keys(capsys):
    assert main(["info", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("mass_kg", "com_body_m", "inertia_body_kgm2", "principal_moments_kgm2",
                "n_particles", "wheel"):
        assert key in report
    assert set(report["wheel"]) >= {"inertia_kgm2", "max_torque_nm", "max_speed_rpm"}
    assert len(report["com_body_m"]) == 3
    assert len(report["inertia_body_kgm2"]) == 3 and len(report["inertia_body_kgm2"][0]) == 3
    assert report["principal_moments_kgm2"] == sorted(report["principal_moments_kgm2"])
    assert report["n_particles"] == 0
    assert "envelope" not in report


def test_info_envelope_and_particles_json(capsys):
    assert main(["info", "--particles", "50", "--envelope", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_particles"] == 50
    assert len(report["envelope"]) == 26
    assert set(report["envelope"][0]) >= {"regolith_at_body_m", "com_body_m", "inertia_body_kgm2"}


def test_info_text(capsys):
    assert main(["info", "--envelope"]) == 0
    out = capsys.readouterr().out
    assert "2.9700 kg" in out and "Inertia envelope" in out


@pytest.mark.parametrize("args, names", [
    (["info", "--particles", "-3"], "--particles"),
    (["info", "--particles", "many"], "--particles"),
    (["info", "--particles", "100", "--radius-mm", "20"], "regolith.count"),
    (["info", "--regolith-mass-kg", "0"], "regolith.mass_kg"),
    (["info", "--regolith-mass-kg", "-1"], "regolith.mass_kg"),
    (["info", "--model", "/no/such/model.xml"], "model"),
    (["frobnicate"], "frobnicate"),
])
def test_bad_input_is_one_line_exit_2(args, names):
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aosat-mj: error:"), result.stderr
    assert names in lines[0]
    assert "Traceback" not in result.stderr


def test_malformed_model_file(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='bus'>")
    result = run_cli("info", "--model", str(bad))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "bad.xml" in result.stderr


def test_models_found_from_any_directory(tmp_path):
    """From a foreign cwd the interpreter imports the installed package, not the checkout.

    After a plain ``pip install .`` (what CI does) that is the wheel, which
    carries models/ inside the package; this checks it is found there.
    """
    code = ("import aosat_mj.resources as r; import pathlib; "
            "print(r.default_model_path()); print(r.scenarios_dir())")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env=env, check=True).stdout.split()
    assert Path(out[0]).is_file() and Path(out[1]).is_dir()
    assert run_cli("info", "--json", cwd=tmp_path).returncode == 0
