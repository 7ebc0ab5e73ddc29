"""scripts/bench_particles.py runs with --quick and prints its JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "bench_particles.py"

ROW_KEYS = {
    "count", "integrator", "solver", "cone", "iterations", "tolerance", "duration_s",
    "physics_steps", "us_per_step", "real_time_factor", "momentum_drift_rel",
    "momentum_drift_rel_per_s", "energy_increase_rel", "energy_change_rel", "penetration_max_mm",
    "penetration_frac_radius", "n_escaped", "wall_overlap_max_mm", "solver_iterations_mean",
    "solver_iterations_max", "iteration_limit_hit_fraction", "error", "passes", "fails",
}


def test_bench_particles_quick():
    out = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True, text=True,
                         timeout=120, check=True)
    report = json.loads(out.stdout)
    assert {"machine", "settings", "limits", "beds", "rows", "recommendation"} <= set(report)
    assert [bed["count"] for bed in report["beds"]] == [50]
    rows = report["rows"]
    assert len(rows) == 2
    for row in rows:
        assert ROW_KEYS <= set(row), ROW_KEYS - set(row)
        assert row["error"] is None
        assert row["physics_steps"] == round(row["duration_s"] / report["settings"]["timestep_s"])
        assert row["us_per_step"] > 0
        # Nothing external acts: the smoke run must conserve H to far better than 1e-4,
        # and no grain may leave a closed box in half a second.
        assert row["momentum_drift_rel"] < 1e-4
        assert row["n_escaped"] == 0
    rec = report["recommendation"]
    assert {"rule", "per_count", "overall"} <= set(rec)
    best = rec["per_count"]["50"]
    if best is not None:
        assert {"integrator", "solver", "cone", "iterations", "tolerance", "us_per_step"} <= set(best)
