"""MuJoCo's options for a flown model: integrator, step and constraint solver."""

from __future__ import annotations

import mujoco

_INTEGRATORS = {
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
_SOLVERS = {"Newton": mujoco.mjtSolver.mjSOL_NEWTON, "CG": mujoco.mjtSolver.mjSOL_CG,
            "PGS": mujoco.mjtSolver.mjSOL_PGS}
_CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


def set_physics_options(model: mujoco.MjModel, physics, contacts, n_particles: int) -> None:
    """Integrator, step and solver of the flown model: ``physics`` (a ``[physics]`` section), or
    ``contacts`` (``[contacts]``) for a loose bed.

    NaN must stop the run, not silently reset it; nothing collides in a rigid model.
    """
    model.opt.timestep = physics.timestep_s
    model.opt.integrator = _INTEGRATORS[physics.integrator]
    flags = mujoco.mjtDisableBit
    model.opt.disableflags |= flags.mjDSBL_AUTORESET
    if n_particles == 0:
        model.opt.disableflags |= flags.mjDSBL_CONTACT | flags.mjDSBL_CONSTRAINT
        return
    set_contact_options(model, contacts)


def set_contact_options(model: mujoco.MjModel, contacts) -> None:
    """Step, integrator and constraint solver of ``contacts`` (a ``[contacts]`` section)."""
    c = contacts
    model.opt.timestep = c.timestep_s
    model.opt.integrator = _INTEGRATORS[c.integrator]
    model.opt.solver = _SOLVERS[c.solver]
    model.opt.cone = _CONES[c.cone]
    model.opt.iterations = c.iterations
    model.opt.tolerance = c.tolerance
