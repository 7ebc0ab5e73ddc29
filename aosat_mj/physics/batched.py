"""Many rigid spacecraft stepped as one batch of worlds on MuJoCo's batch stepping.

``mujoco.batch.Batch`` steps many simulations on a thread pool, each bit for bit as
``mj_step`` on an MjData of its own would. A world here keeps its own MjModel (its
timestep, the coils' field in its gravity, its wheel's limits: ``Batch.set_models``)
and its ``RigidPhysics``, whose MjData is swapped for rows of the batch's live state
arrays (``WorldRows``). The world's code reads and writes those rows as it did its
MjData; what it no longer does itself is MuJoCo's steps and the kinematics after them,
which ``PhysicsBatch.step`` does for every world of the call at once.

A world whose MuJoCo call fails (``mujoco.batch.SimulationError``) keeps the state it
had, and its next ``step`` raises this project's ``SimulationError`` with MuJoCo's
message: the world's run ends, the others go on. A world's MuJoCo warnings are told
apart by its own warning counters.
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from aosat_mj.errors import SimulationError, one_line
from aosat_mj.physics.rigid import RigidPhysics

# The state a world brings into the batch and the inputs it holds there (MjData's names).
STATE_FIELDS = ("qpos", "qvel", "act", "time", "qacc_warmstart", "ctrl", "qfrc_applied", "xfrc_applied")
_OUTPUT_FIELDS = ("xmat", "xpos")  # the kinematics after each step (mjSTAGE_POS)
_POS = mujoco.mjtStage.mjSTAGE_POS


class WorldRows:
    """World ``i``'s rows of the batch's arrays, under MjData's names: a stand-in for its MjData.

    The state and input rows are live views (writing them writes the batch); ``xmat`` and
    ``xpos`` are the kinematics the batch computed after its last call (read-only).
    """

    def __init__(self, bound: dict[str, np.ndarray], i: int):
        for name, array in bound.items():
            setattr(self, name, array[i])


class BatchedRigidPhysics(RigidPhysics):
    """A ``RigidPhysics`` whose MuJoCo steps a ``PhysicsBatch`` takes (``PhysicsBatch.adopt``)."""

    def _kinematics(self) -> None:
        """Computed by the batch after its step."""

    def _mj_step(self, t_next_s: float) -> None:
        """Taken by the batch; its error for this world, if any, ends the run here."""
        error, self.batch_error = self.batch_error, None
        if error is not None:
            raise SimulationError(f"the simulation stopped by t = {t_next_s:.3f} s: MuJoCo {error}")


class PhysicsBatch:
    """The rigid worlds ``physics`` (``RigidPhysics``, state set, none yet stepped) as one batch.

    Parameters
    ----------
    physics
        One ``RigidPhysics`` per world; their models must give MjData one layout (compiled from
        one spacecraft, with any parameters). Each is replaced in ``worlds`` by its batched twin.
    nthread
        MuJoCo's threads for the batch (0: one per CPU).
    """

    def __init__(self, physics: list[RigidPhysics], nthread: int = 1):
        if not physics or any(type(p) is not RigidPhysics for p in physics):
            raise ValueError("a batch of worlds takes rigid physics objects (a loose bed flies alone)")
        self._models = [p.model for p in physics]
        self._batch = mujoco.batch.Batch(self._models[0], len(physics), nthread=nthread, persistent=True)
        self._batch.set_models(self._models)
        bound = {name: self._batch.bind(name) for name in STATE_FIELDS}
        for i, p in enumerate(physics):
            for name in STATE_FIELDS:
                bound[name][i] = getattr(p.data, name)
        self._batch.forward(stage=_POS)
        bound.update((name, self._batch.bind(name)) for name in _OUTPUT_FIELDS)
        self.worlds = [self.adopt(p, WorldRows(bound, i)) for i, p in enumerate(physics)]
        self._warnings = np.zeros(len(physics), dtype=np.int64)  # each world's MuJoCo warnings so far

    @staticmethod
    def adopt(physics: RigidPhysics, rows: WorldRows) -> BatchedRigidPhysics:
        """``physics``'s batched twin: the same model, ledger, coils and plan, on ``rows``."""
        twin = object.__new__(BatchedRigidPhysics)
        twin.__dict__.update(physics.__dict__)
        twin.data = rows
        twin.batch_error = None
        return twin

    def step(self, ids: list[int], warnings: list[str]) -> dict[int, list[str]]:
        """MuJoCo's steps of one control period for worlds ``ids``, each its own ``nstep`` at its own
        timestep, then their kinematics. Returns the MuJoCo warnings raised, by world.

        ``warnings``: the list ``MujocoWarnings`` fills; the messages of this call are taken from it
        and given to the worlds whose warning counters rose.
        """
        if not ids:
            return {}
        self._batch.set_models(self._models)  # the worlds' timesteps and coils may have changed
        by_nstep: dict[int, list[int]] = {}
        for i in ids:
            by_nstep.setdefault(self.worlds[i].nstep, []).append(i)
        before = len(warnings)
        for nstep, group in by_nstep.items():
            try:
                self._batch.step(group, nstep=nstep, stage=_POS)
            except mujoco.batch.SimulationError as exc:
                for i in exc.ids:
                    self.worlds[i].batch_error = one_line(self._batch.error(int(i)))
        raised = warnings[before:]
        del warnings[before:]
        return self._attribute(ids, raised) if raised else {}

    def _attribute(self, ids: list[int], messages: list[str]) -> dict[int, list[str]]:
        """The worlds among ``ids`` whose MuJoCo warning counters rose, with this call's messages."""
        out = {}
        for i in ids:
            count = int(sum(w.number for w in self._batch.get_data(i).warning))
            if count > self._warnings[i]:
                self._warnings[i] = count
                out[i] = messages
        return out
