"""Physics validation of the simulator against closed forms and an outside integrator.

Each test states its tolerance and why. The outside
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

import mujoco
import numpy as np
import pytest

from aosat_mj import reference
from aosat_mj.loading import load_scenario, scenario_from_dict
from aosat_mj.physics.model import build_model
from aosat_mj.truth.orbit import MU_EARTH_M3_S2
from aosat_mj.reference import attitude_error_rad
from aosat_mj.simulator import Simulator
from simulation_helpers import (
    ATTITUDE_KNOWLEDGE_RAD, NO_DISTURBANCES, RPM, quat_to_matrix, run_against_reference,
    system_inertia_and_rotor, tumble_scenario,
)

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
    # The motor torque on the rotor is minus the command on the bus (docs/physics.md section 6).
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
    sim.physics.coils.set(np.asarray(dipole_body_am2, float), np.asarray(b_eci_t, float))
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
        force, torque = reference.gravity_gradient_per_body(r, x, x_cm, mass, inertia_world)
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
