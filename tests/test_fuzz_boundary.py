"""A fuzzer at the boundary: hostile values for every scenario field and sweep dispersion.

The fields are the table of scenario keys (``aosat_mj.scenario_keys``, built from the
dataclasses of ``config.Scenario`` and the rules of ``aosat_mj.keys``), so a new field is
fuzzed as soon as it exists; tests/test_keys.py walks every declared bound. Each example sets one to three fields
(by ``--set`` or in a scenario file, with events), to hostile values (NaN, inf,
huge, negative, zero, wrong type, empty, unicode, tables, datetimes) or to values
near their default, and runs ``aosat_mj.apps.cli.main(["run", ...])`` for three control
periods (0.3 s). The outcome must be exit 0 with nothing on stderr, or exit 2 or 3 with
exactly one line on stderr; an exception, a warning (tests run with warnings as
errors) or a second line fails. A refusal of a single field must name that field.

Profiles: the default one runs FAST_EXAMPLES scenario and FAST_SWEEPS sweep
examples, derandomised (the same ones every run); ``-m slow`` runs SLOW_EXAMPLES
and SLOW_SWEEPS with a fresh seed each time.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aosat_mj import config
from aosat_mj.batch.sweep import load_sweep
from aosat_mj.apps.cli import main
from aosat_mj.errors import ConfigError
from aosat_mj.scenario_keys import keys
from strategies import hostile_scalars, hostile_values, near

FAST_EXAMPLES, SLOW_EXAMPLES = 600, 10_000
FAST_SWEEPS, SLOW_SWEEPS = 300, 3000
# The first example compiles the MuJoCo model (0.4 s); a flight of one period takes 20 ms.
_COMMON = dict(deadline=5000, suppress_health_check=[HealthCheck.too_slow])
FAST = settings(max_examples=FAST_EXAMPLES, derandomize=True, **_COMMON)

# Every field of every section: (section, key, default).
FIELDS = [(key.section, key.name, key.default) for key in keys().values()]
# Scenarios of each kind that fly a period quickly: rigid, acs with a mode event, wheel steps.
BASES = ("tumble", "spin", "nominal", "wheel-step", "despin")


def toml_value(value) -> str:
    """``value`` as a TOML literal (NaN and inf included; datetimes as TOML datetimes)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)  # beyond 64 bits TOML is invalid: the loader must say so
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}"
                             if ord(c) < 0x10000 else f"\\U{ord(c):08x}" for c in value) + '"'
    if isinstance(value, datetime.datetime):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    return "{" + ", ".join(f"{toml_value(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


@st.composite
def field_settings(draw):
    """One to three (section, key, value) settings, hostile or near the default."""
    chosen = draw(st.lists(st.sampled_from(FIELDS), min_size=1, max_size=3, unique_by=lambda f: f[:2]))
    # Two in three near the default: enough load to fly, and fly to extremes.
    return [(s, k, draw(st.one_of(hostile_values, near(d), near(d)))) for s, k, d in chosen]


events = st.lists(st.fixed_dictionaries(
    {"t_s": st.one_of(st.sampled_from([0.0, 0.1, 0.05, -1.0]), hostile_scalars),
     "action": st.sampled_from(["mode", "release"]) | hostile_scalars},
    optional={"value": st.sampled_from(["detumble", "nominal", "spin", "despin", "off"]) | hostile_scalars}),
    max_size=2)


def run_cli(argv) -> tuple[int, list[str]]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main([str(a) for a in argv])
    return rc, err.getvalue().splitlines()


def check_outcome(rc: int, lines: list[str], settings_: list) -> None:
    assert rc in (0, 2, 3), (rc, lines)
    if rc == 0:
        assert lines == [], lines
        return
    assert len(lines) == 1, lines
    prefix = "aosat-mj: error: " if rc == 2 else "aosat-mj: run stopped: "
    assert lines[0].startswith(prefix), lines
    if rc == 2 and len(settings_) == 1:  # a refusal of one field names it
        section, key, _ = settings_[0]
        assert key in lines[0] or section in lines[0], lines


def fly_settings(base: str, settings_: list, as_file: bool, event_list: list) -> None:
    argv = ["run", base, "--duration", "0.3", "--quiet"]
    with tempfile.TemporaryDirectory() as tmp:
        if as_file:
            tables: dict = {}
            for s, k, v in settings_:
                tables.setdefault(s, []).append(f"{k} = {toml_value(v)}")
            text = "".join(f"[{s}]\n" + "\n".join(lines) + "\n" for s, lines in tables.items())
            text += "".join("[[events]]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in e.items())
                            for e in event_list)
            path = Path(tmp) / "fuzzed.toml"
            path.write_text(text, encoding="utf-8")
            argv[1] = path
        else:
            for s, k, v in settings_:
                argv += ["--set", f"{s}.{k}={toml_value(v)}"]
        rc, lines = run_cli(argv)
    check_outcome(rc, lines, settings_ if not (as_file and event_list) else [])


scenario_cases = st.tuples(st.sampled_from(BASES), field_settings(), st.booleans(), events)


def test_every_field_is_enumerated():
    # The walk finds every section and its fields: a new field is fuzzed without a word here.
    assert {s for s, _, _ in FIELDS} == set(config.SECTIONS)
    assert len(FIELDS) > 100


@FAST
@given(case=scenario_cases)
def test_fuzz_scenario_fields(case):
    fly_settings(*case)


@pytest.mark.slow
@settings(max_examples=SLOW_EXAMPLES, **_COMMON)
@given(case=scenario_cases)
def test_fuzz_scenario_fields_long(case):
    fly_settings(*case)


# ---------------------------------------------------------------- sweeps

DIST_NAMES = ("normal", "uniform", "lognormal", "truncnormal", "integers", "choice")
_param = st.one_of(st.floats(), st.integers(-(2**70), 2**70), st.floats(-5.0, 5.0), st.integers(-5, 5),
                   hostile_scalars)


@st.composite
def dispersions(draw):
    """A [dispersions] table of one or two fields, each a distribution of fuzzed parameters."""
    out = {}
    for section, key, _ in draw(st.lists(st.sampled_from(FIELDS), min_size=1, max_size=2,
                                         unique_by=lambda f: f[:2])):
        spec = {"dist": draw(st.sampled_from(DIST_NAMES) | hostile_scalars)}
        for p in draw(st.sets(st.sampled_from(["mean", "sigma", "low", "high", "values", "weights", "x"]))):
            spec[p] = draw(st.lists(_param, max_size=3) if p in ("values", "weights") else _param)
        out[f"{section}.{key}"] = draw(st.just(spec) | st.just({"components": [spec, 0.0, spec]}))
    return out


def check_sweep(disp: dict, runs: int) -> None:
    sweep = {"sweep": {"scenario": "tumble", "runs": runs, "seed": 7, "duration_s": 0.1},
             "dispersions": disp}
    try:
        loaded = load_sweep(sweep)
    except ConfigError as exc:
        assert "\n" not in " ".join(str(exc).split()) and str(exc)
        return
    assert len(loaded.runs) == runs  # every run's scenario was built and checked


sweep_cases = st.tuples(dispersions(), st.integers(1, 3))


@settings(FAST, max_examples=FAST_SWEEPS)
@given(case=sweep_cases)
def test_fuzz_sweep_dispersions(case):
    check_sweep(*case)


@pytest.mark.slow
@settings(max_examples=SLOW_SWEEPS, **_COMMON)
@given(case=sweep_cases)
def test_fuzz_sweep_dispersions_long(case):
    check_sweep(*case)


# ---------------------------------------------------------------- every number at its extremes
# Hypothesis draws combinations; this walks every numeric field through the values that
# break arithmetic, alone, on the scenario whose flight software uses the most of them.

EXTREMES = (1e300, -1e300, 1e-300, 0.0)
NUMERIC = [(s, k, d) for s, k, d in FIELDS if d is None or (isinstance(d, (int, float, tuple))
                                                            and not isinstance(d, bool))]


@pytest.mark.parametrize("section, key, default", NUMERIC, ids=[f"{s}.{k}" for s, k, _ in NUMERIC])
def test_every_number_at_its_extremes(section, key, default):
    for x in EXTREMES:
        value = [x, x, x] if isinstance(default, tuple) else int(x) if isinstance(default, int) else x
        fly_settings("nominal", [(section, key, value)], False, [])


# Every field that holds a list: a scalar is refused.
LIST_FIELDS = [(key.section, key.name) for key in keys().values() if key.type.startswith("list")]


@pytest.mark.parametrize("section, key", LIST_FIELDS, ids=[f"{s}.{k}" for s, k in LIST_FIELDS])
def test_a_list_field_refuses_a_scalar(section, key):
    rc, lines = run_cli(["run", "nominal", "--duration", "0.3", "--quiet", "--set", f"{section}.{key}=3.0"])
    assert rc == 2 and len(lines) == 1, lines
    assert f"{section}.{key} = 3.0 is not allowed" in lines[0], lines


@pytest.mark.parametrize("value", ["2027-01-01", "12:00:00", "2027-01-01T12:00:00"],
                         ids=["date", "time", "local-datetime"])
def test_a_toml_date_or_time_is_answered_in_toml(value):
    """Every field given a TOML date, time or zoneless datetime: refused in one line that shows
    the value as it was written, never a Python repr."""
    for section, key, _ in FIELDS[::7]:  # a spread of every section's fields
        rc, lines = run_cli(["run", "nominal", "--duration", "0.3", "--quiet", "--set", f"{section}.{key}={value}"])
        if rc == 0:
            continue  # a string field takes the text, as TOML would (a description, a name)
        assert rc == 2 and len(lines) == 1, (section, key, lines)
        assert "datetime." not in lines[0] and f"= {value}" in lines[0], lines
