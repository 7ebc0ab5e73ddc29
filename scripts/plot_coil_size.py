#!/usr/bin/env python3
"""P(requirement 3) against coil size, per de-tumble law, from a coil-size batch's report.

    aosat-mj batch coil-size --out coil/ && aosat-mj report coil/
    python scripts/plot_coil_size.py coil/report.json -o docs/coil_size.png

Reads the report's per-grid-point R3 rows (``flight.max_dipole_am2`` x
``controller.detumble_law``), draws each law's probability with its 95 % Wilson
interval and the 0.95 target, and prints, per law, the smallest coil whose
P(R3) reaches 0.95, and the smallest that also has the interval's lower bound
above 0.9 (the Monte Carlo target), as JSON. Needs
matplotlib (``pip install "aosat-mj[plot]"``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

TARGET = 0.95  # P(R3) the coil must give
LOWER_TARGET = 0.9  # ... with the Wilson interval's lower bound above this
SIZE_KEY, LAW_KEY = "grid.flight.max_dipole_am2", "grid.controller.detumble_law"


def curves(report: dict) -> dict[str, list[tuple[float, float, float, float]]]:
    """{law: [(size [A m^2], P, low, high), ...] by size} from the report's grid points."""
    out: dict[str, list] = {}
    for point in report["by_grid_point"]:
        r3 = point["requirements"]["R3"]
        if r3["probability"] is None:
            continue
        law, size = point["grid"].get(LAW_KEY, "default"), float(point["grid"][SIZE_KEY])
        out.setdefault(law, []).append((size, r3["probability"], *r3["ci95"]))
    return {law: sorted(rows) for law, rows in out.items()}


def smallest(rows, lower: bool = False) -> float | None:
    """The smallest coil with P >= 0.95 (and, with ``lower``, its lower bound > 0.9)."""
    return next((size for size, p, low, _ in rows if p >= TARGET and (not lower or low > LOWER_TARGET)), None)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", help="report.json written by aosat-mj report")
    parser.add_argument("-o", "--output", default="coil_size.png", help="PNG to write")
    args = parser.parse_args(argv)
    report = json.loads(Path(args.report).read_text())
    if SIZE_KEY not in report.get("grid_axes", []):
        print(f"plot_coil_size: {args.report} has no {SIZE_KEY[5:]} grid axis", file=sys.stderr)
        return 2
    data = curves(report)
    print(json.dumps({law: {"smallest_coil_p95_am2": smallest(rows),
                            "smallest_coil_p95_low90_am2": smallest(rows, lower=True),
                            "points": [dict(zip(("coil_am2", "p", "low", "high"), r)) for r in rows]}
                      for law, rows in data.items()}, indent=1))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_coil_size: matplotlib is the optional [plot] extra; no figure", file=sys.stderr)
        return 0
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for law, rows in data.items():
        size, p, low, high = (list(c) for c in zip(*rows))
        ax.errorbar(size, p, yerr=[[a - b for a, b in zip(p, low)], [b - a for a, b in zip(p, high)]],
                    marker="o", capsize=3, label=law)
    ax.axhline(TARGET, color="k", lw=0.8, ls="--", label=f"P = {TARGET:g}")
    ax.set_xlabel("coil dipole limit per axis [A m$^2$]")
    ax.set_ylabel("P(de-tumbled within 6 orbits)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"requirement 3, {report['n_rows']} runs (95 % Wilson intervals)")
    fig.savefig(args.output, dpi=110)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
