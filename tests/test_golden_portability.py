"""A run's bits do not depend on the machine's BLAS kernel or NumPy's SIMD level.

OpenBLAS picks its kernels by CPU at run time and NumPy its SIMD loops, so two
machines with the same wheels run different arithmetic wherever a run calls
them. The golden runs are flown again in a child process told to take other
ones (``OPENBLAS_CORETYPE``, and ``NPY_DISABLE_CPU_FEATURES`` for every SIMD
level above NumPy's baseline that this CPU runs); every record of every run,
the loose beds' included, must be the same bits as here. This is what lets a
golden file made on one x86-64 machine hold exactly on another
(``golden_runs.platform_id``).
"""

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from golden_runs import RUNS, fly

# A kernel other than the one any current CPU is given: no FMA, 256-bit AVX.
OTHER_BLAS_KERNEL = {"x86_64": "Sandybridge", "AMD64": "Sandybridge", "aarch64": "ARMV8"}

_CHILD = """
import json, sys
sys.path.insert(0, sys.argv[1])
from golden_runs import RUNS, fly
print(json.dumps({name: fly(name)["hashes"] for name in sorted(RUNS)}))
"""


def _other_numerics_env() -> tuple[dict, str]:
    """The environment of the child, and what it changes, in words."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    env = dict(os.environ)
    changed = []
    kernel = OTHER_BLAS_KERNEL.get(platform.machine())
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
        changed.append(f"OPENBLAS_CORETYPE={kernel}")
    simd = [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]
    if simd:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(simd)
        changed.append(f"NumPy without {' '.join(simd)}")
    return env, ", ".join(changed)


@pytest.fixture(scope="module")
def here():
    return {name: fly(name)["hashes"] for name in sorted(RUNS)}


def test_golden_runs_are_the_same_bits_under_other_kernels(here):
    env, changed = _other_numerics_env()
    if not changed:
        pytest.skip("no other BLAS kernel or SIMD level to try on this machine")
    child = subprocess.run([sys.executable, "-c", _CHILD, str(Path(__file__).parent)], env=env,
                           capture_output=True, text=True, timeout=600)
    assert child.returncode == 0, child.stderr[-2000:]
    there = json.loads(child.stdout.splitlines()[-1])
    differing = {name: sorted(k for k in here[name] if here[name][k] != there[name].get(k))
                 for name in here}
    report = "; ".join(f"{name}: {len(keys)} of {len(here[name])} records differ"
                       + (f" ({', '.join(keys[:6])})" if keys else "") for name, keys in differing.items())
    assert not any(differing.values()), f"under {changed}: {report}"


# Derived records that look at their neighbours: the rate's time derivative (one-sided at
# the last row) and the wobble's window of one spin period (shortened at the end).
_WINDOWED = {"bed_tangential_accel_m_s2": 1, "wobble_deg": None}


@pytest.mark.parametrize("name, short_s", [("tumble", 60.0), ("spin-loose", 80.0)])
def test_a_run_does_not_depend_on_its_length(name, short_s):
    """The same seed flown for T and for 2T: the first T is the same bits, every record."""
    from golden_runs import scenario_for
    from aosat_mj.simulator import Simulator

    short = Simulator(scenario_for(name)).run(duration_s=short_s).records
    long = Simulator(scenario_for(name)).run(duration_s=2 * short_s).records
    n = len(short["t_s"])
    assert long["t_s"][n - 1] == short["t_s"][-1]
    differing = []
    for key, values in short.items():
        if key.startswith("particles_"):
            continue
        rows = n - _WINDOWED.get(key, 0) if key != "wobble_deg" else _unwindowed_rows(short)
        a, b = values[:rows], long[key][:rows]
        if a.tobytes() != b.tobytes():
            differing.append(key)
    assert not differing, f"{name}: the first {short_s} s changed with the run's length: {differing}"


def _unwindowed_rows(records) -> int:
    """Rows whose wobble window (half a spin period each side) ends before the run does."""
    import numpy as np

    t = records["t_s"]
    return int(np.searchsorted(t, t[-1] - 30.0))  # half of one 1 rpm period [s]


def test_golden_files_hold_on_a_cpu_without_fma():
    """The golden test as a machine without FMA runs it: glibc's maths takes its other variants,
    the platform differs, and the comparison within rounding and bands must pass."""
    from golden_runs import _libm_takes_fma

    if platform.system() != "Linux" or not platform.libc_ver()[0] == "glibc" or not _libm_takes_fma():
        pytest.skip("needs glibc on a CPU with FMA, whose maths a tunable can turn back")
    env = dict(os.environ, GLIBC_TUNABLES="glibc.cpu.hwcaps=-AVX2,-FMA")
    child = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            str(Path(__file__).with_name("test_golden.py"))],
                           env=env, capture_output=True, text=True, timeout=600)
    assert child.returncode == 0, child.stdout[-3000:]
    assert "skipped" not in child.stdout.splitlines()[-1], child.stdout[-1000:]  # every run compared
