"""Setting MuJoCo's state: the scenario's initial attitude and rates, and the release of the regolith.

Frames: the MuJoCo world has ECI axes and its origin at the system centre of
mass, which is at rest there (the orbit is propagated analytically outside
MuJoCo). A free joint's velocity is the linear velocity of its body origin
in world axes, then the angular velocity in body axes.
"""

from __future__ import annotations

import mujoco
import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.physics.loose_ledger import LooseMass
from aosat_mj.physics.model import AosatModel, system_inertia_world
from aosat_mj.rotations import matrix_from_euler321, matrix_to_quat_wxyz
from controllers.smallmat import mat_mat3, mat_vec3, norm3, solve3


def free_joint_adr(model: mujoco.MjModel, body_id: int) -> tuple[int, int]:
    """(qpos address, dof address) of a body's free joint."""
    jnt = model.body_jntadr[body_id]
    return int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt])


def set_rigid_motion(model: mujoco.MjModel, data: mujoco.MjData, aosat: AosatModel,
                     rot_bi: np.ndarray, omega_body_rad_s: np.ndarray, wheel_speed_rad_s: float) -> None:
    """Put the bus at attitude ``rot_bi`` turning at ``omega_body_rad_s`` about the system
    centre of mass, which rests at the origin; loose particles move rigidly with it."""
    mujoco.mj_resetData(model, data)
    mujoco.mj_kinematics(model, data)  # reference pose: bus at the origin, unrotated
    com_ref = system_inertia_world(model, data)[1]
    bus_qadr, bus_dadr = free_joint_adr(model, aosat.bus_body_id)
    q_bi = matrix_to_quat_wxyz(rot_bi)
    data.qpos[bus_qadr:bus_qadr + 3] = -mat_vec3(rot_bi, com_ref)
    data.qpos[bus_qadr + 3:bus_qadr + 7] = q_bi
    omega_world = mat_vec3(rot_bi, omega_body_rad_s)
    data.qvel[bus_dadr:bus_dadr + 3] = np.cross(omega_world, data.qpos[bus_qadr:bus_qadr + 3])
    data.qvel[bus_dadr + 3:bus_dadr + 6] = omega_body_rad_s
    data.qvel[aosat.rotor_dof_id] = wheel_speed_rad_s
    for b in aosat.particle_body_ids:
        qadr, dadr = free_joint_adr(model, b)
        data.qpos[qadr:qadr + 3] = mat_vec3(rot_bi, model.body_pos[b] - com_ref)
        data.qpos[qadr + 3:qadr + 7] = q_bi
        data.qvel[dadr:dadr + 3] = np.cross(omega_world, data.qpos[qadr:qadr + 3])
        data.qvel[dadr + 3:dadr + 6] = omega_body_rad_s
    mujoco.mj_forward(model, data)


def initial_motion(initial, rot_oi: np.ndarray, omega_oi_eci_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The initial attitude R_BI (3, 3) and body rate omega_BI (3,) [rad/s, B] of the ``[initial]``
    section: ``euler321_bo_deg`` relative to the orbit frame (R_OI ``rot_oi`` at t = 0) and
    ``omega_body_rpm``, relative to ECI or, with ``rate_frame = "orbit"``, to O."""
    init = initial
    rot_bi = mat_mat3(rot_oi, matrix_from_euler321(*np.deg2rad(init.euler321_bo_deg)))
    omega_body = np.asarray(init.omega_body_rpm) * RAD_S_PER_RPM
    if init.rate_frame == "orbit":
        omega_body = omega_body + mat_vec3(rot_bi.T, omega_oi_eci_rad_s)
    return rot_bi, omega_body


def release(old_model: mujoco.MjModel, old_data: mujoco.MjData, old_aosat: AosatModel,
            inertia_body_kgm2: np.ndarray, rotor_axial_kgm2: float,
            model: mujoco.MjModel, data: mujoco.MjData, aosat: AosatModel, mass: LooseMass) -> float:
    """Turn the stowed block into the loose bed, moving with the bus as one rigid body.

    ``old_*`` is the rigid spacecraft (constant body-axes inertia
    ``inertia_body_kgm2`` about its centre of mass) and ``model``, ``data``,
    ``aosat`` the loose one, whose state is set here. The bus pose, its rate
    and the wheel carry over; the world origin moves to the new system centre
    of mass, which the particles (placed where the block was, in discrete
    spheres) shift slightly. The bus rate is then set so that the total angular
    momentum is exactly what it was: J_new omega + R J_a Omega x = H.
    Returns how much the bus rate changed [rad/s].
    """
    mujoco.mj_forward(old_model, old_data)
    rot = old_data.xmat[old_aosat.bus_body_id].reshape(3, 3).copy()
    x_bus = old_data.xpos[old_aosat.bus_body_id].copy()
    x_cm_old = system_inertia_world(old_model, old_data)[1]
    bus_qadr, bus_dadr = free_joint_adr(old_model, old_aosat.bus_body_id)
    omega_body = old_data.qvel[bus_dadr + 3:bus_dadr + 6].copy()
    spin = float(old_data.qvel[old_aosat.rotor_dof_id])
    rotor_angle = float(old_data.qpos[old_model.jnt_qposadr[old_model.joint("rw_hinge").id]])
    ja = rotor_axial_kgm2
    h_old = mat_vec3(rot, mat_vec3(inertia_body_kgm2, omega_body) + np.array([ja * spin, 0.0, 0.0]))
    q_bi = old_data.qpos[bus_qadr + 3:bus_qadr + 7].copy()

    m, d, a = model, data, aosat
    bus_qadr, bus_dadr = free_joint_adr(m, a.bus_body_id)
    d.time = old_data.time
    d.qpos[bus_qadr:bus_qadr + 3] = x_bus - x_cm_old
    d.qpos[bus_qadr + 3:bus_qadr + 7] = q_bi
    d.qpos[m.jnt_qposadr[m.joint("rw_hinge").id]] = rotor_angle
    for body in a.particle_body_ids:
        qadr, _ = free_joint_adr(m, body)
        d.qpos[qadr:qadr + 3] = d.qpos[bus_qadr:bus_qadr + 3] + mat_vec3(rot, m.body_pos[body])
        d.qpos[qadr + 3:qadr + 7] = q_bi
    mujoco.mj_kinematics(m, d)
    mass.update()
    shift = mass.x_cm_world_m
    for body in (a.bus_body_id, *a.particle_body_ids):
        qadr, _ = free_joint_adr(m, body)
        d.qpos[qadr:qadr + 3] -= shift
    mujoco.mj_kinematics(m, d)
    mass.update()
    x_cm, j_new = mass.x_cm_world_m, mass.inertia_world_kgm2()
    omega_world = solve3(j_new, h_old - mat_vec3(rot, (ja * spin, 0.0, 0.0)))
    omega_body_new = mat_vec3(rot.T, omega_world)
    for body in (a.bus_body_id, *a.particle_body_ids):
        qadr, dadr = free_joint_adr(m, body)
        d.qvel[dadr:dadr + 3] = np.cross(omega_world, d.qpos[qadr:qadr + 3] - x_cm)
        d.qvel[dadr + 3:dadr + 6] = omega_body_new
    d.qvel[a.rotor_dof_id] = spin
    mujoco.mj_forward(m, d)
    return norm3(omega_body_new - omega_body)
