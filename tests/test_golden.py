"""Behaviour that is not meant to change stays bit-identical (tests/golden_runs.py)."""

import json

import numpy as np
import pytest

from golden_runs import CHAOTIC, RUNS, fly, golden_path, platform_id

# On another platform than the golden files' (golden_runs.py), the samples are compared within
# this tolerance, relative to each record's largest sampled magnitude: rounding differences of
# 1e-16 grow to about 1e-13 over the short runs (measured: 1e-15 after the 200 s tumble), while
# a change of the model or a law moves them by 1e-6 or more.
CROSS_PLATFORM_RTOL = 1e-9


@pytest.fixture(scope="module", params=sorted(RUNS))
def flown(request):
    return request.param, fly(request.param)


# A loose bed's run on another platform is another realisation of its chaos, like
# another seed. What does not depend on the realisation is compared instead: the
# books, which are physics, to their own limits; and the statistics a reader
# quotes, within bands of three times the largest difference measured between
# two realisations (this platform with and without glibc's FMA maths, both
# loose golden runs), rounded up.
BOOKS_LIMITS = {  # key -> the largest value allowed
    "ledger_vs_mujoco.com_max_diff_m": 1e-15,  # [m] the ledger against MuJoCo's subtree (measured 4e-17)
    "ledger_vs_mujoco.h_max_diff_nms": 1e-15,  # [N m s] (measured 2e-17)
    "bed_energy_created_max_rel": 1e-5,  # measured 2.3e-6 (the run itself stops only at 0.05)
}
BANDS = {  # key -> (absolute, relative): |got - want| <= absolute + relative |want|
    "final_mode": (0.0, 0.0),
    "spin_rate_rpm": (4e-4, 0.0),  # [rpm] measured 1.0e-4 (the law flies on the estimated rate and K)
    "bed_gravity_m_s2": (0.0, 0.01),  # measured 0.27 %
    "bed_radius_m": (0.0, 0.008),  # measured 0.25 %
    "spinup_energy_dissipated_bed_j": (0.0, 0.1),  # measured 3.0 %
    "energy_dissipated_bed_j": (0.0, 0.2),  # measured 5.4 % (an earlier release's runs)
    "peak_coning_deg": (0.8, 0.0),  # [deg] measured 0.25
    "despin_settle_time_s": (0.5, 0.0),  # [s] measured 0.1
    "max_wheel_speed_rpm": (0.0, 0.004),  # measured 0.12 %
    "final_wheel_speed_rpm": (4.0, 0.0),  # [rpm] measured 1.4 (an earlier release's runs)
    "attitude_error_rms_rad": (0.0, 0.003),  # measured 0.08 % (an earlier release's runs)
    "angular_momentum_drift_rel": (0.0, 0.13),  # measured 4.1 % (of a drift of 5e-6)
    "momentum_drift_max_rel": (0.0, 0.008),  # measured 0.27 %
}
TRANSITION_TIME_BAND_S = 1.0  # the same modes in the same order, each within this of its time


def _same_platform(want: dict) -> bool:
    return want.get("platform_id") == platform_id()


def _chaotic_summary_off(got: dict, want: dict) -> list[str]:
    """What a loose bed's summary from another platform gets wrong: books over their limits,
    statistics out of their bands, or another sequence of modes."""
    off = []
    for key, limit in BOOKS_LIMITS.items():
        section, _, field = key.partition(".")
        value = got[section][field] if field else got[section]
        if not value <= limit:
            off.append(f"{key} = {value:.3g} > {limit:g}")
    for key, (absolute, relative) in BANDS.items():
        g, w = got[key], want[key]
        if isinstance(w, str) or w is None:
            if g != w:
                off.append(f"{key} = {g!r}, golden {w!r}")
        elif not abs(g - w) <= absolute + relative * abs(w):
            off.append(f"{key} = {g:.6g}, golden {w:.6g}, band {absolute:g} + {relative:g} x")
    modes = [(t["from"], t["to"]) for t in got["mode_transitions"]]
    if modes != [(t["from"], t["to"]) for t in want["mode_transitions"]]:
        off.append(f"mode transitions {modes}")
    else:
        late = [t["t_s"] for t, u in zip(got["mode_transitions"], want["mode_transitions"])
                if not abs(t["t_s"] - u["t_s"]) <= TRANSITION_TIME_BAND_S]
        off += [f"a transition at {t:g} s, over {TRANSITION_TIME_BAND_S:g} s from the golden one" for t in late]
    return off


def _close(got, want) -> bool:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    if got.shape != want.shape:
        return False
    scale = np.max(np.abs(want[np.isfinite(want)]), initial=0.0)
    return bool(np.allclose(got, want, rtol=0.0, atol=CROSS_PLATFORM_RTOL * scale, equal_nan=True))


def _summary_close(key: str, got, want) -> bool:
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (got, want))
    if not numbers:
        return False
    if "drift" in key:  # a relative drift is itself rounding: below 1e-9 it means nothing else
        return abs(got - want) <= CROSS_PLATFORM_RTOL
    return _close(got, want)


def test_records_are_bit_identical(flown):
    name, got = flown
    want = json.loads(golden_path(name).read_text())
    assert sorted(got["hashes"]) == sorted(want["hashes"]), "the set of record fields changed"
    if not _same_platform(want):
        if name in CHAOTIC:  # before the release the spacecraft is rigid: its first rows hold
            rows = [i for i, t in enumerate(want["samples"]["t_s"]) if t < _release_s(want)]
            samples = {k: v[:len(rows)] for k, v in want["samples"].items()}
            got_samples = {k: v[:len(rows)] for k, v in got["samples"].items()}
        else:
            samples, got_samples = want["samples"], got["samples"]
        off = [key for key in samples if not _close(got_samples[key], samples[key])]
        assert not off, f"{name}: records changed beyond rounding (another platform): " + ", ".join(off)
        return
    changed = [key for key in want["hashes"] if got["hashes"][key] != want["hashes"][key]]
    detail = []
    for key in changed:
        if key in want["samples"]:
            diff = np.max(np.abs(np.subtract(got["samples"][key], want["samples"][key],
                                             dtype=float)), initial=0.0)
            detail.append(f"{key} (max sampled difference {diff:.3g})")
        else:
            detail.append(key)
    # Exact: a refactor must not change a single bit; a change meant to alter results
    # regenerates the golden files (python tests/golden_runs.py) in the same commit.
    assert not changed, f"{name}: records changed: " + ", ".join(detail)


def _release_s(golden: dict) -> float:
    release = golden["summary"].get("release") or {}
    return float(release.get("t_s", np.inf))


def test_summary_is_identical(flown):
    name, got = flown
    golden = json.loads(golden_path(name).read_text())
    want = golden["summary"]
    assert set(want) == set(got["summary"]), f"{name}: summary keys changed"
    if not _same_platform(golden):
        if name in CHAOTIC:
            off = _chaotic_summary_off(got["summary"], want)
            assert not off, f"{name}: another realisation of the bed, out of its bands: " + "; ".join(off)
            return
        off = sorted(k for k, v in want.items() if v != got["summary"][k] and not _summary_close(k, got["summary"][k], v))
        assert not off, f"{name}: summary changed beyond rounding (another platform): {off}"
        return
    differing = sorted(k for k in set(want) | set(got["summary"]) if want.get(k) != got["summary"].get(k))
    assert not differing, f"{name}: summary keys changed: {differing}"
