"""Numerical health of a run: a state gone unstable, or a grain out of its chamber, ends it with the time."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from aosat_mj.errors import SimulationError
from aosat_mj.physics.model import AosatModel
from controllers.smallmat import norm3

# Soft contacts let a sphere sink into a wall a little (below 1 % of a radius at the
# default contact settings); past 10 % of its radius outside the inner volume a
# particle is taken to have left the chamber.
CONTAINMENT_TOLERANCE = 0.1
# [s] how often the momentum and energy books are checked in flight (and at the end):
# a check costs a few 3x3 products, so every 100 control steps is free; a blow-up
# is caught within 10 s of flight.
BOOKS_CHECK_PERIOD_S = 10.0
# [-] largest energy a loose bed may seem to create, over the largest kinetic energy:
# the books' own error (the work priced per control period) reached 2.4e-3 in the
# spin-loose cycle and 3.6e-4 in payload-envelope points; 0.05 is 20 times that.
MAX_ENERGY_GAIN_REL = 0.05
# The defaults of physics.max_momentum_drift (1e-2) and physics.max_rotation_per_step_rad
# (0.5 rad), by measurement (docs/reliability.md): the drift of normal runs is below
# 1e-6 torque-free or spinning, up to 7.2e-4 over a whole 35 rpm de-tumble (the coils'
# impulse is estimated at each hold's starting rate while the body nutates) and 1e-4
# for loose beds spinning at up to 4 rpm, so 1e-2 is 14 times the worst. RK4's drift on a
# torque-free 35 rpm tumble grows as the fifth power of the rotation per step: 1.2e-7 in
# 200 s at the converged 0.065 rad, 3e-4 at 0.32 rad, 9.5e-3 at 0.64 rad; at 0.5 rad
# a run reaches the drift limit within minutes, so it is stopped at once instead.


def check_stable(data: mujoco.MjData, t_s: float, warnings: list[str]) -> None:
    """Any MuJoCo warning or a non-finite state ends the run."""
    # A sum is NaN or infinite if any term is (and finite sums of finite states stay finite).
    # A rigid model's state is 15 numbers: Python sums them faster than a NumPy reduction.
    qvel, qpos = data.qvel, data.qpos
    total = (sum(qvel.tolist()) + sum(qpos.tolist()) if qvel.size < 64
             else float(qvel.sum()) + float(qpos.sum()))
    if warnings or not math.isfinite(total):
        reason = warnings[0] if warnings else "non-finite state"
        raise SimulationError(f"the simulation went unstable by t = {t_s:.3f} s: {reason}")


def check_contained(p_body: np.ndarray, aosat: AosatModel, t_s: float) -> None:
    """No particle may leave the chamber: an error naming the particle and the time.

    ``p_body`` (P, 3) are the grain centres from the bus origin [m, B].
    """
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


class ConservationWatch:
    """The books of the total angular momentum, and of a loose bed's energy, kept as the run flies.

    Angular momentum: the total about the system centre of mass, H(t), must stay
    H(0) plus the impulse of the external torques. The drift
    |H - H(0) - impulse| / scale, with scale the largest of |H(0)|, |impulse| and
    the parts' |h| seen so far (a spin-up from rest has H = 0 but |h_wheel| =
    |h_bus| > 0), is the integrator's error plus the impulse's (the coils' is
    their mean over each hold at the hold's starting rate, exact for a constant
    rate). Energy: a loose bed can only dissipate, so the energy it has
    dissipated may fall below zero only by the integrators' error.

    ``max_drift`` and ``energy_gain_j`` keep the worst seen, for the summary.
    """

    def __init__(self, max_momentum_drift: float, max_energy_gain_rel: float):
        self.max_momentum_drift = max_momentum_drift
        self.max_energy_gain_rel = max_energy_gain_rel
        self.h0_eci_nms: np.ndarray | None = None
        self.scale_nms = 0.0
        self.max_drift = 0.0
        self.energy_gain_rel = 0.0  # [-] largest energy created over the largest kinetic energy
        self._energy_scale_j = 0.0

    def check_momentum(self, t_s: float, h_eci_nms: np.ndarray, impulse_eci_nms: np.ndarray,
                       parts_nms: float) -> None:
        """Compare H(t) [N m s, ECI] with H(0) + impulse; ``parts_nms`` is sum of the parts' |h|."""
        if self.h0_eci_nms is None:
            self.h0_eci_nms = h_eci_nms.copy()
        self.scale_nms = max(self.scale_nms, norm3(self.h0_eci_nms), norm3(impulse_eci_nms), parts_nms, 1e-300)
        drift = norm3(h_eci_nms - self.h0_eci_nms - impulse_eci_nms) / self.scale_nms
        self.max_drift = max(self.max_drift, drift) if math.isfinite(drift) else math.inf
        if not drift <= self.max_momentum_drift:  # NaN fails too
            raise SimulationError(
                f"the angular momentum diverged by t = {t_s:.3f} s: it drifted by {drift:.3g} of its "
                f"scale {self.scale_nms:.3g} N m s from what the external torques explain, above "
                f"physics.max_momentum_drift = {self.max_momentum_drift:g} (a step too long for the "
                "rate, or an unphysical state)")

    def check_energy(self, t_s: float, dissipated_j: float, kinetic_energy_j: float) -> None:
        """A loose bed's dissipated energy [J] must not fall below minus the integrators' error."""
        self._energy_scale_j = max(self._energy_scale_j, kinetic_energy_j, 1e-300)
        gain = -dissipated_j / self._energy_scale_j
        self.energy_gain_rel = max(self.energy_gain_rel, gain) if math.isfinite(gain) else math.inf
        if not gain <= self.max_energy_gain_rel:
            raise SimulationError(
                f"the loose bed created energy by t = {t_s:.3f} s: {-dissipated_j:.3g} J, "
                f"{gain:.3g} of the kinetic energy {self._energy_scale_j:.3g} J, above "
                f"{self.max_energy_gain_rel:g} (contacts too stiff for their step, or an unphysical state)")


class StepRotationWatch:
    """The fastest rotation in play against what one physics step can follow.

    The rate is the bus rate plus the nutation the wheel's momentum drives,
    J_a |Omega| / sqrt(J_yy J_zz) (a gyrostat's, Hughes 1986, ch. 7), from the rigid
    spacecraft's inertia ``inertia_body_kgm2`` (3, 3) and rotor ``rotor_axial_kgm2``.
    """

    def __init__(self, limit_rad: float, inertia_body_kgm2: np.ndarray, rotor_axial_kgm2: float):
        self.limit_rad = limit_rad
        self._nutation_per_rad_s = rotor_axial_kgm2 / math.sqrt(inertia_body_kgm2[1, 1] * inertia_body_kgm2[2, 2])

    def rate(self, omega_body_rad_s: np.ndarray, wheel_speed_rad_s: float) -> float:
        """[rad/s] the bus rate (body axes) plus the wheel's nutation (the rotor's speed relative to the bus)."""
        wx, wy, wz = omega_body_rad_s.tolist()
        return math.sqrt(wx * wx + wy * wy + wz * wz) + self._nutation_per_rad_s * abs(wheel_speed_rad_s)

    def check(self, t_s: float, rate_rad_s: float, step_s: float) -> None:
        """``check_step_rotation`` at this watch's limit, its cheap test first."""
        if rate_rad_s * step_s > self.limit_rad:  # the function says why
            check_step_rotation(t_s, rate_rad_s, step_s, self.limit_rad)


def check_step_rotation(t_s: float, rate_rad_s: float, step_s: float, limit_rad: float) -> None:
    """The bus may turn at most ``limit_rad`` in one physics step of ``step_s`` [s]."""
    rotation = rate_rad_s * step_s
    if not rotation <= limit_rad:
        raise SimulationError(
            f"the rotation per step diverged by t = {t_s:.3f} s: the bus turns {rotation:.3g} rad in one "
            f"{step_s:.3g} s step at {rate_rad_s:.4g} rad/s, above physics.max_rotation_per_step_rad = "
            f"{limit_rad:g} rad (the rate is beyond what the step can follow)")
