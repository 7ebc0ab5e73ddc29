"""Helpers of the batch tests: comparing runs bit for bit, flying a stored command, reading one error line."""

import shlex

from aosat_mj.batch import flatten_summary
from aosat_mj.apps.cli import build_parser
from aosat_mj.loading import load_scenario
from aosat_mj.simulator import Simulator

TIMING = {"wall_time_s", "real_time_factor"}  # the only summary values a rerun may change

# The smallest sweep: two one-second tumbles.
TINY_SWEEP = """
[sweep]
scenario = "tumble"
runs = 2
seed = 1
duration_s = 1.0
"""


def same(a: dict, b: dict) -> bool:
    """Equal bit for bit: repr tells -0.0 from 0.0 and compares NaN with NaN."""
    return {k: repr(v) for k, v in a.items()} == {k: repr(v) for k, v in b.items()}


def untimed(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


def rerun_command(command: str):
    """Fly a stored command in this process, as ``aosat-mj run`` would; its flattened summary."""
    argv = shlex.split(command)
    assert argv[:2] == ["aosat-mj", "run"]
    args = build_parser().parse_args(argv[1:])
    scenario = load_scenario(args.scenario, args.overrides, duration_s=args.duration, seed=args.seed)
    return scenario, flatten_summary(Simulator(scenario).run().summary)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("aosat-mj: error: "), err
    return lines[0]
