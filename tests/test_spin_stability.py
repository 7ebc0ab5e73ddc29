"""Spin stability with loose regolith (issue 5, item 5).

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

import math

import numpy as np
import pytest

from aosat_mj.config import (
    MODES, ContactsSection, FlightSection, apply_overrides, load_scenario, load_scenario_dict,
    scenario_from_dict,
)
from aosat_mj.model import LumpedRegolith, StowedRegolith, build_model, mass_properties
from aosat_mj.records import STEP_FIELDS as RECORD_FIELDS
from aosat_mj.simulator import Simulator
from controllers.laws import SpinGains
from controllers.mode_manager import ModeManagerParams

RPM = math.pi / 30.0  # [rad/s per rpm]
T_RELEASE_S = 2.0  # [s] the block goes loose, in nominal mode
T_SPIN_S = 5.0  # [s] spin commanded
T_DESPIN_S = 95.0  # [s] de-spin commanded
T_END_S = 155.0  # [s] a minute after the de-spin command (Table 1 req. 6)
REQ6_S = 60.0  # [s] Table 1 req. 6: spin and de-spin to steady state within 1 minute
SPIN_BAND = 0.02  # [-] "holds within 2 %" (issue 4, aosat_mj.metrics.SPIN_TOLERANCE)
REST_RAD_S = 0.01  # [rad/s] de-spun: Table 1 req. 3's rate (mode_manager.despin_exit_rate_rad_s)
MANAGER = ModeManagerParams()  # the fail-safe thresholds the scenarios fly with
WHEEL_MAX_RPM = FlightSection().wheel_max_speed_rpm  # 6000 rpm, RWP015 class: the fail-safes' top speed
AOSAT1_J_XX_KGM2 = FlightSection().j_xx_kgm2  # [kg m^2] the ramp feed-forward's nominal J_xx
# Soft contacts let a sphere sink into a wall; the simulator stops a run when one is
# more than this fraction of its radius outside the chamber (Simulator._CONTAINMENT_TOLERANCE).
SINK_LIMIT = 0.1  # [-] of the radius


def spin_loose_scenario(spin_rate_rpm: float, overrides=(), *, t_despin_s: float | None = T_DESPIN_S,
                        t_end_s: float = T_END_S):
    """``spin-loose`` with the timeline above, a spin target and ``section.key=value`` overrides."""
    data = apply_overrides(load_scenario_dict("spin-loose"),
                           [f"spin.spin_rate_rpm={spin_rate_rpm}", *overrides])
    data["scenario"].update(name="spin-loose-test", duration_s=t_end_s)
    data["events"] = [{"t_s": T_RELEASE_S, "action": "release"},
                      {"t_s": T_SPIN_S, "action": "mode", "value": "spin"}]
    if t_despin_s is not None:
        data["events"].append({"t_s": t_despin_s, "action": "mode", "value": "despin"})
    return scenario_from_dict(data)


class Flown:
    """One flown configuration: the simulator (its final state, its model) and the result."""

    def __init__(self, scenario, aosat=None):
        self.scenario = scenario
        self.sim = Simulator(scenario, aosat=aosat)
        self.result = self.sim.run()
        self.summary = self.result.summary
        self.records = self.result.records

    def mask(self, mode: str) -> np.ndarray:
        return self.records["mode"] == MODES.index(mode)

    def fail_safes(self) -> list[dict]:
        return [tr for tr in self.summary["mode_transitions"] if tr["reason"].startswith("fail-safe")]

    def coning_bo_deg(self) -> np.ndarray:
        """What the mode manager watches: the angle of omega_BO from body x [deg]."""
        o = self.records["omega_bo_body_rad_s"]
        return np.degrees(np.arctan2(np.linalg.norm(o[:, 1:], axis=1), o[:, 0]))

    def held(self) -> np.ndarray:
        """The held spin: from the settle time to the end of the spin mode."""
        t = self.records["t_s"]
        return self.mask("spin") & (t >= T_SPIN_S + self.summary["spin_settle_time_s"] - 1e-9)

    def sink_fraction(self) -> np.ndarray:
        """How far each sampled particle reaches past the chamber's inner walls, in radii (S, P)."""
        a = self.sim.aosat
        p = self.records["particles_body_m"].astype(float)
        r = a.particle_radii_m[None, :, None]
        past = np.maximum(p + r - a.chamber.max_body_m, a.chamber.min_body_m - (p - r))
        return past.max(axis=2) / a.particle_radii_m


@pytest.fixture(scope="module")
def spin_runs():
    """The spin-up, hold, de-spin cycle at each target, flown once per module."""
    cache: dict = {}

    def get(spin_rate_rpm: float, *overrides: str) -> Flown:
        key = (spin_rate_rpm, overrides)
        if key not in cache:
            cache[key] = Flown(spin_loose_scenario(spin_rate_rpm, overrides))
        return cache[key]

    return get


SPIN_RATES_RPM = [1.0, 2.0, 3.0]


def _spin_cycle_holds(run: Flown, spin_rate_rpm: float, t_despin_s: float = T_DESPIN_S) -> None:
    """Reqs. 5-6 with the bed loose: within 2 % within a minute, held to the de-spin command."""
    s, rec = run.summary, run.records
    assert run.result.error is None
    assert run.fail_safes() == []
    assert s["spin_settle_time_s"] is not None and s["spin_settle_time_s"] <= REQ6_S
    # Held: every 10 Hz sample from the settle time to the de-spin command inside the band,
    # which must span at least the 30 s the coning check watches after its grace.
    held = run.held()
    t_held = rec["t_s"][held]
    assert t_held[0] <= T_SPIN_S + REQ6_S and t_held[-1] >= t_despin_s - 0.1 - 1e-9
    target = spin_rate_rpm * math.pi / 30.0  # as aosat_mj.metrics computes it, to the bit
    wx = rec["omega_bo_body_rad_s"][held, 0]
    assert np.max(np.abs(wx - target)) <= SPIN_BAND * target
    # The spin law's time constant J_xx / K1 = 0.034 / 7e-3 = 4.9 s puts the 2 % band
    # 4.9 s ln(50) = 19 s after the command, whatever the target (measured 20.3-20.7 s):
    # the wheel (7e-3 N m s x 3 rpm = 2.2 mN m) never saturates at 4 mN m.
    assert 15.0 < s["spin_settle_time_s"] < 25.0


@pytest.mark.parametrize("spin_rate_rpm", SPIN_RATES_RPM)
def test_spin_up_reaches_the_target_within_60_s_and_holds_within_2_percent(spin_runs, spin_rate_rpm):
    run = spin_runs(spin_rate_rpm)
    _spin_cycle_holds(run, spin_rate_rpm)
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
    """The per-body ledger against MuJoCo's own subtree_com / subtree_angmom.

    Both sum the same ~105 bodies in float64, so they agree to rounding:
    100 terms x 1e-16 x 0.15 m is 2e-15 m, and x |h| (4e-3 N m s) 4e-17 N m s;
    1e-12 m and 1e-12 of the largest part's momentum leave room for any
    summation order and catch any real modelling difference (a missed body,
    a wrong frame), which is of order the parts themselves.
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
# Torque-free: bus, wheel and loose bed alone
# --------------------------------------------------------------------------

TORQUE_FREE_S = 30.0  # [s]
STEP_S = ContactsSection().timestep_s  # [s] the loose bed's default physics step (10 ms)


def torque_free_scenario(omega_body_rpm, timestep_s: float = STEP_S, loose: bool = True):
    """Nothing external, actuators off; the wheel at -1000 rpm; the bed loose from t = 0.

    The contacts keep their default softness (``regolith.solref_timeconst_s``)
    whatever the step, so that halving the step changes the integration only.
    """
    overrides = ["controller.type=off", "disturbances.gravity_gradient=false", "disturbances.drag=false",
                 "disturbances.srp=false", "initial.wheel_speed_rpm=-1000.0",
                 "initial.omega_body_rpm=[{},{},{}]".format(*omega_body_rpm)]
    if loose:
        overrides += ['regolith.state="loose"', "regolith.count=100", f"contacts.timestep_s={timestep_s}"]
    else:  # the rigid spacecraft under the loose bed's integrator and step
        overrides += ["physics.integrator=implicitfast", f"physics.timestep_s={timestep_s}",
                      "physics.adaptive_step=false"]
    return load_scenario("tumble", overrides, duration_s=TORQUE_FREE_S)


NUTATING_RPM = (1.0, 0.1, 0.1)  # a spin about x with a transverse rate: the bus nutates


@pytest.fixture(scope="module")
def torque_free():
    cache: dict = {}

    def get(omega_body_rpm=NUTATING_RPM, timestep_s=STEP_S, loose=True) -> Flown:
        key = (omega_body_rpm, timestep_s, loose)
        if key not in cache:
            cache[key] = Flown(torque_free_scenario(omega_body_rpm, timestep_s, loose))
        return cache[key]

    return get


def momentum_drift(run: Flown) -> float:
    """max_t |H(t) - H(0)| over the largest momentum of bus, wheel and bed together [-]."""
    rec = run.records
    h = rec["h_total_eci_nms"]
    parts = sum(np.linalg.norm(rec[f"h_{p}_eci_nms"], axis=1) for p in ("bus", "wheel", "regolith"))
    return float(np.max(np.linalg.norm(h - h[0], axis=1)) / np.max(parts))


def test_torque_free_spin_about_x_conserves_angular_momentum(torque_free):
    """A spin about body x (near a principal axis), wheel at -1000 rpm, bed loose, nothing external.

    The loose bed's integrator (implicitfast, CG, elliptic) conserves the total
    momentum of bus, wheel and bed to 3e-7 per second here (README, "Contacts";
    measured 8.8e-8 /s at 10 ms, 1.7e-7 /s at 20 ms): 9e-6 over 30 s, in units
    of max(|h_bus| + |h_wheel| + |h_bed|) (|H| itself is 1.1e-3 N m s, the bus's
    3.7e-3 and the wheel's -2.5e-3 nearly cancelling).
    """
    run = torque_free((1.0, 0.0, 0.0))
    assert run.result.error is None
    assert momentum_drift(run) < 3e-7 * TORQUE_FREE_S


def test_torque_free_nutating_drift_is_the_integrators_and_halves_with_the_step(torque_free):
    """With a transverse rate (0.1 rpm on y and z: a nutating gyrostat) the drift is larger.

    implicitfast is an Euler-family step that leaves the gyroscopic terms out
    of its implicit part: its error on a body rotating off a principal axis is
    first order in the step, c dt per second with c = 5.7e-4 s^-2 measured
    (5.7e-6 /s at 10 ms, 1.1e-5 /s at 20 ms; 1.7e-4 in 30 s at 10 ms), held
    here to 1.5 c dt. Halving the step must halve it (measured ratio 0.500;
    0.4-0.6 leaves the contacts, which change with the step, their share).
    The rigid spacecraft flown with the same integrator and step (rate-adaptive
    stepping off) drifts as much (measured 1.9e-4, loose / rigid 0.90): the
    contacts add nothing of their own, where a solver residual acting as an
    internal force (RK4 with CG, ContactsSection) would show as a loose drift
    well above the rigid one. (RK4 on the rigid spacecraft: 2e-13.)
    """
    coarse, fine = torque_free(timestep_s=STEP_S), torque_free(timestep_s=STEP_S / 2)
    rigid = torque_free(timestep_s=STEP_S, loose=False)
    for run in (coarse, fine, rigid):
        assert run.result.error is None
    drift = momentum_drift(coarse)
    assert drift < 1.5 * 5.7e-4 * STEP_S * TORQUE_FREE_S
    assert 0.4 < momentum_drift(fine) / drift < 0.6
    assert 0.5 < drift / momentum_drift(rigid) < 2.0
    # The summary's figure is the same measure at the end (nothing external: no impulse).
    assert coarse.summary["angular_momentum_drift_rel"] <= drift * (1 + 1e-9)


def test_torque_free_bed_only_dissipates(torque_free):
    """Kinetic energy may only fall, the ledger's dissipation only grow, and they are one thing.

    With nothing acting (motor off, no bearing friction, no external torque) the
    ledger's work is zero, so energy_dissipated_bed_j = -(T - T0) to rounding
    (1e-12 of T0 = 0.131 J, the wheel's at -1000 rpm). T may rise only by the
    step's own first-order energy error on the nutating gyrostat (the rigid
    spacecraft at the same 10 ms step gains 1.5e-9 J/s, 4.5e-8 J in 30 s,
    halving with the step) and by the elastic energy a soft contact hands
    back (1/2 m k delta^2 with k = 1/(0.95 x 0.02 s)^2 = 2800 s^-2: 5e-10 J for
    100 grains of 2.5 g each sunk by 1 % of 4 mm). Tolerance 5e-9 J, against
    a measured largest rise above the running minimum of 3.5e-10 J and a
    dissipation of 7.3e-6 J, 1400 times the tolerance.
    """
    run = torque_free()
    rec = run.records
    energy, dissipated = rec["kinetic_energy_j"], rec["energy_dissipated_bed_j"]
    tolerance_j = 5e-9
    np.testing.assert_allclose(dissipated, -(energy - energy[0]), rtol=0, atol=1e-12 * energy[0])
    assert np.max(energy - np.minimum.accumulate(energy)) < tolerance_j
    assert np.max(np.maximum.accumulate(dissipated) - dissipated) < tolerance_j
    assert dissipated[-1] > 1000 * tolerance_j
    # Only the bed can have taken it: the rigid spacecraft under the same step loses
    # nothing (it gains its integrator's 4.5e-8 J).
    rigid = torque_free(loose=False).records["kinetic_energy_j"]
    assert rigid[-1] - rigid[0] > -tolerance_j


# --------------------------------------------------------------------------
# A run is a pure function of (configuration, seed)
# --------------------------------------------------------------------------


def test_same_seed_gives_the_same_trajectory_bit_for_bit(spin_runs):
    """A 40 s run (release, spin-up) must be the first 40 s of the 155 s one, bit for bit.

    Only the length differs: every per-step record (RECORD_FIELDS) and every
    particle sample must be equal, not close (STYLE.md 9). The derived records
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
    # The bed differs, the spin law does not: settle times within 1 s (measured 20.7 s both).
    assert s["spin_settle_time_s"] == pytest.approx(seed0.summary["spin_settle_time_s"], abs=1.0)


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
    # The spin throws the bed out to the chamber's far end, raising J_xx from 0.0340
    # (at the command) to 0.0347 kg m^2 (at the trip): 5815 rpm needed, 5700 allowed.
    k_trip = int(np.searchsorted(rec["t_s"], trip["t_s"] - 1e-9))
    j_xx = rec["inertia_body_kgm2"][k_trip, 0, 0]
    wheel_needed_rpm = j_xx * 4.0 / run.sim.aosat.wheel_inertia_kgm2
    assert wheel_needed_rpm > MANAGER.wheel_speed_limit_fraction * WHEEL_MAX_RPM
    # The spin stops before it settles, and the wheel never reaches its limit: it trips
    # at 95 % (5700 rpm) within one 0.1 s control period of crossing it (at most
    # 4 mN m x 0.1 s / J_a = 160 rpm more; measured 5701 rpm).
    assert s["spin_settle_time_s"] is None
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
    _spin_cycle_holds(run, 1.0)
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
    _spin_cycle_holds(run, 4.0)
    assert np.max(run.coning_bo_deg()[run.held()]) < MANAGER.max_coning_deg
    assert run.summary["max_wheel_speed_rpm"] < MANAGER.wheel_speed_limit_fraction * WHEEL_MAX_RPM
    assert run.summary["despin_settle_time_s"] <= REQ6_S
    assert np.max(run.sink_fraction()) < SINK_LIMIT


@pytest.mark.slow
def test_ten_minute_hold_at_1_rpm_stays_within_the_band_and_trips_nothing():
    """Ten minutes of held spin: the divergence check (60 s window after the 60 s grace)
    and the coning check watch it all; the band and the fail-safes must hold."""
    run = Flown(spin_loose_scenario(1.0, t_despin_s=605.0, t_end_s=665.0))
    _spin_cycle_holds(run, 1.0, t_despin_s=605.0)
    assert np.max(run.coning_bo_deg()[run.held()]) < MANAGER.max_coning_deg
    assert run.summary["despin_settle_time_s"] <= REQ6_S
    assert np.max(run.sink_fraction()) < SINK_LIMIT
