#!/usr/bin/env python3
"""The field direction's error as the estimator sees it, against the truth; prints JSON.

Flies a scenario and, at every attitude-determination call in one phase, turns the
onboard reference field into body axes by the true attitude and compares it with the
reading the flight software hands the filter (the coils' field subtracted): the
direction error e = h x b [rad] (a small turn taking the predicted direction h to the
measured b, body axes). Reported per body axis: its RMS, its mean, the RMS of its
sample-to-sample change over sqrt(2) (the white part), and the autocorrelation of the
error vector (mean kept: a bias counts as correlated) at a few lags.

    python scripts/field_error_budget.py nominal --seed 1 --duration 5553.6
    python scripts/field_error_budget.py knowledge --phase spin --set magnetometer.misalignment_sigma_rad=0
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from aosat_mj.loading import load_scenario
from aosat_mj.rotations import quat_to_matrix_wxyz
from aosat_mj.simulator import Simulator
from controllers.estimation.determination import AttitudeDetermination
from controllers.mode_manager import MODES

LAGS_S = (60.0, 300.0, 600.0, 1200.0, 2400.0)


def field_errors(name: str, seed: int, duration_s: float | None, overrides, phase: str) -> dict:
    """Fly one run, logging what each attitude-determination call was given; the errors' statistics."""
    seen = []
    update = AttitudeDetermination.update

    def logged(self, readings, b_ref_eci_t, *args, **kwargs):
        seen.append((readings.t_s, np.array(readings.b_body_t, float), np.array(b_ref_eci_t, float)))
        return update(self, readings, b_ref_eci_t, *args, **kwargs)

    AttitudeDetermination.update = logged
    try:
        records = Simulator(load_scenario(name, tuple(overrides), seed=seed, duration_s=duration_s)).run().records
    finally:
        AttitudeDetermination.update = update
    t = records["t_s"]
    t_seen = np.array([s[0] for s in seen])
    row = np.minimum(np.searchsorted(t, t_seen), len(t) - 1)
    keep = (np.abs(t[row] - t_seen) < 1e-6) & (records["mode"][row] == MODES.index(phase))
    rot_bi = quat_to_matrix_wxyz(records["q_bi_wxyz"][row[keep]])
    b = np.array([s[1] for s in seen])[keep]
    h = np.einsum("nji,nj->ni", rot_bi, np.array([s[2] for s in seen])[keep])
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    e = np.cross(h, b)
    e = e[np.all(np.isfinite(e), axis=1)]
    if len(e) < 2:
        raise SystemExit(f"field_error_budget: phase {phase!r} has fewer than 2 samples in this run")
    dt = float(np.median(np.diff(t_seen[keep])))
    out = {"scenario": name, "seed": seed, "phase": phase, "n_samples": int(len(e)),
           "rms_deg": np.degrees(np.sqrt(np.mean(e * e, axis=0))).tolist(),
           "mean_deg": np.degrees(e.mean(axis=0)).tolist(),
           "white_rms_deg": np.degrees(np.sqrt(np.mean(np.diff(e, axis=0) ** 2, axis=0) / 2.0)).tolist(),
           "autocorrelation": {}}
    power = np.mean(np.sum(e * e, axis=1))
    for lag_s in LAGS_S:
        k = int(round(lag_s / dt))
        if k < len(e) // 2:
            out["autocorrelation"][f"{lag_s:g}"] = float(np.mean(np.sum(e[:-k] * e[k:], axis=1)) / power)
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="a shipped scenario name or a .toml file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=None, help="[s] instead of the scenario's")
    parser.add_argument("--phase", default="nominal", choices=("nominal", "spin"))
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = parser.parse_args(argv)
    out = field_errors(args.scenario, args.seed, args.duration, args.overrides, args.phase)
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
