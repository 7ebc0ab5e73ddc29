#!/usr/bin/env python3
"""Reproduce the AOSAT-1 paper's results and check the requirements of its Table 1.

    python scripts/reproduce_paper.py --out paper/            # the full set, about 15 min
    python scripts/reproduce_paper.py --out paper/ --quick    # a smoke test, well under a minute
    python scripts/reproduce_paper.py --out paper-truth/ --set estimator.type=truth
                                      # the same on the true attitude: a perfect estimator

Writes to ``--out``:

- ``table3.md`` and ``table3.json``: de-tumble time against the initial rate
  (30-60 rpm on each axis) for the paper's PD law, for B-dot and for the
  momentum law (this model's default), beside the paper's column and the
  proved lower bound of any law with these coils (``aosat_mj.apps.detumble_limit``);
- ``fig5_detumble``, ``fig6_spin``, ``fig7_despin``, ``fig8_nominal`` (the
  default laws) and ``fig8_nominal_pd`` (the paper's PD law): each a
  ``.parquet`` of the records, a ``.rrd`` Rerun recording and, when matplotlib is
  installed, a ``.png`` of the angular velocities and Euler angles;
- ``requirements.md``: requirements 1-6, each PASS or FAIL with the measured
  figure and its margin, and where this model's assumptions differ from the paper's.
  Requirements 1 and 2 (rate and attitude knowledge) are read from the spin and
  nominal figures' runs: the 99th percentile of the estimate's error.

``--set section.key=value`` (repeatable) applies to every run.

Runs are spread over a process pool (``--workers``, default 2); each is a pure
function of its scenario and seed, so the order does not matter.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from aosat_mj.outputs import recording
from aosat_mj.loading import load_scenario
from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.apps.detumble_limit import detumble_limit
from aosat_mj.table1 import BY_ID, CONE_HALF_ANGLE_DEG, DETUMBLE_LIMIT_ORBITS, SETTLE_LIMIT_S, SPIN_TOLERANCE, met
from aosat_mj.truth.orbit_environment import orbit_period_s
from aosat_mj.apps.run import fly

ORBIT_S = orbit_period_s(load_scenario("detumble").orbit)  # [s] the paper's 400 km orbit
# Paper Table 3: de-tumble time [orbits] against the initial rate [rpm on each axis].
PAPER_TABLE_3 = {30: 5.32, 35: 5.77, 40: 6.05, 45: 6.43, 50: 6.93, 55: 7.10, 60: 7.60}
LAWS = {"pd": "PD (paper Eq. 14)", "bdot_gyro": "B-dot (gyro)", "momentum": "momentum (default)"}
# The nominal-pointing figures: the default law and the paper's.
NOMINAL_LAWS = {"fig8_nominal": "wheel-pitch (default)", "fig8_nominal_pd": "PD (paper Eq. 14)"}
MAX_ORBITS = 12.0
# The body must turn well under a radian while a command is held (docs/physics.md section 10):
# |omega| T <= 0.64 rad, i.e. 10 Hz up to 35 rpm on each axis and 20 Hz up to 60 rpm.
MAX_TURN_PER_CONTROL_RAD = 0.64


def control_period_s(rpm_each_axis: float) -> float:
    rate = rpm_each_axis * math.sqrt(3) * RAD_S_PER_RPM
    return 0.1 if rate * 0.1 <= MAX_TURN_PER_CONTROL_RAD else 0.05


def detumble_case(args: tuple[str, float, float, list[str]]) -> dict:
    """De-tumble from ``rpm`` on each axis with ``law``; stops once the mode manager hands over."""
    law, rpm, max_orbits, extra = args
    period = control_period_s(rpm)
    scenario = load_scenario("detumble", [f"controller.detumble_law={law}",
                                          f"initial.omega_body_rpm=[{rpm},{rpm},{rpm}]",
                                          f"physics.control_period_s={period}",
                                          "recording.decimation=10", "scenario.stop_on_mode=nominal", *extra],
                             duration_s=round(max_orbits * ORBIT_S / period) * period)  # on the control grid
    s = fly(scenario)
    return {"law": law, "rpm": rpm, "control_period_s": period,
            "detumble_time_orbits": s["detumble_time_orbits"], "wall_time_s": s["wall_time_s"],
            "error": s["error"]}


def bound_case(args: tuple[float, list[str]]) -> dict:
    """The proved lower bound on the de-tumble time from ``rpm`` on each axis [orbits]."""
    rpm, extra = args
    scenario = load_scenario("detumble", [f"initial.omega_body_rpm=[{rpm},{rpm},{rpm}]", *extra])
    return {"rpm": rpm, **detumble_limit(scenario)}


def figure_case(args: tuple[str, str, list[str], float | None, Path]) -> tuple[str, dict]:
    """One of Figs. 5-8: fly the scenario, writing NAME.parquet and NAME.rrd in ``out``; its summary."""
    name, scenario_name, overrides, duration, out = args
    if scenario_name == "detumble":  # the figure ends when the mode manager hands over
        overrides = [*overrides, "scenario.stop_on_mode=nominal"]
    scenario = load_scenario(scenario_name, overrides, duration_s=duration)
    return name, fly(scenario, rrd=out / f"{name}.rrd", records_path=out / f"{name}.parquet",
                     recording_name=name)


def plot_figure(path: Path, records: dict, title: str) -> bool:
    """Body rates and Euler angles relative to the orbit frame, from a flat records table."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    t = records["t_s"]
    scale, unit = (1 / ORBIT_S, "orbits") if t[-1] > 3 * ORBIT_S / 10 else (1.0, "s")
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for i, axis in enumerate("xyz"):
        a.plot(t * scale, records[f"omega_bo_body_rad_s_{axis}"], lw=0.8, label=f"$\\omega_{axis}$")
        b.plot(t * scale, np.rad2deg(records[f"euler321_bo_rad_{axis}"]), lw=0.8,
               label=("yaw", "pitch", "roll")[i])
    a.set_ylabel("$\\omega_{BO}$, body axes [rad/s]")
    b.set_ylabel("Euler 3-2-1 of B in O [deg]")
    for ax in (a, b):
        ax.set_xlabel(f"time [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def worst_last_orbit_deg(records: dict) -> float:
    """The largest angle of body z from nadir over the run's last orbit (or all of it) [deg]."""
    from aosat_mj.metrics import pointing_error_deg

    q = np.stack([records[f"q_bo_wxyz_{c}"] for c in "wxyz"], axis=1)
    last = records["t_s"] >= records["t_s"][-1] - ORBIT_S
    return float(np.max(pointing_error_deg(q[last])))


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def requirements_report(table: list[dict], figures: dict[str, dict], max_orbits: float,
                        laws: dict[str, str]) -> str:
    def row(rpm, law):
        return next(r for r in table if r["rpm"] == rpm and r["law"] == law)

    lines = ["# AOSAT-1 ACS requirements (paper Table 1)", "",
             "| # | requirement | measured | margin | verdict |", "|---|---|---|---|---|"]
    for req in (BY_ID["R1"], BY_ID["R2"]):
        key, limit, unit = req.metrics[0], req.limit, req.unit
        for fig, phase in (("fig8_nominal", "nominal"), ("fig6_spin", "spin")):
            s = figures[fig]
            value, gap = s.get(key), s.get("estimate_unavailable_fraction")
            lines.append(f"| {req.id[1:]} | {req.title}: {phase} (99th percentile of the error) | "
                         + ("no estimate | - | FAIL |" if value is None else
                            f"{value:.3g} {unit}, no estimate {100 * gap:.1f} % of the time | "
                            f"{limit / value:.2g} x | {verdict(bool(met(req.id, s)))} |"))
    for law, label in laws.items():
        r = row(35, law) if any(x["rpm"] == 35 for x in table) else row(table[0]["rpm"], law)
        t = r["detumble_time_orbits"]
        lines.append(f"| 3 | {BY_ID['R3'].title}, from {r['rpm']:g} rpm on each axis, {label} | "
                     + (f"not within the {max_orbits:g} orbits run | - | FAIL |" if t is None else
                        f"{t:.2f} orbits | {DETUMBLE_LIMIT_ORBITS - t:+.2f} orbits | {verdict(met('R3', r))} |"))
    for fig, label in NOMINAL_LAWS.items():
        nominal = figures[fig]
        cone, worst = nominal["time_in_cone_5deg_orbits"], nominal.get("worst_last_orbit_deg")
        lines.append(f"| 4 | {BY_ID['R4'].title} of its target (nadir), from 90 deg off, {label} | "
                     + (f"never in {nominal['duration_s'] / ORBIT_S:.1f} orbits; "
                        f"{nominal['pointing_error_deg']:.1f} deg at the end | "
                        f"{CONE_HALF_ANGLE_DEG - nominal['pointing_error_deg']:+.1f} deg | FAIL |"
                        if cone is None else
                        f"inside after {cone:.2f} orbits, {worst:.2f} deg at worst over the last orbit | "
                        f"{CONE_HALF_ANGLE_DEG - worst:+.2f} deg | {verdict(met('R4', nominal))} |"))
    spin = figures["fig6_spin"]
    rate = spin["spin_rate_rpm"]
    lines.append(f"| 5 | {BY_ID['R5'].title}, 1 rpm | "
                 + ("never settled | - | FAIL |" if rate is None else
                    f"{rate:.4f} rpm (mean over the hold) | {abs(rate - 1) * 100:.2f} % off, allowed "
                    f"{SPIN_TOLERANCE:.0%} | {verdict(met('R5', {'spin_rate_rpm': rate, 'spin_target_rpm': 1.0}))} |"))
    for key, fig, what in (("spin_settle_time_s", "fig6_spin", "spin up"),
                           ("despin_settle_time_s", "fig7_despin", "de-spin")):
        t = figures[fig][key]
        lines.append(f"| 6 | {what} to steady state within 1 minute | "
                     + ("never | - | FAIL |" if t is None else
                        f"{t:.1f} s | {SETTLE_LIMIT_S - t:+.1f} s | {verdict(met('R6', {key: t}))} |"))
    lines += [
        "",
        "Steady state: within 2 % of the 1 rpm target for good (spin), below 0.01 rad/s for good",
        "(de-spin, de-tumble). Times are counted from the mode command (de-tumble: from the start).",
        "",
        "## Where this model differs from the paper",
        "",
        "- **Magnetorquer limit.** 0.2 A m^2 per axis (typical 3U; the paper gives none), the dipole",
        "  scaled as a whole vector. The torque m x B is always perpendicular to B and at most",
        "  about 1e-5 N m here, while the paper's PD gains ask for 0.03 N m at tumble rates: the law",
        "  works only through the projection m = B x tau / |B|^2 and saturation.",
        "- **Field model.** IGRF-14 to degree 13 with its secular variation, rotated with the",
        "  Earth; the paper gives no field model. The flight software carries its own, lower-degree",
        "  model (`flight.field_degree`, 8 by default).",
        "- **Attitude knowledge.** The laws fly on the flight software's estimate (an MEKF on the",
        "  gyro, magnetometer and Sun sensor, with its own ephemeris from an uploaded state vector),",
        "  unless `--set estimator.type=truth`; the paper's requirements 1-2 are outside its scope.",
        "- **Torque within a control period.** m x B follows the attitude at every RK4 stage",
        "  while the command is held (10 Hz, 20 Hz above 35 rpm), as a real coil's does.",
        "- **Inertia.** Every component has a real size (J_zz = 6.4e-3 kg m^2, not the paper's",
        "  point-mass zero), and the regolith is stowed.",
        "- **Nominal pointing.** With an ideal 3-axis torquer the paper's PD gains settle inside",
        "  the 5 deg cone in about 0.2 orbit; through magnetorquers alone they limit-cycle, because",
        "  the torque along B is lost. The default law turns body x onto the orbit normal and",
        "  points with the wheel in pitch (docs/pointing.md).",
        "- **De-tumble law.** The default, the momentum law, uses the corners of the coils' box;",
        "  the paper's PD and B-dot laws are flown as the paper states them, their dipole scaled",
        "  as a whole vector (docs/detumble.md).",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="paper", help="output folder (default paper/)")
    parser.add_argument("--quick", action="store_true", help="a smoke test: short runs, two rates")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--rates", type=float, nargs="+", metavar="RPM",
                        help="Table 3's initial rates to fly [rpm on each axis] (default all of the paper's)")
    parser.add_argument("--laws", nargs="+", choices=list(LAWS), metavar="LAW",
                        help="Table 3's de-tumble laws to fly (default all: " + ", ".join(LAWS) + ")")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="an override for every run (repeatable)")
    args = parser.parse_args(argv)
    out = recording.check_output_dir(args.out)
    wall0 = time.perf_counter()

    rates = [30, 35] if args.quick else sorted(PAPER_TABLE_3)
    if args.rates:
        unknown = [r for r in args.rates if r not in PAPER_TABLE_3]
        if unknown:
            parser.error(f"--rates {unknown[0]:g} is not allowed: expected rates of the paper's Table 3, "
                         + ", ".join(f"{r:g}" for r in sorted(PAPER_TABLE_3)))
        rates = sorted(int(r) for r in args.rates)
    max_orbits = 0.05 if args.quick else MAX_ORBITS
    # Longest first (the cost grows with the rate), so that the two workers finish together.
    extra = list(args.overrides)
    laws = {law: LAWS[law] for law in (args.laws or LAWS)}
    cases = [(law, float(rpm), max_orbits, extra) for rpm in sorted(rates, reverse=True) for law in laws]
    quick = args.quick
    figure_cases = [
        ("fig5_detumble", "detumble", ["recording.decimation=10", *extra], 300.0 if quick else None),
        ("fig6_spin", "spin", extra, 90.0 if quick else None),
        ("fig7_despin", "despin", extra, 90.0 if quick else None),
        ("fig8_nominal", "nominal", ["recording.decimation=10", *extra], 600.0 if quick else None),
        ("fig8_nominal_pd", "nominal", ["recording.decimation=10", "controller.nominal_law=pd", *extra],
         600.0 if quick else None),
    ]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        figure_futures = [pool.submit(figure_case, (*c, out)) for c in figure_cases]
        bounds = {b["rpm"]: b for b in pool.map(bound_case, [(float(rpm), extra) for rpm in rates])}
        table = sorted(pool.map(detumble_case, cases), key=lambda r: (r["rpm"], r["law"]))
        figures = {}
        for future in figure_futures:
            name, summary = future.result()
            records = recording.read_parquet(out / f"{name}.parquet")
            if name.startswith("fig8"):
                summary["worst_last_orbit_deg"] = worst_last_orbit_deg(records)
            figures[name] = summary
            plot_figure(out / f"{name}.png", records, name.replace("_", ": ", 1))

    recording.write_json(out / "table3.json", {"paper": PAPER_TABLE_3, "rows": table,
                                               "bound": list(bounds.values())})
    md = ["# Table 3 rerun: de-tumble time [orbits] against the initial rate", "",
          "The bound is the proved lower limit of any law with these coils, field, orbit and inertia",
          "(aosat_mj/apps/detumble_limit.py); the ratio is the momentum law's time to it.", "",
          "| rpm on each axis | paper | " + " | ".join(laws.values()) + " | bound | momentum / bound |",
          "|---|---|" + "---|" * (len(laws) + 2)]
    for rpm in rates:
        cells = []
        for law in laws:
            t = next(r for r in table if r["rpm"] == rpm and r["law"] == law)["detumble_time_orbits"]
            cells.append(f"> {max_orbits:g}" if t is None else f"{t:.2f}")
        bound = bounds[float(rpm)]["bound_time_orbits"]
        t = next((r["detumble_time_orbits"] for r in table if r["rpm"] == rpm and r["law"] == "momentum"), None)
        ratio = "-" if t is None or not bound else f"{t / bound:.2f}"
        md.append(f"| {rpm} | {PAPER_TABLE_3[rpm]:.2f} | " + " | ".join(cells)
                  + f" | {bound:.2f} | {ratio} |")
    (out / "table3.md").write_text("\n".join(md) + "\n")
    (out / "requirements.md").write_text(requirements_report(table, figures, max_orbits, laws))
    print("\n".join(md))
    print(f"\nwrote {out}/ in {time.perf_counter() - wall0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
