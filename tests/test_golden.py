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


def _same_platform(want: dict, name: str) -> bool:
    if want.get("platform_id") == platform_id():
        return True
    if name in CHAOTIC:
        pytest.skip(f"{name}: made on {want.get('platform_id')!r}; its loose bed is chaotic, "
                    "so only that platform reproduces it bit for bit")
    return False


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
    if not _same_platform(want, name):
        off = [key for key in want["samples"] if not _close(got["samples"][key], want["samples"][key])]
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


def test_summary_is_identical(flown):
    name, got = flown
    golden = json.loads(golden_path(name).read_text())
    want = golden["summary"]
    if not _same_platform(golden, name):
        assert set(want) == set(got["summary"]), f"{name}: summary keys changed"
        off = sorted(k for k, v in want.items() if v != got["summary"][k] and not _summary_close(k, got["summary"][k], v))
        assert not off, f"{name}: summary changed beyond rounding (another platform): {off}"
        return
    differing = sorted(k for k in set(want) | set(got["summary"]) if want.get(k) != got["summary"].get(k))
    assert not differing, f"{name}: summary keys changed: {differing}"
