"""The ACS mode manager on scripted sensor readings.

Each automatic transition and fail-safe is driven by a hand-made rate,
wheel or sensor history at the simulator's 10 Hz control rate and must fire
at the step its condition first holds (hold times, grace period and window
counted from the step the condition starts), not one step earlier. Times
are compared to 1e-9 s: t = k * 0.1 s carries only rounding.
"""

import math

import numpy as np
import pytest

from controllers.mode_manager import (
    ALLOWED_COMMANDS,
    AUTOMATIC_TRANSITIONS,
    MODES,
    ModeManager,
    ModeManagerParams,
)
from mode_manager_inputs import (
    DT_S, RPM, SPIN_RAD_S, T_TOL_S, at_target, new_manager, only_transition, reading, run, spinning,
)


# ---------------------------------------------------------------- modes, imports


def test_modes_are_the_simulators():
    from aosat_mj.config import MODES as CONFIG_MODES

    assert MODES == ("off", "detumble", "nominal", "spin", "despin", "safe")
    assert MODES == CONFIG_MODES
    assert set(ALLOWED_COMMANDS) == set(MODES) == set(AUTOMATIC_TRANSITIONS)
    for source, targets in ALLOWED_COMMANDS.items():
        assert set(targets) <= set(MODES) and source not in targets



# ---------------------------------------------------------------- de-tumble


def test_detumble_exits_after_the_hold_not_before():
    manager = new_manager()  # detumble, hold 600 s below 0.01 rad/s
    # Tumbling at 0.05 rad/s until t = 1000 s, then 0.008 rad/s.
    t = run(manager, 0.0, 3000.0,
            lambda t: {"omega": (0.05, 0.0, 0.0) if t < 1000.0 - T_TOL_S else (0.0, 0.008, 0.0)})
    assert t == pytest.approx(1600.0, abs=T_TOL_S)
    assert manager.mode == "nominal"
    entry = only_transition(manager)
    assert entry["from"] == "detumble" and entry["to"] == "nominal"
    assert entry["reason"] == "rate 0.008 rad/s below 0.01 rad/s for 600 s"


def test_detumble_hold_restarts_after_a_momentary_dip():
    manager = new_manager()

    def dip(t):
        # Below 0.01 rad/s for 599.9 s, one sample above, then below for good.
        above = t < 100.0 - T_TOL_S or abs(t - 699.9) < T_TOL_S
        return {"omega": (0.02, 0.0, 0.0) if above else (0.005, 0.0, 0.0)}

    t = run(manager, 0.0, 2000.0, dip)
    assert t == pytest.approx(699.9 + DT_S + 600.0, abs=T_TOL_S)


def test_detumble_exit_uses_the_rate_relative_to_the_orbit_frame():
    # An orbit rate exaggerated to 0.02 rad/s so that the two rates fall on
    # either side of the 0.01 rad/s threshold.
    orbit = (0.0, -0.02, 0.0)
    held = new_manager()  # inertially still: omega_BO = 0.02 rad/s
    assert run(held, 0.0, 2000.0, lambda t: {"omega": (0.0, 0.0, 0.0), "omega_oi": orbit}) is None
    tracking = new_manager()  # turning with O: omega_BO = 0
    t = run(tracking, 0.0, 2000.0, lambda t: {"omega": orbit, "omega_oi": orbit})
    assert t == pytest.approx(600.0, abs=T_TOL_S)


def test_nominal_stays_nominal():
    manager = new_manager(initial_mode="nominal")
    # Nominal has no timer: a coarse 1 s step is enough to cover 20000 s.
    assert run(manager, 0.0, 20000.0,
               lambda t: {"omega": (1.0, -2.0, 0.5), "wheel": 5990 * RPM}, dt=1.0) is None
    assert manager.transitions == [] and manager.refused == []


# ---------------------------------------------------------------- spin and despin


def test_spin_only_on_command_and_only_from_nominal():
    manager = new_manager()
    assert manager.command("spin", 5.0) is False
    assert manager.mode == "detumble"
    assert manager.transitions == []
    assert manager.refused == [{
        "t_s": 5.0, "from": "detumble", "to": "spin",
        "reason": "refused: commanded spin not allowed from detumble (allowed: off, nominal, safe)"}]
    assert manager.command("nominal", 6.0, reason="ground: commissioning done")
    assert manager.command("spin", 7.0)
    assert manager.transitions == [
        {"t_s": 6.0, "from": "detumble", "to": "nominal", "reason": "ground: commissioning done"},
        {"t_s": 7.0, "from": "nominal", "to": "spin", "reason": "commanded"}]
    assert manager.command("spin", 8.0)  # already spinning: a no-op, not logged
    assert len(manager.transitions) == 2 and len(manager.refused) == 1


def test_healthy_spin_stays_in_spin():
    manager = spinning()
    # Spin-up from rest (time constant 5 s) with 1e-4 rad/s gyro noise per axis.
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 1e-4, (round(3600 / DT_S) + 1, 3))

    def spin_up(t):
        x = SPIN_RAD_S * (1.0 - math.exp(-t / 5.0))
        return {"omega": (x, 0.0, 0.0) + noise[round(t / DT_S)], "wheel": -14.0 * x / SPIN_RAD_S}

    assert run(manager, 0.0, 3600.0, spin_up) is None


def test_spin_timer():
    manager = spinning(ModeManagerParams(spin_max_duration_s=600.0))
    t = run(manager, 0.0, 1000.0, at_target)
    assert t == pytest.approx(600.0, abs=T_TOL_S)
    entry = only_transition(manager)
    assert (entry["from"], entry["to"]) == ("spin", "despin")
    assert entry["reason"] == "timer: spin for 600 s (spin_max_duration_s = 600 s)"


def test_despin_to_nominal_after_its_hold():
    manager = spinning()
    assert manager.command("despin", 0.0)
    rate = lambda t: SPIN_RAD_S * math.exp(-t / 5.0)  # noqa: E731
    first_below = next(k * DT_S for k in range(1000) if rate(k * DT_S) < 0.01)
    t = run(manager, 0.0, 200.0, lambda t: {"omega": (rate(t), 0.0, 0.0)})
    assert t == pytest.approx(first_below + 30.0, abs=T_TOL_S)
    assert manager.mode == "nominal"
    assert only_transition(manager)["reason"].endswith("below 0.01 rad/s for 30 s")
    # ... or on command, before the hold is over.
    commanded = spinning()
    commanded.command("despin", 0.0)
    assert commanded.command("nominal", 15.0) and commanded.mode == "nominal"


def test_spin_cannot_end_other_than_through_despin_or_safe():
    for target in ("nominal", "detumble", "off"):
        manager = spinning()
        assert manager.command(target, 1.0) is False
        assert manager.mode == "spin"
        assert manager.refused[-1]["reason"] == (
            f"refused: commanded {target} not allowed from spin (allowed: despin, safe)")
    manager = spinning()
    assert manager.command("safe", 1.0) and manager.mode == "safe"



# ---------------------------------------------------------------- commands


def test_unknown_mode_is_a_one_line_error():
    manager = new_manager()
    with pytest.raises(ValueError) as err:
        manager.command("spinn", 1.0)
    message = str(err.value)
    assert "\n" not in message and "'spinn'" in message
    assert all(repr(mode) in message for mode in MODES)
    with pytest.raises(ValueError, match="mode_manager.command t_s = nan"):
        manager.command("nominal", math.nan)
    with pytest.raises(ValueError, match="mode_manager.initial_mode = 'tumble' is not allowed"):
        new_manager(initial_mode="tumble")


def test_full_concept_of_operations():
    """Power-up, de-tumble, nominal, spin, despin, nominal (paper Fig. 3)."""
    manager = new_manager(initial_mode="off")
    assert manager.command("detumble", 0.0)

    def rates(t):
        if t < 5000.0:  # de-tumbling: 0.5 rad/s decaying to 0.005 rad/s
            return {"omega": (0.5 * math.exp(-t / 1000.0), 0, 0)}
        if t < 8000.0:
            return {}
        if t < 11600.0:  # spinning at 1 rpm, spun up from rest at t = 8000 s
            return {"omega": (SPIN_RAD_S * (1 - math.exp(-(t - 8000.0) / 5.0)), 0, 0),
                    "wheel": -1470 * RPM}
        return {"omega": (SPIN_RAD_S * math.exp(-(t - 11600.0) / 5.0), 0, 0)}

    for k in range(round(13000.0 / DT_S)):
        t = k * DT_S
        if abs(t - 8000.0) < T_TOL_S:
            manager.command("spin", t)
        if abs(t - 11600.0) < T_TOL_S:
            manager.command("despin", t)
        manager.update(reading(t, **rates(t)))
    assert [(e["from"], e["to"], e["reason"].split(" ")[0]) for e in manager.transitions] == [
        ("off", "detumble", "commanded"), ("detumble", "nominal", "rate"),
        ("nominal", "spin", "commanded"), ("spin", "despin", "commanded"),
        ("despin", "nominal", "rate")]
    # 0.5 e^(-t/1000) < 0.01 from t = 3912.1 s; then the 600 s hold.
    assert manager.transitions[1]["t_s"] == pytest.approx(3912.1 + 600.0, abs=T_TOL_S)


# ---------------------------------------------------------------- check_sequence


def fly_plan(initial_mode, plan, t_end_s, dt=1.0):
    """Fly a commanded timeline on a spacecraft at rest; the result of each command, in time order.

    At rest every automatic exit that needs a low rate happens (de-tumble after
    its 600 s hold, de-spin after 30 s) and no fail-safe trips: the most that the
    automatic transitions can do for a later command.
    """
    manager = new_manager(initial_mode=initial_mode)
    todo = sorted(plan, key=lambda item: item[0])
    results = []
    for k in range(round(t_end_s / dt) + 1):
        t = k * dt
        while todo and todo[0][0] <= t + T_TOL_S:
            results.append(manager.command(todo.pop(0)[1], t))
        manager.update(reading(t))
    return results, manager


ACCEPTED_PLANS = [
    ("detumble", []),
    # spin while de-tumbling is valid once the de-tumble has ended on its own.
    ("detumble", [(7200.0, "spin"), (10800.0, "despin"), (11000.0, "nominal")]),
    ("off", [(0.0, "detumble"), (0.0, "detumble"), (600.0, "safe"), (700.0, "nominal")]),
    ("nominal", [(100.0, "despin"), (10.0, "spin")]),  # out of time order: sorted first
]


@pytest.mark.parametrize("initial, plan", ACCEPTED_PLANS)
def test_check_sequence_accepts_plans_that_fly(initial, plan):
    # The independent expectation: flown, every command of the plan is taken.
    assert ModeManager.check_sequence(initial, plan) is None
    results, manager = fly_plan(initial, plan, t_end_s=12000.0)
    assert results == [True] * len(plan) and manager.refused == []


@pytest.mark.parametrize("initial, plan", [
    ("nominal", [(5.0, "despin")]),
    ("off", [(5.0, "spin")]),
    ("detumble", [(5.0, "safe"), (6.0, "spin")]),
])
def test_check_sequence_rejects_plans_that_would_be_refused(initial, plan):
    with pytest.raises(ValueError, match="is not allowed"):
        ModeManager.check_sequence(initial, plan)
    results, manager = fly_plan(initial, plan, t_end_s=100.0)
    assert results[-1] is False and len(manager.refused) == 1


@pytest.mark.parametrize("initial, commands, match", [
    ("tumble", [], "mode_manager.initial_mode = 'tumble' is not allowed"),
    ("nominal", [(10.0, "spinning")], "mode_manager.commands at t = 10 s = 'spinning' is not allowed"),
    ("nominal", [(10.0, "spin"), (10.0, "safe")],
     "mode_manager.commands at t = 10 s = 'spin' and 'safe' is not allowed: expected one mode"),
    ("nominal", [(math.inf, "spin")], "mode_manager.commands t_s = inf is not allowed"),
    ("nominal", [(5.0, "despin")], "'despin' is not allowed: expected it only from spin, "
                                   "but the mode then can only be nominal, safe"),
    ("off", [(5.0, "spin")], "'spin' is not allowed: expected it only from nominal"),
    ("detumble", [(5.0, "safe"), (6.0, "spin")], "at t = 6 s = 'spin' is not allowed"),
    ("nominal", [("soon", "spin")], "mode_manager.commands t_s = 'soon' is not allowed"),
    ("nominal", ["spin"], "mode_manager.commands item = 'spin' is not allowed"),
])
def test_check_sequence_rejects(initial, commands, match):
    with pytest.raises(ValueError, match=match) as err:
        ModeManager.check_sequence(initial, commands)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- parameters


@pytest.mark.parametrize("field, value", [
    ("detumble_exit_rate_rad_s", 0.0),
    ("detumble_exit_rate_rad_s", math.nan),
    ("detumble_hold_s", -1.0),
    ("despin_hold_s", math.inf),
    ("spin_max_duration_s", 0.0),
    ("spin_max_duration_s", math.nan),
    ("wheel_speed_limit_fraction", 1.2),
    ("max_coning_deg", 180.0),
    ("coning_min_rate_fraction", 0.0),
    ("divergence_window_s", 0.0),
    ("divergence_factor", 1.0),
    ("divergence_floor_fraction", -0.05),
])
def test_params_are_validated(field, value):
    with pytest.raises(ValueError) as err:
        ModeManagerParams(**{field: value})
    message = str(err.value)
    assert message.startswith(f"mode_manager.{field} = {value!r} is not allowed: expected ")
    assert "\n" not in message


def test_default_params_meet_the_rate_requirement():
    # Table 1 req. 3: de-tumbled is below 0.01 rad/s, within 6 orbits (6 x 92.6 min =
    # 33,336 s). Just below it the manager leaves de-tumble well inside that budget;
    # just above it, never (sampled at 1 s: the checks are per sample).
    six_orbits_s = 6 * 92.6 * 60
    below, above = new_manager(), new_manager()
    t = run(below, 0.0, six_orbits_s, lambda t: {"omega": (0.0099, 0.0, 0.0)}, dt=1.0)
    assert t is not None and t < 0.05 * six_orbits_s and below.mode == "nominal"
    assert run(above, 0.0, six_orbits_s, lambda t: {"omega": (0.0101, 0.0, 0.0)}, dt=1.0) is None


def test_default_params_give_the_spin_a_minute_to_settle():
    # Table 1 req. 6: spin to steady state within one minute. A spin whose coning grows
    # tenfold, from 3 to 30 deg, during its first 59 s (a spin-up still under way) trips
    # no fail-safe; the same coning held past the minute does, once the minute is over.
    def unsettled(t):
        coning = math.radians(3.0 * 10 ** min(t / 59.0, 1.0))
        return {"omega": (SPIN_RAD_S, SPIN_RAD_S * math.tan(coning), 0.0), "wheel": -1470 * RPM}

    manager = spinning()
    assert run(manager, 0.0, 59.0, unsettled) is None and manager.mode == "spin"
    t = run(manager, 59.1, 200.0, unsettled)
    assert t is not None and t >= 60.0 - T_TOL_S and manager.mode == "despin"


def test_default_params_are_frozen_and_checked():
    params = ModeManagerParams()
    with pytest.raises(AttributeError):
        params.detumble_hold_s = 1.0
    with pytest.raises(ValueError, match="mode_manager.params"):
        new_manager(params={"detumble_hold_s": 1.0})


@pytest.mark.parametrize("name, value, section", [
    ("spin_rate_rpm", 0.0, "spin"), ("spin_rate_rpm", True, "spin"), ("spin_rate_rpm", "1", "spin"),
    ("wheel_max_speed_rpm", -6000.0, "flight"), ("wheel_max_speed_rpm", math.nan, "flight"),
])
def test_spin_target_and_wheel_limit_are_validated(name, value, section):
    with pytest.raises(ValueError) as err:
        new_manager(**{name: value})
    message = str(err.value)
    assert message.startswith(f"{section}.{name} = {value!r} is not allowed: expected ")
    assert "\n" not in message


def test_wheel_fail_safe_trips_at_the_fraction_of_the_top_speed_it_is_given():
    # Top speed 3000 rpm: the fail-safe is at 95 % of it, 2850 rpm, whatever the true wheel.
    for speed_rpm, trips in ((2849.0, False), (2851.0, True)):
        manager = new_manager(initial_mode="nominal", wheel_max_speed_rpm=3000.0)
        manager.command("spin", 0.0)
        t = run(manager, 0.1, 1.0, lambda t: {"omega": (SPIN_RAD_S, 0, 0), "wheel": speed_rpm * RPM})
        assert (t is not None) is trips
    assert manager.transitions[-1]["reason"] == "fail-safe: wheel speed 2851 rpm above 95 % of 3000 rpm"


def test_coning_and_divergence_are_relative_to_the_spin_target_given():
    # At a 2 rpm target a steady 2 rpm spin is healthy; at the 1 rpm default the same
    # rates are a rate error of 1 rpm held for ever, but not growing: no trip either.
    # A 1 rpm spin at the 2 rpm target is below 80 % of the target: no coning check.
    for target_rpm, omega_x in ((2.0, 2 * RPM), (1.0, 2 * RPM), (2.0, 1 * RPM)):
        manager = new_manager(initial_mode="nominal", spin_rate_rpm=target_rpm)
        manager.command("spin", 0.0)
        assert run(manager, 0.1, 300.0, lambda t: {"omega": (omega_x, 0.01, 0.0)}) is None
    # Coning of 0.06 rad/s across a 0.2 rad/s spin (17 deg): trips after the grace at 2 rpm.
    manager = new_manager(initial_mode="nominal", spin_rate_rpm=2.0)
    manager.command("spin", 0.0)
    t = run(manager, 0.1, 300.0, lambda t: {"omega": (2 * RPM, 0.06, 0.0)})
    assert t == pytest.approx(61.0, abs=T_TOL_S) and "coning" in manager.transitions[-1]["reason"]


@pytest.mark.parametrize("known_from_s, handover_s", [
    (None, 600.0),  # not asked for: the rates alone, as the paper
    (800.0, 800.0),  # asked for: the first step the 3-sigma is below the limit, past the hold
    (2000.0, 900.0),  # not there within the wait: on at the hold plus handover_wait_s
])
def test_the_handover_waits_for_the_attitude_knowledge_where_asked(known_from_s, handover_s):
    params = None if known_from_s is None else ModeManagerParams(handover_sigma3_rad=1e-3, handover_wait_s=300.0)
    manager = new_manager(params)
    at_rest_from = 0.0 if known_from_s is None else known_from_s

    def profile(t):  # at rest from t = 0; the 3-sigma 5 mrad until known_from_s, then 0.2 mrad
        return {"sigma3": (2e-4, 2e-4, 2e-4) if t >= at_rest_from else (5e-3, 2e-4, 2e-4)}

    assert run(manager, 0.0, 2500.0, profile) == pytest.approx(handover_s)
    assert manager.mode == "nominal"
    reason = manager.transitions[-1]["reason"]
    assert ("attitude 3-sigma" in reason) == (known_from_s is not None)
    assert ("after waiting 300 s" in reason) == (known_from_s == 2000.0)
