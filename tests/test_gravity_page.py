"""``aosat-mj gravity RUN_DIR``: the page from a flown loose-bed run, and its refusals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from aosat_mj.apps.cli import main
from aosat_mj.constants import RAD_S_PER_RPM

SCENARIO = """
[scenario]
duration_s = 70.0
[initial]
rate_frame = "orbit"
mode = "nominal"
[regolith]
count = 20
[controller]
type = "acs"
[[events]]
t_s = 1.0
action = "release"
[[events]]
t_s = 5.0
action = "mode"
value = "spin"
[[events]]
t_s = 50.0
action = "mode"
value = "despin"
"""


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("gravity")
    (root / "spin.toml").write_text(SCENARIO)
    for fmt in ("npz", "parquet"):
        assert main(["run", str(root / "spin.toml"), "--format", fmt, "--full-rate", "--out", str(root / fmt),
                     "--quiet"]) == 0
    return root


def test_the_page_gives_each_phase_and_the_steady_spin_its_omega_squared_r(flown, capsys):
    out = flown / "page"
    assert main(["gravity", str(flown / "npz"), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    result = json.loads((out / "gravity.json").read_text())
    assert list(result["phases"]) == ["spin-up", "steady spin", "de-spin"] and result["floor"] == "+z"
    steady = result["phases"]["steady spin"]
    with np.load(flown / "npz" / "records.npz") as f:
        rho = f["regolith_com_body_m"][-300] - f["com_body_m"][-300]
    # At the end of the spin, the rate within 0.5 % of 1 rpm: omega^2 r at the bed's centre, to
    # the 2 % its settling centre moves from the phase's mean, where the page takes it.
    want = (RAD_S_PER_RPM**2 * np.hypot(rho[1], rho[2])) / 9.80665 * 1e3
    assert steady["reference_milli_g"][1] == pytest.approx(want, rel=0.03)
    assert 0.0 < steady["usable_fraction"][0] <= steady["usable_fraction"][1] < 1.0
    assert "grains_coriolis_share_p99" in steady
    assert "| steady spin |" in (out / "gravity.md").read_text()


def test_a_parquet_run_gives_the_chamber_without_the_grains(flown):
    assert main(["gravity", str(flown / "parquet"), "--quiet"]) == 0
    steady = json.loads((flown / "parquet" / "gravity.json").read_text())["phases"]["steady spin"]
    assert "grains_milli_g_median" not in steady and steady["reference_milli_g"][0] > 0.0


def _spoil_npz(path):
    path.write_bytes(b"not a zip file")


def _drop_mode(path):
    with np.load(path) as f:
        kept = {k: f[k] for k in f.files if k != "mode"}
    np.savez(path, **kept)


def _no_spin_rate(path):
    doc = json.loads(path.read_text())
    doc["spin"]["spin_rate_rpm"] = "fast"
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize("args, spoil, words", [
    (["--spacing-mm", "-2"], None, "--spacing-mm = -2.0 is not allowed"),
    (["--spacing-mm", "0.5"], None, "grid points"),
    (["--spacing-mm", "inf"], None, "expected a finite number"),
    ([], ("records.npz", _spoil_npz), "cannot be read"),
    ([], ("records.npz", _drop_mode), "lacks the record 'mode'"),
    ([], ("scenario.json", _no_spin_rate), "spin.spin_rate_rpm = 'fast'"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(flown, tmp_path, capsys, args, spoil, words):
    run = tmp_path / "run"
    shutil.copytree(flown / "npz", run)
    if spoil is not None:
        spoil[1](run / spoil[0])
    assert main(["gravity", str(run), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err and "Traceback" not in err
    assert not (run / "gravity.md").exists() and not (run / "gravity.json").exists()


def test_a_folder_without_records_is_refused(tmp_path, capsys):
    assert main(["gravity", str(tmp_path)]) == 2
    assert "expected a folder with records.npz" in capsys.readouterr().err
