#!/usr/bin/env python3
"""The estimator's consistency over seeded runs (aosat_mj.consistency); prints JSON.

Flies ``--seeds`` runs of each scenario (seeds 0..N-1, on a process pool) and compares
the estimate's errors with the 3-sigma it reports, per phase and lighting: the run-
averaged NEES against its 95 % band, the share of samples outside 3-sigma per axis, and
the mean error over sigma per axis (a systematic error shows there).

    python scripts/filter_consistency.py nominal knowledge --seeds 20
    python scripts/filter_consistency.py knowledge --seeds 20 --set estimator.magnetometer_sigma_rad=0.05
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os

from aosat_mj.batch.executors import mp_context
from aosat_mj.consistency import QUANTITIES, consistency
from aosat_mj.loading import load_scenario
from controllers.mode_manager import MODES

KEEP = ("t_s", "mode", "ad_status", "eclipse", *(k for pair in QUANTITIES.values() for k in pair))


def fly(job: tuple[str, int, tuple[str, ...], float | None]) -> dict:
    """One seeded run's records that the consistency needs."""
    from aosat_mj.simulator import Simulator

    name, seed, overrides, duration_s = job
    records = Simulator(load_scenario(name, overrides, seed=seed, duration_s=duration_s)).run().records
    return {key: records[key] for key in KEEP}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="+", help="shipped scenario names or .toml files")
    parser.add_argument("--seeds", type=int, default=20, help="runs per scenario (default 20)")
    parser.add_argument("--settle", type=float, default=600.0, help="[s] left out after entering a phase")
    parser.add_argument("--duration", type=float, default=None, help="[s] instead of the scenario's")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    args = parser.parse_args(argv)
    out = {}
    with cf.ProcessPoolExecutor(args.workers, mp_context=mp_context()) as pool:
        for name in args.scenarios:
            jobs = [(name, seed, tuple(args.overrides), args.duration) for seed in range(args.seeds)]
            runs = list(pool.map(fly, jobs))
            out[name] = consistency(runs, MODES, settle_s=args.settle)
    out["overrides"] = args.overrides
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
