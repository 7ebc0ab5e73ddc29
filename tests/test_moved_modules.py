"""A module that moved into a folder fails to import with an error naming where it lives now."""

import importlib

import pytest

from aosat_mj import MOVED_MODULES


@pytest.mark.parametrize("old, new", sorted(MOVED_MODULES.items()))
def test_an_old_path_names_the_new_one_and_the_new_one_imports(old, new):
    with pytest.raises(ImportError, match=rf"^{old} has moved: import {new}$"):
        importlib.import_module(old)
    package, _, name = new.rpartition(".")
    with pytest.raises(ImportError, match=rf"^{old} has moved: from {package} import {name}$"):
        exec(f"from aosat_mj import {old.rpartition('.')[2]}", {})
    assert importlib.import_module(new).__name__ == new


def test_the_entry_points_and_a_missing_name_behave_as_before():
    import aosat_mj

    assert callable(aosat_mj.fly) and callable(aosat_mj.load_scenario)
    with pytest.raises(AttributeError, match="has no attribute 'nothing_here'"):
        aosat_mj.nothing_here
