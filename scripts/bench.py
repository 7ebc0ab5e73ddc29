#!/usr/bin/env python3
"""Speed benchmark of the simulation core; prints JSON.

Rigid spacecraft:

(a) ``tumble``: 6 orbits of the shipped scenario (35 rpm on all axes,
    actuators off, every disturbance on) at the 10 Hz control rate and the
    converged physics timestep, through the whole Simulator (sensing,
    control, disturbances, recording every step);
(b) the bare floor: the same compiled model, timestep and number of physics
    steps in a loop of ``mj_step(model, data, nstep)``, no Python per step.

Loose regolith, for each bed size in ``--particles``:

(c) a 1 rpm hold with the bed settled: the ``spin`` scenario with the bed
    loose from t = 0, starting in spin mode at 1 rpm with the wheel holding
    minus the bus's momentum (as after a spin-up from rest), control at
    10 Hz, the default contacts (10 ms steps). The bed first settles for
    ``--settle`` simulated seconds (not timed); the timed run then starts
    from that state, through the whole Simulator with the bed's ledger
    recorded every control step;
(d) the bare floor on the same compiled model from the same state;
    ``--loose-repeats`` pairs of (c) and (d), their medians. (c) and (d) fly
    different contact histories (the bed is chaotic, and (c) is controlled),
    so (c) is also split at its own physics stage: (c) over its physics is
    the cost of the Python alone; its physics over (d) is the difference of
    the two histories and what the Python's use of the caches costs MuJoCo.

Batch runs:

(e) throughput of a batch of short runs (8 runs of a 1200 s ``tumble``, every
    disturbance on, actuators off) with 1 and with 2 local workers,
    interleaved ``--batch-repeats`` times; and the per-run fixed costs:
    a worker's start and ``Simulator`` construction (model compilation).

(f) the de-tumble Monte Carlo job (tumbles up to 35 rpm per axis, the default flight
    software on its estimate, every record kept), ``--engine-worlds`` runs of
    ``--engine-s`` seconds, on the process pool and on the batch engine (2 workers each,
    interleaved ``--engine-repeats`` times): world-seconds simulated per wall second; and
    one batch of them in this process, its MuJoCo calls timed apart from its Python.

The figures of merit are the wall times, the real-time factor of (c) and
the ratios (a)/(b), (c)/(d) and (e) 2 workers over 1, each pair measured in
the same process one after the other, so that a shared, noisy machine skews
both alike.
``--orbits`` shortens the rigid run and ``--particles`` picks the beds
(``--orbits 0.05 --particles 20 --loose-s 2`` is a smoke test).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import mujoco
import numpy as np

from aosat_mj.loading import load_scenario
from aosat_mj.constants import AOSAT1_J_XX_KGM2, RAD_S_PER_RPM
from aosat_mj.physics.model import build_model
from aosat_mj.truth.orbit_environment import orbit_period_s
from aosat_mj.simulator import Simulator

ORBIT_S = orbit_period_s(load_scenario("tumble").orbit)  # [s] the benchmark's orbit


def bench_tumble(orbits: float) -> dict:
    scenario = load_scenario("tumble", duration_s=round(orbits * ORBIT_S, 1))  # on the 0.1 s control grid
    sim = Simulator(scenario)
    t0 = time.perf_counter()
    result = sim.run()
    wall_a = time.perf_counter() - t0
    n_control = result.summary["n_records"] - 1

    # (b): a fresh state of the same compiled model, same steps, no Python per physics step.
    model, nstep = sim.model, sim.nstep
    data = mujoco.MjData(model)
    data.qvel[3:6] = np.full(3, 35 * RAD_S_PER_RPM)
    t0 = time.perf_counter()
    for _ in range(n_control):
        mujoco.mj_step(model, data, nstep)
    wall_b = time.perf_counter() - t0

    sim_s = result.summary["duration_s"]
    physics_steps = result.summary["physics_steps"]
    assert physics_steps == n_control * nstep, "(b) must take the steps (a) took"
    return {
        "scenario": "tumble",
        "orbits": orbits,
        "simulated_s": sim_s,
        "physics_timestep_s": scenario.physics.timestep_s,
        "control_period_s": scenario.physics.control_period_s,
        "integrator": scenario.physics.integrator,
        "physics_steps": physics_steps,
        "control_steps": n_control,
        "bodies": model.nbody - 1,
        "a_simulator_wall_s": wall_a,
        "a_real_time_factor": sim_s / wall_a,
        "b_bare_mj_step_wall_s": wall_b,
        "b_us_per_physics_step": wall_b / physics_steps * 1e6,
        "ratio_a_over_b": wall_a / wall_b,
        "python_us_per_control_step": (wall_a - wall_b) / n_control * 1e6,
        "angular_momentum_drift_rel": result.summary["angular_momentum_drift_rel"],
    }


SPIN_RPM = 1.0


def loose_hold_scenario(count: int, duration_s: float):
    """The settled-bed benchmark's scenario: a 1 rpm hold in spin mode, ``count`` grains loose
    (0: the regolith stowed)."""
    # The wheel holds minus the bus's momentum, as after a spin-up from rest:
    # J_xx omega = J_a Omega with the stowed J_xx (the loose bed differs by < 1 %).
    wheel_rpm = -AOSAT1_J_XX_KGM2 * SPIN_RPM / build_model().wheel_inertia_kgm2
    bed = ['regolith.state="loose"', f"regolith.count={count}"] if count > 0 else []
    overrides = [*bed, 'initial.mode="spin"',
                 'initial.rate_frame="orbit"', f"initial.omega_body_rpm=[{SPIN_RPM}, 0.0, 0.0]",
                 f"initial.wheel_speed_rpm={wheel_rpm:.3f}", "controller.type=acs"]
    return load_scenario("spin", overrides, duration_s=duration_s)


def _time_physics(sim: Simulator) -> list[float]:
    """Time ``sim``'s physics stage (its ``mj_step`` calls and the checks after them) as it flies:
    the returned one-element list holds the seconds so far."""
    total = [0.0]
    step = sim.step_physics

    def timed(warnings):
        t0 = time.perf_counter()
        step(warnings)
        total[0] += time.perf_counter() - t0
    sim.step_physics = timed
    return total


def _loose_pair(settled: mujoco.MjData, count: int, duration_s: float) -> dict:
    """One (c) and its (d), from the settled state."""
    sim = Simulator(loose_hold_scenario(count, duration_s))
    # Start from the settled state (the world origin stays at the system centre of mass).
    sim.data.qpos[:] = settled.qpos
    sim.data.qvel[:] = settled.qvel
    sim.data.qacc_warmstart[:] = settled.qacc_warmstart
    mujoco.mj_forward(sim.model, sim.data)
    physics_c = _time_physics(sim)
    t0 = time.perf_counter()
    result = sim.run()
    wall_c = time.perf_counter() - t0
    if result.error:
        raise SystemExit(f"the {count}-particle hold failed: {result.error}")
    n_control = result.summary["n_records"] - 1
    nstep = result.summary["physics_steps"] // n_control

    data = mujoco.MjData(sim.model)
    data.qpos[:] = settled.qpos
    data.qvel[:] = settled.qvel
    data.qacc_warmstart[:] = settled.qacc_warmstart
    t0 = time.perf_counter()
    for _ in range(n_control):
        mujoco.mj_step(sim.model, data, nstep)
    wall_d = time.perf_counter() - t0
    return {"c_s": wall_c, "d_s": wall_d, "c_physics_s": physics_c[0], "n_control": n_control,
            "contacts_at_end": int(sim.data.ncon), "summary": result.summary,
            "spin_rate_rpm_end": float(result.records["omega_bo_body_rad_s"][-1, 0] * 30 / np.pi)}


def bench_loose(count: int, settle_s: float, duration_s: float, repeats: int = 3) -> dict:
    """(c) and (d) for ``count`` grains, ``repeats`` pairs one after the other; the medians."""
    settle = Simulator(loose_hold_scenario(count, settle_s))
    settled = settle.run()
    if settled.error:
        raise SystemExit(f"settling {count} particles failed: {settled.error}")
    pairs = [_loose_pair(settle.data, count, duration_s) for _ in range(repeats)]

    def median(values):
        return float(np.median(values))
    wall_c, wall_d = median([p["c_s"] for p in pairs]), median([p["d_s"] for p in pairs])
    physics_c = median([p["c_physics_s"] for p in pairs])
    s, n_control = pairs[0]["summary"], pairs[0]["n_control"]
    sim_s = s["duration_s"]
    return {
        "particles": count,
        "settle_s": settle_s,
        "simulated_s": sim_s,
        "repeats": repeats,
        "contacts_timestep_s": s["contacts_timestep_s"],
        "physics_steps": s["physics_steps"],
        "contacts_at_end": pairs[0]["contacts_at_end"],
        "c_simulator_wall_s": wall_c,
        "c_real_time_factor": sim_s / wall_c,
        "c_us_per_physics_step": wall_c / s["physics_steps"] * 1e6,
        "d_bare_mj_step_wall_s": wall_d,
        "d_real_time_factor": sim_s / wall_d,
        "ratio_c_over_d": median([p["c_s"] / p["d_s"] for p in pairs]),
        "ratio_c_over_d_each": [p["c_s"] / p["d_s"] for p in pairs],
        "python_us_per_control_step": (wall_c - wall_d) / n_control * 1e6,
        # (c) split at its own physics stage (MuJoCo's steps and the finiteness and
        # containment checks after them): (c) and (d) fly different contact histories,
        # so (c)/(d) carries their difference; these two do not.
        "c_physics_wall_s": physics_c,
        "ratio_c_over_own_physics": median([p["c_s"] / p["c_physics_s"] for p in pairs]),
        "ratio_c_physics_over_d": median([p["c_physics_s"] / p["d_s"] for p in pairs]),
        "spin_rate_rpm_end": pairs[0]["spin_rate_rpm_end"],
        "final_mode": s["final_mode"],
    }


BATCH_SWEEP = {
    "sweep": {"name": "bench-batch", "scenario": "tumble", "runs": 8, "seed": 1, "duration_s": 1200.0},
    "dispersions": {"initial.omega_body_rpm": {"dist": "uniform", "low": -35.0, "high": 35.0}},
}


def batch_throughput(sweep, workers: int, quick: bool = False) -> dict:
    """Fly a sweep with ``workers`` local processes in a scratch folder; its throughput.

    Returns ``{"workers", "n_runs", "execute_s" (pool start to last result),
    "runs_per_s", "run_wall_s" (the runs' own wall times, summed),
    "efficiency" (run_wall_s / (execute_s x workers)), "validate_s", "failed"}``.
    """
    import tempfile
    from pathlib import Path

    from aosat_mj.batch import run_batch

    with tempfile.TemporaryDirectory(prefix="aosat-mj-batch-") as tmp:
        stats = run_batch(sweep, Path(tmp) / "out", workers=workers, quick=quick, progress=False,
                          log=lambda line: None)
    return {"workers": workers, "n_runs": stats["n_runs"], "execute_s": stats["execute_s"],
            "runs_per_s": stats["n_runs"] / stats["execute_s"], "run_wall_s": stats["run_wall_s"],
            "efficiency": stats["run_wall_s"] / (stats["execute_s"] * workers),
            "validate_s": stats["validate_s"], "failed": stats["failed"] + stats["diverged"]}


def _noop() -> float:
    return time.perf_counter()


def fixed_cost(particles: int = 100) -> dict:
    """The per-run and per-worker fixed costs [s].

    ``worker_start_s``: a one-worker pool's first task returning (process start
    from the preloaded forkserver, the server's own start included);
    ``construct_<case>_s``: ``Simulator(scenario)`` (model compile, sensors, the
    initial state), median of 5, for the stowed tumble and for spin-loose with
    ``particles`` loose particles (its release model is compiled up front).
    """
    import concurrent.futures as cf

    from aosat_mj.batch.executors import mp_context

    t = time.perf_counter()
    with cf.ProcessPoolExecutor(max_workers=1, mp_context=mp_context()) as pool:
        pool.submit(_noop).result()
        first = time.perf_counter() - t
        t = time.perf_counter()
        pool.submit(_noop).result()
        again = time.perf_counter() - t
    out = {"worker_start_s": first, "task_roundtrip_s": again}
    for case, name, overrides in (("tumble", "tumble", []),
                                  (f"spin_loose_{particles}", "spin-loose", [f"regolith.count={particles}"])):
        scenario = load_scenario(name, overrides)
        times = []
        for _ in range(5):
            t = time.perf_counter()
            Simulator(scenario)
            times.append(time.perf_counter() - t)
        out[f"construct_{case}_s"] = float(np.median(times))
    return out


def bench_batch(repeats: int) -> dict:
    rows = []
    for _ in range(repeats):  # interleaved, so that a noisy spell hits both alike
        one, two = batch_throughput(BATCH_SWEEP, 1), batch_throughput(BATCH_SWEEP, 2)
        rows.append({"one_worker_s": one["execute_s"], "two_workers_s": two["execute_s"],
                     "speedup": one["execute_s"] / two["execute_s"], "efficiency_2": two["efficiency"]})
    speedups = sorted(r["speedup"] for r in rows)
    return {"runs": BATCH_SWEEP["sweep"]["runs"], "run_s": BATCH_SWEEP["sweep"]["duration_s"],
            "repeats": rows, "speedup_median": speedups[len(speedups) // 2],
            "fixed_cost": fixed_cost()}


def detumble_sweep(worlds: int, duration_s: float) -> dict:
    """The de-tumble Monte Carlo job, shortened: ``worlds`` runs of ``duration_s`` [s] from tumbles
    up to 35 rpm per axis, the default flight software on its estimate, every record kept."""
    return {"sweep": {"name": "bench-engines", "scenario": "detumble", "runs": worlds, "seed": 3,
                      "duration_s": duration_s},
            "set": {"recording.decimation": 1},
            "dispersions": {"initial.omega_body_rpm": {"dist": "uniform", "low": -35.0, "high": 35.0}}}


def physics_share(worlds: int, duration_s: float) -> dict:
    """One batch of ``worlds`` de-tumble worlds in this process: the wall time of its MuJoCo calls
    against the rest, per world per control step [us]."""
    from aosat_mj.batch.sweep import load_sweep
    from aosat_mj.physics.batched import PhysicsBatch
    from aosat_mj.worlds import fly_worlds

    sims = [Simulator(spec.scenario) for spec in load_sweep(detumble_sweep(worlds, duration_s)).runs]
    spent = [0.0]
    step = PhysicsBatch.step

    def timed(self, ids, warnings):
        t0 = time.perf_counter()
        out = step(self, ids, warnings)
        spent[0] += time.perf_counter() - t0
        return out
    PhysicsBatch.step = timed
    try:
        t0 = time.perf_counter()
        results = fly_worlds(sims)
        wall = time.perf_counter() - t0
    finally:
        PhysicsBatch.step = step
    world_steps = sum(r.summary["n_records"] - 1 for r in results)
    physics_us, python_us = spent[0] / world_steps * 1e6, (wall - spent[0]) / world_steps * 1e6
    return {"worlds": worlds, "world_control_steps": world_steps, "physics_us_per_world_step": physics_us,
            "python_us_per_world_step": python_us, "python_over_physics": python_us / physics_us}


def bench_engines(worlds: int, duration_s: float, repeats: int, workers: int = 2) -> dict:
    """The process pool against the batch engine on ``detumble_sweep``, interleaved ``repeats``
    times, ``workers`` local workers each: world-seconds simulated per wall second."""
    import tempfile
    from pathlib import Path

    from aosat_mj.batch import run_batch

    sweep = detumble_sweep(worlds, duration_s)
    rows = []
    for _ in range(repeats):
        row = {}
        for engine in ("pool", "batch"):
            with tempfile.TemporaryDirectory(prefix="aosat-mj-engines-") as tmp:
                stats = run_batch(sweep, Path(tmp) / "out", workers=workers, progress=False, engine=engine,
                                  log=lambda line: None)
            row[f"{engine}_s"] = stats["execute_s"]
            row[f"{engine}_world_s_per_s"] = worlds * duration_s / stats["execute_s"]
        row["batch_over_pool"] = row["batch_world_s_per_s"] / row["pool_world_s_per_s"]
        rows.append(row)
    ratios = sorted(r["batch_over_pool"] for r in rows)
    return {"worlds": worlds, "run_s": duration_s, "workers": workers, "repeats": rows,
            "batch_over_pool_median": ratios[len(ratios) // 2],
            "in_one_process": physics_share(min(worlds, 64), duration_s)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--orbits", type=float, default=6.0, help="orbits of tumble (default 6)")
    parser.add_argument("--particles", type=int, nargs="*", default=[100, 300, 1000, 3000],
                        help="loose-bed sizes (default 100 300 1000 3000; none to skip)")
    parser.add_argument("--settle", type=float, default=20.0, help="bed settling time [s] (20)")
    parser.add_argument("--loose-s", type=float, default=60.0,
                        help="timed hold [s] for 300 particles, scaled by 300/N (60)")
    parser.add_argument("--loose-repeats", type=int, default=3,
                        help="(c), (d) pairs per bed size, their medians reported (3)")
    parser.add_argument("--batch-repeats", type=int, default=3,
                        help="interleaved 1- and 2-worker batches (3; 0 to skip)")
    parser.add_argument("--engine-worlds", type=int, default=32,
                        help="(f): de-tumble worlds for the pool against the batch engine (32; 0 to skip)")
    parser.add_argument("--engine-s", type=float, default=300.0, help="(f): each world's simulated time [s] (300)")
    parser.add_argument("--engine-repeats", type=int, default=3, help="(f): interleaved pairs (3)")
    args = parser.parse_args(argv)
    if args.loose_repeats < 1:
        parser.error(f"--loose-repeats {args.loose_repeats}: must be >= 1")
    report = {
        "machine": {"python": sys.version.split()[0], "mujoco": mujoco.__version__,
                    "processor": platform.processor() or platform.machine()},
        "tumble": bench_tumble(args.orbits) if args.orbits > 0 else None,
        "loose_hold_1rpm": [bench_loose(n, args.settle, max(2.0, args.loose_s * 300 / max(n, 300)),
                                        args.loose_repeats) for n in args.particles],
        "batch": bench_batch(args.batch_repeats) if args.batch_repeats > 0 else None,
        "engines": (bench_engines(args.engine_worlds, args.engine_s, args.engine_repeats)
                    if args.engine_worlds > 0 else None),
    }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
