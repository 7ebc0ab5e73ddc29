#!/usr/bin/env python3
"""Which axis to spin about with a loose bed: the nutation about x, y and z at 1 rpm; prints JSON.

    python scripts/spin_axis_study.py                  # the study of docs/science.md (about 40 core-min)
    python scripts/spin_axis_study.py --quick          # a smoke run of a few seconds
    python scripts/spin_axis_study.py --figure docs/spin_axis_nutation.png

Each case flies the AOSAT-1 model from t = 0 spinning at 1 rpm about one body axis, with
2 % of that rate on the next axis (a nutation of about 1 deg about x or y and 6 deg
about z, whose transverse moment is 5.3 times its spin moment), the bed loose from the
start. Disturbances are off, so that the bed is the only sink.

- ``passive``: actuators off (controller.type = "off"). The wheel's rotor is free on
  its bearing, so it keeps its own spin about x: its 2.4e-5 kg m^2 leaves the bus's
  effective moment about x, 0.07 % of it, a third of x's 0.2 % lead over y.
- ``held``: passive, the wheel held at rest on the bus by its motor (``WheelHold``,
  the whole controller; coils off): the rigid bus with its full J_xx.
- ``bias``: passive, with the wheel at 1000 rpm, 2.5e-3 N m s along x (the momentum
  bias of a gyrostat).
- ``flight``: the shipped flight software in spin mode (its law spins about x).
- ``active``: the coils' nutation damper (``controllers.nutation_damper``) as the
  whole controller, k_n = ``DAMPER_GAIN_PER_S`` about the spin axis.
- ``still``: no transverse rate, for the bed's own settling power under the spin alone.

Per case, from ``aosat_mj.science.nutation.spin_axis_summary`` after the first
``SETTLE_S`` (the bed's first fall onto its wall): the nutation angle from H at start and
end, its fitted growth or decay rate, the bed's dissipated power, the energy-sink
estimate of the rate from that power, and the body axis nearest H at the end.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from aosat_mj.constants import WHEEL_INERTIA_KGM2
from aosat_mj.loading import load_scenario
from aosat_mj.rotations import quat_to_matrix_wxyz
from aosat_mj.science.nutation import nutation_angle_rad, spin_axis_summary
from aosat_mj.simulator import Simulator
from controllers.base import ActuatorCommand

SETTLE_S = 120.0
TRANSVERSE = 0.02  # of the spin rate, on the next axis
WHEEL_BIAS_RPM = 1000.0
DAMPER_GAIN_PER_S = 3e-3  # about a 5-minute decay, a few per cent of the coils' dipole
TRANSVERSE_MOMENT_KGM2 = 0.034  # about z: J_xx, J_yy with the bed loose
# (axis, kind, regolith mass [kg], grains, seed)
STUDY = ([(a, "passive", 0.25, 100, s) for a in "xyz" for s in (0, 1, 2)]
         + [("z", "still", 0.25, 100, 0), ("x", "still", 0.25, 100, 0)]
         + [("z", "passive", m, 100, 0) for m in (0.15, 0.35)]
         + [("z", "passive", 0.25, n, 0) for n in (50, 200)]
         + [("x", "bias", 0.25, 100, 0), ("y", "bias", 0.25, 100, 0)]
         + [(a, "held", 0.25, 100, 0) for a in "xyz"]
         + [(a, "flight", 0.25, 100, 0) for a in "xyz"]
         + [("z", "active", 0.25, 100, s) for s in (0, 1, 2)])


class WheelHold:
    """The wheel's motor holds the rotor at rest on the bus: tau_bus = k omega_w, coils off.

    k = the rotor's axial moment over 1 s [N m s]: a one-second time constant.
    """

    def __call__(self, nav, mode=None) -> ActuatorCommand:
        return ActuatorCommand(dipole_body_am2=np.zeros(3),
                               wheel_torque_bus_nm=WHEEL_INERTIA_KGM2 * nav.wheel_speed_rad_s)


def make_wheel_hold(scenario) -> WheelHold:
    """The factory of ``controller.factory`` for the ``held`` cases."""
    return WheelHold()


def overrides(axis: str, kind: str, mass_kg: float, count: int) -> list[str]:
    k = "xyz".index(axis)
    omega = [0.0, 0.0, 0.0]
    omega[k] = 1.0
    if kind != "still":
        omega[(k + 1) % 3] = TRANSVERSE
    out = [f"initial.omega_body_rpm={omega}", 'initial.rate_frame="inertial"', 'regolith.state="loose"',
           f"regolith.count={count}", f"regolith.mass_kg={mass_kg}", "disturbances.gravity_gradient=false",
           "disturbances.drag=false", "disturbances.srp=false"]
    if kind == "flight":
        return out + ['controller.type="acs"', 'initial.mode="spin"']
    if kind == "held":
        return out + ['controller.type="python"', f'controller.factory="{Path(__file__).resolve()}:make_wheel_hold"',
                      'initial.mode="off"']
    if kind == "active":
        return out + ['controller.type="python"', 'controller.factory="controllers.nutation_damper:make"',
                      f"controller.parameters=[{k}, {DAMPER_GAIN_PER_S}, {TRANSVERSE_MOMENT_KGM2}]",
                      'initial.mode="off"']
    out += ['controller.type="off"', 'initial.mode="off"']
    if kind == "bias":
        out.append(f"initial.wheel_speed_rpm={WHEEL_BIAS_RPM}")
    return out


def run_case(axis: str, kind: str, mass_kg: float, count: int, seed: int, duration_s: float) -> dict:
    sets = overrides(axis, kind, mass_kg, count)
    result = Simulator(load_scenario("tumble", sets, duration_s=duration_s, seed=seed)).run()
    rec = result.records
    k = "xyz".index(axis)
    out = {"axis": axis, "kind": kind, "mass_kg": mass_kg, "particles": count, "seed": seed,
           "duration_s": float(rec["t_s"][-1]), "error": result.error, "final_mode": result.summary["final_mode"],
           "command": "aosat-mj run tumble --seed {} --duration {} ".format(seed, duration_s)
                      + " ".join(f"--set '{s}'" for s in sets)}
    out.update(spin_axis_summary(rec, k, start_s=min(SETTLE_S, 0.5 * duration_s)))
    dipole = np.linalg.norm(rec["dipole_cmd_body_am2"], axis=1)
    out["dipole_mean_am2"], out["dipole_p99_am2"] = float(np.mean(dipole)), float(np.percentile(dipole, 99))
    rot = quat_to_matrix_wxyz(rec["q_bi_wxyz"])
    theta = np.degrees(nutation_angle_rad(rec["h_total_eci_nms"], rot[:, :, k]))
    rows = np.unique(np.linspace(0, len(theta) - 1, 400).round().astype(int))
    out["trace"] = {"t_s": rec["t_s"][rows].tolist(), "nutation_deg": theta[rows].tolist()}
    return out


def placement(z_m: float = 0.13) -> list[dict]:
    """The tie against where the payload sits: a 0.25 kg point mass at (x, y, z_m) in the chamber.

    Per place: J_xx - J_yy [kg m^2] and the major axis's tilt from body x [deg] (about z),
    of the rigid spacecraft (``mass_properties``; the paper's placement method, Eqs. 4-7).
    """
    from aosat_mj.physics.model import LumpedRegolith, build_model, mass_properties

    out = []
    for x_m in (0.0, 0.01, 0.02, 0.045):
        for y_m in (0.0, 0.01, 0.02, 0.045):
            props = mass_properties(build_model(LumpedRegolith((x_m, y_m, z_m))))
            j = props.inertia_body_kgm2
            moments, axes = np.linalg.eigh(j)
            major = axes[:, 2]
            out.append({"position_body_m": [x_m, y_m, z_m], "jxx_minus_jyy_kgm2": float(j[0, 0] - j[1, 1]),
                        "jxy_kgm2": float(j[0, 1]),
                        "major_axis_tilt_deg": float(np.degrees(np.arctan2(np.hypot(major[1], major[2]),
                                                                           abs(major[0]))))})
    return out


def figure(cases: list[dict], path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharex=True)
    for ax, axis in zip(axes, "xyz"):
        for c in (c for c in cases if c["axis"] == axis):
            label = f"{c['kind']}, {c['mass_kg']} kg, {c['particles']} grains, seed {c['seed']}"
            ax.plot(np.array(c["trace"]["t_s"]) / 60.0, c["trace"]["nutation_deg"], lw=1, label=label)
        ax.set_title(f"spin about body {axis} at 1 rpm")
        ax.set_xlabel("time [min]")
        ax.set_ylabel(f"body {axis} from H [deg]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=7200.0, help="simulated time per case [s] (7200)")
    parser.add_argument("--workers", type=int, default=2, help="processes (2)")
    parser.add_argument("--quick", action="store_true", help="one passive case per axis, 20 grains, 60 s")
    parser.add_argument("--kinds", default=None, help="fly only these kinds, comma-separated (e.g. active)")
    parser.add_argument("--figure", default=None, help="also draw the nutation angles here (needs matplotlib)")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and np.isfinite(args.duration)) or args.workers < 1:
        print(f"spin_axis_study: --duration = {args.duration}, --workers = {args.workers} are not allowed: "
              "expected a time > 0 s and an integer >= 1", file=sys.stderr)
        return 2
    cases, duration = STUDY, args.duration
    if args.kinds:
        cases = [c for c in cases if c[1] in args.kinds.split(",")]
    if args.quick:
        cases, duration = [(a, "passive", 0.25, 20, 0) for a in "xyz"], 60.0
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_case, *zip(*cases), [duration] * len(cases)))
    if args.figure:
        figure(rows, args.figure)
    print(json.dumps({"study": "spin axis", "duration_s": duration, "cases": rows, "placement": placement()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
