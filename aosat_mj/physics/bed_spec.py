"""The loose bed in an MjSpec: its grains as free spheres, and the chamber walls' friction."""

from __future__ import annotations

import mujoco
import numpy as np

from aosat_mj.physics.bed import PARTICLE_CONTACT_BITS, LooseRegolith, is_chamber_wall, particle_masses_kg

# MuJoCo's arena (contacts, constraint rows, the collision pairs) for a loose bed. Its own
# default reserves 14 GB for 3000 grains, and cannot at 10,000. Measured in a 4 rpm tumble
# (maxuse_arena): 1.2 MB at 300 grains, 36 MB at 3000, 400 MB at 10,000, growing as the
# square of the count; this gives it twice that. A run that outgrows it stops on MuJoCo's warning.
ARENA_BASE_BYTES = 64 * 2**20
ARENA_PER_GRAIN_BYTES = 64 * 2**10
ARENA_PER_GRAIN_PAIR_BYTES = 8


def add_particles(spec: mujoco.MjSpec, bed: LooseRegolith, radii: np.ndarray,
                   centres_body_m: np.ndarray) -> None:
    """Add the grains to ``spec``'s world: one free sphere per radius [m] at each centre [m, B]."""
    masses = particle_masses_kg(radii, bed.mass_kg)
    n = len(radii)
    spec.memory = ARENA_BASE_BYTES + ARENA_PER_GRAIN_BYTES * n + ARENA_PER_GRAIN_PAIR_BYTES * n * n
    for i, (r, m, c) in enumerate(zip(radii, masses, centres_body_m)):
        # gravcomp 1: no weight in the magnetorquers' carrier field (models/aosat1.xml).
        body = spec.worldbody.add_body(name=f"particle_{i:04d}", pos=c, gravcomp=1.0)
        body.add_freejoint(name=f"particle_{i:04d}")
        body.add_geom(
            name=f"particle_{i:04d}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[r, 0, 0],
            mass=m,
            contype=PARTICLE_CONTACT_BITS,
            conaffinity=PARTICLE_CONTACT_BITS,
            condim=bed.condim,
            friction=bed.grain_friction(r),
            solref=[bed.solref_timeconst_s, bed.dampratio],
            rgba=[0.55, 0.42, 0.3, 1],
        )


def set_wall_friction(spec: mujoco.MjSpec, bed: LooseRegolith) -> None:
    """The chamber walls' friction (the geoms the grains collide with, conaffinity 2).

    MuJoCo takes the larger coefficient of two touching geoms, so walls at zero
    leave the grain's own coefficients to the contact.
    """
    for geom in spec.geoms:
        if is_chamber_wall(geom.contype, geom.conaffinity):
            geom.friction = [bed.wall_friction, 0.0, 0.0]  # torsion and rolling: the grain's
