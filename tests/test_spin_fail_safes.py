"""The mode manager's fail-safes on unsafe spins with loose regolith: near wheel saturation, a lopsided bed."""


from __future__ import annotations

import math

import numpy as np
import pytest

from aosat_mj.config import MODES
from aosat_mj.loading import load_scenario
from aosat_mj.physics.model import LumpedRegolith, build_model, mass_properties
from spin_helpers import (
    MANAGER, REQ6_S, REST_RAD_S, SINK_LIMIT, T_SPIN_S, WHEEL_MAX_RPM, Flown, spin_cycle_holds,
    spin_loose_scenario,
)


# --------------------------------------------------------------------------
# Fail-safes on unsafe cases
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def near_saturation():
    """4 rpm with the full 0.25 kg bed: J_xx 4 rpm = 0.0347 x 0.419 = 0.0145 N m s,
    beyond 95 % of the wheel's 0.015 N m s (0.01425)."""
    return Flown(spin_loose_scenario(4.0, t_despin_s=None, t_end_s=85.0))


def test_spin_near_wheel_saturation_trips_the_wheel_margin_fail_safe(near_saturation):
    run = near_saturation
    rec, s = run.records, run.summary
    assert run.result.error is None
    trips = run.fail_safes()
    assert len(trips) == 1
    trip = trips[0]
    assert (trip["from"], trip["to"]) == ("spin", "despin")
    assert trip["reason"].startswith("fail-safe: wheel speed") and "above 95 % of 6000 rpm" in trip["reason"]
    # The closed form says it must: from rest H ~ 0, so the wheel must hold J_xx omega.
    # The spin throws the bed out to the chamber's far end, raising J_xx from 0.0340 kg m^2
    # (at the command) until the wheel would need more than the 5700 rpm allowed.
    k_trip = int(np.searchsorted(rec["t_s"], trip["t_s"] - 1e-9))
    j_xx = rec["inertia_body_kgm2"][k_trip, 0, 0]
    wheel_needed_rpm = j_xx * 4.0 / run.sim.aosat.wheel_inertia_kgm2
    assert wheel_needed_rpm > MANAGER.wheel_speed_limit_fraction * WHEEL_MAX_RPM
    # The wheel never reaches its limit: it trips at 95 % (5700 rpm) within one 0.1 s control
    # period of crossing it (at most 4 mN m x 0.1 s / J_a = 160 rpm more; measured 5701 rpm).
    # Whether the spin settles first depends on how fast the bed creeps out: the smooth bed
    # flowed out before the spin settled; the calibrated one settles at 20 s, and J_xx keeps
    # growing until the trip.
    assert s["spin_settle_time_s"] is None or s["spin_settle_time_s"] < trip["t_s"] - T_SPIN_S
    wheel = np.abs(rec["wheel_speed_rpm"])
    assert np.max(wheel) < WHEEL_MAX_RPM
    assert np.max(wheel) < MANAGER.wheel_speed_limit_fraction * WHEEL_MAX_RPM + 160.0
    after = rec["t_s"] > trip["t_s"] + 0.05
    assert not np.any(rec["mode"][after] == MODES.index("spin"))
    # De-spun (the wheel slowing as it takes the spin back) and handed to nominal.
    assert (s["mode_transitions"][-1]["from"], s["final_mode"]) == ("despin", "nominal")
    assert s["despin_settle_time_s"] <= REQ6_S
    # The wheel slows as it takes the spin back, rising at most 1 rpm in a 0.1 s step where
    # the sloshing bed hands momentum back to the bus (measured 0.15 rpm).
    assert np.all(np.diff(wheel[after & run.mask("despin")]) < 1.0)
    assert s["final_rate_bo_rad_s"] < REST_RAD_S


def gyrostat_coning_deg(position_body_m) -> float:
    """Coning of a spin made from rest with the regolith lumped at ``position_body_m`` [deg].

    From rest the total momentum stays about zero (the magnetorquers' 1e-5 N m
    change it little within minutes), so the bus and the wheel form a gyrostat with
    J omega = H - h_wheel e_x ~ -h_wheel e_x: the body rate settles along
    J^-1 e_x, constant in body axes, whatever the wheel law does about x. Off the
    principal axes (J_xy, J_xz != 0) that is off body x by atan(|(J^-1 e_x)_yz| /
    (J^-1 e_x)_x); the magnetorquers cannot supply the omega x H ~ omega^2 J_xz
    (2e-5 N m at 1 rpm) that a spin about x would need.
    """
    j = mass_properties(build_model(LumpedRegolith(tuple(position_body_m)))).inertia_body_kgm2
    w = np.linalg.solve(j, [1.0, 0.0, 0.0])
    return math.degrees(math.atan2(math.hypot(w[1], w[2]), w[0]))


# The regolith lumped at the chamber's +z corner (the paper's inertia-envelope
# method, all 0.25 kg in one corner), at a corner mid-chamber, on the axis at +z.
LUMPS = {
    "corner +x+y+z": ((0.045, 0.045, 0.15), True),
    "corner +x+y mid-z": ((0.045, 0.045, 0.05), False),
    "axis +z": ((0.0, 0.0, 0.15), False),
}


@pytest.fixture(scope="module")
def lumped_runs():
    cache: dict = {}

    def get(position_body_m) -> Flown:
        if position_body_m not in cache:
            # The shipped spin scenario: nominal at rest, spin to 1 rpm at 10 s. Rigid:
            # RK4, no contacts, 0.2 s of wall time.
            cache[position_body_m] = Flown(load_scenario("spin", duration_s=150.0),
                                           build_model(LumpedRegolith(position_body_m), fuse=True))
        return cache[position_body_m]

    return get


@pytest.mark.parametrize("name", LUMPS)
def test_off_axis_lumped_bed_trips_the_coning_fail_safe_when_the_gyrostat_cones_past_10_deg(
        lumped_runs, name):
    """An off-axis lump makes the spin cone by the gyrostat's angle; past 10 deg it trips.

    Predicted (gyrostat_coning_deg): 14.7 deg at the +z corner, 6.2 deg at a
    mid-chamber corner, 0 on the axis. The body nutates about that
    equilibrium, undamped by the weak magnetorquers (measured swings of +-4
    deg), and the orbit rate adds up to 0.6 deg: the mean coning over the
    spin must lie within 4 deg of the prediction (measured 15.2, 6.2, 0.5).
    The fail-safe waits out the 60 s grace and its 1 s hold: a coning present
    from the spin-up trips at 10 + 60 + 1 = 71 s exactly.
    """
    position, trips_expected = LUMPS[name]
    run = lumped_runs(position)
    rec, s = run.records, run.summary
    assert run.result.error is None
    predicted = gyrostat_coning_deg(position)
    assert (predicted > MANAGER.max_coning_deg) == trips_expected
    t_spin = 10.0
    trips = run.fail_safes()
    t_stop = trips[0]["t_s"] if trips else rec["t_s"][-1]
    t = rec["t_s"]
    watched = (t >= t_spin + 30.0) & (t < t_stop) & run.mask("spin")
    cone = run.coning_bo_deg()
    assert np.mean(cone[watched]) == pytest.approx(predicted, abs=4.0)
    # Total momentum about zero: the premise of the prediction (measured < 4 % of |h_wheel|).
    h = np.linalg.norm(rec["h_total_eci_nms"], axis=1)
    assert np.max(h) < 0.05 * np.max(np.linalg.norm(rec["h_wheel_eci_nms"], axis=1))
    if not trips_expected:
        assert trips == [] and s["final_mode"] == "spin"
        assert np.max(cone[t >= t_spin + MANAGER.spin_settle_grace_s]) < MANAGER.max_coning_deg
        return
    assert len(trips) == 1
    trip = trips[0]
    assert (trip["from"], trip["to"]) == ("spin", "despin")
    assert trip["reason"].startswith("fail-safe: coning") and "above 10 deg" in trip["reason"]
    t_trip = t_spin + MANAGER.spin_settle_grace_s + MANAGER.coning_hold_s
    assert trip["t_s"] == pytest.approx(t_trip, abs=1e-6)
    # The spin stops: de-spun to rest within a minute, handed to nominal.
    assert s["despin_settle_time_s"] <= REQ6_S
    assert (s["mode_transitions"][-1]["to"], s["final_mode"]) == ("nominal", "nominal")
    assert s["final_rate_bo_rad_s"] < REST_RAD_S
    assert np.max(np.abs(rec["wheel_speed_rpm"])) < MANAGER.wheel_speed_limit_fraction * WHEEL_MAX_RPM


# --------------------------------------------------------------------------
# Heavier cases
# --------------------------------------------------------------------------


@pytest.mark.slow
def test_300_particle_bed_spins_holds_and_despins(spin_runs):
    """300 smaller grains instead of 100 (measured: settle 21.1 s, peak coning 2.3 deg,
    peak sink 2.3 % of a radius, de-spin 12.2 s)."""
    run = spin_runs(1.0, "regolith.count=300")
    assert run.sim.aosat.n_particles == 300
    spin_cycle_holds(run, 1.0)
    assert np.max(run.coning_bo_deg()[run.held()]) < MANAGER.max_coning_deg
    assert run.summary["despin_settle_time_s"] <= REQ6_S
    assert np.max(run.sink_fraction()) < SINK_LIMIT
    assert run.summary["energy_dissipated_bed_j"] > 0


@pytest.mark.slow
def test_4_rpm_holds_with_a_light_bed(spin_runs):
    """0.1 kg: J_xx drops to about 0.0315 kg m^2 and 4 rpm needs 0.0132 N m s, 88 % of the
    wheel, under the 95 % margin. The spin holds (measured settle 17.7 s, 3.995 rpm,
    wheel 5270 rpm). The step de-spin from 4 rpm throws the grains at the walls at up
    to 3.2 cm/s, where a soft contact sinks about v tc / e: 0.24 mm, 6 % of a 4.1 mm
    grain, at the default tc = 0.02 s (measured peak sinks 2.0-2.6 %, seeds 0-2, 0.5 s
    samples), twice that at the former 0.04 s, where one simulator revision stopped
    this run with "particle 1 left the payload chamber by t = 98.400 s"."""
    run = spin_runs(4.0, "regolith.mass_kg=0.1")
    spin_cycle_holds(run, 4.0)
    assert np.max(run.coning_bo_deg()[run.held()]) < MANAGER.max_coning_deg
    assert run.summary["max_wheel_speed_rpm"] < MANAGER.wheel_speed_limit_fraction * WHEEL_MAX_RPM
    assert run.summary["despin_settle_time_s"] <= REQ6_S
    assert np.max(run.sink_fraction()) < SINK_LIMIT


@pytest.mark.slow
def test_ten_minute_hold_at_1_rpm_stays_within_the_band_and_trips_nothing():
    """Ten minutes of held spin: the divergence check (60 s window after the 60 s grace)
    and the coning check watch it all; the band and the fail-safes must hold."""
    run = Flown(spin_loose_scenario(1.0, t_despin_s=605.0, t_end_s=665.0))
    spin_cycle_holds(run, 1.0, t_despin_s=605.0)
    assert np.max(run.coning_bo_deg()[run.held()]) < MANAGER.max_coning_deg
    assert run.summary["despin_settle_time_s"] <= REQ6_S
    assert np.max(run.sink_fraction()) < SINK_LIMIT
