"""The spacecraft with its bed of grains loose in the payload chamber."""

from __future__ import annotations

import numpy as np

from aosat_mj.physics.health import check_contained
from aosat_mj.physics.loose_ledger import LooseLedger
from aosat_mj.physics.model import AosatModel
from aosat_mj.physics.base import PhysicsSettings, WorldPhysics
from aosat_mj.rotations import cross_rows
from controllers.base import ZERO3
from controllers.smallmat import mat_vec3, matmul


class LoosePhysics(WorldPhysics):
    """A loose bed: a mass state that changes every step (``LooseMass``), each grain's own
    gravity-gradient wrench, contacts on their fixed step, the containment check, and the
    ledger of momentum and of the energy the bed dissipates (``LooseLedger``).

    Parameters
    ----------
    aosat
        A model with loose grains.
    settings
        What it is flown with (``PhysicsSettings``); the step is ``contacts.timestep_s``.
    """

    def __init__(self, aosat: AosatModel, settings: PhysicsSettings):
        super().__init__(aosat, settings)
        self.ledger = LooseLedger(self.model, aosat, self.data, settings.control_period_s)
        self.mass = self.ledger.mass
        self.nstep = round(settings.control_period_s / settings.contacts.timestep_s)
        self._omega_world = self._rotor_angle = self._wheel_speed = None  # this step's, for the ledger

    @property
    def ledger_check(self) -> dict:
        """The ledger's largest differences from MuJoCo's subtree quantities (``LooseLedger.check``)."""
        return self.ledger.check

    def begin_step(self):
        """The bus's state (``bus_state``) and the centre of mass [m, B] where the grains are now;
        the last period's work is priced into the ledger."""
        rot_bi, omega_body, wheel_speed, q_bi = self.bus_state()
        self.mass.update()
        self._omega_world = mat_vec3(rot_bi, omega_body)
        self._wheel_speed = wheel_speed
        self._rotor_angle = self.ledger.price_work(self._omega_world, wheel_speed)
        return rot_bi, self.mass.com_body_m, omega_body, wheel_speed, q_bi

    def gravity_gradient_nm(self, r_eci_m: np.ndarray, rot_ib: np.ndarray, enabled: bool) -> np.ndarray:
        """The gravity-gradient torque on the whole about its centre of mass [N m, B]; each grain's
        tidal force and the rigid tree's wrench set in ``xfrc_applied`` (``LooseMass.gravity_gradient``)."""
        xfrc = self.data.xfrc_applied
        if not enabled:
            xfrc[self.aosat.bus_body_id] = 0.0
            return ZERO3
        return self.mass.gravity_gradient(r_eci_m, xfrc)

    def apply_external(self, rot_bi: np.ndarray, couple_body_nm: np.ndarray, total_body_nm: np.ndarray) -> None:
        """Add the couples [N m, B] to the bus's wrench (the gravity gradient's is set already)."""
        self.data.xfrc_applied[self.aosat.bus_body_id, 3:] += mat_vec3(rot_bi, couple_body_nm)

    def plan_steps(self, rate_rad_s: float) -> int:
        """The MuJoCo steps of the next control period: contacts need their fixed step."""
        return self.nstep

    def after_control(self, rotor_torque_nm: float, tau_ext_world_nm: np.ndarray) -> None:
        """Remember what the period holds (the rotor's torque, the external torque [N m, ECI]) to
        price its work at the next step."""
        self.ledger.hold(rotor_torque_nm, self._rotor_angle, self._wheel_speed, tau_ext_world_nm,
                         self._omega_world)

    def keep(self, rec: dict, i: int) -> None:
        """Keep record row ``i``'s state for the ledger's columns (``LooseLedger.keep``)."""
        self.ledger.keep(rec, i)

    def finish(self, rec: dict) -> None:
        """Write the ledger's pending rows."""
        self.ledger.flush(rec)

    def books(self, rot_bi: np.ndarray, omega_body_rad_s: np.ndarray, wheel_speed_rad_s: float):
        """(h [N m s, ECI], the sum of the parts' |h| [N m s], the energy the bed has dissipated
        [J] (None before the first loose step), the kinetic energy [J]), now."""
        return self.ledger.books()

    def step(self, t_next_s: float, warnings: list[str]) -> None:
        """MuJoCo's steps and their health checks; no grain may leave the chamber."""
        super().step(t_next_s, warnings)
        check_contained(self.grain_positions_body_m(), self.aosat, t_next_s)

    # ------------------------------------------------------------ grains

    def _grains_from_bus_world(self) -> np.ndarray:
        d, a = self.data, self.aosat
        return d.xpos[a.particle_body_ids] - d.xpos[a.bus_body_id]

    def grain_positions_body_m(self) -> np.ndarray:
        """Grain centres from the bus origin [m, B] (P, 3), at the current kinematics."""
        rot = self.data.xmat[self.aosat.bus_body_id].reshape(3, 3)
        return matmul(self._grains_from_bus_world(), rot)

    def particles_body_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grain centres from the bus origin [m, B] (P, 3), their velocity relative to the bus
        [m/s, B] (P, 3) and its magnitude [m/s] (P,), at the current kinematics."""
        m, d, a = self.model, self.data, self.aosat
        rot = d.xmat[a.bus_body_id].reshape(3, 3)
        rel = self._grains_from_bus_world()
        dadr = self._bus_dadr
        omega_world = mat_vec3(rot, d.qvel[dadr + 3:dadr + 6])
        v_bus = d.qvel[dadr:dadr + 3]
        dofs = m.jnt_dofadr[m.body_jntadr[a.particle_body_ids]][:, None] + np.arange(3)
        v = d.qvel[dofs]  # free joints: linear velocity of each centre, world axes
        v_rel = v - v_bus - cross_rows(np.broadcast_to(omega_world, rel.shape), rel)
        return matmul(rel, rot), matmul(v_rel, rot), np.linalg.norm(v_rel, axis=1)

    def sample_particles(self, particles, i_rec: int, last: bool) -> None:
        """Add the grains' state to ``particles`` (``records.ParticleSamples``) where it is due."""
        if particles.due(i_rec, last):
            particles.add(i_rec, *self.particles_body_state())
