#!/usr/bin/env python3
"""Plot a run's records (records.parquet) to a PNG: rates, wheel, torques, momentum.

    python scripts/plot_run.py out/records.parquet -o out/run.png

Needs matplotlib (``pip install "aosat-mj[plot]"``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from aosat_mj.outputs.recording import read_parquet


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("records", help="records.parquet written by aosat-mj run --out")
    parser.add_argument("-o", "--output", default="run.png", help="PNG to write")
    parser.add_argument("--title", default=None)
    parser.add_argument("--zoom", type=float, default=None, metavar="S",
                        help="show only the first S seconds of rates and wheel speed")
    args = parser.parse_args(argv)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_run: matplotlib is not installed: pip install 'aosat-mj[plot]'", file=sys.stderr)
        return 2

    r = read_parquet(args.records)
    t = r["t_s"] / 60.0
    z = slice(None) if args.zoom is None else r["t_s"] <= args.zoom
    tz, unit = (t[z], "min") if args.zoom is None or args.zoom > 300 else (r["t_s"][z], "s")
    xyz = ("x", "y", "z")
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=args.zoom is None,
                             constrained_layout=True)
    ax = axes[0, 0]
    for a in xyz:
        ax.plot(tz, r[f"omega_bi_body_rad_s_{a}"][z], lw=0.8, label=f"$\\omega_{a}$")
    ax.set_ylabel("body rate $\\omega_{BI}$ [rad/s]")
    ax.legend(loc="upper right", ncol=3)
    ax = axes[0, 1]
    ax.plot(tz, r["wheel_speed_rpm"][z], color="tab:red", lw=1)
    ax.set_ylabel("wheel speed [rpm]")
    if args.zoom is not None:
        for ax in axes[0]:
            ax.set_xlabel(f"time [{unit}]")
            ax.xaxis.set_tick_params(labelbottom=True)
    ax = axes[1, 0]
    for name, label in (("tau_gg_body_nm", "gravity gradient"), ("tau_drag_body_nm", "drag"),
                        ("tau_srp_body_nm", "SRP"), ("tau_mtq_body_nm", "magnetorquer")):
        mag = np.sqrt(sum(r[f"{name}_{a}"] ** 2 for a in xyz))
        if mag.max() > 0:
            ax.semilogy(t, mag, lw=0.8, label=label)
    ax.set_ylabel("|torque| [N m]")
    ax.set_xlabel("time [min]")
    ax.legend(loc="lower right", fontsize=8)
    ax = axes[1, 1]
    h = np.stack([r[f"h_total_eci_nms_{a}"] for a in xyz], axis=1)
    ax.plot(t, np.linalg.norm(h - h[0], axis=1) / np.linalg.norm(h[0]), color="k", lw=1)
    ax.set_ylabel("$|H(t) - H(0)| / |H(0)|$ (ECI)")
    ax.set_xlabel("time [min]")
    if args.title:
        fig.suptitle(args.title)
    fig.savefig(args.output, dpi=110)
    print(args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
