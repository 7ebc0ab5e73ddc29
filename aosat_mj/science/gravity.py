"""The apparent gravity in the payload chamber: the acceleration a grain feels in the spinning bus.

The bus frame B turns at omega (body axes) about the system's centre of mass c, which
falls freely (the disturbances act on the spacecraft as torques, so nothing else moves
it). A grain at r in B (from the bus origin) with velocity v relative to the bus moves,
relative to the bus, as its contact forces and the apparent gravity push it:

    g = - omega x (omega x rho)          centrifugal
        - omega_dot x rho                Euler, while the rate changes
        - 2 omega x v                    Coriolis, for a grain that moves
        + 2 omega x c_dot + c_ddot       recoil: the bus's own motion as the bed shifts
        + T rho                          tidal: the Earth's gravity gradient

with rho = r - c and T = (mu / R^3) (3 R_hat R_hat^T - 1) the first-order tidal term
the simulation applies to each grain (``aosat_mj.truth.disturbances.tidal_forces_n``). It follows from differentiating
r = c + rho twice in a frame that turns at omega (Goldstein, Poole and Safko,
"Classical Mechanics", 3rd ed., 2002, section 4.10). A point fixed in the bus has v = 0.

Everything is in body axes B, SI units: [m], [rad/s], [rad/s^2], [m/s^2]. Shapes:
``(T, ...)`` for T times; points ``(T, P, 3)`` or, when fixed in the bus, ``(P, 3)``.
The rates of change (omega_dot, c_dot, c_ddot) are finite differences of the recorded
motion in ``from_records``: give it records at the control rate (``aosat-mj run
--full-rate``) for spin-ups and de-spins.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from aosat_mj.rotations import quat_to_matrix_wxyz
from aosat_mj.truth.disturbances import tidal_forces_n


@dataclass(frozen=True)
class ApparentGravity:
    """The apparent gravity's terms at T times and P points, each (T, P, 3) [m/s^2], body axes."""

    centrifugal: np.ndarray
    euler: np.ndarray
    coriolis: np.ndarray
    recoil: np.ndarray
    tidal: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """Their sum (T, P, 3) [m/s^2]: the acceleration a free grain would take relative to the bus."""
        return self.centrifugal + self.euler + self.coriolis + self.recoil + self.tidal

    def terms(self) -> dict[str, np.ndarray]:
        """Each term by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _tidal(r_cm_body_m: np.ndarray, rho_body_m: np.ndarray) -> np.ndarray:
    """The tidal acceleration at rho (T, P, 3) [m/s^2]: ``tidal_forces_n`` per unit mass, each time."""
    return np.stack([tidal_forces_n(r, rho) for r, rho in zip(r_cm_body_m, rho_body_m)])


def apparent_gravity(points_body_m, com_body_m, omega_body_rad_s, omega_dot_body_rad_s2, *,
                     velocity_rel_body_m_s=None, com_velocity_body_m_s=None, com_accel_body_m_s2=None,
                     r_cm_body_m=None) -> ApparentGravity:
    """The apparent gravity (module docstring) at points of the bus [m/s^2], body axes.

    Parameters
    ----------
    points_body_m : (T, P, 3) or (P, 3)
        Where, from the bus origin [m]: grains over time, or points fixed in the bus.
    com_body_m : (T, 3)
        The system's centre of mass c from the bus origin [m].
    omega_body_rad_s, omega_dot_body_rad_s2 : (T, 3)
        The bus's rate relative to inertial space and its rate of change.
    velocity_rel_body_m_s : (T, P, 3), optional
        The points' velocity relative to the bus (grains); None for points fixed in it.
    com_velocity_body_m_s, com_accel_body_m_s2 : (T, 3), optional
        c_dot and c_ddot, the centre of mass's motion in the bus; None: it holds still.
    r_cm_body_m : (T, 3), optional
        The centre of mass's orbit position in body axes [m], for the tidal term; None leaves it out.
    """
    omega = np.asarray(omega_body_rad_s, dtype=float)[:, None, :]
    rho = np.asarray(points_body_m, dtype=float) - np.asarray(com_body_m, dtype=float)[:, None, :]
    shape = np.broadcast_shapes(rho.shape, omega.shape)
    rho = np.broadcast_to(rho, shape)
    zero = np.zeros(shape)
    coriolis = zero if velocity_rel_body_m_s is None else -2.0 * np.cross(omega, velocity_rel_body_m_s)
    recoil = zero.copy()
    if com_velocity_body_m_s is not None:
        recoil = recoil + 2.0 * np.cross(omega, np.asarray(com_velocity_body_m_s, dtype=float)[:, None, :])
    if com_accel_body_m_s2 is not None:
        recoil = recoil + np.asarray(com_accel_body_m_s2, dtype=float)[:, None, :]
    tidal = zero if r_cm_body_m is None else _tidal(np.asarray(r_cm_body_m, dtype=float), rho)
    return ApparentGravity(
        centrifugal=-np.cross(omega, np.cross(omega, rho)),
        euler=-np.cross(np.asarray(omega_dot_body_rad_s2, dtype=float)[:, None, :], rho),
        coriolis=np.broadcast_to(coriolis, shape), recoil=np.broadcast_to(recoil, shape),
        tidal=np.broadcast_to(tidal, shape))


def _rate(values: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """d values / dt by second-order differences (``numpy.gradient``); zeros for one sample."""
    return np.gradient(values, t_s, axis=0) if len(t_s) > 2 else np.zeros_like(values)


def from_records(records, points_body_m=None, rows=None) -> tuple[np.ndarray, ApparentGravity]:
    """The apparent gravity of a run from its records: ``(t_s, ApparentGravity)``.

    ``points_body_m`` (P, 3) [m]: points fixed in the bus, at the records ``rows`` (indices;
    None: every record); None: the grains where they were sampled (``particles_body_m`` at
    ``particles_record_index``), moving at ``particles_vel_rel_body_m_s``. The rates of
    change are differences over every record, taken before the rows are picked.
    """
    t = np.asarray(records["t_s"], dtype=float)
    omega = np.asarray(records["omega_bi_body_rad_s"], dtype=float)
    com = np.asarray(records["com_body_m"], dtype=float)
    motion = {"omega_dot": _rate(omega, t), "com_vel": _rate(com, t)}
    motion["com_acc"] = _rate(motion["com_vel"], t)
    rot_bi = quat_to_matrix_wxyz(np.asarray(records["q_bi_wxyz"], dtype=float))
    r_cm_body = np.einsum("tji,tj->ti", rot_bi, np.asarray(records["r_eci_m"], dtype=float))
    rows = slice(None) if rows is None else np.asarray(rows, dtype=np.int64)
    velocity = None
    if points_body_m is None:
        rows = np.asarray(records["particles_record_index"], dtype=np.int64)
        points_body_m = np.asarray(records["particles_body_m"], dtype=float)
        velocity = np.asarray(records["particles_vel_rel_body_m_s"], dtype=float)
    field = apparent_gravity(points_body_m, com[rows], omega[rows], motion["omega_dot"][rows],
                             velocity_rel_body_m_s=velocity, com_velocity_body_m_s=motion["com_vel"][rows],
                             com_accel_body_m_s2=motion["com_acc"][rows], r_cm_body_m=r_cm_body[rows])
    return t[rows], field
