"""The loose bed's ledger and gravity gradient against per-body sums over MuJoCo's own body state.

The ledger treats the bus's tree as two rigid parts and reads the grains from
qpos and qvel; the references here sum every body from MuJoCo's kinematics
(xipos, ximat, cvel) instead. Both are exact sums of the same terms in float64,
so they agree to rounding: a tolerance of 1e-12 of each quantity's scale
leaves room for any summation order and catches any modelling slip (a body
left out, a wrong frame), which is of the order of the parts themselves.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aosat_mj import reference
from aosat_mj.physics import loose_ledger
from aosat_mj.physics.ledger import group_matrix
from aosat_mj.physics.loose_ledger import ledger_rows
from aosat_mj.physics.model import parallel_axis_kgm2
from aosat_mj.rotations import cross_rows
from aosat_mj.simulator import Simulator
from tests.spin_helpers import T_RELEASE_S, spin_loose_scenario

TOL = 1e-12


@pytest.fixture(scope="module")
def flown():
    """A 100-grain bed 40 s into the spin-loose cycle (released at 2 s, spun up from 5 s)."""
    scenario = spin_loose_scenario(1.0, t_despin_s=None, t_end_s=40.0)
    sim = Simulator(scenario)
    result = sim.run()
    assert result.error is None
    return sim, result


def every_body(model, data):
    """Every body but the world: ids, masses, centres and inertias about them (world axes),
    and the system centre of mass, from MuJoCo's kinematics (done)."""
    bodies = np.arange(1, model.nbody)
    mass = model.body_mass[bodies]
    x = data.xipos[bodies]
    rot = data.ximat[bodies].reshape(-1, 3, 3)
    inertia = np.einsum("kij,kj,klj->kil", rot, model.body_inertia[bodies], rot)
    return bodies, mass, x, inertia, mass @ x / mass.sum()


def per_body(model, data, aosat):
    """Each part's momentum, energy and the whole's inertia and centres, summed over every body
    from MuJoCo's own state (the reference)."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_comVel(model, data)
    bodies, mass, x, inertia, x_cm = every_body(model, data)
    omega, v = data.cvel[bodies, :3], data.cvel[bodies, 3:].copy()  # at each root's subtree centre
    v += cross_rows(omega, x - data.subtree_com[model.body_rootid[bodies]])
    v_cm = mass @ v / mass.sum()
    rho, dv = x - x_cm, v - v_cm
    spin = np.einsum("kij,kj->ki", inertia, omega)
    groups = group_matrix(aosat, bodies)
    h = groups @ (spin + mass[:, None] * cross_rows(rho, dv))
    energy = groups @ (0.5 * (np.sum(omega * spin, axis=1) + mass * np.sum(dv * dv, axis=1)))
    rot_bi = data.xmat[aosat.bus_body_id].reshape(3, 3)
    j_body = rot_bi.T @ (inertia.sum(axis=0) + parallel_axis_kgm2(mass, rho)) @ rot_bi
    reg = groups[2] > 0
    x_bed = mass[reg] @ x[reg] / mass[reg].sum()
    x_bus = data.xpos[aosat.bus_body_id]
    return {"h": h, "energy": energy, "inertia_body_kgm2": j_body, "x_cm": x_cm,
            "com_body_m": rot_bi.T @ (x_cm - x_bus), "regolith_com_body_m": rot_bi.T @ (x_bed - x_bus)}


def test_the_ledger_of_a_state_is_the_sum_over_its_bodies(flown):
    sim, _ = flown
    m, d, a = sim.model, sim.data, sim.aosat
    ref = per_body(m, d, a)
    got = {k: v[0] for k, v in ledger_rows(sim.physics.ledger.layout, d.qpos[None], d.qvel[None]).items()}
    h_got = np.array([got["h_bus_eci_nms"], got["h_wheel_eci_nms"], got["h_regolith_eci_nms"]])
    h_scale = np.abs(ref["h"]).max()
    np.testing.assert_allclose(h_got, ref["h"], rtol=0, atol=TOL * h_scale)
    # The bed's own share is real (the spin is up): 1e-12 of the largest part is far below it.
    assert np.linalg.norm(ref["h"][2]) > 1e-3 * h_scale
    e_got = [got["kinetic_energy_bus_j"], got["kinetic_energy_wheel_j"], got["kinetic_energy_regolith_j"]]
    np.testing.assert_allclose(e_got, ref["energy"], rtol=0, atol=TOL * ref["energy"].max())
    np.testing.assert_allclose(got["inertia_body_kgm2"], ref["inertia_body_kgm2"], rtol=0,
                               atol=TOL * np.abs(ref["inertia_body_kgm2"]).max())
    for name in ("com_body_m", "regolith_com_body_m"):  # lengths of ~0.1 m
        np.testing.assert_allclose(got[name], ref[name], rtol=0, atol=TOL)
    np.testing.assert_allclose(got["x_cm_world_m"], ref["x_cm"], rtol=0, atol=TOL)


def test_the_recorded_ledger_is_the_ledger_of_the_recorded_states(flown, monkeypatch):
    """Blocks of any size give the same rows, none left out: 7-row blocks against one block."""
    sim, result = flown
    monkeypatch.setattr(loose_ledger, "_BLOCK_GRAIN_ROWS", 7 * sim.aosat.n_particles)
    small = Simulator(sim.scenario)
    rec = small.run().records
    assert len(small.physics.ledger._work) == 7
    loose = result.records["t_s"] >= T_RELEASE_S
    assert loose.sum() > 7 * 20
    for name in ("h_regolith_eci_nms", "kinetic_energy_regolith_j", "inertia_body_kgm2",
                 "energy_dissipated_bed_j", "regolith_com_body_m"):
        assert np.all(np.isfinite(rec[name][loose]))
        scale = np.abs(result.records[name][loose]).max()
        np.testing.assert_allclose(rec[name], result.records[name], rtol=0, atol=TOL * scale)


def test_the_gravity_gradient_is_the_per_body_model(flown):
    """The grains' tidal forces one by one, and the tree's wrench as the sum of its bodies'."""
    sim, result = flown
    m, d, a = sim.model, sim.data, sim.aosat
    mass_state = sim.physics.ledger.mass
    mujoco.mj_kinematics(m, d)
    mass_state.update()
    r = result.records["r_eci_m"][-1]
    xfrc = np.zeros((m.nbody, 6))
    tau_body = mass_state.gravity_gradient(r, xfrc)

    bodies, mass, x, inertia, x_cm = every_body(m, d)
    force, torque = reference.gravity_gradient_per_body(r, x, x_cm, mass, inertia)
    grains = np.isin(bodies, a.particle_body_ids)
    f_scale = np.abs(force).max()
    np.testing.assert_allclose(xfrc[bodies[grains], :3], force[grains], rtol=0, atol=TOL * f_scale)
    # The tree's bodies' wrenches about the bus's centre of mass, summed, are the bus row's.
    tree = ~grains
    arm = x[tree] - d.xipos[a.bus_body_id]
    bus_torque = torque[tree].sum(axis=0) + cross_rows(arm, force[tree]).sum(axis=0)
    np.testing.assert_allclose(xfrc[a.bus_body_id, :3], force[tree].sum(axis=0), rtol=0, atol=TOL * f_scale)
    t_scale = np.abs(torque).max() + np.abs(cross_rows(x - x_cm, force)).max()
    np.testing.assert_allclose(xfrc[a.bus_body_id, 3:], bus_torque, rtol=0, atol=TOL * t_scale)
    assert not np.any(xfrc[bodies[tree & (bodies != a.bus_body_id)]])
    total = torque.sum(axis=0) + cross_rows(x - x_cm, force).sum(axis=0)
    rot_bi = d.xmat[a.bus_body_id].reshape(3, 3)
    np.testing.assert_allclose(tau_body, rot_bi.T @ total, rtol=0, atol=TOL * t_scale)
