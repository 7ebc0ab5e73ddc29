"""Spin stability with loose regolith: the spin-up, hold and de-spin cycle with the bed loose.

The centrifuge's cycle with the bed loose: the stowed block is released into the
chamber (100 particles) in nominal mode, the ACS spins the bus up to 1-3 rpm
about body x (paper Table 1 reqs. 5-6), holds, and de-spins; the mode manager's
fail-safes watch throughout. Each run is a variant of the shipped
``spin-loose`` scenario with a shorter timeline (release 2 s, spin 5 s, de-spin
95 s, end 155 s): the spin settles by about 25 s, leaving 70 s of held spin
(30 s of them after the coning check's 60 s grace) and 60 s for the de-spin.

Module-scoped fixtures fly each configuration once and several tests read it.
Every tolerance says where its number comes from. A test that fails because
the physics does not meet a requirement is a finding to report, not a
tolerance to loosen.

Default cost: about 35 s on one core (measured, 10 ms loose-bed step); ``slow``
adds 300 particles, a 4 rpm spin with a light bed and a ten-minute hold (55 s).
"""

from __future__ import annotations

import numpy as np
import pytest

from aosat_mj.physics.model import StowedRegolith, build_model, mass_properties
from aosat_mj.records import STEP_FIELDS as RECORD_FIELDS
from controllers.laws import SpinGains
from spin_helpers import (
    AOSAT1_J_XX_KGM2, MANAGER, REQ6_S, REST_RAD_S, RPM, SINK_LIMIT, SPIN_BAND, T_DESPIN_S, T_RELEASE_S,
    T_SPIN_S, WHEEL_MAX_RPM, Flown, spin_cycle_holds, spin_loose_scenario,
)


SPIN_RATES_RPM = [1.0, 2.0, 3.0]


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_spin_up_reaches_the_target_within_60_s_and_holds_within_2_percent(spin_runs, spin_rate_rpm):
    run = spin_runs(spin_rate_rpm)
    spin_cycle_holds(run, spin_rate_rpm)
    # The wheel pays for the spin: the total momentum stays near zero (the magnetorquers
    # and gravity gradient change it by < 2 % of the bus's), so the wheel holds
    # J_xx omega / J_a, under the 95 % margin the fail-safe keeps up to 3 rpm.
    margin = run.summary["min_wheel_margin_rpm"]
    assert margin > (1 - MANAGER.wheel_speed_limit_fraction) * WHEEL_MAX_RPM
    h_bus = np.linalg.norm(run.records["h_bus_eci_nms"][run.held()], axis=1)
    h_total = np.linalg.norm(run.records["h_total_eci_nms"][run.held()], axis=1)
    assert np.max(h_total / h_bus) < 0.02


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_held_spin_cones_below_the_fail_safe_threshold(spin_runs, spin_rate_rpm):
    """Coning of the held spin stays below the mode manager's 10 deg.

    Two angles: the manager's (omega_BO from body x; here from the true rates,
    the manager sees them through the gyro) and the record's ``coning_deg``
    (omega_BI), which carries the orbit rate too, atan(n / omega) = 0.62 deg
    at 1 rpm. The threshold is the tolerance: above it the manager aborts the
    experiment. Measured peaks 2.6, 1.1, 0.8 deg (omega_BI; omega_BO 2.0,
    0.9, 0.6) at 1, 2, 3 rpm: the bed's shifted inertia tilts the spin, less
    so the faster the spin holds it.
    """
    run = spin_runs(spin_rate_rpm)
    assert MANAGER.max_coning_deg == 10.0
    held = run.held()
    assert np.max(run.coning_bo_deg()[held]) < MANAGER.max_coning_deg
    assert run.summary["peak_coning_deg"] < MANAGER.max_coning_deg
    assert run.summary["peak_coning_deg"] == pytest.approx(np.max(run.records["coning_deg"][held]))
    assert not any("coning" in tr["reason"] for tr in run.summary["mode_transitions"])


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_despin_stops_below_0_01_rad_s_within_60_s(spin_runs, spin_rate_rpm):
    run = spin_runs(spin_rate_rpm)
    s, rec = run.summary, run.records
    assert s["despin_settle_time_s"] is not None and s["despin_settle_time_s"] <= REQ6_S
    # For good: every sample from the settle time on (to the run's end) is at rest.
    t, rate = rec["t_s"], np.linalg.norm(rec["omega_bo_body_rad_s"], axis=1)
    assert np.all(rate[t >= T_DESPIN_S + s["despin_settle_time_s"] - 1e-9] < REST_RAD_S)
    # The manager saw it too: despin -> nominal after its 30 s hold at rest, within the run.
    last = s["mode_transitions"][-1]
    assert (last["from"], last["to"]) == ("despin", "nominal")
    assert s["final_mode"] == "nominal"


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_no_particle_leaves_the_chamber(spin_runs, spin_rate_rpm):
    """The simulator stops a run when a sphere sinks past 10 % of its radius into a wall.

    Checked here independently, in body axes: every sampled position over the
    whole run (every 0.5 s, all particles), and the final state from MuJoCo's
    own float64 data. A soft contact (critically damped, time constant
    regolith.solref_timeconst_s = 0.02 s) lets a grain striking a wall at v
    sink by about v 0.02 s / e; measured peak sinks (0.5 s samples) 1.0 %,
    1.3 %, 1.7 % of a radius at 1, 2, 3 rpm (grains at up to 1.0, 1.7, 2.1
    cm/s relative to the bus).
    """
    run = spin_runs(spin_rate_rpm)
    assert run.result.error is None
    # Sampled from the release on (the bed is rigid before it) at least every 0.5 s, and
    # at the end. The simulator's own check runs at every 0.1 s control step.
    sampled = run.records["particles_record_index"]
    first = int(np.searchsorted(run.records["t_s"], T_RELEASE_S - 1e-9))
    assert first <= sampled[0] <= first + 5 and np.all(np.diff(sampled) <= 5)
    assert sampled[-1] == len(run.records["t_s"]) - 1
    assert np.max(run.sink_fraction()) < SINK_LIMIT
    a, d = run.sim.aosat, run.sim.data
    assert a.n_particles == 100
    rot = d.xmat[a.bus_body_id].reshape(3, 3)
    p_body = (d.xpos[a.particle_body_ids] - d.xpos[a.bus_body_id]) @ rot
    assert np.all(a.chamber.contains(p_body, (1 - SINK_LIMIT) * a.particle_radii_m))


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_regolith_ledger_matches_mujoco_and_its_parts_add_up(spin_runs, spin_rate_rpm):
    """The ledger against MuJoCo's own subtree_com / subtree_angmom, at every momentum check.

    The ledger sums two rigid parts and 100 grains, MuJoCo its ~105 bodies, both
    in float64, so they agree to rounding: 100 terms x 1e-16 x 0.15 m is 2e-15 m,
    and x |h| (4e-3 N m s) 4e-17 N m s; 1e-12 m and 1e-12 of the largest part's
    momentum leave room for any summation order and catch any real modelling
    difference (a missed body, a wrong frame), which is of order the parts themselves.
    """
    run = spin_runs(spin_rate_rpm)
    rec, check = run.records, run.summary["ledger_vs_mujoco"]
    h_scale = max(np.max(np.linalg.norm(rec[f"h_{p}_eci_nms"], axis=1)) for p in ("bus", "wheel", "regolith"))
    assert check["com_max_diff_m"] < 1e-12
    assert check["h_max_diff_nms"] < 1e-12 * h_scale
    parts_h = rec["h_bus_eci_nms"] + rec["h_wheel_eci_nms"] + rec["h_regolith_eci_nms"]
    np.testing.assert_allclose(parts_h, rec["h_total_eci_nms"], rtol=0, atol=1e-12 * h_scale)
    parts_t = rec["kinetic_energy_bus_j"] + rec["kinetic_energy_wheel_j"] + rec["kinetic_energy_regolith_j"]
    np.testing.assert_allclose(parts_t, rec["kinetic_energy_j"], rtol=1e-12, atol=0)
    # The bed carries its own share of the spin's momentum once loose (0.25 kg at ~14 cm
    # is 13 % of J_xx).
    h_bed = np.linalg.norm(rec["h_regolith_eci_nms"][run.held()], axis=1)
    h_bus = np.linalg.norm(rec["h_bus_eci_nms"][run.held()], axis=1)
    assert np.all(h_bed > 0.05 * h_bus)


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_bed_dissipates_energy_over_the_cycle(spin_runs, spin_rate_rpm):
    """The bed's ledger: what the wheel and the external torques put in, less the rise in T.

    With torques acting, that ledger prices the motor's work as torque x angle
    turned and the external torques' trapezoidally, and the implicitfast step
    adds its own first-order energy error (see the torque-free test): dips of
    the running total are allowed up to 1e-3 of what it measures (measured
    0.4-2e-6 of it). The spin-up and the cycle must dissipate something:
    grains sliding and colliding (measured 2.0e-5, 5.0e-5, 8.9e-5 J over the
    cycle at 1, 2, 3 rpm, half or more of it in the spin-up).
    """
    run = spin_runs(spin_rate_rpm)
    rec, s = run.records, run.summary
    e = rec["energy_dissipated_bed_j"][rec["t_s"] >= T_RELEASE_S]
    assert e[0] == 0.0
    assert s["energy_dissipated_bed_j"] > 0 and s["spinup_energy_dissipated_bed_j"] > 0
    dip = np.max(np.maximum.accumulate(e) - e)
    assert dip <= 1e-3 * s["energy_dissipated_bed_j"]


# --------------------------------------------------------------------------
# A run is a pure function of (configuration, seed)
# --------------------------------------------------------------------------


def test_same_seed_gives_the_same_trajectory_bit_for_bit(spin_runs):
    """A 40 s run (release, spin-up) must be the first 40 s of the 155 s one, bit for bit.

    Only the length differs: every per-step record (RECORD_FIELDS) and every
    particle sample must be equal, not close. The derived records
    (rates' gradients, the wobble's window) are left out: they look ahead.
    """
    full = spin_runs(1.0).records
    short = Flown(spin_loose_scenario(1.0, t_despin_s=None, t_end_s=40.0)).records
    n, m = len(short["t_s"]), len(short["particles_record_index"])
    assert n == 401 and len(full["t_s"]) > n
    for name in RECORD_FIELDS:
        assert np.array_equal(short[name], full[name][:n]), name
    for name in ("particles_record_index", "particles_body_m", "particles_speed_rel_m_s"):
        assert np.array_equal(short[name], full[name][:m]), name


@pytest.fixture(scope="module")
def other_seed():
    return Flown(spin_loose_scenario(1.0, ["scenario.seed=1"], t_despin_s=None, t_end_s=80.0))


def test_another_seed_gives_another_bed_that_spins_as_well(spin_runs, other_seed):
    """Seed 1: other radii, other places (the lattice's jitter), the same requirements met."""
    seed0 = spin_runs(1.0)
    assert not np.array_equal(other_seed.sim.aosat.particle_radii_m, seed0.sim.aosat.particle_radii_m)
    p0 = seed0.records["particles_body_m"][0]  # at the release
    p1 = other_seed.records["particles_body_m"][0]
    assert np.min(np.linalg.norm(p0 - p1, axis=1)) > 0
    # Same validity: settled within a minute, held within 2 %, coning under its limit, contained.
    s = other_seed.summary
    assert other_seed.result.error is None and other_seed.fail_safes() == []
    assert s["spin_settle_time_s"] <= REQ6_S
    wx = other_seed.records["omega_bo_body_rad_s"][other_seed.held(), 0]
    assert np.max(np.abs(wx - RPM)) <= SPIN_BAND * RPM
    assert np.max(other_seed.coning_bo_deg()[other_seed.held()]) < MANAGER.max_coning_deg
    assert np.max(other_seed.sink_fraction()) < SINK_LIMIT
    # The bed differs, the spin law does not, but each seed draws its own gyro
    # scale-factor error (0.33 % 1 sigma), and the law holds the gyro's reading: the
    # true rate ends up to 1 % off the target, which moves where its exponential
    # approach (time constant Jxx / K1 = 5 s) enters the 2 % band by up to
    # 5 s ln(2 / 1.5) = 1.4 s at 2 sigma. Measured 20.1 and 21.6 s; allowed 2.5 s.
    assert s["spin_settle_time_s"] == pytest.approx(seed0.summary["spin_settle_time_s"], abs=2.5)


# --------------------------------------------------------------------------
# Spin-up profile: the paper's step against the rate-limited ramp
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ramp_run():
    return Flown(spin_loose_scenario(1.0, ['spin.profile="ramp"'], t_despin_s=None, t_end_s=80.0))


def test_ramp_spin_up_shoves_the_bed_less_than_the_step(spin_runs, ramp_run):
    """Peak tangential over held centrifugal acceleration at the bed, step vs ramp, 1 rpm.

    Step (paper): the bus's angular acceleration K1 omega_d / J is that ratio
    times omega_d^2 at K1 / (J omega_d), r dropping out. Which J: at the first
    instants the loose grains are not dragged along (nothing presses them on a
    wall yet), so only the spacecraft without its regolith, J_rest = 0.0289
    kg m^2, takes the torque: 2.31; if the bed followed at once, J_xx = 0.034:
    1.97. Measured 2.13.

    Ramp: the feed-forward asks for J_nom alpha with J_nom = 0.0351 (the
    stowed J_xx, SpinGains.inertia_xx_kgm2) and alpha = 0.5 omega_d^2; with
    the bed left behind J_rest gets it, so the ratio is at most
    0.5 J_nom / J_rest = 0.61 before the P law catches up (measured 0.57).
    5 % on both bounds: the bed's centre moves between the spin-up and the
    held spin (the ratio's r does not quite drop out). Both settle within
    req. 6's minute.
    """
    step = spin_runs(1.0)
    ratio = SpinGains().tangential_to_centrifugal
    j_rest = mass_properties(build_model(StowedRegolith(mass_kg=1e-9))).inertia_body_kgm2[0, 0]
    assert j_rest == pytest.approx(0.0289, abs=1e-4)
    k1, wd = SpinGains().k1, RPM
    j_loose = step.records["inertia_body_kgm2"][np.searchsorted(step.records["t_s"], T_SPIN_S), 0, 0]
    s_step, s_ramp = step.summary, ramp_run.summary
    assert 0.95 * k1 / (j_loose * wd) < s_step["spinup_tangential_to_centrifugal"] < 1.05 * k1 / (j_rest * wd)
    assert s_ramp["spinup_tangential_to_centrifugal"] <= 1.05 * ratio * AOSAT1_J_XX_KGM2 / j_rest
    assert s_step["spinup_tangential_to_centrifugal"] > 3 * s_ramp["spinup_tangential_to_centrifugal"]
    assert ramp_run.result.error is None and ramp_run.fail_safes() == []
    for s in (s_step, s_ramp):
        assert s["spin_settle_time_s"] is not None and s["spin_settle_time_s"] <= REQ6_S
        assert s["spin_rate_rpm"] == pytest.approx(1.0, rel=SPIN_BAND)
    # The ramp takes 1 / (ratio omega_d) = 19.1 s to reach the target, the step's P law
    # about 19.6 s to enter the 2 % band: similar settle times (measured 18.8 and 20.7 s).
    assert abs(s_ramp["spin_settle_time_s"] - s_step["spin_settle_time_s"]) < 5.0
