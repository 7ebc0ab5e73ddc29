"""Grains alone, in small MuJoCo models: the bed checked against closed forms and calibrated.

- ``incline``: one grain of the bed resting on a plane tilted by theta, under a
  uniform gravity (by default the centrifugal gravity at the chamber's far wall
  at 1 rpm): the single-grain closed forms of rolling and sliding.
- ``SpinningChamber``: the payload chamber's six walls alone, spinning about an
  axis parallel to body x through the spacecraft's centre of mass, with the
  bed inside: the rotating frame the bed flies in, without the spacecraft.
  A second, slow rotation of the chamber about a parallel axis through the
  bed tilts it against its gravity (the repose test, ``aosat_mj.apps.repose``).

Both take the grains, their contacts and MuJoCo's contact options from the
same ``LooseRegolith`` and ``[contacts]`` section the flight model does. The
driven rotations are hinges of the spacecraft's inertia about x held at their
rates by stiff velocity servos (gain 100 N m s): the grains' contact torques,
below 1e-4 N m, leave the rates within 1e-6 rad/s, and MuJoCo knows the walls'
velocity at every contact. (A huge armature instead would hold the rates too,
but an inertia 1e6 times a grain's spoils the constraint solver's accuracy at
the grains' contacts: they chatter off the floor.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from aosat_mj.physics.bed import PARTICLE_CONTACT_BITS, LooseRegolith, is_chamber_wall, pack_particles_body_m, particle_radii_m
from aosat_mj.physics.bed_spec import add_particles, set_wall_friction
from aosat_mj.config import ContactsSection
from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.physics.model import AosatModel, StowedRegolith, build_model, chamber_from_spec, load_spec, mass_properties
from aosat_mj.physics import set_contact_options
from aosat_mj.physics.state import free_joint_adr

DRIVE_ARMATURE_KGM2 = 0.035  # [kg m^2] about AOSAT-1's J_xx
DRIVE_GAIN_NMS = 100.0  # [N m s] velocity servo holding each driven rate


def spin_axis_body_m(stowed: AosatModel | None = None) -> np.ndarray:
    """Where the spin axis crosses the bus's y-z plane [m, B]: the centre of mass with the
    regolith stowed at the chamber's far end (``stowed``, built if not given), as the bed
    sits when it spins."""
    stowed = build_model(StowedRegolith()) if stowed is None else stowed
    return mass_properties(stowed).com_body_m * np.array([0.0, 1.0, 1.0])


def bed_gravity_m_s2(spin_rpm: float = 1.0, bed: LooseRegolith = LooseRegolith()) -> float:
    """Centrifugal gravity omega^2 rho [m/s^2] at the centre of a mean grain on the far wall."""
    chamber = chamber_from_spec(load_spec())
    r_mean = float(np.mean(particle_radii_m(bed)))
    rho = chamber.max_body_m[2] - r_mean - spin_axis_body_m()[2]
    return (spin_rpm * RAD_S_PER_RPM) ** 2 * rho


# ---------------------------------------------------------------- one grain on a slope


def incline(bed: LooseRegolith, slope_deg: float, gravity_m_s2: float,
            contacts: ContactsSection = ContactsSection()) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A grain of the bed's mean radius and density resting on a plane tilted by ``slope_deg``.

    The plane is the x-y plane; gravity has the components g (sin theta, 0,
    -cos theta), so "down the slope" is +x. The plane's friction is the walls'
    (``bed.wall_friction``), so a contact takes max(friction, wall_friction) as
    in the chamber. The grain starts at rest, touching the plane.
    """
    r = float(np.mean(particle_radii_m(bed)))
    mass = 4.0 / 3.0 * math.pi * r**3 * bed.grain_density_kg_m3
    spec = mujoco.MjSpec()
    theta = math.radians(slope_deg)
    spec.option.gravity = [gravity_m_s2 * math.sin(theta), 0.0, -gravity_m_s2 * math.cos(theta)]
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1], contype=0,
                            conaffinity=PARTICLE_CONTACT_BITS, solref=[bed.solref_timeconst_s, bed.dampratio])
    add_particles(spec, bed, np.array([r]), np.array([[0.0, 0.0, r]]))
    spec.body("particle_0000").gravcomp = 0.0  # this model's gravity is the grain's weight
    set_wall_friction(spec, bed)
    spec.geom("particle_0000").mass = mass
    model = spec.compile()
    set_contact_options(model, contacts)
    return model, mujoco.MjData(model)


@dataclass(frozen=True)
class InclineMotion:
    """How a grain moved down a slope: fitted over the timed interval."""

    acceleration_m_s2: float  # along the slope, + down, from a quadratic fit of the distance
    distance_m: float  # travelled down the slope in the timed interval
    slip_speed_m_s: float  # at the end: the contact point's speed, v - omega r (0: rolling)


def incline_motion(model: mujoco.MjModel, data: mujoco.MjData, settle_s: float = 2.0,
                   duration_s: float = 20.0) -> InclineMotion:
    """Let the grain settle onto the plane, then time its motion down the slope."""
    dt = model.opt.timestep
    mujoco.mj_step(model, data, round(settle_s / dt))
    x0 = float(data.qpos[0])
    n = round(duration_s / dt)
    x = np.empty(n)
    for k in range(n):
        mujoco.mj_step(model, data)
        x[k] = data.qpos[0] - x0
    t = dt * np.arange(1, n + 1)
    r = float(model.geom_size[-1, 0])
    return InclineMotion(acceleration_m_s2=2.0 * float(np.polyfit(t, x, 2)[0]), distance_m=float(x[-1]),
                         slip_speed_m_s=float(data.qvel[0] - data.qvel[4] * r))


# ---------------------------------------------------------------- the spinning chamber


def _add_walls(body: mujoco.MjsBody, source: mujoco.MjModel, pivot_body_m: np.ndarray, bed: LooseRegolith) -> None:
    """The flight model's six chamber walls (the geoms grains collide with) on ``body``,
    placed about ``pivot_body_m`` [m, B], with the grains' contact softness."""
    walls = 0
    for g in range(source.ngeom):
        if is_chamber_wall(source.geom_contype[g], source.geom_conaffinity[g]):
            # Bodies of the stowed model are unrotated: a geom's place in B is its body's plus its own.
            centre = source.body_pos[source.geom_bodyid[g]] + source.geom_pos[g]
            body.add_geom(name=source.geom(g).name, type=mujoco.mjtGeom.mjGEOM_BOX, size=source.geom_size[g],
                          pos=centre - pivot_body_m, mass=0.1, contype=0, conaffinity=PARTICLE_CONTACT_BITS,
                          solref=[bed.solref_timeconst_s, bed.dampratio])
            walls += 1
    if walls != 6:
        raise ValueError(f"the chamber has {walls} walls in the model, expected 6")


class SpinningChamber:
    """The chamber's walls spinning about the x axis at ``spin_rpm``, with the bed inside.

    World frame: origin on the spin axis, axes those of the bus at t = 0. The
    walls hang from body ``spin`` (a hinge about world x through the origin, at
    ``spin_rpm``) through body ``chamber``, a hinge about x through
    ``tilt_axis_body_m`` turning at ``tilt_rate_deg_s`` relative to ``spin``.
    The grains are packed as the flight model packs them, and start at rest in the
    spinning frame (moving with the walls). ``grain_positions_spin_m()`` gives them
    in the frame of body ``spin``, whose centrifugal gravity at a point is
    omega^2 (0, y, z).
    """

    def __init__(self, bed: LooseRegolith, spin_rpm: float = 1.0, tilt_rate_deg_s: float = 0.0,
                 tilt_axis_body_m=(0.0, 0.0, 0.15), contacts: ContactsSection = ContactsSection()):
        self.bed = bed
        self.omega_rad_s, self.tilt_rate_rad_s = spin_rpm * RAD_S_PER_RPM, math.radians(tilt_rate_deg_s)
        source = build_model(StowedRegolith())
        self.chamber_body_m = chamber = source.chamber  # the inner box, in B
        self.axis_body_m = axis = spin_axis_body_m(source)
        pivot = np.asarray(tilt_axis_body_m, float) * np.array([0.0, 1.0, 1.0])
        self._box_local_m = (chamber.min_body_m - pivot, chamber.max_body_m - pivot)  # in body "chamber"
        spec = mujoco.MjSpec()
        spec.option.gravity = [0.0, 0.0, 0.0]
        spin = spec.worldbody.add_body(name="spin")
        spin.add_joint(name="spin", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0], armature=DRIVE_ARMATURE_KGM2)
        spin.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0], mass=1.0, contype=0, conaffinity=0)
        walls = spin.add_body(name="chamber", pos=pivot - axis)
        walls.add_joint(name="tilt", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0], armature=DRIVE_ARMATURE_KGM2)
        _add_walls(walls, source.model, pivot, bed)
        self.radii_m = particle_radii_m(bed)
        add_particles(spec, bed, self.radii_m, pack_particles_body_m(self.radii_m, chamber, bed.fill, bed.seed) - axis)
        set_wall_friction(spec, bed)
        for joint in ("spin", "tilt"):
            spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT).set_to_velocity(
                kv=DRIVE_GAIN_NMS)
        self.model = spec.compile()
        set_contact_options(self.model, contacts)
        self.data = mujoco.MjData(self.model)
        self.particle_body_ids = np.array([self.model.body(f"particle_{i:04d}").id for i in range(bed.count)])
        self._start_co_rotating()

    def _start_co_rotating(self) -> None:
        """The drives at their rates and every grain moving with the walls."""
        m, d = self.model, self.data
        for joint, rate in (("spin", self.omega_rad_s), ("tilt", self.tilt_rate_rad_s)):
            d.ctrl[m.actuator(joint).id] = d.qvel[m.joint(joint).dofadr[0]] = rate
        mujoco.mj_kinematics(m, d)
        omega = np.array([self.omega_rad_s, 0.0, 0.0])
        for body in self.particle_body_ids:
            _, dof = free_joint_adr(m, body)
            d.qvel[dof:dof + 3] = np.cross(omega, d.xpos[body])
            d.qvel[dof + 3:dof + 6] = omega

    def set_grain(self, i: int, position_spin_m, velocity_spin_m_s=(0.0, 0.0, 0.0)) -> None:
        """Put grain ``i`` at a point of the spinning frame [m], moving relative to it [m/s],
        not turning relative to it."""
        rot = self.data.xmat[self.model.body("spin").id].reshape(3, 3)
        w = self.data.qvel[self.model.joint("spin").dofadr[0]]
        omega = np.array([w, 0.0, 0.0])
        p = rot @ np.asarray(position_spin_m, float)
        qadr, dof = free_joint_adr(self.model, self.particle_body_ids[i])
        self.data.qpos[qadr:qadr + 3] = p
        self.data.qpos[qadr + 3:qadr + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[dof:dof + 3] = np.cross(omega, p) + rot @ np.asarray(velocity_spin_m_s, float)
        self.data.qvel[dof + 3:dof + 6] = omega  # body axes = world axes: the grain is unrotated
        mujoco.mj_kinematics(self.model, self.data)

    def set_tilt_rate(self, rate_deg_s: float) -> None:
        """Turn the chamber about its tilt axis at ``rate_deg_s`` [deg/s] from now on."""
        self.tilt_rate_rad_s = math.radians(rate_deg_s)
        self.data.ctrl[self.model.actuator("tilt").id] = self.tilt_rate_rad_s
        self.data.qvel[self.model.joint("tilt").dofadr[0]] = self.tilt_rate_rad_s

    def wall_distance_m(self, phi_rad: np.ndarray) -> np.ndarray:
        """How far from the spin axis a ray at angle ``phi_rad`` about x (from +z towards +y,
        spinning frame) meets the chamber's inner wall [m], as the chamber is tilted now."""
        d, m = self.data, self.model
        rot_spin = d.xmat[m.body("spin").id].reshape(3, 3)
        body = m.body("chamber").id
        rot, origin = d.xmat[body].reshape(3, 3), d.xpos[body]
        phi = np.asarray(phi_rad, float)
        u_world = np.stack([np.zeros_like(phi), np.sin(phi), np.cos(phi)], axis=-1) @ rot_spin.T
        start, direction = (-origin) @ rot, u_world @ rot  # the ray in the chamber body's axes
        low, high = self._box_local_m
        with np.errstate(divide="ignore", invalid="ignore"):
            exits = np.where(direction > 0, (high - start) / direction, (low - start) / direction)
        return np.min(np.where(np.abs(direction) > 1e-12, exits, np.inf), axis=-1)

    @property
    def tilt_rad(self) -> float:
        """The chamber's tilt about x relative to the spinning frame [rad]."""
        return float(self.data.qpos[self.model.joint("tilt").qposadr[0]])

    def step(self, duration_s: float) -> None:
        mujoco.mj_step(self.model, self.data, max(1, round(duration_s / self.model.opt.timestep)))

    def grain_positions_spin_m(self) -> np.ndarray:
        """Grain centres in the spinning frame [m], shape (N, 3), origin on the spin axis."""
        spin = self.model.body("spin").id
        rot = self.data.xmat[spin].reshape(3, 3)
        return self.data.xpos[self.particle_body_ids] @ rot

    def grain_velocities_spin_m_s(self) -> np.ndarray:
        """Grain velocities relative to the spinning frame, in its axes [m/s], shape (N, 3)."""
        p_world = self.data.xpos[self.particle_body_ids]
        dofs = self.model.jnt_dofadr[self.model.body_jntadr[self.particle_body_ids]]
        v_world = self.data.qvel[dofs[:, None] + np.arange(3)]
        w = self.data.qvel[self.model.joint("spin").dofadr[0]]
        v_rel = v_world - np.cross(np.array([w, 0.0, 0.0]), p_world)
        return v_rel @ self.data.xmat[self.model.body("spin").id].reshape(3, 3)
