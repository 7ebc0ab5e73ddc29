"""Fixtures shared by the test modules."""

import pytest

from spin_helpers import Flown, spin_loose_scenario


@pytest.fixture(scope="session")
def spin_runs():
    """The spin-up, hold, de-spin cycle at each target, flown once per session and shared."""
    cache: dict = {}

    def get(spin_rate_rpm: float, *overrides: str) -> Flown:
        key = (spin_rate_rpm, overrides)
        if key not in cache:
            cache[key] = Flown(spin_loose_scenario(spin_rate_rpm, overrides))
        return cache[key]

    return get
