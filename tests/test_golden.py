"""Behaviour that is not meant to change stays bit-identical (tests/golden_runs.py)."""

import json

import numpy as np
import pytest

from golden_runs import RUNS, fly, golden_path


@pytest.fixture(scope="module", params=sorted(RUNS))
def flown(request):
    return request.param, fly(request.param)


def test_records_are_bit_identical(flown):
    name, got = flown
    want = json.loads(golden_path(name).read_text())
    assert sorted(got["hashes"]) == sorted(want["hashes"]), "the set of record fields changed"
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
    want = json.loads(golden_path(name).read_text())["summary"]
    differing = sorted(k for k in set(want) | set(got["summary"]) if want.get(k) != got["summary"].get(k))
    assert not differing, f"{name}: summary keys changed: {differing}"
