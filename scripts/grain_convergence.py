#!/usr/bin/env python3
"""The loose bed's observables against its grain count, at the same mass and spin profile; prints JSON.

Flies ``spin-loose`` (release at 10 s, spin-up to 1 rpm at 60 s, de-spin at 200 s,
300 s) with ``regolith.count`` = each of ``--counts`` and the same 0.25 kg, and
reports per count:

- ``com_shift_mm``: how far the system centre of mass moved in body axes from the
  release to the end of the held spin (200 s) [mm];
- ``jxx_change_rel``: the change of the system's J_xx (about the spin axis), its largest
  in the spin against its value at the release, relative;
- ``peak_coning_deg``, ``energy_dissipated_bed_j``, ``spinup_energy_dissipated_bed_j``
  and ``bed_gravity_milli_g`` (the centrifugal gravity at the bed's centre of mass in
  the held spin) from the run's summary;
- ``wall_s``, the run's wall time.

Each observable is compared with its value at the largest count: ``converged_at``
names, per observable, the smallest count within ``--tolerance`` of it (relative)
from which every larger count stays within it too; None when only the largest is.

    python scripts/grain_convergence.py --counts 100 300 1000 3000 --workers 2 > docs/grain_convergence.json
    python scripts/grain_convergence.py --input docs/grain_convergence.json --plot docs/grain_convergence.png

``--plot FILE`` draws each observable over its value at the largest count (needs
matplotlib); ``--input JSON`` reads the rows of an earlier run instead of flying.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from aosat_mj.loading import load_scenario
from aosat_mj.constants import STANDARD_GRAVITY_M_S2
from aosat_mj.simulator import Simulator

OBSERVABLES = ("com_shift_mm", "jxx_change_rel", "peak_coning_deg", "energy_dissipated_bed_j",
               "spinup_energy_dissipated_bed_j", "bed_gravity_milli_g")


def fly(count: int, seed: int) -> dict:
    scenario = load_scenario("spin-loose", [f"regolith.count={count}"], seed=seed)
    t0 = time.perf_counter()
    result = Simulator(scenario).run()
    wall = time.perf_counter() - t0
    rec, summary = result.records, result.summary
    t = rec["t_s"]
    release = int(np.searchsorted(t, summary["release"]["t_s"]))
    held = int(np.searchsorted(t, 200.0)) - 1
    spin = (t >= 60.0) & (t <= 200.0)
    jxx = rec["inertia_body_kgm2"][:, 0, 0]  # [kg m^2] about body x, the spin axis
    com = rec["com_body_m"]
    return {
        "count": count, "seed": seed, "error": result.error, "wall_s": wall,
        "com_shift_mm": float(np.linalg.norm(com[held] - com[release]) * 1e3),
        "jxx_change_rel": float(np.max(jxx[spin]) / jxx[release] - 1.0),
        "peak_coning_deg": summary["peak_coning_deg"],
        "energy_dissipated_bed_j": summary["energy_dissipated_bed_j"],
        "spinup_energy_dissipated_bed_j": summary["spinup_energy_dissipated_bed_j"],
        "bed_gravity_milli_g": summary["bed_gravity_m_s2"] / STANDARD_GRAVITY_M_S2 * 1e3,
    }


def converged_at(rows: list[dict], tolerance: float) -> dict:
    """Per observable, the smallest count from which every count is within ``tolerance`` of the largest's."""
    rows = sorted(rows, key=lambda r: r["count"])
    out = {}
    for name in OBSERVABLES:
        reference = rows[-1][name]
        within = [abs(r[name] - reference) <= tolerance * abs(reference) for r in rows]
        first = len(rows) - 1
        while first > 0 and within[first - 1]:
            first -= 1
        out[name] = rows[first]["count"] if first < len(rows) - 1 or len(rows) == 1 else None
    return out


LABELS = {"com_shift_mm": "centre-of-mass shift", "jxx_change_rel": "change of J_xx",
          "peak_coning_deg": "peak coning", "energy_dissipated_bed_j": "energy dissipated",
          "spinup_energy_dissipated_bed_j": "dissipated in the spin-up", "bed_gravity_milli_g": "milli-g at the bed"}


def plot(rows: list[dict], tolerance: float, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(rows, key=lambda r: r["count"])
    counts = [r["count"] for r in rows]
    fig, (ax, ax_j) = plt.subplots(1, 2, figsize=(9.6, 4.0), dpi=120, gridspec_kw={"width_ratios": [3, 2]})
    ax.axhspan(1 - tolerance, 1 + tolerance, color="0.9", label=f"+-{tolerance:.0%} of the {counts[-1]}-grain value")
    for name in OBSERVABLES:
        if name != "jxx_change_rel":
            ax.plot(counts, [r[name] / rows[-1][name] for r in rows], "o-", lw=1.2, ms=4, label=LABELS[name])
    ax.set_ylabel(f"over the value at {counts[-1]} grains")
    ax.set_title("spin-loose: release, 1 rpm spin-up, hold, de-spin", fontsize=10)
    ax.legend(fontsize=7)
    ax_j.loglog(counts, [100 * r["jxx_change_rel"] for r in rows], "o-", color="tab:orange", lw=1.2, ms=4)
    ax_j.set_ylabel("change of J_xx from the release [%]")
    ax_j.set_title("change of J_xx: not converged", fontsize=10)
    for a in (ax, ax_j):
        a.set_xscale("log")
        a.set_xticks(counts, [str(c) for c in counts])
        a.set_xlabel("grains (0.25 kg in all)")
    fig.tight_layout()
    fig.savefig(path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[100, 300, 1000, 3000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tolerance", type=float, default=0.1, help="relative (default 0.1)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--input", help="the JSON of an earlier run: its rows, not flown again")
    parser.add_argument("--plot", help="write the figure here")
    args = parser.parse_args(argv)
    if args.input:
        with open(args.input) as f:
            rows = json.load(f)["rows"]
    else:
        counts = sorted(args.counts, reverse=True)  # the slowest first, so the pool ends together
        with ProcessPoolExecutor(args.workers) as pool:
            rows = sorted(pool.map(fly, counts, [args.seed] * len(counts)), key=lambda r: r["count"])
    if args.plot:
        plot(rows, args.tolerance, args.plot)
    print(json.dumps({"scenario": "spin-loose", "tolerance": args.tolerance, "rows": rows,
                      "converged_at": converged_at(rows, args.tolerance)}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
