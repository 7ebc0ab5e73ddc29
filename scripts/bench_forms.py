#!/usr/bin/env python3
"""Which form the per-step models take over a batch of worlds: a measurement; prints JSON.

Two per-step models of the flight software, the six-state MEKF (one update period:
ten gyro samples propagated, the covariance propagated, one update on two unit
vectors) and the momentum de-tumble law (one call), are written over a leading
world axis in three forms (``scripts/batch_forms``): NumPy array code, numba loops
over worlds (``cache=True``), and JAX ``jit`` of ``vmap`` (float64). The shipped
per-world code (controllers/estimation/mekf.py, controllers/momentum.py) is the
reference, called once per world.

For each form and each N in ``--worlds``:

* agreement with the reference on the same inputs (largest relative difference of
  the quaternions, biases, covariances, NIS and dipoles), which must be at rounding
  (below 1e-12) for the timing to mean anything;
* the warm cost per world of one control step: (MEKF period) / 10 + (law), the
  median of ``--repeats`` timings after a warm-up;
* ``--cold``: the cold start of each compiled form in a fresh process with an empty
  cache (import and first call, compilation included) and again with the cache
  filled by the first: what a fresh install pays once, then every later start.

Needs numba and jax for their forms (``pip install numba jax``); a form whose
package is missing is reported as such. Run from the repository root:
``python scripts/bench_forms.py [--worlds 1,64,1024] [--cold]``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from controllers.estimation.mekf import MultiplicativeEKF  # noqa: E402
from controllers.momentum import MomentumDamping, MomentumGains  # noqa: E402

SAMPLES = 10  # gyro samples per update period (1 s of 10 Hz control)
DT_S = 0.1
SIGMA_V, SIGMA_U, SCALE = 1.5e-4, 2e-6, 1e-3  # gyro noise densities, scale sigma
SIGMA_RAD = np.array((0.05, 0.02))  # the two directions' errors: a Sun sensor, a magnetometer
INERTIA, K_PER_S, M_MAX, B2_MIN = np.array((0.0351, 0.0350, 0.0064)), 2.2e-3, 0.2, 1e-14
FORMS = ("reference", "numpy", "numba", "jax")


def inputs(n_worlds: int, seed: int = 0) -> dict:
    """A spread of worlds: attitudes, biases, covariances, rates from rest to a 35 rpm tumble."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n_worlds, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True) * np.where(q[:, :1] < 0, -1.0, 1.0)
    root = rng.normal(size=(n_worlds, 6, 6)) * np.array((1e-2,) * 3 + (1e-4,) * 3)[:, None]
    P = root @ np.swapaxes(root, 1, 2) + np.diag((1e-6,) * 3 + (1e-10,) * 3)
    rates = rng.normal(size=(n_worlds, 3)) * rng.choice((1e-3, 0.05, 2.1), size=(n_worlds, 1))
    omega = rates[None] + 1e-4 * rng.normal(size=(SAMPLES, n_worlds, 3))
    r_ref = rng.normal(size=(n_worlds, 2, 3))
    b_meas = rng.normal(size=(n_worlds, 2, 3)) * 0.3 + r_ref
    b_field = rng.normal(size=(n_worlds, 3)) * 3e-5
    return dict(q=q, bias=1e-4 * rng.normal(size=(n_worlds, 3)), P=P, omega=omega, r_ref=r_ref,
                b_meas=b_meas, b_field=b_field, rates=rates)


def run_reference(x: dict) -> dict:
    """The shipped per-world code, world by world."""
    law = MomentumDamping(MomentumGains(k_per_s=K_PER_S, inertia_kgm2=tuple(INERTIA), max_dipole_am2=M_MAX,
                                        min_field_t=B2_MIN ** 0.5))
    out = {k: [] for k in ("q", "bias", "P", "nis", "dipole")}
    for n in range(len(x["q"])):
        f = MultiplicativeEKF(x["q"][n], x["bias"][n], x["P"][n], SIGMA_V, SIGMA_U, SCALE)
        for s in range(SAMPLES):
            f.propagate(tuple(x["omega"][s, n].tolist()), DT_S)
        f.propagate_covariance()
        nis, _ = f.update([(x["b_meas"][n, v].tolist(), x["r_ref"][n, v].tolist(), float(SIGMA_RAD[v]))
                           for v in range(2)])
        nav = SimpleNamespace(b_body_t=x["b_field"][n], omega_body_rad_s=x["rates"][n])
        for k, v in zip(out, (f.q_bi, f.bias, f.P, nis, law(nav).dipole_body_am2)):
            out[k].append(np.array(v))
    return {k: np.array(v) for k, v in out.items()}


def run_form(form, x: dict) -> dict:
    """One update period and one law call of ``form`` over all worlds at once."""
    n = len(x["q"])
    if form.__name__.endswith("numba_form"):
        q, bias, P = x["q"].copy(), x["bias"].copy(), x["P"].copy()
        q_start, angle, interval = q.copy(), np.zeros((n, 3)), np.zeros(n)
        for s in range(SAMPLES):
            form.propagate(q, bias, angle, interval, x["omega"][s], DT_S)
        form.propagate_covariance(q_start, q, angle, interval, P, SIGMA_V ** 2, SIGMA_U ** 2, SCALE)
        nis = np.empty(n)
        form.update(q, bias, P, x["b_meas"], x["r_ref"], SIGMA_RAD, nis)
        dipole = np.empty((n, 3))
        form.momentum_damping(x["b_field"], x["rates"], INERTIA, K_PER_S, M_MAX, B2_MIN, dipole)
        return dict(q=q, bias=bias, P=P, nis=nis, dipole=dipole)
    q, bias, P = x["q"], x["bias"], x["P"]
    q_start, angle, interval = q, np.zeros((n, 3)), np.zeros(n)
    for s in range(SAMPLES):
        q, angle, interval = form.propagate(q, bias, angle, interval, x["omega"][s], DT_S)
    P = form.propagate_covariance(q_start, q, angle, interval, P, SIGMA_V ** 2, SIGMA_U ** 2, SCALE)
    q, bias, P, nis = form.update(q, bias, P, x["b_meas"], x["r_ref"], SIGMA_RAD)
    dipole = form.momentum_damping(x["b_field"], x["rates"], INERTIA, K_PER_S, M_MAX, B2_MIN)
    out = dict(q=q, bias=bias, P=P, nis=nis, dipole=dipole)
    return {k: np.asarray(v) for k, v in out.items()}  # JAX: blocks until computed


def load(name: str):
    """The form's module, or the reason it cannot be had."""
    if name == "reference":
        return None
    try:
        return importlib.import_module(f"batch_forms.{name}_form")
    except ImportError as exc:
        return str(exc)


def agreement(a: dict, b: dict) -> float:
    """The largest difference relative to each quantity's scale."""
    return max(float(np.max(np.abs(a[k] - b[k])) / max(float(np.max(np.abs(a[k]))), 1e-300)) for k in a)


def warm_cost_us(run, x: dict, repeats: int) -> float:
    """Median over ``repeats`` of one control step's cost per world [us]: a period over SAMPLES."""
    run(x)  # warm-up: compilation, caches
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(x)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / len(x["q"]) / SAMPLES * 1e6


COLD = """
import time, sys, os; t0 = time.perf_counter()
sys.path.insert(0, {scripts!r}); sys.path.insert(0, {root!r})
import bench_forms as b
form = b.load({name!r}); b.run_form(form, b.inputs(4))
print(time.perf_counter() - t0)
"""


def cold_start_s(name: str) -> dict:
    """Import and first call in a fresh process: with an empty cache, then with it filled."""
    scripts = os.path.dirname(os.path.abspath(__file__))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, JAX_COMPILATION_CACHE_DIR=cache)
        code = COLD.format(scripts=scripts, root=os.path.dirname(scripts), name=name)
        runs = [float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                     text=True).stdout.split()[-1]) for _ in range(2)]
    return {"empty_cache_s": round(runs[0], 2), "filled_cache_s": round(runs[1], 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="1,64,1024", help="comma-separated N")
    ap.add_argument("--forms", default=",".join(FORMS))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--cold", action="store_true", help="measure each compiled form's cold start")
    args = ap.parse_args(argv)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    worlds = [int(v) for v in args.worlds.split(",")]
    report = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
              "numpy": np.__version__, "per_world_step_us": {}, "agreement": {}, "unavailable": {}}
    for name in args.forms.split(","):
        form = load(name)
        if isinstance(form, str):
            report["unavailable"][name] = form
            continue
        run = run_reference if form is None else (lambda x, f=form: run_form(f, x))
        if form is not None:
            report["agreement"][name] = agreement(run_reference(inputs(64, 1)), run(inputs(64, 1)))
            report[f"{name}_version"] = getattr(importlib.import_module(name), "__version__", "")
        report["per_world_step_us"][name] = {n: round(warm_cost_us(run, inputs(n), args.repeats), 3)
                                             for n in worlds}
        if args.cold and name in ("numba", "jax"):
            report.setdefault("cold_start", {})[name] = cold_start_s(name)
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
