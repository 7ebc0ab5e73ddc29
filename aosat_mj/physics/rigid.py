"""The spacecraft as one rigid body with a wheel: the payload stowed or lumped."""

from __future__ import annotations

import math

import numpy as np

from aosat_mj.truth import disturbances
from aosat_mj.physics.ledger import RigidLedger
from aosat_mj.physics.model import AosatModel
from aosat_mj.physics.base import PhysicsSettings, WorldPhysics
from aosat_mj.physics.loose import LoosePhysics
from aosat_mj.physics.state import release
from controllers.base import ZERO3
from controllers.smallmat import mat_vec3


def build_physics(aosat: AosatModel, settings: PhysicsSettings, ledger: RigidLedger):
    """The physics object for ``aosat``: loose where it has grains, else rigid.

    ``ledger`` holds the rigid spacecraft's mass properties (its stowed configuration's,
    for a loose one), which the rigid physics flies on.
    """
    if aosat.n_particles:
        return LoosePhysics(aosat, settings)
    return RigidPhysics(aosat, settings, ledger)


class RigidPhysics(WorldPhysics):
    """A rigid spacecraft: constant body-axes mass properties (``ledger``), the gravity gradient
    of its whole inertia, and steps that may adapt to the rate (``physics.adaptive_step``).

    Parameters
    ----------
    aosat
        A model without loose grains.
    settings
        What it is flown with (``PhysicsSettings``).
    ledger
        Its mass properties (``aosat_mj.physics.ledger.RigidLedger``).
    """

    ledger_check = None  # no ledger to check against MuJoCo's subtree quantities

    def __init__(self, aosat: AosatModel, settings: PhysicsSettings, ledger: RigidLedger):
        super().__init__(aosat, settings)
        self.ledger = ledger
        phys = settings.physics
        self._adaptive = phys.adaptive_step
        self.nstep = phys.steps_per_control  # MuJoCo steps in the next control period
        self._max_rotation = phys.adaptive_reference_rate_rad_s * phys.timestep_s  # [rad] per step
        self._max_steps = 100 * phys.steps_per_control  # a guard against a runaway rate, far above any real one

    def begin_step(self):
        """The bus's state (``bus_state``) and the centre of mass [m, B]."""
        rot_bi, omega_body, wheel_speed, q_bi = self.bus_state()
        return rot_bi, self.ledger.com_body_m, omega_body, wheel_speed, q_bi

    def gravity_gradient_nm(self, r_eci_m: np.ndarray, rot_ib: np.ndarray, enabled: bool) -> np.ndarray:
        """The gravity-gradient torque about the centre of mass [N m, B] at position r [m, ECI].

        Per-body wrenches would sum exactly to the rigid-body torque, and nothing else moves:
        it is applied with the couples (``apply_external``).
        """
        if not enabled:
            return ZERO3
        return disturbances.gravity_gradient_torque_rigid_nm(mat_vec3(rot_ib, r_eci_m), self.ledger.inertia_body_kgm2)

    def apply_external(self, rot_bi: np.ndarray, couple_body_nm: np.ndarray, total_body_nm: np.ndarray) -> None:
        """Hold the external torque over the period: ``total_body_nm`` (the couples and the
        gravity gradient) [N m, B] on the bus."""
        self.data.xfrc_applied[self.aosat.bus_body_id, 3:] = mat_vec3(rot_bi, total_body_nm)

    def plan_steps(self, rate_rad_s: float) -> int:
        """The MuJoCo steps of the next control period: the fewest equal steps that turn the body
        by at most theta_max at ``rate_rad_s`` (the fastest rotation in play) with adaptive steps,
        theta_max = reference rate x ``physics.timestep_s`` (0.065 rad by default, about the
        converged 35 rpm x 0.01 s), never longer than the control period; else the fixed count.
        The timestep set here is the one MuJoCo uses for the next ``step``."""
        if not self._adaptive:
            return self.nstep
        period = self.settings.control_period_s
        nstep = min(self._max_steps, max(1, math.ceil(rate_rad_s * period / self._max_rotation)))
        if nstep != self.nstep:
            self.model.opt.timestep = period / nstep
            self.nstep = nstep
        return nstep

    def after_control(self, rotor_torque_nm: float, tau_ext_world_nm: np.ndarray) -> None:
        """Nothing to remember: a rigid run's ledger is computed after it."""

    def keep(self, rec: dict, i: int) -> None:
        """Nothing to keep: a rigid run's ledger is computed after it (``RigidLedger.records``)."""

    def sample_particles(self, particles, i_rec: int, last: bool) -> None:
        """No grains to sample."""

    def books(self, rot_bi: np.ndarray, omega_body_rad_s: np.ndarray, wheel_speed_rad_s: float):
        """(h [N m s, ECI], the sum of the parts' |h| [N m s], None, None): nothing dissipates."""
        h, parts = self.ledger.momentum_eci_nms(rot_bi, omega_body_rad_s, wheel_speed_rad_s)
        return h, parts, None, None

    def finish(self, rec: dict) -> None:
        """Nothing pending."""

    def release(self, loose: AosatModel, dipole_body_am2: np.ndarray, b_eci_t: np.ndarray):
        """The loose spacecraft ``loose`` (its bed where the stowed block was), moving as this one
        does with the angular momentum kept exactly (``aosat_mj.physics.state.release``), its coils
        holding the dipole [A m^2, B] in the field [T, ECI] held now.

        Returns (the ``LoosePhysics``, how much the bus rate changed [rad/s]).
        """
        new = LoosePhysics(loose, self.settings)
        change = release(self.model, self.data, self.aosat, self.ledger.inertia_body_kgm2,
                         self.ledger.rotor_axial_kgm2, new.model, new.data, new.aosat, new.mass)
        new.coils.set(dipole_body_am2, b_eci_t)
        new._coils_on = dipole_body_am2 is not ZERO3
        return new, change
