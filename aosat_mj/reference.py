"""Independent reference solutions that the MuJoCo simulation is validated against."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from aosat_mj.constants import MU_EARTH_M3_S2
from aosat_mj.truth.disturbances import tidal_forces_n
from controllers.smallmat import mat_vec_rows, norm3


def torque_free_gyrostat(inertia_body_kgm2: np.ndarray, rotor_axial_kgm2: float,
                         omega0_body_rad_s: np.ndarray, t_eval_s: np.ndarray,
                         q0_wxyz: np.ndarray = np.array([1.0, 0.0, 0.0, 0.0]),
                         wheel_speed0_rad_s: float = 0.0, rtol: float = 1e-11,
                         atol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Attitude and body rate of a torque-free gyrostat, by scipy's DOP853.

    The rotor spins freely about body x, so its absolute axial momentum
    a = J_a (omega_x + Omega) is constant. With J the whole system's inertia
    about its centre of mass (rotor included as a rigid part) and J' = J less
    J_a in J'_xx (Hughes, *Spacecraft Attitude Dynamics*, 1986, ch. 7):

        J' omega_dot + omega x (J' omega + a e_x) = 0,   q_dot = 1/2 q (0, omega).

    Parameters
    ----------
    inertia_body_kgm2 : (3, 3) system inertia about the centre of mass, body axes.
    rotor_axial_kgm2 : rotor axial inertia J_a [kg m^2].
    omega0_body_rad_s : (3,) initial body rate omega_BI in body axes [rad/s].
    t_eval_s : (N,) output times [s], increasing from 0.
    q0_wxyz : (4,) initial attitude, body to inertial, scalar first.
    wheel_speed0_rad_s : initial rotor speed relative to the bus [rad/s].

    Returns
    -------
    q_wxyz : (N, 4) unit quaternions, body to inertial, scalar first.
    omega_body_rad_s : (N, 3) body rates [rad/s].
    """
    jp = np.array(inertia_body_kgm2, float)
    jp[0, 0] -= rotor_axial_kgm2
    a = rotor_axial_kgm2 * (omega0_body_rad_s[0] + wheel_speed0_rad_s)
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = jp.tolist()
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = np.linalg.inv(jp).tolist()

    def rhs(_t, y):
        # On floats: small-array NumPy calls would dominate the cost.
        wx, wy, wz, qw, qx, qy, qz = y
        hx = j11 * wx + j12 * wy + j13 * wz + a
        hy = j21 * wx + j22 * wy + j23 * wz
        hz = j31 * wx + j32 * wy + j33 * wz
        cx, cy, cz = wz * hy - wy * hz, wx * hz - wz * hx, wy * hx - wx * hy  # -omega x h
        return [i11 * cx + i12 * cy + i13 * cz, i21 * cx + i22 * cy + i23 * cz,
                i31 * cx + i32 * cy + i33 * cz,
                0.5 * (-qx * wx - qy * wy - qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy - qx * wz + qz * wx), 0.5 * (qw * wz + qx * wy - qy * wx)]

    t_eval_s = np.asarray(t_eval_s, float)
    y0 = np.concatenate([omega0_body_rad_s, q0_wxyz])
    sol = solve_ivp(rhs, (0.0, float(t_eval_s[-1])), y0, method="DOP853", t_eval=t_eval_s,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"DOP853 failed: {sol.message}")
    q = sol.y[3:].T
    return q / np.linalg.norm(q, axis=1, keepdims=True), sol.y[:3].T


def attitude_error_rad(q_a_wxyz: np.ndarray, q_b_wxyz: np.ndarray) -> np.ndarray:
    """Angle of the rotation between two attitudes [rad], shape (...,)."""
    from aosat_mj.rotations import quat_conj_wxyz, quat_mul_wxyz

    rel = quat_mul_wxyz(quat_conj_wxyz(np.asarray(q_a_wxyz)), np.asarray(q_b_wxyz))
    # atan2 of the vector and scalar parts: accurate for small angles, unlike arccos.
    return 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))


def gravity_gradient_per_body(r_cm_eci_m, x_world_m, x_cm_world_m, mass_kg, inertia_world_kgm2):
    """Tidal force and gravity-gradient torque on each body of a cluster.

    Per body, so that a shifting mass (loose regolith) feels the gradient where
    it is (docs/physics.md section 5): the reference that the model a loose bed flies,
    one grain at a time and the rigid tree summed (``aosat_mj.physics.loose_ledger.LooseMass``),
    is checked against. With R
    the orbit position of the system centre of mass and rho_k = x_k - x_cm,

        F_k = -(mu m_k / |R|^3) (rho_k - 3 (R_hat . rho_k) R_hat)
        tau_k = 3 mu / |R|^3 (R_hat x I_k R_hat)

    F_k is the first-order expansion of the Earth's pull on body k minus
    the pull on the whole system's centre of mass (the free-falling frame in
    which MuJoCo integrates); tau_k is the gradient torque on body k about
    its own centre of mass. Summed over a rigid cluster, sum tau_k +
    sum rho_k x F_k = 3 mu / |R|^5 (R x J R) with J the composite inertia
    about the system centre of mass (the paper's Eq. 12), and sum F_k = 0
    when x_cm is the mass-weighted mean of the x_k. Errors are of order
    |rho| / |R| ~ 3e-8 relative.

    Parameters
    ----------
    r_cm_eci_m : array_like of shape (3,)
        Orbit position of the system centre of mass, ECI [m].
    x_world_m : array_like of shape (N, 3)
        Centre of mass of each body, world frame (ECI axes) [m].
    x_cm_world_m : array_like of shape (3,)
        System centre of mass, world frame [m].
    mass_kg : array_like of shape (N,)
        Body masses [kg].
    inertia_world_kgm2 : array_like of shape (N, 3, 3)
        Each body's inertia about its own centre of mass, world axes [kg m^2].

    Returns
    -------
    force_world_n : ndarray of shape (N, 3)
        Tidal force on each body, world axes [N], to apply at its centre of mass.
    torque_world_nm : ndarray of shape (N, 3)
        Gravity-gradient torque on each body about its centre of mass, world axes [N m].
    """
    r = np.asarray(r_cm_eci_m, dtype=float)
    x = np.asarray(x_world_m, dtype=float)
    mass = np.asarray(mass_kg, dtype=float)
    inertia = np.asarray(inertia_world_kgm2, dtype=float)
    n_bodies = x.shape[0] if x.ndim == 2 else -1
    if (r.shape != (3,) or x.shape != (n_bodies, 3) or mass.shape != (n_bodies,)
            or inertia.shape != (n_bodies, 3, 3)):
        raise ValueError(
            "gravity_gradient_per_body: expected shapes r (3,), x (N, 3), mass (N,), "
            f"inertia (N, 3, 3); got {r.shape}, {x.shape}, {mass.shape}, {inertia.shape}")
    radius = norm3(r)
    r_hat = r / radius
    k = MU_EARTH_M3_S2 / radius**3  # [1/s^2] n^2 on a circular orbit
    force = tidal_forces_n(r, mass[:, None] * (x - np.asarray(x_cm_world_m, dtype=float)))
    i_r_hat = mat_vec_rows(inertia, r_hat)  # (N, 3)
    # R_hat x (I_k R_hat), written out: np.cross checks and broadcasts more than needed.
    ux, uy, uz = r_hat
    torque = np.empty_like(i_r_hat)
    torque[:, 0] = uy * i_r_hat[:, 2] - uz * i_r_hat[:, 1]
    torque[:, 1] = uz * i_r_hat[:, 0] - ux * i_r_hat[:, 2]
    torque[:, 2] = ux * i_r_hat[:, 1] - uy * i_r_hat[:, 0]
    torque *= 3.0 * k
    return force, torque
