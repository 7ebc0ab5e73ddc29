"""What the rigid and the loose spacecraft share: a copied model, its data, the coils, the bus."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from aosat_mj.physics.coils import MagnetorquerCoils
from aosat_mj.errors import SimulationError, one_line
from aosat_mj.physics.health import check_stable
from aosat_mj.physics.model import AosatModel
from aosat_mj.physics.options import set_physics_options
from aosat_mj.physics.state import free_joint_adr, set_rigid_motion
from controllers.base import ZERO3


@dataclass(frozen=True)
class PhysicsSettings:
    """What a physics object is built with: the ``[physics]`` and ``[contacts]`` sections, the
    wheel's torque limit [N m] and the control period [s]."""

    physics: object
    contacts: object
    wheel_max_torque_nm: float
    control_period_s: float


class WorldPhysics:
    """One spacecraft's MjModel (a copy of ``aosat.model``, so that options, limits and the
    coils' gravity compensation stay its own) and MjData, its coils and its bus's free joint.

    Subclasses add the mass state, the wrenches and the books of their kind.
    """

    def __init__(self, aosat: AosatModel, settings: PhysicsSettings):
        self.aosat = aosat
        self.settings = settings
        self.model = m = copy.copy(aosat.model)
        set_physics_options(m, settings.physics, settings.contacts, aosat.n_particles)
        self.data = mujoco.MjData(m)
        m.actuator_ctrlrange[aosat.wheel_actuator_id] = (-settings.wheel_max_torque_nm, settings.wheel_max_torque_nm)
        self.coils = MagnetorquerCoils(m, aosat.bus_body_id)
        self._coils_on = False
        self._bus_qadr, self._bus_dadr = free_joint_adr(m, aosat.bus_body_id)

    # ------------------------------------------------------------ state

    def set_motion(self, rot_bi: np.ndarray, omega_body_rad_s: np.ndarray, wheel_speed_rad_s: float) -> None:
        """The bus at attitude R_BI turning at omega [rad/s, B] about the system centre of mass
        at rest at the origin, the wheel at its speed [rad/s] (``aosat_mj.physics.state``)."""
        set_rigid_motion(self.model, self.data, self.aosat, rot_bi, omega_body_rad_s, wheel_speed_rad_s)

    def bus_state(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """After the kinematics at the current state: R_BI (3, 3) (a view, valid until the next
        step), omega_BI [rad/s, B] (3,), the wheel's speed relative to the bus [rad/s] and q_BI
        (scalar first, (4,), a view)."""
        d, a = self.data, self.aosat
        self._kinematics()
        rot_bi = d.xmat[a.bus_body_id].reshape(3, 3)
        omega_body = d.qvel[self._bus_dadr + 3:self._bus_dadr + 6].copy()
        wheel_speed = float(d.qvel[a.rotor_dof_id])
        return rot_bi, omega_body, wheel_speed, d.qpos[self._bus_qadr + 3:self._bus_qadr + 7]

    # ------------------------------------------------------------ commands and steps

    def hold(self, dipole_body_am2: np.ndarray, b_eci_t: np.ndarray, motor_nm: float, friction_nm: float) -> None:
        """Hold over the next control period: the coils' dipole [A m^2, B] in the field [T, ECI],
        the wheel motor's torque and the bearing's friction [N m]."""
        if dipole_body_am2 is not ZERO3 or self._coils_on:  # a zero dipole held: nothing to set
            self.coils.set(dipole_body_am2, b_eci_t)
            self._coils_on = dipole_body_am2 is not ZERO3
        d, a = self.data, self.aosat
        d.ctrl[a.wheel_actuator_id] = motor_nm
        d.qfrc_applied[a.rotor_dof_id] = friction_nm

    def step(self, t_next_s: float, warnings: list[str]) -> None:
        """MuJoCo's ``nstep`` steps of one control period (the subclass's, as planned), to
        ``t_next_s`` [s], then the health checks: an engine error, a warning or a non-finite state
        ends the run."""
        self._mj_step(t_next_s)
        check_stable(self.data, t_next_s, warnings)

    def _kinematics(self) -> None:
        """The bodies' poses at the current state (a batch of worlds has computed them)."""
        mujoco.mj_kinematics(self.model, self.data)

    def _mj_step(self, t_next_s: float) -> None:
        """MuJoCo's steps of the period (a batch of worlds has taken them, for all its worlds)."""
        try:
            mujoco.mj_step(self.model, self.data, self.nstep)
        except (ValueError, mujoco.FatalError) as exc:  # an engine error (its arena full): the run stops
            raise SimulationError(f"the simulation stopped by t = {t_next_s:.3f} s: MuJoCo {one_line(exc)}") from None
