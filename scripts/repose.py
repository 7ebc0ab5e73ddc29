#!/usr/bin/env python3
"""The bed's angle of repose in the spinning chamber, for a set of rolling resistances; prints JSON.

Each case settles the bed on the far wall at 1 rpm for ``--settle`` s, then tilts
the chamber at ``--rate`` deg/s to ``--max-tilt`` deg (``aosat_mj.apps.repose``), and
reports the tilt at which the bed failed and its repose angle (the median slope
from the failure to 65 deg of tilt). Cases run in parallel on ``--workers``
processes. ``--plot FILE`` draws the slope against the tilt (needs matplotlib).

    python scripts/repose.py --count 1000 --rolling 0 0.2 0.25 0.3 --plot docs/repose.png
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

from aosat_mj.physics.bed import LooseRegolith
from aosat_mj.apps.repose import tilt_test


def case(count: int, rolling: float, wall_friction: float, settle_s: float, rate_deg_s: float,
         max_tilt_deg: float, seed: int) -> dict:
    bed = LooseRegolith(count=count, rolling_friction=rolling, torsional_friction=rolling,
                        wall_friction=wall_friction, seed=seed)
    t0 = time.perf_counter()
    run = tilt_test(bed, settle_s=settle_s, tilt_rate_deg_s=rate_deg_s, max_tilt_deg=max_tilt_deg)
    return {"count": count, "rolling_friction": rolling, "torsional_friction": rolling,
            "friction": bed.friction, "wall_friction": wall_friction, "seed": seed,
            "failure_tilt_deg": run.failure_tilt_deg, "repose_angle_deg": run.repose_angle_deg,
            "wall_s": time.perf_counter() - t0, "tilt_deg": run.tilt_deg, "slope_deg": run.slope_deg}


def plot(cases: list[dict], path: str, rate_deg_s: float) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ax.plot([0, 90], [0, 90], color="0.8", lw=1, label="surface turning with the chamber")
    for c in cases:
        ax.plot(c["tilt_deg"], c["slope_deg"], lw=1.2,
                label=f"mu_r = {c['rolling_friction']:g}: repose {c['repose_angle_deg']:.1f} deg")
    ax.axhspan(37, 43, color="tab:orange", alpha=0.15, label="angular grains, about 40 deg (Kleinhans 2011)")
    ax.set_xlabel("chamber tilt [deg]")
    ax.set_ylabel("free-surface slope [deg]")
    ax.set_title(f"{cases[0]['count']} grains, 1 rpm, tilted at {rate_deg_s:g} deg/s", fontsize=10)
    ax.set_xlim(0, max(max(c["tilt_deg"]) for c in cases))
    ax.set_ylim(-10, 60)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--rolling", type=float, nargs="+", default=[0.0, 0.2, 0.25, 0.3],
                        help="rolling (and torsional) friction coefficients to try")
    parser.add_argument("--wall-friction", type=float, default=0.0, help="0: the grain's own (default)")
    parser.add_argument("--settle", type=float, default=20.0, help="settling time [s]")
    parser.add_argument("--rate", type=float, default=0.25, help="tilt rate [deg/s]")
    parser.add_argument("--max-tilt", type=float, default=70.0, help="[deg]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--plot", help="write the slope-against-tilt figure here")
    args = parser.parse_args(argv)
    with ProcessPoolExecutor(args.workers) as pool:
        cases = list(pool.map(case, *zip(*[(args.count, r, args.wall_friction, args.settle, args.rate,
                                            args.max_tilt, args.seed) for r in args.rolling])))
    if args.plot:
        plot(cases, args.plot, args.rate)
    print(json.dumps({"cases": cases}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
