"""Physics validation of the simulator against closed forms and an outside integrator.

Each test states its tolerance and why (STYLE.md section 7). The outside
authority for free rotation is scipy's DOP853 at rtol 1e-11 on the gyrostat
equations (the rotor spins freely on its hinge), written here on plain floats
so that it does not share a line with the code under test:

    a = J_a (omega_x + Omega) = const,   J' = J - J_a e_x e_x^T,
    J' omega_dot + omega x (J' omega + a e_x) = 0,   q_dot = 1/2 q (0, omega),

with J the system inertia about the centre of mass in body axes (Hughes,
*Spacecraft Attitude Dynamics*, 1986, ch. 7). Measured on this machine
(MuJoCo 4.0.1, RK4), a 35 rpm all-axes tumble at dt = 0.01 s gives after
600 s an attitude error of 5.1e-4 rad and an ECI momentum drift of 3.0e-7.

The slow companions (one orbit, gravity-gradient libration) are in
``test_simulator_slow.py``.
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict

import mujoco
import numpy as np
import pytest

from aosat_mj import disturbances, recording
from aosat_mj.config import MODES, load_scenario, scenario_from_dict
from aosat_mj.model import build_model, mass_properties, rerun_geometry
from aosat_mj.orbit import MU_EARTH_M3_S2, OMEGA_EARTH_RAD_S, R_EARTH_EQ_M
from aosat_mj.reference import attitude_error_rad, torque_free_gyrostat
from aosat_mj.rerun_writer import write_rrd
from aosat_mj.records import STEP_FIELDS
from aosat_mj.simulator import Simulator
from controllers.base import OffController

RPM = math.pi / 30.0  # [rad/s per rpm]
TUMBLE_RPM = 35.0  # [rpm] on each body axis, the paper's de-tumble case
# Table 1, requirement 2: attitude knowledge to 0.001 rad. The simulated truth
# must be better than what the flight software is asked to know.
ATTITUDE_KNOWLEDGE_RAD = 1e-3
RECORD_FIELDS = {name: f.shape for name, f in STEP_FIELDS.items()}
DERIVED_FIELDS = {"q_bo_wxyz": (4,), "omega_bo_body_rad_s": (3,), "euler321_bo_rad": (3,),
                  "nadir_body": (3,)}
NO_DISTURBANCES = {"gravity_gradient": False, "drag": False, "srp": False}


# --------------------------------------------------------------------------
# Helpers: an outside reference, written without the code under test
# --------------------------------------------------------------------------


def system_inertia_and_rotor():
    """System inertia about the CoM in body axes [kg m^2] and rotor axial inertia [kg m^2]."""
    aosat = build_model()
    return mass_properties(aosat).inertia_body_kgm2, aosat.wheel_inertia_kgm2


def gyrostat_reference(inertia_kgm2, rotor_axial_kgm2, omega0_body_rad_s, q0_wxyz, t_eval_s,
                       wheel_speed0_rad_s=0.0, rtol=1e-11):
    """Torque-free gyrostat by DOP853 (aosat_mj.reference: scipy, not MuJoCo).

    Returns body rates (N, 3) [rad/s], q_BI (N, 4) and the rotor's absolute axial
    momentum a [N m s].
    """
    q, omega = torque_free_gyrostat(inertia_kgm2, rotor_axial_kgm2,
                                    np.asarray(omega0_body_rad_s, float), t_eval_s,
                                    q0_wxyz=np.asarray(q0_wxyz, float),
                                    wheel_speed0_rad_s=wheel_speed0_rad_s, rtol=rtol, atol=1e-14)
    a = rotor_axial_kgm2 * (float(omega0_body_rad_s[0]) + wheel_speed0_rad_s)
    return omega, q, a


def quat_to_matrix(q_wxyz):
    """Body-to-reference rotation matrices (N, 3, 3) of scalar-first quaternions (N, 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q_wxyz, float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def tumble_scenario(duration_s, **sections):
    """35 rpm on every body axis, actuators off, every disturbance off; default physics."""
    data = {
        "scenario": {"name": "torque-free", "duration_s": duration_s},
        "initial": {"omega_body_rpm": [TUMBLE_RPM] * 3, "rate_frame": "inertial"},
        "disturbances": dict(NO_DISTURBANCES),
    }
    for name, table in sections.items():
        data.setdefault(name, {}).update(table)
    return scenario_from_dict(data)


def run_against_reference(scenario):
    """Run ``scenario``, and the DOP853 gyrostat from its first record at the record times."""
    result = Simulator(scenario).run()
    assert result.error is None
    rec = result.records
    inertia, ja = system_inertia_and_rotor()
    omega_ref, q_ref, _ = gyrostat_reference(inertia, ja, rec["omega_bi_body_rad_s"][0],
                                             rec["q_bi_wxyz"][0], rec["t_s"],
                                             rec["wheel_speed_rpm"][0] * RPM)
    return rec, omega_ref, q_ref, result.summary


# --------------------------------------------------------------------------
# 1. Torque-free tumble, 600 s at the default step
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tumble_600s():
    return run_against_reference(tumble_scenario(600.0))


def test_reference_conserves_its_own_momentum(tumble_600s):
    # The reference is only an authority if it is far better than what it
    # judges: its ECI momentum R (J' omega + a e_x) must hold to ~rtol, 1e-9
    # being 1000x below the 1e-6 the simulator is held to.
    rec, omega_ref, q_ref, _ = tumble_600s
    inertia, ja = system_inertia_and_rotor()
    jp = inertia.copy()
    jp[0, 0] -= ja
    a = ja * rec["omega_bi_body_rad_s"][0, 0]
    h_body = omega_ref @ jp.T + np.array([a, 0.0, 0.0])
    h_eci = np.einsum("nij,nj->ni", quat_to_matrix(q_ref), h_body)
    drift = np.linalg.norm(h_eci - h_eci[0], axis=1) / np.linalg.norm(h_eci[0])
    assert drift.max() < 1e-9


def test_torque_free_tumble_conserves_momentum_and_energy(tumble_600s):
    rec, _, _, summary = tumble_600s
    # Default physics: 0.01 s steps at 35 rpm (10 per 0.1 s control period).
    assert summary["physics_steps"] == 60000
    np.testing.assert_allclose(rec["t_s"][-1], 600.0, rtol=1e-12)
    h = rec["h_total_eci_nms"]
    # RK4 at dt = 0.01 s on |omega| = 6.35 rad/s (omega dt = 0.064 rad): the
    # truncation error is ~(omega dt)^4 per radian turned; measured 3.0e-7
    # of |H| (0.18 N m s) after 600 s, held to 1e-6.
    drift_h = np.linalg.norm(h - h[0], axis=1) / np.linalg.norm(h[0])
    assert drift_h.max() < 1e-6
    # Energy: same origin, measured 5.4e-7 of 0.51 J, held to 2e-6.
    energy = rec["kinetic_energy_j"]
    assert np.max(np.abs(energy - energy[0])) / energy[0] < 2e-6
    # The ledger's momentum is the rotor-and-bus total: with no torque the
    # wheel's share must change (the rotor keeps its absolute spin while the bus
    # rate changes), so a ledger that forgot the rotor would show up here.
    assert np.ptp(rec["wheel_speed_rpm"]) > 10.0


def test_torque_free_tumble_matches_dop853_attitude(tumble_600s):
    rec, omega_ref, q_ref, _ = tumble_600s
    # Attitude within the 0.001 rad knowledge requirement (measured 5.1e-4 rad).
    err = attitude_error_rad(rec["q_bi_wxyz"], q_ref)
    assert err.max() < ATTITUDE_KNOWLEDGE_RAD
    # Body rate: a phase error of the nutation (period ~1.3 s) of 5e-4 rad
    # turns the transverse rates by about that fraction: measured 6.2e-5 rad/s
    # of 6.35 rad/s; held to 3e-4 rad/s (5e-5 of |omega|).
    assert np.max(np.abs(rec["omega_bi_body_rad_s"] - omega_ref)) < 3e-4


# --------------------------------------------------------------------------
# 2. Convergence order
# --------------------------------------------------------------------------


def test_rk4_error_falls_at_fourth_order_under_halving():
    # RK4 is 4th order: each halving of dt must cut the global error by 2^4.
    # Measured here 24-26x (attitude, momentum) and 16x (rates); 0.7 x 16 = 11.2
    # leaves room for dt = 0.02 s (omega dt = 0.13 rad) being not quite
    # asymptotic. At dt = 0.005 s the error (1.2e-6 rad) is still ~1000x the
    # DOP853 error. Fixed steps (adaptive_step = false): the rate-adaptive
    # rule would take ceil(|omega| T / 0.0635 rad) = 11 steps per 0.1 s period
    # whenever timestep_s allows more, and hide the halving from 0.01 to 0.005 s.
    errors = []
    for dt in (0.02, 0.01, 0.005):
        scenario = tumble_scenario(120.0, physics={"timestep_s": dt, "adaptive_step": False})
        rec, omega_ref, q_ref, summary = run_against_reference(scenario)
        assert summary["physics_steps"] == round(120.0 / dt)
        h = rec["h_total_eci_nms"]
        errors.append((attitude_error_rad(rec["q_bi_wxyz"], q_ref).max(),
                       np.max(np.abs(rec["omega_bi_body_rad_s"] - omega_ref)),
                       np.max(np.linalg.norm(h - h[0], axis=1)) / np.linalg.norm(h[0])))
    errors = np.array(errors)  # rows dt, columns attitude, rate, momentum
    ratios = errors[:-1] / errors[1:]
    assert np.all(ratios > 0.7 * 2**4), ratios


# --------------------------------------------------------------------------
# 3. Reaction-wheel spin-up from rest
# --------------------------------------------------------------------------


def test_wheel_step_spin_up_matches_closed_form():
    scenario = load_scenario("wheel-step")
    assert not any((scenario.disturbances.gravity_gradient, scenario.disturbances.drag,
                    scenario.disturbances.srp))
    sim = Simulator(scenario)
    result = sim.run()
    assert result.error is None
    rec = result.records
    inertia, ja = system_inertia_and_rotor()
    jxx = inertia[0, 0]
    tau = scenario.controller.wheel_torque_bus_nm  # [N m] on the bus about +x
    max_speed = scenario.reaction_wheel.max_speed_rad_s
    t = rec["t_s"]
    omega = rec["omega_bi_body_rad_s"]
    spin = rec["wheel_speed_rpm"] * RPM  # rotor relative to the bus [rad/s]

    # The bus and everything welded to it (J_xx - J_a about x) takes +tau, the
    # rotor's absolute spin J_a (omega_x + Omega) takes the motor torque -tau:
    # omega_x = tau t / (J_xx - J_a), Omega = -tau t J_xx / (J_a (J_xx - J_a)),
    # and J_xx omega_x + J_a Omega = 0. Full torque lasts until |Omega| = max.
    t_limit = max_speed * ja * (jxx - ja) / (tau * jxx)  # 15.006 s
    before, after = t <= t_limit - 0.1, t >= t_limit + 0.1
    # The motor torque on the rotor is minus the command on the bus (PHYSICS.md 6).
    np.testing.assert_array_equal(rec["wheel_torque_nm"][before], -tau)
    # Constant accelerations: RK4 is exact on motion linear in time, so only
    # float rounding is left (measured 3e-13 relative); 1e-10 of the final rate.
    omega_x = tau * t[before] / (jxx - ja)
    spin_closed = -tau * t[before] * jxx / (ja * (jxx - ja))
    np.testing.assert_allclose(omega[before, 0], omega_x, rtol=0, atol=1e-10 * omega_x[-1])
    np.testing.assert_allclose(spin[before], spin_closed, rtol=0, atol=1e-10 * max_speed)
    # x is a principal axis (products of inertia ~1e-22 kg m^2): no cross-axis
    # motion beyond rounding, measured 9e-12 rad/s.
    assert np.abs(omega[:, 1:]).max() < 1e-9

    # Past the limit: no torque in that direction, the wheel and the bus hold.
    assert after.sum() > 100
    np.testing.assert_array_equal(rec["wheel_torque_nm"][after], 0.0)
    assert np.ptp(spin[after]) <= 1e-12 * max_speed
    assert np.ptp(omega[after, 0]) <= 1e-10 * omega[-1, 0]
    # At 6000 rpm: the last, partial step's torque is sized with the relative
    # spin's acceleration tau (1/J_a + 1/(J_xx - J_a)), so the wheel stops on the
    # limit, to rounding (1e-12 relative), neither short of it nor past it.
    np.testing.assert_allclose(-spin[-1], max_speed, rtol=1e-12)
    # And the bus keeps the momentum the wheel gave up: J_xx omega_x = -J_a Omega.
    np.testing.assert_allclose(omega[-1, 0], -ja * spin[-1] / jxx, rtol=1e-10)

    # Total momentum: the motor torque is internal (equal and opposite
    # generalised forces on the hinge), so H = 0 to float rounding, and the ledger
    # uses the unfused model's inertia, equal to the fused one to ~1e-15.
    # Measured 6e-12 of |h_bus|; 1e-9 is a 100x margin.
    h_total = np.linalg.norm(rec["h_total_eci_nms"], axis=1)
    h_bus = np.linalg.norm(rec["h_bus_eci_nms"], axis=1)
    assert np.all(h_total <= 1e-9 * h_bus)
    assert h_bus[-1] > 0.01  # the test means something: 0.015 N m s moved
    assert result.summary["angular_momentum_drift_rel"] < 1e-9


# --------------------------------------------------------------------------
# 4. Magnetorquer torque as MuJoCo applies it
# --------------------------------------------------------------------------


def _tumbling_simulator():
    """A simulator at a non-trivial attitude, tumbling, with the wheel turning."""
    scenario = scenario_from_dict({
        "disturbances": dict(NO_DISTURBANCES),
        "initial": {"omega_body_rpm": [3.0, -5.0, 7.0], "euler321_bo_deg": [30.0, -40.0, 120.0],
                    "wheel_speed_rpm": 2000.0}})
    return Simulator(scenario)


def _generalised_forces(sim, dipole_body_am2, b_eci_t):
    """(qfrc_passive - qfrc_bias, qacc) with the coils set; everything else unchanged."""
    sim.coils.set(np.asarray(dipole_body_am2, float), np.asarray(b_eci_t, float))
    mujoco.mj_forward(sim.model, sim.data)
    return sim.data.qfrc_passive - sim.data.qfrc_bias, sim.data.qacc.copy()


DIPOLE_AM2 = np.array([0.15, -0.2, 0.1])  # [A m^2] within the 0.2 A m^2 coils
B_ECI_T = np.array([2e-5, -3e-5, 1.5e-5])  # [T] a 40 uT field, typical of 400 km


def test_magnetorquer_torque_is_m_cross_b_at_the_current_attitude():
    sim = _tumbling_simulator()
    m, d, a = sim.model, sim.data, sim.aosat
    free = m.jnt_dofadr[m.body_jntadr[a.bus_body_id]]
    f_off, acc_off = _generalised_forces(sim, np.zeros(3), B_ECI_T)
    f_on, acc_on = _generalised_forces(sim, DIPOLE_AM2, B_ECI_T)
    rot_bi = d.xmat[a.bus_body_id].reshape(3, 3)
    assert abs(rot_bi[0, 0]) < 0.99  # the attitude is not the identity
    b_body = rot_bi.T @ B_ECI_T
    tau_body = np.cross(DIPOLE_AM2, b_body)  # ~1e-5 N m
    scale = np.linalg.norm(DIPOLE_AM2) * np.linalg.norm(b_body)
    df = f_on - f_off  # the coils' generalised forces alone (same state, same field)
    # The free joint's rotational generalised force is the torque in body axes
    # about its origin; with no net force it is the torque about any point.
    # The couple is built from weights of ~0.1 N cancelled by gravcomp: 1e-12
    # of m B allows for that rounding (measured 1e-13).
    np.testing.assert_allclose(df[free + 3:free + 6], tau_body, rtol=0, atol=1e-12 * scale)
    # No net force (world axes) and nothing on the rotor hinge.
    assert np.linalg.norm(df[free:free + 3]) < 1e-15  # [N], against couple forces of ~1e-4 N
    assert abs(df[a.rotor_dof_id]) < 1e-12 * scale
    # The torque of a dipole is always across the field.
    assert abs(df[free + 3:free + 6] @ b_body) < 1e-12 * scale * np.linalg.norm(b_body)

    # Its effect on the motion: with the rotor free, the bus and the rotor's
    # transverse part (J' = J - J_a e_x e_x) take the torque and the rotor's
    # absolute axial rate is untouched: d_omega = J'^-1 tau, d_Omega = -d_omega_x.
    inertia, ja = system_inertia_and_rotor()
    jp = inertia.copy()
    jp[0, 0] -= ja
    d_omega_dot = np.linalg.solve(jp, tau_body)
    d_acc = acc_on - acc_off
    np.testing.assert_allclose(d_acc[free + 3:free + 6], d_omega_dot, rtol=1e-9)
    np.testing.assert_allclose(d_acc[a.rotor_dof_id], -d_omega_dot[0], rtol=1e-9)
    # The system's centre of mass is not pushed (its Jacobian maps the change
    # of qacc at the same state; the velocity terms cancel in the difference).
    jac_com = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, d, jac_com, a.bus_body_id)
    assert np.linalg.norm(jac_com @ d_acc) < 1e-15  # [m/s^2], against ~1e-4 rad/s^2 x 0.17 m


def test_magnetorquer_full_dynamics_with_gyroscopic_terms():
    # Euler's equations of the gyrostat with the coil torque: J' omega_dot +
    # omega x (J omega + J_a Omega e_x) = m x B. The gyroscopic term (~1e-2 N m
    # at 0.9 rad/s with the wheel at 2000 rpm) dwarfs m x B (~1e-5 N m); 1e-9 of
    # the acceleration it drives allows for the fused model's inertia rounding
    # (measured 3e-11).
    sim = _tumbling_simulator()
    d, a = sim.data, sim.aosat
    _, acc = _generalised_forces(sim, DIPOLE_AM2, B_ECI_T)
    rot_bi = d.xmat[a.bus_body_id].reshape(3, 3)
    omega = d.qvel[3:6].copy()
    spin = float(d.qvel[a.rotor_dof_id])
    inertia, ja = system_inertia_and_rotor()
    jp = inertia.copy()
    jp[0, 0] -= ja
    gyro = np.cross(omega, inertia @ omega + np.array([ja * spin, 0.0, 0.0]))
    omega_dot = np.linalg.solve(jp, np.cross(DIPOLE_AM2, rot_bi.T @ B_ECI_T) - gyro)
    np.testing.assert_allclose(acc[3:6], omega_dot, rtol=0,
                               atol=1e-9 * np.linalg.norm(np.linalg.solve(jp, gyro)))


def test_magnetorquer_gives_nothing_without_field():
    sim = _tumbling_simulator()
    f_none, _ = _generalised_forces(sim, np.zeros(3), np.zeros(3))
    f_dipole, _ = _generalised_forces(sim, DIPOLE_AM2, np.zeros(3))
    # B = 0 makes the carrier field zero: no torque, exactly.
    np.testing.assert_array_equal(f_dipole, f_none)
    np.testing.assert_array_equal(sim.model.opt.gravity, 0.0)


def test_constant_dipole_run_torque_follows_attitude():
    # From rest with a constant dipole (controller "constant"), no disturbances.
    scenario = scenario_from_dict({
        "scenario": {"duration_s": 60.0},
        "disturbances": dict(NO_DISTURBANCES),
        "controller": {"type": "constant", "dipole_body_am2": [0.2, -0.1, 0.15]}})
    result = Simulator(scenario).run()
    assert result.error is None
    rec = result.records
    tau, b_body = rec["tau_mtq_body_nm"], rec["b_body_t"]
    np.testing.assert_array_equal(rec["dipole_cmd_body_am2"],
                                  np.tile([0.2, -0.1, 0.15], (len(tau), 1)))
    # Recorded m x B is across B to rounding (1e-16 relative measured).
    cos = (np.sum(tau * b_body, axis=1)
           / (np.linalg.norm(tau, axis=1) * np.linalg.norm(b_body, axis=1)))
    assert np.abs(cos).max() < 1e-12
    assert np.linalg.norm(tau, axis=1).min() > 1e-6  # [N m] a real torque, ~6e-6

    # The momentum MuJoCo accumulates is the integral of (R(t) m) x B_k over each
    # hold (B held at its value at the control instant k): the trapezoid of the
    # torques at both ends of each hold matches it to (omega T)^2 / 12 ~ 1e-7
    # (the body reaches 0.01 rad/s); 2e-6 is held. A torque frozen in world
    # axes over the hold (the rectangle rule) is off by 4e-4: this tells them apart.
    period = scenario.physics.control_period_s
    rot = quat_to_matrix(rec["q_bi_wxyz"])
    m = rec["dipole_cmd_body_am2"]
    b_eci = np.einsum("nij,nj->ni", rot, b_body)
    tau_start = np.einsum("nij,nj->ni", rot[:-1], np.cross(m[:-1], b_body[:-1]))
    tau_end = np.cross(np.einsum("nij,nj->ni", rot[1:], m[:-1]), b_eci[:-1])
    impulse = np.cumsum(0.5 * period * (tau_start + tau_end), axis=0)
    dh = rec["h_total_eci_nms"][1:] - rec["h_total_eci_nms"][0]
    assert np.max(np.linalg.norm(dh - impulse, axis=1)) < 2e-6 * np.linalg.norm(dh[-1])


# --------------------------------------------------------------------------
# 5. Gravity gradient
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gravity_gradient_run():
    scenario = scenario_from_dict({
        "scenario": {"duration_s": 100.0},
        "physics": {"timestep_s": 0.01, "control_period_s": 0.5},
        "initial": {"omega_body_rpm": [0.7, -1.3, 2.1], "euler321_bo_deg": [25.0, -35.0, 70.0]},
        "disturbances": {"gravity_gradient": True, "drag": False, "srp": False}})
    result = Simulator(scenario).run()
    assert result.error is None
    return result.records


def gg_closed_form_body(r_eci_m, q_bi_wxyz, inertia_body_kgm2):
    """3 mu / R^3 R_hat x J R_hat in body axes (N, 3) [N m] (Wertz 1978, 17.2; paper Eq. 12)."""
    rot_bi = quat_to_matrix(q_bi_wxyz)
    radius = np.linalg.norm(r_eci_m, axis=1)
    r_hat_body = np.einsum("nji,nj->ni", rot_bi, r_eci_m / radius[:, None])
    torque = np.cross(r_hat_body, r_hat_body @ np.asarray(inertia_body_kgm2).T)
    return 3.0 * MU_EARTH_M3_S2 / radius[:, None] ** 3 * torque


def test_gravity_gradient_record_is_the_rigid_body_closed_form(gravity_gradient_run):
    rec = gravity_gradient_run
    inertia, _ = system_inertia_and_rotor()
    expected = gg_closed_form_body(rec["r_eci_m"], rec["q_bi_wxyz"], inertia)
    # Same formula, other rounding path: 1e-12 of the torque's scale
    # 3 n^2 |J| (~1.3e-7 N m); the torque itself is 1e-8 to 1e-7 N m.
    n2 = MU_EARTH_M3_S2 / np.linalg.norm(rec["r_eci_m"][0]) ** 3
    scale = 3 * n2 * np.linalg.norm(inertia, 2)
    np.testing.assert_allclose(rec["tau_gg_body_nm"], expected, rtol=0, atol=1e-12 * scale)
    assert np.linalg.norm(rec["tau_gg_body_nm"], axis=1).max() > 1e-3 * scale


def test_gravity_gradient_per_body_sums_to_the_rigid_torque(gravity_gradient_run):
    rec = gravity_gradient_run
    inertia, _ = system_inertia_and_rotor()
    aosat = build_model()  # unfused: every component a body of its own
    m = aosat.model
    d = mujoco.MjData(m)
    bodies = np.arange(1, m.nbody)
    mass = m.body_mass[bodies]
    assert len(bodies) > 8
    qadr = m.jnt_qposadr[m.body_jntadr[aosat.bus_body_id]]
    rows = np.linspace(0, len(rec["t_s"]) - 1, 7).astype(int)
    for i in rows:
        q, r = rec["q_bi_wxyz"][i], rec["r_eci_m"][i]
        d.qpos[qadr:qadr + 3] = [0.01, -0.02, 0.03]  # anywhere: only rho matters
        d.qpos[qadr + 3:qadr + 7] = q
        mujoco.mj_kinematics(m, d)
        x = d.xipos[bodies].copy()
        rot = d.ximat[bodies].reshape(-1, 3, 3)
        inertia_world = np.einsum("kij,kj,klj->kil", rot, m.body_inertia[bodies], rot)
        x_cm = mass @ x / mass.sum()
        force, torque = disturbances.gravity_gradient_per_body(r, x, x_cm, mass, inertia_world)
        total_world = torque.sum(axis=0) + np.cross(x - x_cm, force).sum(axis=0)
        rot_bi = d.xmat[aosat.bus_body_id].reshape(3, 3)
        expected = gg_closed_form_body(r[None], q[None], inertia)[0]
        # The first-order tidal forces give the rigid torque exactly (the point-mass
        # terms sum to R_hat x J_shift R_hat): rounding only, 1e-12 of the scale.
        scale = 3 * MU_EARTH_M3_S2 / np.linalg.norm(r) ** 3 * np.linalg.norm(inertia, 2)
        np.testing.assert_allclose(rot_bi.T @ total_world, expected, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(rot_bi.T @ total_world, rec["tau_gg_body_nm"][i], rtol=0,
                                   atol=1e-12 * scale)
        # And no net tidal force on the centre of mass (they sum to -k sum m rho = 0),
        # to 1e-12 of the largest single-body force (n^2 m |rho| ~ 1e-7 N).
        assert np.linalg.norm(force.sum(axis=0)) < 1e-12 * np.abs(force).max()


# --------------------------------------------------------------------------
# 6. Drag
# --------------------------------------------------------------------------


@pytest.mark.parametrize("v_dir", [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1],
                                   [0, 0, -1], [1, 1, 0], [-1, 0, 1]])
def test_drag_centred_box_has_no_torque(v_dir):
    # A box about its own centre: the projected-area-weighted centroid of the
    # faces that meet the flow is (V / 2) v_hat, on the line of the force, for any
    # v_hat. Axis-aligned and symmetric flows give exactly zero.
    v = 7600.0 * np.asarray(v_dir, float) / np.linalg.norm(v_dir)
    _, torque = disturbances.drag_force_torque_body(v, 3.725e-12, disturbances.box_facets((0.10, 0.10, 0.34)),
                                                    np.zeros(3))
    np.testing.assert_array_equal(torque, 0.0)


def test_drag_torque_closed_form_for_any_direction_and_offset():
    # With A_p = sum A_i max(n_i.v_hat, 0) (projected area) and q = Cd rho v^2 / 2,
    # the box gives tau = q A_p (com x v_hat). Rounding only: 1e-12 of q A_p |com|.
    rng = np.random.default_rng(11)
    facets = disturbances.box_facets((0.10, 0.10, 0.34))
    for _ in range(20):
        v_hat = rng.normal(size=3)
        v_hat /= np.linalg.norm(v_hat)
        com = rng.uniform(-0.02, 0.02, size=3)
        force, torque = disturbances.drag_force_torque_body(7600.0 * v_hat, 3.725e-12, facets,
                                                            com, cd=2.2)
        q = 0.5 * 2.2 * 3.725e-12 * 7600.0**2
        # One face of each pair meets the flow: 0.10 x 0.34 m (x, y) and 0.10 x 0.10 m (z).
        area = 0.034 * abs(v_hat[0]) + 0.034 * abs(v_hat[1]) + 0.01 * abs(v_hat[2])
        np.testing.assert_allclose(force, -q * area * v_hat, rtol=1e-12)
        np.testing.assert_allclose(torque, q * area * np.cross(com, v_hat), rtol=0,
                                   atol=1e-12 * q * area * np.linalg.norm(com))


def test_drag_torque_at_400_km_in_the_simulator():
    # Equatorial circular orbit at 400 km: the air turns with the Earth in the
    # orbit plane, so v_rel = sqrt(mu/a) - omega_E a = 7174 m/s along o1 exactly,
    # and with B = O (zero Euler angles) body x meets the flow head on. Only the
    # +x face (0.10 x 0.34 m, centroid x = +5 cm) is hit; about the CoM at z = -0.79 cm
    # the force -q A x_hat gives tau = (0.05, 0, -z_c) x (-q A, 0, 0) = (0, q A z_c, 0),
    # about -y since z_c < 0: 5.67e-8 N m.
    scenario = scenario_from_dict({
        "scenario": {"duration_s": 1.0},
        "orbit": {"altitude_km": 400.0, "inclination_deg": 0.0},
        "initial": {"euler321_bo_deg": [0.0, 0.0, 0.0]},
        "disturbances": {"gravity_gradient": False, "drag": True, "srp": False, "drag_cd": 2.2}})
    rec = Simulator(scenario).run().records
    z_c = mass_properties(build_model()).com_body_m[2]
    assert -0.0080 < z_c < -0.0078  # [m] PHYSICS.md section 1: about -0.8 cm
    a = R_EARTH_EQ_M + 400e3
    v_rel = math.sqrt(MU_EARTH_M3_S2 / a) - OMEGA_EARTH_RAD_S * a
    rho = 3.725e-12  # [kg/m^3] Vallado Table 8-4 at its 400 km band base
    q = 0.5 * 2.2 * rho * v_rel**2
    expected = np.array([0.0, q * 0.10 * 0.34 * z_c, 0.0])
    # Vallado's table is discontinuous at 400 km by 3e-5 relative (the 350-400 km
    # band ends at 3.7251e-12), and |r| = a to rounding may sit on either side:
    # 1e-4 relative. The zero components are rounding of v_rel_body (~1e-16).
    tau = rec["tau_drag_body_nm"][0]
    np.testing.assert_allclose(tau[1], expected[1], rtol=1e-4)
    assert tau[1] < 0 and 5.5e-8 < -tau[1] < 5.8e-8
    assert np.abs(tau[[0, 2]]).max() < 1e-12 * abs(tau[1])


# --------------------------------------------------------------------------
# 7. Solar pressure and the Earth's shadow
# --------------------------------------------------------------------------


def test_srp_is_zero_in_eclipse_and_not_in_sunlight():
    # Slow rotation, 1 s control: the default orbit and epoch enter the shadow
    # at about 535 s.
    scenario = scenario_from_dict({
        "scenario": {"duration_s": 700.0},
        "physics": {"timestep_s": 0.1, "control_period_s": 1.0},
        "initial": {"omega_body_rpm": [0.1, 0.2, 0.3]},
        "disturbances": {"gravity_gradient": False, "drag": False, "srp": True}})
    rec = Simulator(scenario).run().records
    eclipse = rec["eclipse"]
    assert eclipse.any() and not eclipse.all()
    srp = np.linalg.norm(rec["tau_srp_body_nm"], axis=1)
    assert np.all(rec["tau_srp_body_nm"][eclipse] == 0.0)
    # Sunlit: ~1e-9 N m (0.034 m^2 x 4.5e-6 Pa x a ~1 cm arm, PHYSICS.md 5).
    assert srp[~eclipse].min() > 1e-11
    # The shadow flags are the cylindrical model (PHYSICS.md 5), recomputed here
    # from the recorded orbit and Sun direction: r.s < 0 and |r - (r.s) s| < R_E.
    r = rec["r_eci_m"]
    sun = np.einsum("nij,nj->ni", quat_to_matrix(rec["q_bi_wxyz"]), rec["sun_body"])
    along = np.sum(r * sun, axis=1)
    off_axis = np.linalg.norm(r - along[:, None] * sun, axis=1)
    np.testing.assert_array_equal(eclipse, (along < 0) & (off_axis < R_EARTH_EQ_M))


# --------------------------------------------------------------------------
# 8. Recordings
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_tumble():
    sim = Simulator(load_scenario("tumble", duration_s=20.0))
    return sim, sim.run()


def expected_columns():
    """Flat column names of every record field, built from the layout rules alone."""
    names = []
    for field, shape in {**RECORD_FIELDS, **DERIVED_FIELDS}.items():
        if shape == ():
            names.append(field)
        elif shape == (4,):
            names += [f"{field}_{c}" for c in "wxyz"]
        elif shape == (3,):
            names += [f"{field}_{c}" for c in "xyz"]
        else:
            assert shape == (3, 3)
            names += [f"{field}_{a}{b}" for a in "xyz" for b in "xyz"]
    return names


def test_records_hold_every_field_with_its_shape(short_tumble):
    _, result = short_tumble
    rec = result.records
    n = len(rec["t_s"])
    assert n == 201
    for field, shape in {**RECORD_FIELDS, **DERIVED_FIELDS}.items():
        assert rec[field].shape == (n, *shape), field
        if field not in ("mode", "eclipse"):
            assert np.all(np.isfinite(rec[field])), field


def test_parquet_round_trip(short_tumble, tmp_path):
    import pyarrow.parquet as pq

    _, result = short_tumble
    path = tmp_path / "records.parquet"
    recording.write_parquet(path, result.records, {"summary": result.summary})
    columns = recording.read_parquet(path)
    assert set(expected_columns()) <= set(columns)
    flat = recording.flatten_records(result.records)
    for name in expected_columns():
        np.testing.assert_array_equal(columns[name], flat[name], err_msg=name)
    # Spot checks against the unflattened records, exact (Parquet stores float64).
    np.testing.assert_array_equal(columns["q_bi_wxyz_w"], result.records["q_bi_wxyz"][:, 0])
    np.testing.assert_array_equal(columns["omega_bi_body_rad_s_z"],
                                  result.records["omega_bi_body_rad_s"][:, 2])
    np.testing.assert_array_equal(columns["inertia_body_kgm2_xz"],
                                  result.records["inertia_body_kgm2"][:, 0, 2])
    np.testing.assert_array_equal(columns["eclipse"], result.records["eclipse"])
    np.testing.assert_array_equal(columns["mode"], result.records["mode"])
    meta = pq.read_schema(path).metadata
    assert json.loads(meta[b"summary"])["n_records"] == len(result.records["t_s"])


def _rrd_entities(path):
    from rerun.chunk import RrdReader

    chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().collect().stream():
        chunks[chunk.entity_path.lstrip("/")].append((chunk.is_static, chunk.to_record_batch()))
    return chunks


def test_rrd_of_a_run_opens_with_rerun(short_tumble, tmp_path):
    sim, result = short_tumble
    path = tmp_path / "run.rrd"
    write_rrd(path, result.records, rerun_geometry(sim.aosat))
    chunks = _rrd_entities(path)
    wanted = ["world/body", "world/body/bus", "world/body/b_field", "world/body/sun",
              "world/body/nadir", "world/orbit",
              "timeseries/rates/omega_bi", "timeseries/rates/omega_bo",
              "timeseries/euler/euler321_bo", "timeseries/wheel/speed_rpm",
              "timeseries/wheel/torque_nm", "timeseries/torques/mtq", "timeseries/torques/gg",
              "timeseries/torques/drag", "timeseries/torques/srp", "timeseries/torques/res",
              "timeseries/mode", "timeseries/momentum/total", "timeseries/momentum/bus",
              "timeseries/momentum/wheel", "timeseries/momentum/regolith",
              "timeseries/energy/kinetic_j", "timeseries/magnetorquer/dipole_cmd",
              "timeseries/environment/b_body_ut", "timeseries/environment/eclipse",
              "timeseries/mass/com_body_mm", "timeseries/mass/inertia_diag_kgm2"]
    missing = [e for e in wanted if e not in chunks]
    assert not missing
    # One point per record on the time series, and the attitude as logged.
    times, quats = [], []
    for is_static, batch in chunks["world/body"]:
        if not is_static and "Transform3D:quaternion" in batch.schema.names:
            times += batch.column("sim_time").cast("int64").to_pylist()
            quats += [row[0] for row in batch.column("Transform3D:quaternion").to_pylist()]
    order = np.argsort(times)
    q_xyzw = np.array(quats)[order]
    # Rerun stores float32, hence 1e-7 on unit quaternions; scalar last.
    np.testing.assert_allclose(q_xyzw[:, 3], result.records["q_bi_wxyz"][:, 0], atol=1e-7)
    np.testing.assert_allclose(q_xyzw[:, :3], result.records["q_bi_wxyz"][:, 1:], atol=1e-7)
    n_points = sum(batch.num_rows for is_static, batch in chunks["timeseries/wheel/speed_rpm"]
                   if not is_static)
    assert n_points == len(result.records["t_s"])


# --------------------------------------------------------------------------
# 9-10. Determinism, and logging that never steers
# --------------------------------------------------------------------------


class GyroSpy:
    """The off controller, keeping what the gyro read."""

    def __init__(self):
        self.omega = []

    def __call__(self, readings, mode):
        self.omega.append(readings.omega_body_rad_s.copy())
        return OffController()(readings, mode)


def _run_with_spy(seed, duration_s=10.0):
    spy = GyroSpy()
    scenario = load_scenario("tumble", duration_s=duration_s, seed=seed)
    return Simulator(scenario, controller=spy).run(), np.array(spy.omega)


def _assert_records_identical(a, b):
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key, strict=True)


def test_same_seed_same_run_bit_for_bit():
    (first, gyro_first), (second, gyro_second) = _run_with_spy(3), _run_with_spy(3)
    _assert_records_identical(first.records, second.records)
    np.testing.assert_array_equal(gyro_first, gyro_second)
    ignore = {"wall_time_s", "real_time_factor"}
    assert ({k: v for k, v in first.summary.items() if k not in ignore}
            == {k: v for k, v in second.summary.items() if k not in ignore})


def test_other_seed_other_noise_same_physics():
    (first, gyro_first), (other, gyro_other) = _run_with_spy(3), _run_with_spy(4)
    # Gyro white noise is 3.5e-5 / sqrt(0.1 s) = 1.1e-4 rad/s per sample: two
    # seeds must differ at every sample (identical draws would be a seeding bug).
    assert np.all(np.any(gyro_first != gyro_other, axis=1))
    assert 1e-5 < np.std(gyro_first - gyro_other) < 1e-3
    # The off controller ignores the sensors: the physics is the same bit for bit.
    _assert_records_identical(first.records, other.records)
    assert other.summary["seed"] == 4


def test_decimation_never_changes_the_physics():
    # 20.5 s: 205 control steps, so the last record (always kept) is not on
    # the decimation grid.
    full = Simulator(load_scenario("tumble", duration_s=20.5)).run().records
    thin = Simulator(load_scenario("tumble", ["recording.decimation=10"],
                                   duration_s=20.5)).run().records
    keep = np.r_[np.arange(0, 205, 10), 205]
    np.testing.assert_array_equal(thin["t_s"], full["t_s"][keep])
    assert set(thin) == set(full)
    # Statistics over neighbouring samples (a window mean, a time derivative) are
    # computed from the records kept, so they may differ; every state may not.
    windowed = {"wobble_deg", "bed_tangential_accel_m_s2"}
    for key in set(full) - windowed:
        np.testing.assert_array_equal(thin[key], full[key][keep], err_msg=key, strict=True)


# --------------------------------------------------------------------------
# 11. Events
# --------------------------------------------------------------------------


def test_commanded_mode_event_switches_at_its_time(tmp_path):
    path = tmp_path / "event.toml"
    path.write_text(
        '[scenario]\nname = "event"\nduration_s = 10.0\n'
        '[disturbances]\ngravity_gradient = false\ndrag = false\nsrp = false\n'
        '[[events]]\nt_s = 5.0\naction = "mode"\nvalue = "safe"\n')
    result = Simulator(load_scenario(str(path))).run()
    assert result.error is None
    t, mode = result.records["t_s"], result.records["mode"]
    np.testing.assert_array_equal(mode[t < 5.0 - 1e-9], MODES.index("off"))
    np.testing.assert_array_equal(mode[t >= 5.0 - 1e-9], MODES.index("safe"))
    transitions = result.summary["mode_transitions"]
    assert len(transitions) == 1
    (entry,) = transitions
    assert entry["from"] == "off" and entry["to"] == "safe" and entry["reason"] == "commanded"
    assert entry["t_s"] == pytest.approx(5.0, abs=1e-9)
    assert result.summary["final_mode"] == "safe"
    assert result.transitions == transitions


# --------------------------------------------------------------------------
# 12. Instability
# --------------------------------------------------------------------------


def test_unstable_run_stops_with_the_time_and_keeps_finite_records():
    # MuJoCo's explicit Euler at 0.1 s on the 35 rpm tumble (omega dt = 0.6 rad)
    # blows up within seconds (PHYSICS.md section 10).
    scenario = tumble_scenario(600.0, physics={"timestep_s": 0.1, "control_period_s": 0.1,
                                               "integrator": "Euler"})
    result = Simulator(scenario).run()
    assert result.error is not None
    match = re.search(r"t = (\d+\.\d+) s", result.error)
    assert match, result.error
    t_error = float(match.group(1))
    rec = result.records
    assert 0.0 < t_error < 600.0
    assert 0 < len(rec["t_s"]) < 6001
    # Records stop at the last good control instant, one period before the
    # step that failed.
    np.testing.assert_allclose(rec["t_s"][-1], t_error - 0.1, atol=1e-9)
    for key, values in rec.items():
        if key not in ("mode", "eclipse"):
            assert np.all(np.isfinite(values)), key
    assert result.summary["error"] == result.error
    assert result.summary["duration_s"] == rec["t_s"][-1]


# --------------------------------------------------------------------------
# The README's recipe for a finer step
# --------------------------------------------------------------------------


def test_timestep_setting_is_the_step_taken_at_35_rpm():
    # README ("Integrator and timestep"): "runs that need that phase to 1e-3 rad
    # per orbit set physics.timestep_s=0.0025". At 35 rpm on all axes the step
    # must then be 2.5 ms: 40 RK4 steps per 0.1 s control period. With the
    # rate-adaptive rule at its default 0.0635 rad per step the simulator takes
    # ceil(|omega| 0.1 s / 0.0635 rad) = 10 or 11 steps (~9.4 ms) instead:
    # measured over one torque-free orbit, 592 528 steps, an attitude error of
    # 2.9e-2 rad and a momentum drift of 2.0e-6, where a true 2.5 ms step gives
    # 3.7e-5 rad and 2.6e-9 (test_simulator_slow.py). Halving timestep_s at
    # 35 rpm changes nothing, so the convergence test of PHYSICS.md section 10
    # ("halve it until the answer stops changing") passes vacuously, and the
    # summary reports a physics_timestep_s that was not used.
    scenario = load_scenario("tumble", ["physics.timestep_s=0.0025"], duration_s=10.0)
    summary = Simulator(scenario).run().summary
    assert summary["physics_timestep_s"] == 0.0025
    assert summary["physics_steps"] == round(10.0 / 0.0025)


def test_loose_bed_conserves_momentum_and_only_dissipates():
    """100 loose particles in the chamber, the bus spinning at 1 rpm, nothing external.

    With the measured contact settings (implicitfast, CG, elliptic cone, 20 ms;
    scripts/bench_particles.py) the total angular momentum of bus, wheel and bed
    drifts up to 3e-7 per second (first order in the step): held to 2.5e-6 over
    5 s, an equivalent torque of 2e-9 N m, 1/25 of the gravity-gradient torque at
    1 rpm. Contacts are dissipative, so the kinetic energy may only fall (to 1e-9 of
    it, rounding of the ledger's sums).
    """
    from aosat_mj.model import LooseRegolith

    scenario = load_scenario("tumble", ["disturbances.gravity_gradient=false", "disturbances.drag=false",
                                        "disturbances.srp=false", "initial.omega_body_rpm=[1,0,0]"],
                             duration_s=5.0)
    aosat = build_model(LooseRegolith(count=100, seed=2), fuse=True)
    result = Simulator(scenario, aosat=aosat).run()
    assert result.error is None
    rec = result.records
    h = rec["h_total_eci_nms"]
    assert np.linalg.norm(h[-1] - h[0]) / np.linalg.norm(h[0]) < 2.5e-6
    energy = rec["kinetic_energy_j"]
    assert np.max(energy) <= energy[0] * (1 + 1e-9)
    assert energy[-1] < energy[0]  # the bed settles: something was dissipated
    # The bed carries momentum of its own: the ledger keeps the parts apart.
    assert np.linalg.norm(rec["h_regolith_eci_nms"][-1]) > 0.05 * np.linalg.norm(h[-1])


def _release_scenario(tmp_path, extra: str = "") -> str:
    path = tmp_path / "release.toml"
    path.write_text("""
[scenario]
duration_s = 3.0
[physics]
timestep_s = 0.002
[initial]
omega_body_rpm = [1.0, 0.05, 0.0]
wheel_speed_rpm = -1000.0
[disturbances]
gravity_gradient = false
drag = false
srp = false
[regolith]
count = 60
[[events]]
t_s = 1.0
action = "release"
""" + extra)
    return str(path)


def test_release_conserves_angular_momentum_and_moves_the_bed_with_the_bus(tmp_path):
    """The stowed block becomes loose particles at t = 1 s, nothing external acting.

    The release is internal: the total angular momentum must not jump. The bed
    starts as a rigid part of the bus, so the bus rate is set to keep J omega +
    h_wheel = H with the bed's inertia; the jump is held to 1e-12 (rounding of
    one 3x3 solve). Before the release the rigid ledger applies, after it the
    per-body one: both describe the same H.
    """
    sim = Simulator(load_scenario(_release_scenario(tmp_path)))
    result = sim.run()
    assert result.error is None
    rec, s = result.records, result.summary
    i = int(np.searchsorted(rec["t_s"], 1.0))
    assert s["release"]["t_s"] == pytest.approx(1.0) and s["release"]["n_particles"] == 60
    h = rec["h_total_eci_nms"]
    assert np.linalg.norm(h[i] - h[i - 1]) <= 1e-12 * np.linalg.norm(h[i - 1])
    # The centre of mass moves with the bed (the particles sit lower than the block's 14 cm).
    assert rec["com_body_m"][i, 2] < rec["com_body_m"][i - 1, 2]
    # The bed holds its share of the momentum from the first loose record.
    assert np.linalg.norm(rec["h_regolith_eci_nms"][i]) > 0.05 * np.linalg.norm(h[i])
    # Every particle is still in the chamber at the end, in body axes. Soft contacts
    # let a sphere sink into a wall by a little (measured below 1 % of a radius,
    # scripts/bench_particles.py); 10 % is allowed.
    aosat = sim.aosat
    d = sim.data
    rot = d.xmat[aosat.bus_body_id].reshape(3, 3)
    p_body = (d.xpos[aosat.particle_body_ids] - d.xpos[aosat.bus_body_id]) @ rot
    assert np.all(aosat.chamber.contains(p_body, 0.9 * aosat.particle_radii_m))


@pytest.mark.parametrize("extra, names", [
    ('[[events]]\nt_s = 2.0\naction = "release"\n', "events"),
])
def test_release_twice_is_rejected(tmp_path, extra, names):
    from aosat_mj.errors import ConfigError

    with pytest.raises(ConfigError, match=names):
        load_scenario(_release_scenario(tmp_path, extra))


def test_release_of_a_loose_bed_is_rejected(tmp_path):
    from aosat_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="release"):
        load_scenario(_release_scenario(tmp_path), ['regolith.state="loose"'])


def test_a_particle_outside_the_chamber_stops_the_run_with_the_time(tmp_path):
    # Shrink the chamber the check uses (not the walls): the bed is then "outside".
    from dataclasses import replace

    sim = Simulator(load_scenario(_release_scenario(tmp_path)))
    small = replace(sim._release_aosat.chamber, max_body_m=sim._release_aosat.chamber.max_body_m - [0, 0, 0.05])
    sim._release_aosat = replace(sim._release_aosat, chamber=small)
    result = sim.run()
    assert result.error is not None and "left the payload chamber by t = 1.100 s" in result.error
    assert np.isfinite(result.records["h_total_eci_nms"]).all()


def test_loose_bed_is_recorded_for_rerun(tmp_path):
    """After the release the particles are sampled (body axes, speed relative to the bus).

    At the release they move with the bus as one rigid body: relative speed zero to
    rounding (1e-12 m/s against the 1e-2 m/s the rotation gives them).
    """
    from rerun.chunk import RrdReader

    sim = Simulator(load_scenario(_release_scenario(tmp_path)))
    rec = sim.run().records
    index, pos, speed = rec["particles_record_index"], rec["particles_body_m"], rec["particles_speed_rel_m_s"]
    assert pos.shape == (len(index), 60, 3) and speed.shape == (len(index), 60)
    assert rec["t_s"][index[0]] == pytest.approx(1.0)  # from the release on
    assert np.max(speed[0]) < 1e-12
    assert np.all(sim.aosat.chamber.contains(pos[0], 0.99 * sim.aosat.particle_radii_m))
    # The per-record Parquet table leaves the sampled particles out; npz keeps them.
    recording.write_parquet(tmp_path / "bed.parquet", rec)
    assert not any(k.startswith("particles_") for k in recording.read_parquet(tmp_path / "bed.parquet"))
    recording.write_npz(tmp_path / "bed.npz", rec)
    with np.load(tmp_path / "bed.npz") as npz:
        np.testing.assert_array_equal(npz["particles_body_m"], pos)
    path = tmp_path / "bed.rrd"
    write_rrd(path, rec, rerun_geometry(sim.aosat))
    temporal = {c.entity_path.lstrip("/") for c in RrdReader(path).stream().collect().stream()
                if not c.is_static}
    assert "world/body/particles" in temporal


def test_a_loose_bed_keeps_the_physics_clock_on_the_control_clock():
    # Loose beds step at contacts.timestep_s, not physics.timestep_s: each control
    # period must still advance MuJoCo's time by exactly one period (to rounding of
    # the sum of 0.025 s steps, 1e-12 s over 40 steps).
    scenario = load_scenario("tumble", ['regolith.state="loose"', "regolith.count=20",
                                        "initial.omega_body_rpm=[1,0,0]", "contacts.timestep_s=0.025",
                                        "regolith.solref_timeconst_s=0.05"], duration_s=1.0)
    sim = Simulator(scenario)
    result = sim.run()
    assert result.error is None
    assert sim.data.time == pytest.approx(1.0, abs=1e-12)
    assert result.summary["physics_steps"] == 40


def test_a_lumped_payload_flies_where_the_scenario_puts_it():
    # regolith.state = "lumped": the paper's point-mass placement (Eqs. 4-7). At a
    # chamber corner the centre of mass moves by m p / M (closed form, to rounding)
    # and the major axis swings about z (0.2 % between Jxx and Jyy: 42 deg, as the
    # `aosat-mj info --envelope` corner does).
    from aosat_mj.model import LumpedRegolith, mass_properties

    corner = (0.045, 0.045, 0.15)
    sim = Simulator(load_scenario("tumble", ['regolith.state="lumped"',
                                             f"regolith.position_body_m={list(corner)}"], duration_s=1.0))
    rec = sim.run().records
    expected = mass_properties(build_model(LumpedRegolith(corner)))
    np.testing.assert_allclose(rec["com_body_m"][0], expected.com_body_m, atol=1e-12)
    np.testing.assert_allclose(rec["inertia_body_kgm2"][0], expected.inertia_body_kgm2, atol=1e-12)
    assert rec["major_axis_tilt_deg"][0] > 40.0
