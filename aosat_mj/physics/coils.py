"""Magnetorquer torque m x B, evaluated by MuJoCo at every integrator stage.

A dipole fixed in the body in a field fixed in inertial space gives a torque
that turns with the body: at 35 rpm and a 10 Hz control rate the body turns
0.6 rad while one command is held, so the torque must follow the attitude
within the hold (docs/physics.md section 10), and Python must stay out of the
physics steps. MuJoCo has no magnetic dipole, but it has the same structure
in gravity: a body-fixed lever arm in a uniform world-fixed field.

Three pole bodies (the +x, +y and +z panels) sit at arms l_i from the bus
body's centre of mass c, body-fixed. With the world gravity set to
g = s B_eci, every body compensating its own weight exactly (gravcomp 1)
except that pole i takes gravcomp 1 - a_i and the bus 1 + sum(a_i mu_i)/M_bus,
pole i feels a_i mu_i g and the bus minus their sum: no net force, and the
couple

    tau = sum_i a_i mu_i (R l_i) x g = (R m) x B_eci   with   s sum_i a_i mu_i l_i = m,

the exact torque of the body-fixed dipole m at the current attitude R, at every
RK4 stage. The arms need only be independent; a = (s L diag(mu))^-1 m.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from aosat_mj.rotations import cross3
from controllers.smallmat import dot3, inv3, mat_vec3

# Pole bodies of models/aosat1.xml, children of the bus.
POLE_BODIES = ("panel_px", "panel_py", "panel_pz")

# Gravity per tesla [m s^-2 T^-1]. Any value works; 1e3 keeps |g| ~ 0.05 m/s^2
# and the gravcomp offsets near 1, so the cancelled weights stay small.
_FIELD_SCALE = 1e3


class MagnetorquerCoils:
    """Sets the model so that MuJoCo applies the torque of a body-fixed dipole.

    Parameters
    ----------
    model
        A compiled AOSAT-1 model (its +x, +y, +z panels carry the poles).
    bus_body_id
        Id of the bus body, the frame of the dipole and the counter-pole.
    """

    def __init__(self, model: mujoco.MjModel, bus_body_id: int):
        self._model = model
        self._bus = bus_body_id
        self._poles = np.array([model.body(name).id for name in POLE_BODIES])
        if any(model.body_parentid[b] != bus_body_id for b in self._poles) or \
                not np.allclose(model.body_quat[self._poles], [1, 0, 0, 0]):
            raise ValueError("magnetorquer poles must be unrotated children of the bus")
        mu = model.body_mass[self._poles]
        self._mu = mu
        self._bus_mass = float(model.body_mass[bus_body_id])
        # Arms from the bus body's centre of mass to each pole's, bus axes [m], as columns.
        arms = (model.body_pos[self._poles] + model.body_ipos[self._poles]
                - model.body_ipos[bus_body_id]).T
        # a = A m, A = (s L diag(mu))^-1  [1 / (A m^2)]
        self._a_per_am2 = inv3(_FIELD_SCALE * arms * mu)
        if not np.all(model.body_gravcomp[1:] == 1.0):
            raise ValueError("every body must compensate its weight (gravcomp 1)")
        self.set(np.zeros(3), np.zeros(3))

    def set(self, m_body_am2: np.ndarray, b_eci_t: np.ndarray) -> None:
        """Hold the dipole ``m_body_am2`` [A m^2, body axes] in the field ``b_eci_t`` [T, ECI]."""
        a = mat_vec3(self._a_per_am2, m_body_am2)
        gravcomp = self._model.body_gravcomp
        gravcomp[self._poles] = 1.0 - a
        gravcomp[self._bus] = 1.0 + dot3(a, self._mu) / self._bus_mass
        self._model.opt.gravity[:] = _FIELD_SCALE * b_eci_t


def mean_rotation_applied(omega_body_rad_s: np.ndarray, period_s: float, v: np.ndarray) -> np.ndarray:
    """(1/T) integral over [0, T] of exp([omega]x t) v: a body vector's mean over a hold [body axes].

    For a constant rate, exp([k]x phi) = I + sin(phi) K + (1 - cos(phi)) K^2, whose mean
    over phi in [0, theta] is I + (1 - cos theta)/theta K + (1 - sin theta / theta) K^2.
    """
    wx, wy, wz = omega_body_rad_s.tolist()
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    theta = rate * period_s
    if theta < 1e-9:
        return v
    k = omega_body_rad_s / rate
    kv = cross3(k, v)
    return v + (1.0 - math.cos(theta)) / theta * kv + (1.0 - math.sin(theta) / theta) * cross3(k, kv)
