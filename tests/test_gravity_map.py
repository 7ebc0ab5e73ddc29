"""The apparent gravity in the chamber against closed forms and against MuJoCo's own kinematics.

Tolerance 1e-9 relative throughout: every case is exact in arithmetic (the differences
of a linear rate are exact), so what is left is rounding, ~1e-15; 1e-9 leaves room for
the rounding of the finite differences and fails on any wrong sign or factor.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aosat_mj.constants import MU_EARTH_M3_S2
from aosat_mj.physics.bed import Chamber
from aosat_mj.science.chamber_map import WALL_NAMES, chamber_grid, gravity_map
from aosat_mj.science.gravity import apparent_gravity, from_records

REL = 1e-9
RNG = np.random.default_rng(7)
FAR_M = 1e12  # an orbit so wide that the tidal term (mu / R^3 ~ 4e-22 /s^2) is nothing


def assert_vectors_close(got, want):
    """|got - want| <= REL |want| for each vector (a component may cancel; the vector does not)."""
    err = np.linalg.norm(np.asarray(got) - want, axis=-1)
    assert np.all(err <= REL * np.linalg.norm(want, axis=-1) + 1e-20), float(np.max(err))


def _records(t_s, omega_body_rad_s, com_body_m, r_eci_m=(FAR_M, 0.0, 0.0)):
    n = len(t_s)
    return {"t_s": np.asarray(t_s, float), "omega_bi_body_rad_s": np.asarray(omega_body_rad_s, float),
            "com_body_m": np.broadcast_to(np.asarray(com_body_m, float), (n, 3)),
            "q_bi_wxyz": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), "r_eci_m": np.tile(r_eci_m, (n, 1)),
            "regolith_com_body_m": np.tile([0.0, 0.0, 0.12], (n, 1))}


def test_a_steady_spin_gives_omega_squared_r_straight_out_from_the_axis():
    omega = 2.0 * np.pi / 60.0 * 1.0  # 1 rpm about x
    com = np.array([0.001, -0.002, 0.01])
    points = RNG.uniform(-0.05, 0.15, (200, 3))
    g = apparent_gravity(points, com[None], [[omega, 0.0, 0.0]], np.zeros((1, 3)))
    radial = (points - com) * [0.0, 1.0, 1.0]
    assert_vectors_close(g.total[0], omega**2 * radial)
    assert not np.any(g.euler) and not np.any(g.coriolis)


def test_a_constant_spin_up_from_the_records_adds_the_euler_term():
    alpha = 1e-3  # [rad/s^2] about x
    t = np.arange(0.0, 20.0, 0.1)
    com = np.array([0.0, 0.003, 0.02])
    records = _records(t, np.outer(alpha * t, [1.0, 0.0, 0.0]), com)
    points = RNG.uniform(-0.05, 0.15, (50, 3))
    _, g = from_records(records, points)
    rho = points - com
    tangential = np.stack([np.zeros(len(rho)), rho[:, 2], -rho[:, 1]], axis=1)  # -x_hat x rho
    assert_vectors_close(g.euler, np.broadcast_to(alpha * tangential, g.euler.shape))
    want = (alpha * t)[:, None, None] ** 2 * (rho * [0.0, 1.0, 1.0]) + alpha * tangential
    assert_vectors_close(g.total, want)


def test_the_tidal_term_stretches_along_the_radius_and_squeezes_across_it():
    r = 6.778e6
    k = MU_EARTH_M3_S2 / r**3
    d = 0.1
    g = apparent_gravity([[d, 0.0, 0.0], [0.0, d, 0.0]], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)),
                         r_cm_body_m=[[r, 0.0, 0.0]])
    np.testing.assert_allclose(g.tidal[0], [[2.0 * k * d, 0.0, 0.0], [0.0, -k * d, 0.0]], rtol=REL, atol=1e-30)


def _bus_and_free_grain() -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    for name, mass, inertia in (("bus", 3.5, [0.035, 0.034, 0.0064]), ("grain", 0.25, [1e-6] * 3)):
        body = spec.worldbody.add_body(name=name, mass=mass, inertia=inertia)
        body.add_freejoint()
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0], contype=0, conaffinity=0)
    model = spec.compile()
    return model, mujoco.MjData(model)


def test_a_free_grain_in_a_torqued_tumbling_bus_moves_as_the_apparent_gravity_says():
    # No contact and no gravity act on the grain, so its acceleration relative to the bus is the
    # apparent gravity alone; MuJoCo's Newton-Euler dynamics give it, and the bus's, exactly.
    model, data = _bus_and_free_grain()
    bus, grain = model.body("bus").id, model.body("grain").id
    data.qvel[3:6] = [0.1, 0.02, -0.01]  # bus rate, body axes
    data.qpos[7:10] = [0.02, -0.01, 0.1]
    data.qvel[6:9] = [0.003, -0.2 * 0.1, 0.01]
    data.xfrc_applied[bus, 3:] = [2e-4, -1e-4, 5e-5]  # a torque: the rate changes
    m_bus, m_grain = model.body_mass[bus], model.body_mass[grain]
    for _ in range(3):
        mujoco.mj_step(model, data, 50)
        mujoco.mj_forward(model, data)
        rot = data.xmat[bus].reshape(3, 3)
        omega, omega_dot = data.qvel[3:6], data.qacc[3:6]  # body axes for a free joint
        r = rot.T @ (data.xpos[grain] - data.xpos[bus])
        v = rot.T @ (data.qvel[6:9] - data.qvel[0:3]) - np.cross(omega, r)
        a = rot.T @ (data.qacc[6:9] - data.qacc[0:3]) - np.cross(omega_dot, r) - 2.0 * np.cross(omega, v) \
            - np.cross(omega, np.cross(omega, r))
        share = m_grain / (m_bus + m_grain)  # the system's centre of mass from the bus's: share * r
        g = apparent_gravity(r[None, None], share * r[None], omega[None], omega_dot[None],
                             velocity_rel_body_m_s=v[None, None], com_velocity_body_m_s=share * v[None],
                             com_accel_body_m_s2=share * a[None])
        assert_vectors_close(g.total[0, 0], a)


def test_the_chamber_map_of_a_steady_spin_is_asteroid_like_in_a_cylinder_about_the_reference():
    chamber = Chamber(np.array([-0.045, -0.045, -0.05]), np.array([0.045, 0.045, 0.15]))
    com, ref = np.array([0.0, 0.0, 0.01]), np.array([0.0, 0.0, 0.13])
    omega = 0.2
    records = _records([0.0, 1.0, 2.0], np.tile([omega, 0.0, 0.0], (3, 1)), com)
    gmap = gravity_map(records, chamber, spacing_m=0.005, reference_body_m=ref)
    assert gmap.floor == "+z" and WALL_NAMES.index(gmap.floor) == 5
    radial = (gmap.points_body_m - com) * [0.0, 1.0, 1.0]
    np.testing.assert_allclose(gmap.magnitude_m_s2[1], omega**2 * np.linalg.norm(radial, axis=1), rtol=REL)
    off_axis = np.linalg.norm((gmap.points_body_m - ref)[:, 1:], axis=1)
    inside = off_axis <= 0.1 * (ref[2] - com[2])
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(gmap.asteroid_like(0.1)[1], inside)
    # The floor angle: atan of the lean across y against the pull along z.
    lean = np.degrees(np.arctan2(np.abs(radial[:, 1]), radial[:, 2]))
    np.testing.assert_allclose(gmap.floor_angle_deg[1], lean, rtol=1e-7, atol=1e-7)


def test_the_grid_fills_the_chamber_in_cells_of_the_spacing():
    chamber = Chamber(np.array([-0.045, -0.045, -0.05]), np.array([0.045, 0.045, 0.15]))
    points = chamber_grid(chamber, 0.01)
    assert points.shape == (9 * 9 * 20, 3)
    assert chamber.contains(points).all()
    np.testing.assert_allclose(points.mean(axis=0), chamber.centre_body_m, atol=1e-15)


@pytest.mark.parametrize("missing", ["particles_vel_rel_body_m_s"])
def test_the_grains_field_needs_their_recorded_velocities(missing):
    records = _records([0.0, 1.0, 2.0], np.tile([0.1, 0.0, 0.0], (3, 1)), np.zeros(3))
    records.update(particles_record_index=np.array([0, 2]), particles_body_m=np.zeros((2, 4, 3), np.float32),
                   particles_vel_rel_body_m_s=np.zeros((2, 4, 3), np.float32))
    t, g = from_records(records)
    assert t.tolist() == [0.0, 2.0] and g.total.shape == (2, 4, 3)
    del records[missing]
    with pytest.raises(KeyError):
        from_records(records)
