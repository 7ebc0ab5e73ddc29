#!/usr/bin/env python3
"""Where a control step's time goes, stage by stage; prints JSON.

Flies a scenario (``tumble`` by default: 35 rpm on all axes, every
disturbance on, the onboard estimator running) with each stage of
``Simulator``'s control step wrapped in a timer: the state read
(``_begin_step``), the sensors, the flight software, the actuators, the
disturbances, the commands held over the period, the records, the health
checks and MuJoCo's physics steps. "loop" is what is left: the loop itself
and the timers (about 0.2 us each, some 2 us a step in all).

The figures are microseconds per control step. On a shared machine they move
by tens of per cent between runs; compare stages within one run.

    python scripts/profile_step.py --scenario tumble --duration 600
    python scripts/profile_step.py --particles 100 --duration 30
    python scripts/profile_step.py --particles 100 --first-calls
    python scripts/profile_step.py --particles 0 --duration 30 --cold 100
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

from aosat_mj.loading import load_scenario
from aosat_mj.simulator import Simulator
from bench import loose_hold_scenario

STAGES = ("_begin_step", "_sense", "_actuate", "_disturb", "_apply", "_record",
          "_external_torque_world", "_check_health", "step_physics")


class _TimedFlight:
    """The flight software with its call timed; everything else passed through."""

    def __init__(self, flight, totals):
        self._flight, self._totals = flight, totals

    def __getattr__(self, name):
        return getattr(self._flight, name)

    def __call__(self, readings):
        t0 = time.perf_counter()
        command = self._flight(readings)
        self._totals["flight_software"] += time.perf_counter() - t0
        return command


def _timed(method, label, totals):
    clock = time.perf_counter

    def timed(*args, **kwargs):
        t0 = clock()
        out = method(*args, **kwargs)
        totals[label] += clock() - t0
        return out
    return timed


def timed_simulator(scenario) -> tuple[Simulator, dict[str, float]]:
    """A Simulator whose stages add their wall time [s] to the returned totals as it flies."""
    sim = Simulator(scenario)
    totals: dict[str, float] = defaultdict(float)
    for stage in STAGES:
        label = "physics_step" if stage == "step_physics" else stage.strip("_")
        setattr(sim, stage, _timed(getattr(sim, stage), label, totals))
    sim.flight = _TimedFlight(sim.flight, totals)
    return sim, totals


def profile(scenario_name: str, duration_s: float, particles: int | None = None, cold: int = 0) -> dict:
    """Per-stage microseconds of a control step: of ``scenario_name``, or, with ``particles``,
    of the loose-bed benchmark's 1 rpm hold with that many grains (``bench.loose_hold_scenario``;
    bed not settled; 0: the regolith stowed).

    ``cold`` > 0 steps a bed of that many grains (a model of its own) after each control
    period, timed apart as "other_bed_physics": the run's Python then meets caches as cold
    as a loose run's.
    """
    scenario = (load_scenario(scenario_name, duration_s=duration_s) if particles is None
                else loose_hold_scenario(particles, duration_s))
    sim, totals = timed_simulator(scenario)
    if cold > 0:
        _step_another_bed(sim, cold, totals)
    t0 = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - t0
    n = result.summary["n_records"]
    per_step = {name: round(seconds / n * 1e6, 2) for name, seconds in
                sorted(totals.items(), key=lambda item: -item[1])}
    per_step["loop"] = round((wall - sum(totals.values())) / n * 1e6, 2)
    python_us = sum(v for k, v in per_step.items() if k not in ("physics_step", "other_bed_physics"))
    return {
        "scenario": scenario_name if particles is None else f"1 rpm hold, {particles} grains loose",
        "cold_from_grains": cold,
        "simulated_s": result.summary["duration_s"],
        "control_steps": n,
        "us_per_control_step": per_step,
        "python_us_per_control_step": round(python_us, 2),
        "physics_us_per_control_step": per_step["physics_step"],
        "ratio_whole_over_physics": round((python_us + per_step["physics_step"]) / per_step["physics_step"], 3),
    }


def _step_another_bed(sim: Simulator, grains: int, totals: dict[str, float]) -> None:
    """After each of ``sim``'s control periods, step a settled bed of ``grains`` for one period."""
    import mujoco
    bed = Simulator(loose_hold_scenario(grains, 2.0))
    bed.run()
    m, d, nstep = bed.model, bed.data, bed.physics.nstep
    physics = sim.step_physics

    def step(warnings):
        physics(warnings)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep)
        totals["other_bed_physics"] += time.perf_counter() - t0
    sim.step_physics = step


# Calls timed by ``first_calls``: each is one call of a kind the control step makes.
_PROBES = {
    "empty Python call": lambda a, m, p: None,
    "3-vector add": lambda a, m, p: a + a,
    "3x3 times 3-vector": lambda a, m, p: m @ a,
    "(N, 3) times 3x3": lambda a, m, p: p @ m,
    "(N, 3) elementwise": lambda a, m, p: p * p,
    "30 Python float products": lambda a, m, p: [1.1 * 2.2 for _ in range(30)],
}


def first_calls(particles: int, repeats: int = 100) -> dict:
    """Microseconds of a call right after the loose hold's physics steps, and of the same call again.

    After a control period of a loose bed's contact steps MuJoCo has filled the
    core's caches with its own data, so the first call of each kind pays to fetch
    its code and data again; the second, made at once, finds them there.
    """
    import mujoco
    import numpy as np
    sim = Simulator(loose_hold_scenario(particles, 2.0))
    sim.run()  # a bed in contact
    m, d, nstep = sim.model, sim.data, sim.physics.nstep
    a, mat, p = np.ones(3), np.eye(3), np.ones((particles, 3))
    out = {}
    for name, call in _PROBES.items():
        first = again = 0.0
        for _ in range(repeats):
            mujoco.mj_step(m, d, nstep)
            t0 = time.perf_counter()
            call(a, mat, p)
            t1 = time.perf_counter()
            call(a, mat, p)
            first, again = first + t1 - t0, again + time.perf_counter() - t1
        out[name] = {"first_us": round(first / repeats * 1e6, 1), "again_us": round(again / repeats * 1e6, 1)}
    return {"particles": particles, "after_physics_steps": nstep, "calls": out}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="tumble")
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds (default 600)")
    parser.add_argument("--particles", type=int, default=None,
                        help="profile the loose-bed benchmark's 1 rpm hold with this many grains instead "
                             "(0: the regolith stowed)")
    parser.add_argument("--first-calls", action="store_true",
                        help="with --particles: time calls right after the physics steps, and again")
    parser.add_argument("--cold", type=int, default=0, metavar="N",
                        help="step an N-grain bed between control steps, to profile with cold caches")
    args = parser.parse_args(argv)
    if not args.duration > 0:
        parser.error(f"--duration {args.duration}: must be > 0 s")
    if args.particles is not None and args.particles < 0:
        parser.error(f"--particles {args.particles}: must be >= 0")
    if args.cold < 0:
        parser.error(f"--cold {args.cold}: must be >= 0")
    if args.first_calls:
        if not args.particles or args.particles <= 0:
            parser.error("--first-calls needs --particles N (N > 0)")
        report = first_calls(args.particles)
    else:
        report = profile(args.scenario, args.duration, args.particles, args.cold)
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
