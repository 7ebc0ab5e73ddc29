"""The command line a Python user expects: --version, help with examples, the shipped lists, batch --set,
and progress bars that neither clutter a log nor lie about a run that stops early."""

from __future__ import annotations

import io

import pyarrow.parquet as pq
import pytest

from aosat_mj import __version__
from aosat_mj.batch.sweep import builtin_sweeps
from aosat_mj.apps.cli import build_parser, main
from aosat_mj.loading import builtin_scenarios, load_scenario
from aosat_mj.simulator import Simulator

SUBCOMMANDS = ("info", "run", "batch", "report", "scenarios", "sweeps")


def test_version(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"aosat-mj {__version__}"


@pytest.mark.parametrize("command", (None, *SUBCOMMANDS))
def test_help_has_an_example_and_no_markup(command, capsys):
    with pytest.raises(SystemExit):
        main(["--help"] if command is None else [command, "--help"])
    text = capsys.readouterr().out
    assert "example" in text and "aosat-mj " in text.split("example", 1)[1]
    assert "``" not in text and ":class:" not in text and ":func:" not in text
    assert "--list" not in text  # there is no such flag: the lists are subcommands


def test_the_shipped_lists(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_scenarios()
    assert main(["sweeps"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_sweeps()
    assert all(" runs  " in line for line in lines)


def test_batch_takes_set_like_run(tmp_path):
    out = tmp_path / "b"
    assert main(["batch", "detumble-mc", "--out", str(out), "--quick", "--quiet", "--workers", "1",
                 "--set", "scenario.duration_s=3.0", "--set", "initial.omega_body_rpm=[1.0, 0.0, 0.0]"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert rows and all(r["status"] == "ok" for r in rows)
    assert all(r["out.duration_s"] == pytest.approx(3.0) for r in rows)
    # The dispersion of the initial rate is fixed by --set: every run starts the same.
    assert len({r["command"].split("--seed")[0] for r in rows}) == 1
    assert "initial.omega_body_rpm=[1.0, 0.0, 0.0]" in rows[0]["command"]


def test_a_bad_batch_set_is_one_line(tmp_path, capsys):
    assert main(["batch", "detumble-mc", "--out", str(tmp_path / "b"), "--set", "nonsense"]) == 2
    assert "--set 'nonsense' is not allowed" in capsys.readouterr().err


def test_no_progress_bar_off_a_terminal(tmp_path, capsys):
    assert main(["run", "detumble", "--duration", "2", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "step/s" not in err and "%|" not in err


def test_a_run_stopped_early_fills_its_progress_bar(monkeypatch):
    """stop_on_mode ends a run before its duration: the bar ends at 100 %, not where the duration would."""
    import tqdm

    bars = []
    real = tqdm.tqdm

    def recording_bar(*args, **kwargs):
        bar = real(*args, file=io.StringIO(), **{**kwargs, "delay": 0.0})
        bars.append(bar)
        return bar

    monkeypatch.setattr(tqdm, "tqdm", recording_bar)
    scenario = load_scenario("detumble", ["initial.omega_body_rpm=[0.05, 0.0, 0.0]",
                                          "mode_manager.detumble_hold_s=5.0"], duration_s=60.0)
    result = Simulator(scenario).run(progress=True, stop_on_mode="nominal")
    assert result.summary["ended_by"] == "stop_on_mode" and result.summary["duration_s"] < 30.0
    (bar,) = bars
    assert bar.n == bar.total and bar.total < 300


def test_batch_set_of_the_seed_is_refused(tmp_path, capsys):
    assert main(["batch", "detumble-mc", "--out", str(tmp_path / "b"), "--set", "scenario.seed=3"]) == 2
    assert "each run's seed is drawn from the sweep's [sweep] seed" in capsys.readouterr().err


def test_the_readme_python_snippet_runs_from_any_folder(tmp_path):
    """Every ```python block of the README, run as a user would paste it, outside the repository."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert blocks
    for code in blocks:
        done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300, env={k: v for k, v in __import__("os").environ.items()
                                                if k != "PYTHONPATH"})
        assert done.returncode == 0, done.stderr[-2000:]
        # The damper takes 5 rpm per axis (0.91 rad/s) to 0.067 rad/s within the orbit.
        assert float(done.stdout.split()[-1]) < 0.1
