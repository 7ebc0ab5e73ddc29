"""Multiplicative extended Kalman filter for attitude and gyro bias.

The formulation of Markley and Crassidis, *Fundamentals of Spacecraft Attitude
Determination and Control* (2014), chapter 6 (section 6.2, the MEKF, with
Farrenkopf's gyro model of section 4.7 and its discrete process noise), written
for this project's Hamilton quaternion q_bi (body to ECI, scalar first).

State: the quaternion estimate q_bi and bias estimate beta [rad/s] (body axes).
Error state, six: the attitude error rotation vector dtheta in body axes and the
bias error dbeta, with the true attitude q_bi = q_hat (x) exp(dtheta / 2), i.e.
R_true = R_hat R(dtheta). Then A = R^T (ECI to body, Markley and Crassidis's
attitude matrix) is A_true = R(dtheta)^T A_hat = (I - [dtheta x]) A_hat to first
order: their body-frame multiplicative error, so their equations hold as written.

Gyro model (Farrenkopf 1978): omega_meas = omega + beta + eta_v, d(beta)/dt = eta_u,
with white eta_v, eta_u of densities sigma_v [rad/s/sqrt(Hz)] and sigma_u
[rad/s^2/sqrt(Hz)]. Error dynamics, omega_hat = omega_meas - beta_hat:

    d(dtheta)/dt = -[omega_hat x] dtheta - dbeta - eta_v,   d(dbeta)/dt = eta_u.

Propagation over an interval T (the estimator's update period):
  * the quaternion every gyro sample, exact for a constant rate over the sample,
    q <- q (x) exp(omega_hat dt / 2);
  * the covariance P <- Phi P Phi^T + Q_k with the transition matrix (closed form
    for a constant rate omega, |omega| = w, as in Markley and Crassidis section 6.2)

        Phi11 = exp(-[omega x] T) = R(dq)^T,  dq = q_hat(t)^* (x) q_hat(t + T),
        Phi12 = -I T + [omega x] (1 - cos wT) / w^2 - [omega x]^2 (wT - sin wT) / w^3,
        Phi21 = 0, Phi22 = I.

    Phi11 is taken from the propagated quaternions themselves, so it is exact for
    any rate history; Phi12 uses the mean rate over T (it only couples the small
    bias error). The discrete process noise of the ARW/RRW model (Markley and
    Crassidis's Q_k for Farrenkopf's model):

        Q11 = (sigma_v^2 T + sigma_u^2 T^3 / 3) I,  Q12 = -(sigma_u^2 T^2 / 2) I,
        Q22 = sigma_u^2 T I,

    plus (s |omega| T)^2 I in Q11 for a gyro scale-factor and misalignment error of
    relative size s, which the state does not carry: the attitude error it leaves
    grows with the rate, so without it the filter would call a de-tumble diverged.
Measurement updates: all those of one time together (the gain in three dimensions,
see ``MultiplicativeEKF.update``), in the symmetric form P+ = P - K S K^T, then
symmetrised, and reset at once (the reset below):
  * a unit vector b measured in body axes of a reference r: predicted h = A_hat r,
    and b = h + h x dtheta + noise (Markley and Crassidis, H = [[A_hat r x], 0]).
    Only the two components across h carry information, so the residual is taken
    in a tangent basis (e1, e2, h): y = (e1 . b, e2 . b), H = [[-e2^T, 0], [e1^T, 0]],
    R = sigma^2 I2, sigma [rad] the error about each axis across the line of sight;
  * a quaternion (a star-tracker head) q_meas = q_true (x) exp(v / 2): y = 2 vec(q_hat^* q_meas)
    (as a rotation vector), H = [I3, 0], R = sigma_c^2 (I - z z^T) + sigma_r^2 z z^T with z
    the head's boresight in B, sigma_c its error across the boresight and sigma_r about it.
    Heads are independent measurements: their information adds.
Reset: q_hat <- q_hat (x) exp(dtheta_hat / 2), beta_hat <- beta_hat + dbeta_hat,
and the error state back to zero (the covariance is unchanged to first order).

Optionally, nine more states: the gyro's sensitivity error K (3, 3), its diagonal the
scale-factor errors and its off-diagonal terms the misalignments, k = vec(K) row by row,
in omega_meas = (I + K) omega + beta + eta_v (Markley and Crassidis section 6.4, the
calibration filter). The rate estimate is omega_hat = (I + K_hat)^-1 (omega_meas -
beta_hat); to first order the attitude error rate gains -dK omega_hat = -W(omega_hat) dk,
W(w)[i, 3 i + j] = w_j, and so Phi13 = Phi12 W(omega_mean), Phi33 = I, with no process
noise on k (a constant). Reset: k_hat <- k_hat + dk_hat. Column j of K is observable
only while the body turns about axis j: in the spin, the spin axis's column (its scale
factor and how much of the spin the other two axes read); at the orbit rate, hardly any.
Optionally, three more states after those: a time-correlated error of the measured
directions flagged as correlated (the field's), a first-order Gauss-Markov process in body
axes (``correlated.py``); then one more: the relative error delta of the coils' field that
the flight software subtracts from the magnetometer (its ground calibration, and the coils'
gain where they saturate), Gauss-Markov too, with b = b_true + delta c for the field c it
subtracted; and, last, for each sensor named in ``mounting_sigmas``, its mounting: a
constant turn m of its axes, b = h + m x h (three states each, no process noise). Their
updates then take the textbook form in m dimensions.
Each update returns its normalised innovation squared y^T S^-1 y, S = H P H^T + R,
chi-square with 2 (vector) or 3 (quaternion) degrees of freedom when consistent.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.smallmat import matmul
from controllers.estimation.correlated import gauss_markov_decay, kalman_update
from controllers.estimation.measurements import line_of_sight, measurement_model
from controllers.estimation.quaternion import (qconj, qmul, qnormalize, quat_from_rotvec,
                                               rotvec_from_quat)


def transition_bias_block(omega_rad_s, period_s: float) -> list[list[float]]:
    """Phi12 (3, 3) as nested lists, for a constant body rate omega [rad/s] over period_s [s].

    Phi12 = -I T + c1 [omega x] - c2 [omega x]^2 with c1 = (1 - cos wT) / w^2 and
    c2 = (wT - sin wT) / w^3 (module docstring); on Python floats, since NumPy's
    per-call cost on 3x3 matrices exceeds the arithmetic.
    """
    x, y, z = omega_rad_s
    t = period_s
    w2 = x * x + y * y + z * z
    wt = math.sqrt(w2) * t
    if wt < 1e-3:  # series: the closed forms lose digits to cancellation here
        c1, c2 = 0.5 * t * t, t ** 3 / 6.0
    else:
        w = math.sqrt(w2)
        c1, c2 = (1.0 - math.cos(wt)) / w2, (wt - math.sin(wt)) / (w2 * w)
    # [omega x]^2 = omega omega^T - w^2 I
    return [[-t - c2 * (x * x - w2), -c1 * z - c2 * x * y, c1 * y - c2 * x * z],
            [c1 * z - c2 * x * y, -t - c2 * (y * y - w2), -c1 * x - c2 * y * z],
            [-c1 * y - c2 * x * z, c1 * x - c2 * y * z, -t - c2 * (z * z - w2)]]


def sensitivity_prior(scale_sigma: float, misalignment_sigma_rad: float) -> list[float]:
    """The variances of K's nine elements, row by row: scale factors on the diagonal,
    misalignments off it (1 sigma each)."""
    return [(scale_sigma if i % 4 == 0 else misalignment_sigma_rad) ** 2 for i in range(9)]


class MultiplicativeEKF:
    """Six- or fifteen-state MEKF (attitude error, gyro bias, and the gyro's sensitivity error
    when ``sensitivity`` is given), with the measurement errors' states when asked for;
    equations in the module docstring.

    Parameters
    ----------
    q_bi_wxyz : sequence of 4 floats
        Initial attitude estimate, body to ECI.
    bias_rad_s : sequence of 3 floats
        Initial bias estimate [rad/s], body axes.
    covariance : ndarray (6, 6), or (15, 15) with ``sensitivity``
        Initial covariance of (dtheta [rad], dbeta [rad/s], dk [-]), body axes.
    gyro_noise_density_rad_s_rthz, gyro_rate_random_walk_rad_s2_rthz : float
        sigma_v and sigma_u of the gyro model.
    gyro_scale_sigma : float
        Relative scale-factor and misalignment error s (dimensionless), see Q11: what
        the state does not carry.
    sensitivity : sequence of 9 floats or None
        Initial estimate of the gyro's sensitivity error K [-], row by row (scale factors
        on the diagonal, misalignments off it), carried as nine more states; None: not
        estimated.
    correlated_error : (sigma_rad, tau_s) or (sigma_rad, tau_s, turn_rad) or None
        The steady-state 1 sigma [rad] per axis, the correlation time [s] and turn [rad]
        (0: by time alone) of the correlated error of the directions ``update`` is told
        are correlated, carried as three more states (last, starting at 0); None: not
        carried. ``covariance`` then has these three too.
    mounting_sigmas : dict or None
        ``{sensor: sigma_rad}``: carry each sensor's mounting, a constant turn of its axes
        with that 1 sigma per axis [rad] (> 0), as three more states (last, in this order, and
        in ``covariance`` too), taken by the vectors that name the sensor (``update``).
    rate_scale_sigma : float or None
        s as it enters the rate's 3-sigma (``rate_sigma3``); None: ``gyro_scale_sigma``.
    coil_calibration : (sigma, tau_s) or None
        Carry the coils' calibration error delta [-] as one more state (last, starting at 0),
        seen in the directions ``update`` is given a coil field for: a first-order Gauss-Markov
        process of steady-state 1 sigma ``sigma`` and correlation time ``tau_s`` [s];
        ``covariance`` then has it too. None: not carried.
    """

    def __init__(self, q_bi_wxyz, bias_rad_s, covariance, gyro_noise_density_rad_s_rthz: float,
                 gyro_rate_random_walk_rad_s2_rthz: float, gyro_scale_sigma: float = 0.0,
                 sensitivity=None, correlated_error=None, coil_calibration=None, rate_scale_sigma=None,
                 mounting_sigmas=None):
        self.q_bi = qnormalize(tuple(float(v) for v in q_bi_wxyz))
        self.bias = tuple(float(v) for v in bias_rad_s)
        self.sensitivity = None if sensitivity is None else tuple(float(v) for v in sensitivity)
        n = self._n_gyro = 6 if self.sensitivity is None else 15
        # Where the correlated error's states begin, its sigma and tau; None: not carried.
        self._ce = None if correlated_error is None else (n, *map(float, (tuple(correlated_error) + (0.0,))[:3]))
        self.direction_error = (0.0, 0.0, 0.0)  # [rad] the correlated error's estimate, body axes
        n += 0 if correlated_error is None else 3
        # delta's index, sigma and tau; None: not carried
        self._coil = None if coil_calibration is None else (n, *map(float, coil_calibration))
        self.coil_calibration = 0.0  # [-] delta's estimate
        n += 0 if coil_calibration is None else 1
        # The sensors' mounting turns (constants), each three states: sensor -> first state.
        self._mountings = {}
        for sensor, sigma in (mounting_sigmas or {}).items():
            if sigma > 0.0:
                self._mountings[sensor] = n
                n += 3
        self.mountings = {sensor: (0.0, 0.0, 0.0) for sensor in self._mountings}  # [rad] body axes
        self.P = np.array(covariance, dtype=float).reshape(n, n).copy()
        self._sv2 = float(gyro_noise_density_rad_s_rthz) ** 2
        self._su2 = float(gyro_rate_random_walk_rad_s2_rthz) ** 2
        self._scale = float(gyro_scale_sigma)
        self._rate_scale = self._scale if rate_scale_sigma is None else float(rate_scale_sigma)
        self._rate_hint = (0.0, 0.0, 0.0)  # [rad/s] the last rate estimate (for W between steps)
        self._start_interval()

    def _start_interval(self):
        self._q_start = self.q_bi
        self._p11 = self.P[:3, :3].tolist()
        self._interval_s = 0.0
        self._angle = [0.0, 0.0, 0.0]  # [rad] sum of omega_hat dt over the interval
        self._cache_growth()

    def _cache_growth(self):
        """C = Cov(dtheta, db) and S = Cov(db) (3x3 nested lists) of the rate error db = dbeta + W dk.

        Between covariance steps the attitude error grows as dtheta - tau db (Phi12 = -I tau to
        first order), which ``attitude_sigma3_now`` adds; W is taken at the last rate estimate.
        """
        p = self.P.tolist()
        c = [row[3:6] for row in p[:3]]
        sm = [row[3:6] for row in p[3:6]]
        if self.sensitivity is not None:
            w = self._rate_hint
            # (P13 W^T)[a][i] = sum_j P[a][6 + 3 i + j] w_j; the same for P23; W P33 W^T likewise.
            pw = [[sum(p[a][6 + 3 * i + j] * w[j] for j in range(3)) for i in range(3)] for a in range(15)]
            for a in range(3):
                for i in range(3):
                    c[a][i] += pw[a][i]
            for i in range(3):
                for k in range(3):
                    sm[i][k] += pw[3 + k][i] + pw[3 + i][k] + sum(pw[6 + 3 * i + j][k] * w[j] for j in range(3))
        self._growth = (c, sm)

    def propagate(self, omega_meas_rad_s, dt_s: float) -> None:
        """Advance the quaternion by one gyro sample: omega_meas [rad/s] (floats) held over dt_s [s]."""
        px, py, pz = self._rate_hint = self.rate(omega_meas_rad_s)
        px, py, pz = px * dt_s, py * dt_s, pz * dt_s
        angle = self._angle
        angle[0] += px
        angle[1] += py
        angle[2] += pz
        self._interval_s += dt_s
        self.q_bi = qnormalize(qmul(self.q_bi, quat_from_rotvec((px, py, pz))))

    def rate(self, omega_meas_rad_s) -> tuple[float, float, float]:
        """The rate estimate omega_hat [rad/s], body axes, of a gyro reading (3 floats)."""
        bx, by, bz = self.bias
        wx, wy, wz = omega_meas_rad_s
        if self.sensitivity is None:
            return wx - bx, wy - by, wz - bz
        # (I + K)^-1 (omega_meas - beta) by the adjugate, on floats
        k0, k1, k2, k3, k4, k5, k6, k7, k8 = self.sensitivity
        a, b, c, d, e, f, g, h, i = 1.0 + k0, k1, k2, k3, 1.0 + k4, k5, k6, k7, 1.0 + k8
        ux, uy, uz = wx - bx, wy - by, wz - bz
        co0, co1, co2 = e * i - f * h, f * g - d * i, d * h - e * g
        r = 1.0 / (a * co0 + b * co1 + c * co2)
        return ((co0 * ux + (c * h - b * i) * uy + (b * f - c * e) * uz) * r,
                (co1 * ux + (a * i - c * g) * uy + (c * d - a * f) * uz) * r,
                (co2 * ux + (b * g - a * h) * uy + (a * e - b * d) * uz) * r)

    def propagate_covariance(self) -> None:
        """P <- Phi P Phi^T + Q_k over the samples since the last call (module docstring)."""
        t = self._interval_s
        if t <= 0.0:
            return
        w, x, y, z = qmul(qconj(self._q_start), self.q_bi)
        mean_rate = [a / t for a in self._angle]
        phi12 = transition_bias_block(mean_rate, t)
        # Only the attitude rows of Phi differ from I: A = [Phi11, Phi12 (, Phi13)] (3, n),
        # Phi11 = R(dq)^T, Phi13 = Phi12 W(omega_mean).
        if self.sensitivity is not None:
            phi12 = [row + [row[i] * w for i in range(3) for w in mean_rate] for row in phi12]
        p = self.P
        pad = [0.0] * (p.shape[0] - self._n_gyro)  # the measurement errors do not feed dtheta
        a = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)] + phi12[0] + pad,
                      [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)] + phi12[1] + pad,
                      [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)] + phi12[2] + pad])
        ap = matmul(a, p)
        rate2 = mean_rate[0] ** 2 + mean_rate[1] ** 2 + mean_rate[2] ** 2
        q11 = self._sv2 * t + self._su2 * t ** 3 / 3.0 + self._scale ** 2 * rate2 * t * t
        p[:3, :3] = matmul(ap, a.T)
        p[:3, 3:] = ap[:, 3:]
        q12, q22 = -0.5 * self._su2 * t * t, self._su2 * t
        for i in range(3):
            p[i, i] += q11
            p[i, i + 3] += q12
            p[i + 3, i + 3] += q22
        p[3:, :3] = p[:3, 3:].T
        if self._ce is not None:
            first, sigma, tau, turn = self._ce
            # Decorrelated by time and by the body's turn (the error's inertial part turns in body axes).
            lag = t / tau + (math.sqrt(rate2) * t / turn if turn > 0.0 else 0.0)
            self.direction_error = gauss_markov_decay(p, self.direction_error, first, sigma, lag)
        if self._coil is not None:
            at, sigma, tau = self._coil
            self.coil_calibration = gauss_markov_decay(p, (self.coil_calibration,), at, sigma, t / tau)[0]
        self._start_interval()

    def update(self, vectors=(), attitudes=()) -> tuple[float, int]:
        """One measurement update on unit vectors and measured attitudes.

        All the measurements act on the attitude error alone (H = [H_theta, 0], R
        diagonal), so the update is done in three dimensions: with the information
        J = H_theta^T R^-1 H_theta and g = H_theta^T R^-1 y (for a unit vector,
        J = (I - h h^T) / sigma^2), and M = (I + J P11)^-1 (3, 3),

            K y = P[:, :3] M g,   P+ = P - P[:, :3] M J P[:3, :],
            NIS = y^T S^-1 y = y^T R^-1 y - g^T P11 M g,

        which is the Kalman update K = P H^T S^-1 rewritten by the push-through
        identity H_theta^T (H_theta P11 H_theta^T + R)^-1 = M H_theta^T R^-1 (and
        Woodbury's for the NIS): one 3x3 inverse instead of an m x m one. P+ is the
        symmetric (non-Joseph) form, symmetrised.

        Parameters
        ----------
        vectors : sequence of (b_meas_body, r_ref_eci, sigma_rad), (..., correlated) or (..., correlated, coil)
            Unit vectors measured in body axes (3 floats), their references (ECI) and
            their white errors about each axis across the line of sight [rad]; with
            ``correlated`` true, a filter that carries the correlated error takes it as
            this vector's too (``_update_correlated``); ``coil`` (3 floats, the units of
            b_meas, body axes, or None): the coils' field subtracted from b_meas, whose
            calibration error a filter that carries it takes into this vector's.
        attitudes : sequence of (q_meas_bi_wxyz, boresight_body, sigma_cross_rad, sigma_roll_rad)
            Measured attitudes (star-tracker heads): q_BI (4 floats), the head's
            unit boresight in B, and its errors across and about it [rad]. With
            equal sigmas the boresight does not matter.

        Returns
        -------
        (nis, dof)
            The normalised innovation squared of the update and its degrees of
            freedom (2 per vector, 3 per attitude); (0.0, 0) when given nothing.
        """
        if self.P.shape[0] > self._n_gyro:
            return self._update_correlated(vectors, attitudes) if (vectors or attitudes) else (0.0, 0)
        j = [0.0] * 9
        g = [0.0, 0.0, 0.0]
        yry = 0.0
        dof = 0
        q = self.q_bi
        for b_meas, r_ref, sigma, *_ in vectors:
            bx, by, bz, nb, h, e1, e2 = line_of_sight(q, b_meas, r_ref)
            y1 = (e1[0] * bx + e1[1] * by + e1[2] * bz) / nb
            y2 = (e2[0] * bx + e2[1] * by + e2[2] * bz) / nb
            wt = 1.0 / (sigma * sigma)
            yry += wt * (y1 * y1 + y2 * y2)
            for i in range(3):  # rows of H: -e2 (residual y1) and e1 (residual y2)
                g[i] += wt * (y2 * e1[i] - y1 * e2[i])
                for k in range(3):
                    j[3 * i + k] += wt * ((i == k) - h[i] * h[k])
            dof += 2
        for q_meas, z, sigma_cross, sigma_roll in attitudes:
            yv = rotvec_from_quat(qmul(qconj(q), tuple(q_meas)))
            # R^-1 = w_c I + (w_r - w_c) z z^T
            w_c = 1.0 / (sigma_cross * sigma_cross)
            dw = 1.0 / (sigma_roll * sigma_roll) - w_c
            yz = yv[0] * z[0] + yv[1] * z[1] + yv[2] * z[2]
            for i in range(3):
                g[i] += w_c * yv[i] + dw * yz * z[i]
                for k in range(3):
                    j[3 * i + k] += (i == k) * w_c + dw * z[i] * z[k]
            yry += w_c * (yv[0] ** 2 + yv[1] ** 2 + yv[2] ** 2) + dw * yz * yz
            dof += 3
        if not dof:
            return 0.0, 0
        p = self.P
        rows = p.tolist()
        p11 = [r[:3] for r in rows[:3]]
        # I + J P11, inverted by its adjugate (3x3 on floats: cheaper than np.linalg here).
        (a, b, c), (d, e, f), (gg, hh, ii) = [
            [(i == k) + j[3 * i] * p11[0][k] + j[3 * i + 1] * p11[1][k] + j[3 * i + 2] * p11[2][k]
             for k in range(3)] for i in range(3)]
        co0, co1, co2 = e * ii - f * hh, f * gg - d * ii, d * hh - e * gg
        r = 1.0 / (a * co0 + b * co1 + c * co2)
        m = ((co0 * r, (c * hh - b * ii) * r, (b * f - c * e) * r),
             (co1 * r, (a * ii - c * gg) * r, (c * d - a * f) * r),
             (co2 * r, (b * gg - a * hh) * r, (a * e - b * d) * r))
        mg = [mi[0] * g[0] + mi[1] * g[1] + mi[2] * g[2] for mi in m]
        dx = [ri[0] * mg[0] + ri[1] * mg[1] + ri[2] * mg[2] for ri in rows]
        nis = yry - (dx[0] * g[0] + dx[1] * g[1] + dx[2] * g[2])
        mj = np.array([[mi[0] * j[k] + mi[1] * j[3 + k] + mi[2] * j[6 + k] for k in range(3)]
                       for mi in m])
        p_left = p[:, :3]
        p = p - matmul(matmul(p_left, mj), p_left.T)
        self.P = 0.5 * (p + p.T)
        self._reset(dx)
        return nis, dof

    def _update_correlated(self, vectors, attitudes) -> tuple[float, int]:
        """``update`` in m dimensions, the measurement errors' states in H (``measurements.py``)."""
        h, y, r = measurement_model(self.q_bi, vectors, attitudes, self.P.shape[0],
                                    None if self._ce is None else self._ce[0], self.direction_error,
                                    None if self._coil is None else self._coil[0], self.coil_calibration,
                                    {k: (at, self.mountings[k]) for k, at in self._mountings.items()})
        dx, self.P, nis = kalman_update(self.P, h, y, r)
        self._reset(dx.tolist())
        return nis, len(y)

    def _reset(self, dx) -> None:
        """Fold the error-state estimate dx (n floats) into the state; the error state is zero again."""
        turned = qmul(qconj(self._q_start), self.q_bi)  # the propagation so far this interval
        self.q_bi = qnormalize(qmul(self.q_bi, quat_from_rotvec(dx[:3])))
        self.bias = (self.bias[0] + dx[3], self.bias[1] + dx[4], self.bias[2] + dx[5])
        if self.sensitivity is not None:
            self.sensitivity = tuple(k + d for k, d in zip(self.sensitivity, dx[6:15]))
        if self._ce is not None:
            first = self._ce[0]
            self.direction_error = tuple(e + d for e, d in zip(self.direction_error, dx[first:first + 3]))
        if self._coil is not None:
            self.coil_calibration += dx[self._coil[0]]
        for sensor, at in self._mountings.items():
            self.mountings[sensor] = tuple(e + d for e, d in zip(self.mountings[sensor], dx[at:at + 3]))
        # Re-anchor so that the next Phi11 sees the propagation alone, not the reset.
        self._q_start = qmul(self.q_bi, qconj(turned))
        self._p11 = self.P[:3, :3].tolist()
        self._cache_growth()

    def update_vector(self, b_meas_body, r_ref, sigma_rad: float) -> float:
        """``update`` on one unit vector; returns its NIS (2 degrees of freedom)."""
        return self.update(((b_meas_body, r_ref, sigma_rad),))[0]

    def update_attitude(self, q_meas_bi_wxyz, sigma_rad: float) -> float:
        """``update`` on one measured attitude q_bi, sigma_rad about every axis; its NIS (3 dof)."""
        return self.update((), ((q_meas_bi_wxyz, (0.0, 0.0, 1.0), sigma_rad, sigma_rad),))[0]

    def attitude_sigma3_now(self) -> tuple[float, float, float] | None:
        """3-sigma [rad] of the attitude error about today's body axes, or None at a covariance step.

        Between covariance steps P refers to the body axes of the last one, tau ago. The
        error has grown since, as dtheta - tau db with db = dbeta + W dk the rate error,
        by the gyro's noise and by the scale term: P' = P11 - tau (C + C^T) + tau^2 S
        + (sigma_v^2 tau + sigma_u^2 tau^3 / 3 + s^2 |omega|^2 tau^2) I, with C and S
        from ``_cache_growth`` (first order in the turn). The error, nearly fixed in
        inertial space, also turns in body axes with the body: with D = R(dq), dq the
        turn since then, its variance about body axis i is sum_jk D_ji D_ki P'_jk.
        """
        tau = self._interval_s
        if tau <= 0.0:
            return None
        a0, a1, a2 = self._angle
        (c, sm) = self._growth
        rate2 = (a0 * a0 + a1 * a1 + a2 * a2) / (tau * tau)
        q = self._sv2 * tau + self._su2 * tau ** 3 / 3.0 + self._scale ** 2 * rate2 * tau * tau
        pp = [[self._p11[i][k] - tau * (c[i][k] + c[k][i]) + tau * tau * sm[i][k] + (q if i == k else 0.0)
               for k in range(3)] for i in range(3)]
        # dq = conj(q_start) q_bi and the columns of R(dq), inline: this runs every
        # control step at spin and tumble rates.
        sw, sx, sy, sz = self._q_start
        qw, qx, qy, qz = self.q_bi
        w = sw * qw + sx * qx + sy * qy + sz * qz
        x = sw * qx - sx * qw - sy * qz + sz * qy
        y = sw * qy + sx * qz - sy * qw - sz * qx
        z = sw * qz - sx * qy + sy * qx - sz * qw
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = pp
        xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
        cols = ((1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)),
                (2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)),
                (2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)))
        sqrt = math.sqrt
        return tuple(3.0 * sqrt(max(u * u * p00 + v * v * p11 + t * t * p22
                                    + 2.0 * (u * v * p01 + u * t * p02 + v * t * p12), 0.0))
                     for u, v, t in cols)

    def sigma3(self) -> tuple[list[float], list[float]]:
        """3-sigma of the attitude error [rad] and of the bias [rad/s], body axes, 3 floats each."""
        d = [3.0 * math.sqrt(max(v, 0.0)) for v in self.P.diagonal().tolist()]
        return d[:3], d[3:6]

    def rate_sigma3(self, omega_hat_rad_s, sample_period_s: float) -> tuple[float, float, float]:
        """3-sigma [rad/s] per body axis of the rate estimate omega_hat (3 floats) of one gyro
        sample of ``sample_period_s`` [s]: its error -(dbeta + W(omega_hat) dk + eta_v) has the
        covariance of the bias (and the sensitivity) plus the white noise sigma_v^2 / T, plus
        (s_r |omega_hat|)^2 for the scale-factor and misalignment error the state does not carry
        (``rate_scale_sigma``)."""
        wx, wy, wz = omega_hat_rad_s
        white = self._sv2 / sample_period_s + self._rate_scale ** 2 * (wx * wx + wy * wy + wz * wz)
        p = self.P
        if self.sensitivity is None:
            var = p.diagonal()[3:6].tolist()
        else:
            g = np.zeros((3, 12))
            for i in range(3):
                g[i, i] = 1.0
                g[i, 3 + 3 * i:6 + 3 * i] = omega_hat_rad_s
            var = np.einsum("ij,ij->i", matmul(g, p[3:15, 3:15]), g).tolist()
        return tuple(3.0 * math.sqrt(max(v, 0.0) + white) for v in var)
