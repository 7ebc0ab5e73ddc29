"""Golden runs: short flights of the shipped scenarios whose outputs must not change by accident.

Each run is stored as a small JSON file: a SHA-256 of every record array (its
name, dtype, shape and bytes), the summary without its wall-clock fields, and a
few decimated rows of every float record so that a mismatch says by how much.
Regenerate with ``python tests/golden_runs.py`` when a change is meant to alter
results, and say so in the commit.

What fixes the bits (docs/validation.md, "Bits across machines"): the machine's
architecture, the C library and whether its maths takes the fused multiply-add
variants (glibc picks them on CPUs with FMA and AVX2), and the releases of Python,
NumPy, SciPy and MuJoCo. Not the BLAS kernel, nor NumPy's SIMD level: no BLAS or
LAPACK call and no dispatched transcendental loop is on a run's path
(``controllers.smallmat``, ``controllers.elementwise``), so the CPU's model does not
enter. Each file records the platform it was made on (``platform_id``); where that
is the platform here, every record must match bit for bit. On another, the rigid
runs are compared within a rounding-level tolerance, and the loose-bed runs, whose
contacts are chaotic (an ulp grows to degrees in seconds), by what is not chaotic:
the conservation checks, the ledger and summary statistics within stated bands.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from aosat_mj.loading import load_scenario_dict, scenario_from_dict
from aosat_mj.simulator import Simulator

GOLDEN_DIR = Path(__file__).with_name("golden")
# Wall-clock fields vary from run to run; everything else is a pure function of the inputs.
WALL_CLOCK_KEYS = ("wall_time_s", "real_time_factor")
N_SAMPLES = 8  # decimated rows kept per record, for a readable diff

# Runs whose loose bed makes them chaotic: comparable bit for bit on their own platform only.
CHAOTIC = frozenset(("spin-loose", "conops"))

# name -> (shipped scenario, duration [s], replacement events or None, overrides)
RUNS: dict[str, tuple[str, float, list[dict] | None, dict]] = {
    "tumble": ("tumble", 200.0, None, {}),
    "detumble": ("detumble", 200.0, None, {}),
    "spin": ("spin", 200.0, None, {}),
    "despin": ("despin", 200.0, None, {}),
    "spin-loose": ("spin-loose", 240.0, None, {}),
    # The recommended design in nominal pointing: three star-tracker heads fused in the
    # filter with the gyro's sensitivity, the field's correlated error and the coils'
    # calibration among its states.
    "recommended": ("knowledge", 200.0, None, {"scenario": {"design": "recommended"}}),
    # The concept of operations compressed into 300 s: the end of a de-tumble (a short
    # hold), nominal, release, spin, de-spin and back to nominal.
    "conops": ("conops", 300.0, [{"t_s": 60.0, "action": "release"},
                                 {"t_s": 100.0, "action": "mode", "value": "spin"},
                                 {"t_s": 220.0, "action": "mode", "value": "despin"}],
               {"initial": {"omega_body_rpm": [0.04, -0.03, 0.03]},
                "mode_manager": {"detumble_hold_s": 30.0}}),
}


def scenario_for(name: str):
    base, duration_s, events, overrides = RUNS[name]
    data = load_scenario_dict(base)
    data.setdefault("scenario", {}).update(name=base, duration_s=duration_s)
    for section, table in overrides.items():
        data.setdefault(section, {}).update(table)
    if events is not None:
        data["events"] = events
    return scenario_from_dict(data)


def _digest(values: np.ndarray) -> str:
    a = np.ascontiguousarray(values)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def fingerprint(records: dict, summary: dict) -> dict:
    """What a golden file holds for one run: hashes, decimated samples and the summary."""
    hashes, samples = {}, {}
    for key in sorted(records):
        values = np.asarray(records[key])
        hashes[key] = _digest(values)
        if values.dtype.kind == "f" and len(values) and not key.startswith("particles_"):
            rows = np.unique(np.linspace(0, len(values) - 1, N_SAMPLES).round().astype(int))
            samples[key] = values[rows].astype(float).tolist()
    kept = {k: v for k, v in summary.items() if k not in WALL_CLOCK_KEYS}
    # JSON round trip: the summary is compared as it is written to summary.json.
    kept = json.loads(json.dumps(kept, default=_plain))
    return {"hashes": hashes, "samples": samples, "summary": kept}


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(type(value))


def platform_id() -> str:
    """What fixes the last bits of a run: the architecture, the C library's maths and the releases."""
    import mujoco
    import scipy

    libc = " ".join(platform.libc_ver()) or "libc unknown"
    python = ".".join(platform.python_version_tuple()[:2])
    return (f"{platform.machine()} {'fma' if _libm_takes_fma() else 'no-fma'} | {libc} | python {python} | "
            f"numpy {np.__version__} scipy {scipy.__version__} mujoco {mujoco.__version__}")


def _libm_takes_fma() -> bool:
    """Whether glibc's libm runs its fused multiply-add variants: on CPUs with FMA and AVX2,
    unless ``GLIBC_TUNABLES`` masks either (``glibc.cpu.hwcaps=-AVX2,-FMA`` flies as an older CPU)."""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return False
    masked = {item.strip().lstrip("-").lower() for tunable in os.environ.get("GLIBC_TUNABLES", "").split(":")
              if tunable.startswith("glibc.cpu.hwcaps=")
              for item in tunable.split("=", 1)[1].split(",") if item.strip().startswith("-")}
    return "fma" in flags and "avx2" in flags and not masked & {"fma", "avx2"}


def fly(name: str) -> dict:
    result = Simulator(scenario_for(name)).run()
    return fingerprint(result.records, result.summary)


def golden_path(name: str) -> Path:
    return GOLDEN_DIR / f"{name}.json"


def main(names: list[str]) -> None:
    GOLDEN_DIR.mkdir(exist_ok=True)
    for name in names or list(RUNS):
        golden_path(name).write_text(json.dumps({**fly(name), "platform_id": platform_id()}, indent=1,
                                                sort_keys=True) + "\n")
        print(f"wrote {golden_path(name)}")


if __name__ == "__main__":
    main(sys.argv[1:])
