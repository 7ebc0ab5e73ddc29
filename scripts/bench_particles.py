#!/usr/bin/env python3
"""Cost and quality of MuJoCo's constraint-solver options for a loose regolith bed; prints JSON.

What is measured (the ``[contacts]`` defaults are chosen from it)
-----------------------------------------------------------------
AOSAT-1 spins at 1 rpm about body x with every disturbance and actuator off
(the shipped ``tumble`` scenario with ``initial.omega_body_rpm = [1, 0, 0]``,
``controller.type = off``), its 0.25 kg of regolith loose as N spheres
(``LooseRegolith(count=N)``, top fill, fused bus), physics step 10 ms (``contacts.timestep_s``), control
period 0.1 s. At 1 rpm the grains feel about 1.7e-3 m/s^2 (docs/physics.md section
9): starting in rigid rotation with the bus they take about 3 s to drift onto
the +z wall, and the bed keeps packing for many seconds after. A bed that
touches nothing costs no solver time at all, so each bed is first *settled*
(``--settle`` seconds, 8 s by default, with implicitfast + CG + pyramidal, not
timed) and every case starts from that one settled state.

Each case then sets ``sim.model.opt`` (solver Newton / CG / PGS, cone
pyramidal / elliptic, ``iterations``, ``tolerance``; the integrator through
``contacts.integrator``, which a loose bed flies) on a fresh ``Simulator`` and flies it through
``Simulator.run`` for ``--duration`` seconds (5 s) for beds of up to 100
particles and ``duration * 100 / N`` for larger beds, so that every case
advances about the same number of particle-steps. It records:

- ``us_per_step``: wall time of ``Simulator.run`` per physics step [us]
  (MuJoCo, plus the simulator's one ``mj_forward`` and Python ledger per
  control period of 50 steps: a few per cent), and ``real_time_factor``;
- ``momentum_drift_rel``: |H(end) - H(0)| / |H(0)| of the records'
  ``h_total_eci_nms``; nothing external acts, so H must be conserved;
- ``energy_increase_rel``: max(T - T(0)) / T(0) of ``kinetic_energy_j``
  (bus, wheel and grains). Internal contact forces can only dissipate;
  ``energy_change_rel`` is T(end) / T(0) - 1, the bed's dissipation plus the
  spin-down as the grains move outward at constant H;
- ``penetration_max_mm`` and ``penetration_frac_radius``: the deepest
  contact (most negative ``data.contact.dist``), absolute and as a fraction
  of the smaller particle radius in that contact, over the last state of the
  run and a ``--track-steps`` (25) step manual loop of single ``mj_step``
  calls that continues it;
- ``n_escaped`` and ``wall_overlap_max_mm``: particles whose sphere reaches
  through a chamber wall deeper than the penetration limit, from the
  particle centres in body axes, p_B = R_BI^T (x - x_bus), against
  ``aosat.chamber``; and the deepest geometric overlap with a wall;
- solver iterations per step in the loop (max over islands), and the
  fraction of steps that hit the iteration limit.

Limits a case must meet to be recommended, and why
--------------------------------------------------
- momentum drift <= 2e-7 per simulated second (1e-6 over the 5 s run).
  Linearly extrapolated to the 300 s spin scenario that is 6e-5 of H, three
  orders below the grains' own share of H (about 0.15 at 1 rpm, printed as
  ``h_regolith_share``), so the built-in conservation check (docs/physics.md
  section 9) still resolves the bus-wheel-grain momentum exchange.
  (A primal solver's residual, M qacc != qfrc_smooth + J^T f to its
  tolerance, is an unbalanced internal force where the integrator uses the
  solver's qacc, as RK4 does; implicitfast recomputes qacc from
  qfrc_smooth + qfrc_constraint, PGS solves for the forces themselves.)
- penetration <= 10 % of the smaller particle radius in the contact: the bed's
  packing, centre of mass and inertia are then resolved to a tenth of a grain,
  and no sphere can tunnel through a 2 mm wall.
- kinetic-energy increase <= 1e-4 of T(0): the soft contacts' springs hold at
  most about M a delta / 2 ~ 2e-9 J here (1e-5 of T), so more than ten times
  that is energy made by the solver, a sign of instability.
- the solver converged: it stopped at its iteration limit on at most 10 % of
  the tracked steps. The checks above are blind to how accurate the contact
  forces are (implicitfast balances whatever forces it gets), so a solver cut
  off before its tolerance on most steps is not vouched for by them.
- no particle escaped, and no MuJoCo warning or non-finite state (the
  simulator's own check).

The recommendation is, per bed size, the case of least ``us_per_step`` that
meets every limit; ``overall`` is the option set (integrator, solver, cone,
iterations, tolerance) that meets them at every bed size, cheapest at the
largest bed. Cases within 10 % of the cheapest are listed as
``near_ties``: on a shared 2-core machine such differences are noise.

Which cases run
---------------
For every bed: each solver x cone with the first integrator, iteration limit
and tolerance given (implicitfast, 100, 1e-8: MuJoCo's defaults but the
integrator). Then, one at a time, each other integrator (RK4: four solver
calls per step), each other iteration limit (with the first integrator), and
each other tolerance (with every integrator; for Newton and CG only, whose
primal solutions feed RK4's accelerations directly, unlike PGS's dual one).
Beds above ``--thin-above`` (300) particles run these variants only for the
two solver x cone pairs that were cheapest with the first settings; ``--full``
runs the whole product everywhere. The default invocation takes about
4 minutes on 2 cores; ``--quick`` is a smoke test of a few seconds.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import platform
import sys
import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from aosat_mj.config import ContactsSection
from aosat_mj.loading import load_scenario
from aosat_mj.physics.model import AosatModel, LooseRegolith, build_model
from aosat_mj.simulator import Simulator

SPIN_RPM = 1.0  # [rpm] about body x
REFERENCE_COUNT = 100  # beds above this fly duration * REFERENCE_COUNT / N

# Limits a recommended case meets (reasons in the module docstring).
MOMENTUM_DRIFT_REL_PER_S = 2e-7  # [1/s]
PENETRATION_FRAC_RADIUS = 0.10  # [-] of the smaller particle radius in a contact
ENERGY_INCREASE_REL = 1e-4  # [-] of the initial kinetic energy
ITERATION_LIMIT_HIT_FRACTION = 0.10  # [-] of the tracked steps
NEAR_TIE = 0.10  # [-] relative cost within which cases are listed as near ties

SOLVERS = {"Newton": mujoco.mjtSolver.mjSOL_NEWTON, "CG": mujoco.mjtSolver.mjSOL_CG,
           "PGS": mujoco.mjtSolver.mjSOL_PGS}
CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
PRIMAL_SOLVERS = ("Newton", "CG")  # optimise over qacc; PGS works on the forces
SETTLE_OPTIONS = ("implicitfast", "CG", "pyramidal")


@dataclass(frozen=True)
class Case:
    """One set of solver options."""

    integrator: str
    solver: str
    cone: str
    iterations: int
    tolerance: float

    @property
    def pair(self) -> tuple[str, str]:
        return self.solver, self.cone


@dataclass(frozen=True)
class BedState:
    """A settled bed: the state every case of one bed size starts from."""

    qpos: np.ndarray
    qvel: np.ndarray
    qacc_warmstart: np.ndarray


# --------------------------------------------------------------------------
# Set-up
# --------------------------------------------------------------------------


def spin_scenario(integrator: str, timestep_s: float, control_period_s: float, duration_s: float):
    """The 1 rpm spin about body x, nothing external acting, actuators off."""
    overrides = [f"initial.omega_body_rpm=[{SPIN_RPM}, 0.0, 0.0]", 'initial.rate_frame="inertial"',
                 "controller.type=off", "disturbances.gravity_gradient=false",
                 "disturbances.drag=false", "disturbances.srp=false",
                 f"physics.timestep_s={timestep_s}", f"physics.control_period_s={control_period_s}",
                 f'physics.integrator="{integrator}"', f'contacts.integrator="{integrator}"',
                 f"contacts.timestep_s={timestep_s}"]
    return load_scenario("tumble", overrides, duration_s=duration_s)


def set_solver_options(opt: mujoco.MjOption, case: Case) -> None:
    """Every solver option a case varies (the model is shared between the cases of a bed)."""
    opt.solver = SOLVERS[case.solver]
    opt.cone = CONES[case.cone]
    opt.iterations = case.iterations
    opt.tolerance = case.tolerance


def make_simulator(aosat: AosatModel, case: Case, args, duration_s: float,
                   state: BedState | None) -> Simulator:
    """A Simulator with the case's options, started from ``state`` (its own initial state if None)."""
    sim = Simulator(spin_scenario(case.integrator, args.timestep, args.control_period, duration_s),
                    aosat=aosat)
    set_solver_options(sim.model.opt, case)
    if state is not None:
        d = sim.data
        d.qpos[:] = state.qpos
        d.qvel[:] = state.qvel
        d.qacc_warmstart[:] = state.qacc_warmstart
        mujoco.mj_forward(sim.model, d)
    return sim


def settle_bed(aosat: AosatModel, args) -> tuple[BedState, dict]:
    """Fly the bed for ``args.settle`` s from rigid rotation; the state it ends in and a summary."""
    integrator, solver, cone = SETTLE_OPTIONS
    case = Case(integrator, solver, cone, 100, 1e-8)
    sim = make_simulator(aosat, case, args, args.settle, None)
    result = sim.run()
    if result.error:
        raise SystemExit(f"settling {aosat.n_particles} particles failed: {result.error}")
    d = sim.data
    rec = result.records
    h_total = np.linalg.norm(rec["h_total_eci_nms"][-1])
    info = {
        "settle_s": args.settle,
        "settle_options": dict(zip(("integrator", "solver", "cone"), SETTLE_OPTIONS)),
        "settle_wall_s": result.summary["wall_time_s"],
        "ncon_settled": int(d.ncon),
        "nefc_settled": int(d.nefc),
        "nisland_settled": int(d.nisland),
        "h_regolith_share": float(np.linalg.norm(rec["h_regolith_eci_nms"][-1]) / h_total),
    }
    return BedState(d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy()), info


# --------------------------------------------------------------------------
# Quality checks
# --------------------------------------------------------------------------


def geom_radii_m(aosat: AosatModel) -> np.ndarray:
    """Radius of each geom that is a particle [m], shape (ngeom,); inf for every other geom."""
    m = aosat.model
    radii = np.full(m.ngeom, np.inf)
    geoms = m.body_geomadr[aosat.particle_body_ids]
    radii[geoms] = m.geom_size[geoms, 0]
    return radii


def deepest_contact(data: mujoco.MjData, radii_m: np.ndarray) -> tuple[float, float]:
    """Deepest penetration [m] (>= 0) and the largest penetration / smaller radius [-] of the contacts."""
    n = data.ncon
    if n == 0:
        return 0.0, 0.0
    depth = np.maximum(-data.contact.dist[:n], 0.0)
    geom = data.contact.geom[:n]
    r_min = np.minimum(radii_m[geom[:, 0]], radii_m[geom[:, 1]])
    return float(depth.max()), float(np.max(depth / r_min))


def chamber_check(aosat: AosatModel, data: mujoco.MjData) -> tuple[int, float]:
    """Particles through a wall deeper than the penetration limit, and the deepest wall overlap [m].

    Centres in body axes: p_B = R_BI^T (x - x_bus), with R_BI = ``xmat`` of the bus
    (body to world); a sphere of radius r overlaps a wall by how far p +- r lies
    outside the chamber's inner box.
    """
    b = aosat.bus_body_id
    rot_bi = data.xmat[b].reshape(3, 3)
    p_body = (data.xpos[aosat.particle_body_ids] - data.xpos[b]) @ rot_bi  # rows: R^T (x - x_bus)
    r = aosat.particle_radii_m
    ch = aosat.chamber
    overlap = np.maximum(p_body + r[:, None] - ch.max_body_m, ch.min_body_m - (p_body - r[:, None]))
    escaped = ~ch.contains(p_body, r * (1.0 - PENETRATION_FRAC_RADIUS))
    return int(escaped.sum()), float(max(overlap.max(), 0.0))


def solver_iterations(data: mujoco.MjData) -> int:
    """Solver iterations of the last step, the most over the islands (0 with no constraints)."""
    if data.nefc == 0:
        return 0
    n = min(max(int(data.nisland), 1), len(data.solver_niter))  # MuJoCo keeps the first 20 islands
    return int(data.solver_niter[:n].max())


def track(sim: Simulator, steps: int, radii_m: np.ndarray) -> dict:
    """Continue the run ``steps`` single physics steps, watching contacts and the solver."""
    m, d = sim.model, sim.data
    depth, frac = deepest_contact(d, radii_m)  # the run's last state (its last mj_forward)
    iterations = []
    warnings: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: warnings.append(" ".join(str(text).split())))
    try:
        for _ in range(steps):
            mujoco.mj_step(m, d)
            di, fi = deepest_contact(d, radii_m)  # contacts of the state the step started from
            depth, frac = max(depth, di), max(frac, fi)
            iterations.append(solver_iterations(d))
    finally:
        mujoco.set_mju_user_warning(previous)
    mujoco.mj_kinematics(m, d)
    n_escaped, overlap = chamber_check(sim.aosat, d)
    finite = math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum()))
    it = np.asarray(iterations or [0])
    return {
        "penetration_max_mm": depth * 1e3,
        "penetration_frac_radius": frac,
        "n_escaped": n_escaped,
        "wall_overlap_max_mm": overlap * 1e3,
        "solver_iterations_mean": float(it.mean()),
        "solver_iterations_max": int(it.max()),
        "iteration_limit_hit_fraction": float(np.mean(it >= m.opt.iterations)),
        "ncon_end": int(d.ncon),
        "nefc_end": int(d.nefc),
        "nisland_end": int(d.nisland),
        "track_error": warnings[0] if warnings else (None if finite else "non-finite state"),
    }


# --------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------


def run_case(aosat: AosatModel, state: BedState, case: Case, args, duration_s: float,
             radii_m: np.ndarray) -> dict:
    """Fly one case from the settled ``state`` and measure it: one JSON row."""
    sim = make_simulator(aosat, case, args, duration_s, state)
    result = sim.run()
    s, rec = result.summary, result.records
    row = {"count": aosat.n_particles, **asdict(case), "duration_s": s["duration_s"],
           "physics_steps": s["physics_steps"], "wall_s": s["wall_time_s"],
           "us_per_step": s["wall_time_s"] / max(s["physics_steps"], 1) * 1e6,
           "real_time_factor": s["real_time_factor"], "error": result.error}
    h, energy = rec["h_total_eci_nms"], rec["kinetic_energy_j"]
    drift = float(np.linalg.norm(h[-1] - h[0]) / np.linalg.norm(h[0]))
    row.update({
        "momentum_drift_rel": drift,
        "momentum_drift_rel_per_s": drift / max(s["duration_s"], 1e-300),
        "energy_increase_rel": float(max(energy.max() - energy[0], 0.0) / energy[0]),
        "energy_change_rel": float(energy[-1] / energy[0] - 1.0),
    })
    if result.error is None:
        row.update(track(sim, args.track_steps, radii_m))
        row["error"] = row.pop("track_error")
    row["fails"] = failed_limits(row)
    row["passes"] = not row["fails"]
    return row


def failed_limits(row: dict) -> list[str]:
    """Names of the limits a row misses (empty: it passes)."""
    if row["error"] is not None:
        return ["error"]
    fails = []
    if not row["momentum_drift_rel_per_s"] <= MOMENTUM_DRIFT_REL_PER_S:
        fails.append("momentum_drift")
    if not row["penetration_frac_radius"] <= PENETRATION_FRAC_RADIUS:
        fails.append("penetration")
    if not row["energy_increase_rel"] <= ENERGY_INCREASE_REL:
        fails.append("energy_increase")
    if not row["iteration_limit_hit_fraction"] <= ITERATION_LIMIT_HIT_FRACTION:
        fails.append("iteration_limit")
    if row["n_escaped"]:
        fails.append("escaped")
    return fails


def reference_cases(args) -> list[Case]:
    return [Case(args.integrators[0], s, c, args.iterations[0], args.tolerances[0])
            for s, c in itertools.product(args.solvers, args.cones)]


def variant_cases(args, pairs: list[tuple[str, str]]) -> list[Case]:
    """The one-at-a-time variants of each (solver, cone) pair, or the whole product with --full."""
    i0, it0, tol0 = args.integrators[0], args.iterations[0], args.tolerances[0]
    if args.full:
        every = [Case(i, s, c, it, tol) for i, (s, c), it, tol in
                 itertools.product(args.integrators, pairs, args.iterations, args.tolerances)]
        return [c for c in every if (c.integrator, c.iterations, c.tolerance) != (i0, it0, tol0)]
    cases = []
    for s, c in pairs:
        cases += [Case(i, s, c, it0, tol0) for i in args.integrators[1:]]
        cases += [Case(i0, s, c, it, tol0) for it in args.iterations[1:]]
        if s in PRIMAL_SOLVERS:
            cases += [Case(i, s, c, it0, tol) for tol in args.tolerances[1:] for i in args.integrators]
    return cases


def bench_bed(count: int, args) -> tuple[dict, list[dict]]:
    """Build and settle a bed of ``count`` particles, then run its cases: (bed summary, rows)."""
    aosat = build_model(LooseRegolith(count=count, seed=args.seed), fuse=True)
    state, info = settle_bed(aosat, args)
    radii = geom_radii_m(aosat)
    duration = args.duration * min(1.0, REFERENCE_COUNT / count)
    bed = {"count": count, "radius_mean_mm": float(aosat.particle_radii_m.mean() * 1e3),
           "radius_min_mm": float(aosat.particle_radii_m.min() * 1e3), "nv": aosat.model.nv,
           "case_duration_s": duration, **info}
    rows = []

    def run(cases):
        for case in cases:
            row = run_case(aosat, state, case, args, duration, radii)
            rows.append(row)
            print(f"N={count:5d} {case.integrator:12s} {case.solver:6s} {case.cone:9s} "
                  f"it={case.iterations:<4d} tol={case.tolerance:.0e} {row['us_per_step']:9.0f} us/step "
                  f"drift {row['momentum_drift_rel']:.1e} {'ok' if row['passes'] else row['fails']}",
                  file=sys.stderr, flush=True)

    run(reference_cases(args))
    ranked = sorted(rows, key=lambda r: r["us_per_step"])
    pairs = [(r["solver"], r["cone"]) for r in ranked]
    if not args.full and count > args.thin_above:
        pairs = pairs[:2]
    run(variant_cases(args, pairs))
    return bed, rows


# --------------------------------------------------------------------------
# Recommendation and output
# --------------------------------------------------------------------------

OPTION_KEYS = ("integrator", "solver", "cone", "iterations", "tolerance")


def recommend(rows: list[dict]) -> dict:
    counts = sorted({r["count"] for r in rows})
    per_count = {}
    for n in counts:
        ok = [r for r in rows if r["count"] == n and r["passes"]]
        ok.sort(key=lambda r: r["us_per_step"])
        if ok:
            ties = [{k: r[k] for k in (*OPTION_KEYS, "us_per_step")} for r in ok[1:]
                    if r["us_per_step"] <= (1 + NEAR_TIE) * ok[0]["us_per_step"]]
            per_count[str(n)] = {**{k: ok[0][k] for k in (*OPTION_KEYS, "us_per_step")},
                                 "near_ties": ties}
        else:
            per_count[str(n)] = None
    by_options: dict[tuple, dict[int, dict]] = {}
    for r in rows:
        by_options.setdefault(tuple(r[k] for k in OPTION_KEYS), {})[r["count"]] = r
    everywhere = [(key, runs) for key, runs in by_options.items()
                  if set(runs) == set(counts) and all(r["passes"] for r in runs.values())]
    overall = None
    if everywhere:
        key, runs = min(everywhere, key=lambda kr: kr[1][counts[-1]]["us_per_step"])
        overall = {**dict(zip(OPTION_KEYS, key)),
                   "us_per_step": {str(n): runs[n]["us_per_step"] for n in counts}}
    return {
        "rule": ("per bed size: the least us_per_step among the cases meeting every limit; overall: "
                 "the option set meeting them at every bed size, cheapest at the largest bed"),
        "per_count": per_count,
        "overall": overall,
    }


def markdown_table(rows: list[dict]) -> str:
    head = ("| N | integrator | solver | cone | iter | tol | us/step | RTF | H drift | dT+ | "
            "pen. [mm] | pen./r | esc. | iters mean/max | pass |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r['count']} | {r['integrator']} | {r['solver']} | {r['cone']} | {r['iterations']} | "
            f"{r['tolerance']:.0e} | {r['us_per_step']:.0f} | {r['real_time_factor']:.2f} | "
            f"{r['momentum_drift_rel']:.1e} | {r['energy_increase_rel']:.1e} | "
            f"{r.get('penetration_max_mm', float('nan')):.4f} | "
            f"{r.get('penetration_frac_radius', float('nan')):.1e} | {r.get('n_escaped', '-')} | "
            f"{r.get('solver_iterations_mean', float('nan')):.1f}/{r.get('solver_iterations_max', '-')} | "
            f"{'yes' if r['passes'] else ','.join(r['fails'])} |")
    return "\n".join(lines)


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[100, 300, 1000], help="bed sizes")
    parser.add_argument("--duration", type=float, default=5.0,
                        help="simulated time per case [s] for beds of up to 100 particles; "
                             "larger beds fly duration * 100 / N (default 5)")
    parser.add_argument("--settle", type=float, default=8.0,
                        help="simulated time [s] the bed settles before the cases (default 8)")
    parser.add_argument("--timestep", type=float, default=ContactsSection().timestep_s,
                        help=f"physics timestep while loose [s] ({ContactsSection().timestep_s})")
    parser.add_argument("--control-period", type=float, default=0.1, help="control period [s] (0.1)")
    parser.add_argument("--integrators", nargs="+", default=["implicitfast", "RK4"],
                        choices=["implicitfast", "RK4", "Euler", "implicit"],
                        help="the first is the reference")
    parser.add_argument("--solvers", nargs="+", default=list(SOLVERS), choices=list(SOLVERS))
    parser.add_argument("--cones", nargs="+", default=list(CONES), choices=list(CONES))
    parser.add_argument("--iterations", type=int, nargs="+", default=[100, 10],
                        help="solver iteration limits; the first (MuJoCo's default) is the reference")
    parser.add_argument("--tolerances", type=float, nargs="+", default=[1e-8, 1e-12],
                        help="solver tolerances; the first (MuJoCo's default) is the reference")
    parser.add_argument("--track-steps", type=int, default=25,
                        help="single physics steps after each run that watch the contacts (25)")
    parser.add_argument("--thin-above", type=int, default=300,
                        help="beds above this many particles run the variants for the 2 cheapest "
                             "solver x cone pairs only (300)")
    parser.add_argument("--full", action="store_true", help="run the whole product of the options")
    parser.add_argument("--seed", type=int, default=0, help="particle layout seed (0)")
    parser.add_argument("--table", action="store_true", help="also print a Markdown table to stderr")
    parser.add_argument("--quick", action="store_true",
                        help="smoke test: 50 particles, 3.5 s settling, 0.5 s, two cases")
    args = parser.parse_args(argv)
    if args.quick:
        args.counts, args.duration, args.settle, args.track_steps = [50], 0.5, 3.5, 5
        args.integrators, args.iterations, args.tolerances = ["implicitfast"], [100, 10], [1e-8]
        args.solvers, args.cones = ["Newton"], ["pyramidal"]
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    t0 = time.perf_counter()
    beds, rows = [], []
    for count in args.counts:
        bed, bed_rows = bench_bed(count, args)
        beds.append(bed)
        rows += bed_rows
    report = {
        "machine": {"python": sys.version.split()[0], "mujoco": mujoco.__version__,
                    "processor": platform.processor() or platform.machine()},
        "settings": {"spin_rpm_body_x": SPIN_RPM, "timestep_s": args.timestep,
                     "control_period_s": args.control_period, "duration_s": args.duration,
                     "reference_count": REFERENCE_COUNT, "settle_s": args.settle,
                     "track_steps": args.track_steps, "counts": args.counts, "full": args.full,
                     "thin_above": args.thin_above},
        "limits": {"momentum_drift_rel_per_s": MOMENTUM_DRIFT_REL_PER_S,
                   "penetration_frac_radius": PENETRATION_FRAC_RADIUS,
                   "energy_increase_rel": ENERGY_INCREASE_REL,
                   "iteration_limit_hit_fraction": ITERATION_LIMIT_HIT_FRACTION, "n_escaped": 0},
        "beds": beds,
        "rows": rows,
        "recommendation": recommend(rows),
        "total_wall_s": time.perf_counter() - t0,
    }
    print(json.dumps(report, indent=2))
    if args.table:
        print(markdown_table(rows), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
