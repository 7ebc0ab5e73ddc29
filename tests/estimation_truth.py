"""A pure-kinematics truth for the estimator tests: no MuJoCo, no aosat_mj.

A body turning at a constant body rate (so the attitude is exact in closed form,
q(t) = q0 exp(omega t / 2)), a gyro with the simulation's ARW + rate-random-walk
model (the same discrete form as ``aosat_mj``'s gyro: the bias walks by
K sqrt(dt) N(0, 1), then the reading is omega + bias + N / sqrt(dt) N(0, 1)), and
the field and Sun directions measured in body axes with an angular error of
sigma about each axis (a rotation by sigma N(0, I3), as the simulation's Sun
sensor). The references are simple analytic fields: a unit field direction
turning twice per orbit (as a dipole's does along a polar orbit) and a fixed Sun.
Everything is vectorised over the run's samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

ORBIT_RATE_RAD_S = 2.0 * math.pi / 5554.0  # [rad/s] a 400 km circular orbit
FIELD_T = 30e-6  # [T] field strength
SUN_ECI = np.array([0.8, 0.5, 0.33]) / np.linalg.norm([0.8, 0.5, 0.33])
NOMINAL_RATE_RAD_S = (1.0e-3, -0.6e-3, 0.8e-3)  # [rad/s] the order of the nominal mode's
SPIN_RATE_RAD_S = (math.pi / 30.0, 0.5e-3, -0.5e-3)  # [rad/s] 1 rpm about x


def wxyz(rot: Rotation) -> np.ndarray:
    xyzw = rot.as_quat()
    return np.concatenate([xyzw[..., 3:], xyzw[..., :3]], axis=-1)


def field_eci(t_s: np.ndarray) -> np.ndarray:
    """Unit field direction (N, 3), ECI, turning at twice the orbit rate about a tilted axis."""
    a = 2.0 * ORBIT_RATE_RAD_S * t_s
    v = np.stack([np.cos(a), 0.35 * np.ones_like(a), np.sin(a)], axis=1)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@dataclass
class Truth:
    t_s: np.ndarray  # (N,) [s]
    q_bi: np.ndarray  # (N, 4) true attitude, body to ECI
    bias_rad_s: np.ndarray  # (N, 3) true gyro bias at each reading
    gyro_rad_s: np.ndarray  # (N, 3) gyro readings
    mag_body_t: np.ndarray  # (N, 3) measured field [T], body axes
    b_ref_eci_t: np.ndarray  # (N, 3) reference field [T], ECI
    sun_body: np.ndarray  # (N, 3) measured Sun, body axes; NaN when not valid
    sun_valid: np.ndarray  # (N,) bool
    sun_ref_eci: np.ndarray  # (N, 3)


def noisy_directions(rng, v: np.ndarray, sigma_rad: float) -> np.ndarray:
    """Unit vectors (N, 3) turned by a rotation sigma N(0, I3) each."""
    return Rotation.from_rotvec(sigma_rad * rng.standard_normal(v.shape)).apply(v)


def kinematic_truth(rng: np.random.Generator, duration_s: float, dt_s: float, omega_body_rad_s,
                    *, noise_density: float, rate_random_walk: float, bias_sigma_rad_s: float,
                    mag_sigma_rad: float, sun_sigma_rad: float, eclipse_s=None,
                    q0: Rotation | None = None, sensitivity=None) -> Truth:
    """One seeded run at samples t = 0, dt, ..., duration (eclipse_s: (start, end) with no Sun;
    sensitivity: the gyro's sensitivity error K (3, 3), reading (I + K) omega + bias + noise)."""
    n = int(round(duration_s / dt_s)) + 1
    t = np.arange(n) * dt_s
    omega = np.asarray(omega_body_rad_s, float)
    q0 = Rotation.random(random_state=rng) if q0 is None else q0
    rot = q0 * Rotation.from_rotvec(t[:, None] * omega[None, :])
    bias0 = bias_sigma_rad_s * rng.standard_normal(3)
    walk = rate_random_walk * math.sqrt(dt_s) * rng.standard_normal((n, 3))
    bias = bias0 + np.cumsum(walk, axis=0)
    sensed = omega if sensitivity is None else (np.eye(3) + np.asarray(sensitivity, float)) @ omega
    gyro = sensed + bias + noise_density / math.sqrt(dt_s) * rng.standard_normal((n, 3))
    b_ref = field_eci(t)
    mag = FIELD_T * noisy_directions(rng, rot.inv().apply(b_ref), mag_sigma_rad)
    sun_ref = np.broadcast_to(SUN_ECI, (n, 3)).copy()
    sun = noisy_directions(rng, rot.inv().apply(sun_ref), sun_sigma_rad)
    valid = np.ones(n, bool)
    if eclipse_s is not None:
        valid = ~((t >= eclipse_s[0]) & (t < eclipse_s[1]))
        sun[~valid] = np.nan
    return Truth(t, wxyz(rot), bias, gyro, mag, FIELD_T * b_ref, sun, valid, sun_ref)


def attitude_error_body(q_est_wxyz, q_true_wxyz) -> np.ndarray:
    """dtheta (N, 3) [rad], body axes, with q_true = q_est exp(dtheta / 2)."""
    def rot(q):
        q = np.asarray(q, float)
        return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], axis=-1))
    return (rot(q_est_wxyz).inv() * rot(q_true_wxyz)).as_rotvec()


@dataclass
class FilterRun:
    truth: Truth
    q_bi: np.ndarray  # (N, 4) estimates
    bias_rad_s: np.ndarray  # (N, 3)
    covariance: np.ndarray  # (N, n, n): n = 6, or 9 with the scale factor
    sensitivity: np.ndarray | None = None  # (N, 9) estimates of K row by row, when carried
    sensitivity_true: np.ndarray | None = None  # (9,) the drawn truth

    def errors(self) -> np.ndarray:
        """(N, n): attitude error dtheta [rad], bias error [rad/s] (and the sensitivity's error),
        truth less estimate."""
        parts = [attitude_error_body(self.q_bi, self.truth.q_bi), self.truth.bias_rad_s - self.bias_rad_s]
        if self.sensitivity is not None:
            parts.append(self.sensitivity_true[None, :] - self.sensitivity)
        return np.concatenate(parts, axis=1)

    def nees(self) -> np.ndarray:
        """(N,) normalised estimation error squared, e^T P^-1 e (6 or 15 dof)."""
        e = self.errors()
        return np.einsum("ni,ni->n", e, np.linalg.solve(self.covariance, e[..., None])[..., 0])


def drawn_start(rng: np.random.Generator, truth: Truth, sigma0_rad: float) -> np.ndarray:
    """An initial estimate q_hat (wxyz) of the truth's first attitude, its error dtheta drawn with
    ``sigma0_rad`` per axis: q_true = q_hat exp(dtheta / 2)."""
    dtheta0 = sigma0_rad * rng.standard_normal(3)
    q_true0 = Rotation.from_quat(np.r_[truth.q_bi[0, 1:], truth.q_bi[0, :1]])
    return wxyz(q_true0 * Rotation.from_rotvec(-dtheta0))


def run_mekf(seed: int, omega_body_rad_s, params, *, duration_s: float, attitude_sigma0_rad: float,
             eclipse_s=None, scale_sigma: float = 0.0, misalignment_sigma_rad: float = 0.0,
             carry_sensitivity: bool = True) -> FilterRun:
    """The MEKF alone at 1 Hz on a kinematic truth, its initial error drawn from its P0.

    Each step propagates on the previous gyro sample (the discrete model whose process
    noise is Q_k exactly), then updates on the Sun (when valid) and the field.
    ``scale_sigma``, ``misalignment_sigma_rad``: the gyro's sensitivity error K is drawn with
    these 1 sigmas on and off its diagonal, and the filter carries it (fifteen states) from
    an estimate of zero with those sigmas, unless ``carry_sensitivity`` is false (six states,
    as before, on that truth). Both 0: a perfect gyro, six states.
    """
    from controllers.estimation.mekf import sensitivity_prior
    from controllers.estimation import MultiplicativeEKF

    rng = np.random.default_rng(seed)
    drawn = scale_sigma > 0.0 or misalignment_sigma_rad > 0.0
    prior = sensitivity_prior(scale_sigma, misalignment_sigma_rad)
    k_true = np.sqrt(prior) * np.random.default_rng([seed, 9]).standard_normal(9) if drawn else None
    truth = kinematic_truth(
        rng, duration_s, 1.0, omega_body_rad_s, noise_density=params.gyro_noise_density_rad_s_rthz,
        rate_random_walk=params.gyro_rate_random_walk_rad_s2_rthz,
        bias_sigma_rad_s=params.initial_bias_sigma_rad_s, mag_sigma_rad=params.magnetometer_sigma_rad,
        sun_sigma_rad=params.sun_sensor_sigma_rad, eclipse_s=eclipse_s,
        sensitivity=None if k_true is None else k_true.reshape(3, 3))
    carried = drawn and carry_sensitivity
    p0 = np.diag([attitude_sigma0_rad ** 2] * 3 + [params.initial_bias_sigma_rad_s ** 2] * 3
                 + (prior if carried else []))
    f = MultiplicativeEKF(drawn_start(rng, truth, attitude_sigma0_rad), (0.0, 0.0, 0.0), p0, params.gyro_noise_density_rad_s_rthz,
                          params.gyro_rate_random_walk_rad_s2_rthz, params.gyro_scale_sigma,
                          sensitivity=(0.0,) * 9 if carried else None)
    n = len(truth.t_s)
    m = len(p0)
    q_est, b_est, cov = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, m, m))
    s_est = np.empty((n, 9)) if carried else None
    gyro, mag, bref = truth.gyro_rad_s.tolist(), truth.mag_body_t.tolist(), truth.b_ref_eci_t.tolist()
    sun, sref, valid = truth.sun_body.tolist(), truth.sun_ref_eci.tolist(), truth.sun_valid.tolist()
    for k in range(n):
        if k:
            f.propagate(gyro[k - 1], 1.0)
            f.propagate_covariance()
            vectors = [(mag[k], bref[k], params.magnetometer_sigma_rad)]
            if valid[k]:
                vectors.insert(0, (sun[k], sref[k], params.sun_sensor_sigma_rad))
            f.update(vectors)
        q_est[k], b_est[k], cov[k] = f.q_bi, f.bias, f.P
        if s_est is not None:
            s_est[k] = f.sensitivity
    # The filter's bias at step k is that of the sample it propagated last.
    shifted = Truth(**{**truth.__dict__, "bias_rad_s": np.vstack([truth.bias_rad_s[:1],
                                                                  truth.bias_rad_s[:-1]])})
    return FilterRun(shifted, q_est, b_est, cov, s_est, k_true)


def readings_at(truth: Truth, k: int, star_solutions=()):
    from controllers.base import SensorReadings

    return SensorReadings(float(truth.t_s[k]), truth.gyro_rad_s[k], truth.mag_body_t[k],
                          truth.sun_body[k], bool(truth.sun_valid[k]), 0.0, star_solutions)


def fly_determination(ad, truth: Truth, b_ref_eci_t=None, sun_ref_eci=None):
    """Feed every sample to an AttitudeDetermination; return the Navigation of each step.

    The orbit frame is taken as ECI here (q_oi = identity, a 400 km orbit rate about y).
    """
    b_ref = truth.b_ref_eci_t if b_ref_eci_t is None else b_ref_eci_t
    s_ref = truth.sun_ref_eci if sun_ref_eci is None else sun_ref_eci
    q_oi = np.array([1.0, 0.0, 0.0, 0.0])
    w_oi = np.array([0.0, ORBIT_RATE_RAD_S, 0.0])
    return [ad.update(readings_at(truth, k), b_ref[k], s_ref[k], q_oi, w_oi)
            for k in range(len(truth.t_s))]


def fly_vectors(f, truth: Truth, sun_sigma_rad: float, field_vector, state):
    """Fly an MEKF over a kinematic truth at 1 Hz, on the Sun and the field.

    Each step propagates on the previous gyro sample, then updates on the Sun
    (``sun_sigma_rad``) and on ``field_vector(k)``, the field's tuple for ``update``.
    Returns the estimates q (N, 4) and bias (N, 3), ``state(f)`` (N, ...) and P (N, n, n).
    """
    n = len(truth.t_s)
    q_est, b_est = np.empty((n, 4)), np.empty((n, 3))
    extra, cov = [], np.empty((n, *f.P.shape))
    gyro, sun, sref = truth.gyro_rad_s.tolist(), truth.sun_body.tolist(), truth.sun_ref_eci.tolist()
    for k in range(n):
        if k:
            f.propagate(gyro[k - 1], 1.0)
            f.propagate_covariance()
            f.update([(sun[k], sref[k], sun_sigma_rad), field_vector(k)])
        q_est[k], b_est[k], cov[k] = f.q_bi, f.bias, f.P
        extra.append(state(f))
    return q_est, b_est, np.array(extra), cov
