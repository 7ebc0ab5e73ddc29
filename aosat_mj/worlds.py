"""Fly many runs as one batch of worlds: each its own Simulator, their physics one MuJoCo call.

Every world is a ``Simulator`` built from its own scenario and seed, and takes the
steps ``Simulator.run`` takes (``start``, then ``advance`` and ``step_physics`` in
turn, then ``finish``); only MuJoCo's steps are taken for all the worlds together,
by ``aosat_mj.physics.batched.PhysicsBatch``, which is bit for bit what each world's
own ``mj_step`` would do. So a world flies the same run alone or among a thousand,
keeps its own mode, holds, fail-safes and stop condition, and stops costing once it
has ended; a world that fails (a non-finite state, a MuJoCo error or warning, a health
check) ends with its error in its summary, as a run does, and the others go on.

What a batch takes: rigid spacecraft (a loose bed, or a release event, flies alone
with ``Simulator.run``) whose models share one layout, as the runs of one sweep do.
``fly_worlds`` groups the rest by layout and flies the groups one after the other.
"""

from __future__ import annotations

from typing import Sequence

from aosat_mj.physics.batched import PhysicsBatch
from aosat_mj.physics.health import MujocoWarnings
from aosat_mj.physics.rigid import RigidPhysics
from aosat_mj.simulator import RunResult, Simulator


def batchable(sim: Simulator) -> bool:
    """Whether ``sim`` can fly as a world of a batch: rigid throughout (no grains, no release)."""
    return type(sim.physics) is RigidPhysics and sim._release_aosat is None


def layout(sim: Simulator) -> tuple[int, ...]:
    """What must agree for worlds to share a batch: the sizes of MjData's arrays."""
    m = sim.physics.model
    return (m.nq, m.nv, m.nu, m.na, m.nbody, m.njnt, m.ngeom, m.nsite, m.nsensordata, m.nuserdata)


def fly_worlds(sims: Sequence[Simulator], nthread: int = 1) -> list[RunResult]:
    """Fly each of ``sims`` (built, not flown) for its scenario's duration; their results in order.

    The batchable ones (``batchable``) fly as batches of worlds, one per layout; any other flies
    alone. ``nthread``: MuJoCo's threads for a batch (0: one per CPU).
    """
    results: list[RunResult | None] = [None] * len(sims)
    groups: dict[tuple[int, ...], list[int]] = {}
    for i, sim in enumerate(sims):
        if batchable(sim):
            groups.setdefault(layout(sim), []).append(i)
        else:
            results[i] = sim.run()
    for members in groups.values():
        for i, result in zip(members, _fly_batch([sims[i] for i in members], nthread)):
            results[i] = result
    return results


def _fly_batch(sims: list[Simulator], nthread: int) -> list[RunResult]:
    """Rigid worlds of one layout, stepped together until every one has ended."""
    for sim in sims:
        sim.start()
    batch = PhysicsBatch([sim.physics for sim in sims], nthread)
    for sim, world in zip(sims, batch.worlds):
        sim.physics = world
    active = list(range(len(sims)))
    with MujocoWarnings() as warnings:
        while active:
            active = [i for i in active if sims[i].advance()]
            raised = batch.step(active, warnings)
            for i in active:
                sims[i].step_physics(raised.get(i, []))
    return [sim.finish() for sim in sims]
