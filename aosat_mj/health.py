"""Numerical health of a run: a state gone unstable, or a grain out of its chamber, ends it with the time."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from aosat_mj.errors import SimulationError
from aosat_mj.model import AosatModel

# Soft contacts let a sphere sink into a wall a little (below 1 % of a radius at the
# default contact settings); past 10 % of its radius outside the inner volume a
# particle is taken to have left the chamber.
CONTAINMENT_TOLERANCE = 0.1


def check_stable(data: mujoco.MjData, t_s: float, warnings: list[str]) -> None:
    """Any MuJoCo warning or a non-finite state ends the run."""
    # A sum is NaN or infinite if any term is (and finite sums of finite states stay finite).
    if warnings or not math.isfinite(float(data.qvel.sum()) + float(data.qpos.sum())):
        reason = warnings[0] if warnings else "non-finite state"
        raise SimulationError(f"the simulation went unstable by t = {t_s:.3f} s: {reason}")


def check_contained(data: mujoco.MjData, aosat: AosatModel, t_s: float) -> None:
    """No particle may leave the chamber: an error naming the particle and the time."""
    rot = data.xmat[aosat.bus_body_id].reshape(3, 3)
    p_body = (data.xpos[aosat.particle_body_ids] - data.xpos[aosat.bus_body_id]) @ rot
    inside = aosat.chamber.contains(p_body, (1 - CONTAINMENT_TOLERANCE) * aosat.particle_radii_m)
    if not inside.all():
        j = int(np.flatnonzero(~inside)[0])
        raise SimulationError(f"particle {j} left the payload chamber by t = {t_s:.3f} s, at "
                              f"{np.round(p_body[j] * 100, 2).tolist()} cm in body axes")


class MujocoWarnings:
    """While active, MuJoCo's warnings are collected (for the run's error), not printed."""

    def __init__(self):
        self.messages: list[str] = []
        self._previous = None

    def __enter__(self) -> list[str]:
        self._previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda text: self.messages.append(" ".join(str(text).split())))
        return self.messages

    def __exit__(self, *exc) -> None:
        mujoco.set_mju_user_warning(self._previous)
