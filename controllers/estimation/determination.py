"""The flight software's attitude determination: readings and onboard references in, Navigation out.

Once per control step, ``AttitudeDetermination.update``:

1. **Initialises** from a star-tracker solution, the first step one comes (the
   head's covariance as the initial attitude covariance), or else from the static
   solution (QUEST on the Sun and the field, weighted by 1/sigma^2, with Shuster's
   covariance as the initial attitude covariance) the first step the Sun is valid
   and the measured Sun and field are at least ``min_vector_angle_deg`` apart (in
   body axes and in the references).
   *Fallback*: until then there is no estimate (``AD_NONE``): the gyro still gives
   the body rate, so rate laws (B-dot, rate damping) fly, and the laws that need the
   attitude wait. A field-only start would leave the rotation about the field free
   over half a turn, beyond what a linearised filter can be trusted with, and the
   geometry always comes: the Sun returns after at most an eclipse (~35 min), and
   the Sun-field angle changes along the orbit. After ``reset()`` it starts over.
2. **Filters** with the MEKF (``mekf.py``): the quaternion every control step on the
   gyro (its mean over the step, exact for a constant rate: at a 35 rpm tumble a
   step turns 0.37 rad); the covariance and the measurement updates every
   ``period_s``: the Sun when valid, the field always (so through eclipse on the
   magnetometer and gyro alone); and each star-tracker solution at the step it comes,
   whatever the schedule (a head's clock is its own: a solution held to the next
   scheduled update would be a measurement of an attitude the body has turned from).
3. **Checks its health** after each update: ``AD_DIVERGED`` when the state or
   covariance is not finite, an attitude 3-sigma exceeds ``diverged_sigma3_rad``, or
   the mean normalised innovation squared per degree of freedom over the last
   ``divergence_window`` updates exceeds ``divergence_nis_per_dof``. A diverged filter
   stays diverged, and stops updating, until ``reset()``. With the field's correlated error
   carried, also when its estimate exceeds ``diverged_direction_error_sigmas`` of its sigma. Otherwise ``AD_FINE`` when
   every attitude 3-sigma is within ``fine_sigma3_rad``, else ``AD_COARSE``.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from controllers.base import AD_COARSE, AD_DIVERGED, AD_FINE, AD_NONE, Navigation, SensorReadings
from controllers.checks import check_positive
from controllers.estimation.measurements import head_covariance
from controllers.estimation.mekf import MultiplicativeEKF, sensitivity_prior
from controllers.estimation.params import EstimatorParams
from controllers.estimation.wahba import quest, quest_covariance


def _frozen(values) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.flags.writeable = False
    return a


_IDENTITY = (1.0, 0.0, 0.0, 0.0)


class AttitudeDetermination:
    """Attitude determination for one spacecraft (see the module docstring).

    Parameters
    ----------
    params : EstimatorParams
    control_period_s : float
        [s] the period of ``update`` calls; the filter updates every
        ``round(period_s / control_period_s)`` calls (at least every call).
    coil_compensated : bool
        The flight software subtracts the coils' field from the magnetometer (and says so in
        ``SensorReadings.coil_field_body_t``): the filter carries that calibration's error
        when ``params.coil_calibration_sigma`` > 0.
    """

    def __init__(self, params: EstimatorParams, control_period_s: float, coil_compensated: bool = False):
        check_positive("control", "period_s", control_period_s, "a control period > 0 s")
        self.params = params
        self.control_period_s = float(control_period_s)
        self._steps_per_update = max(1, round(params.period_s / control_period_s))
        self._sin_min_angle = math.sin(math.radians(params.min_vector_angle_deg))
        self._field_correlated = params.magnetometer_correlated_sigma_rad > 0.0
        self._coil_state = coil_compensated and params.coil_calibration_sigma > 0.0
        # The sensors' mounting turns carried, sensor -> 1 sigma per axis [rad], in state order.
        self._mountings = {sensor: sigma for sensor, sigma in (("field", params.magnetometer_mounting_sigma_rad),
                                                               ("sun", params.sun_sensor_mounting_sigma_rad))
                           if sigma > 0.0}
        self._none_sigma3 = _frozen((math.pi,) * 3)
        self._none_bias_sigma3 = _frozen((3.0 * params.initial_bias_sigma_rad_s,) * 3)
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next steps initialise again from the static solution."""
        self.filter: MultiplicativeEKF | None = None
        self.status = AD_NONE
        self.last_nis: tuple[float, int] = (0.0, 0)  # (NIS, dof) of the last update
        self._window: deque = deque()
        self._window_nis = 0.0
        self._window_dof = 0
        self._count = 0
        self._prev_gyro = None
        self._t_prev = None
        self._bias = _frozen((0.0, 0.0, 0.0))
        self._att_sigma3 = self._none_sigma3
        self._bias_sigma3 = self._none_bias_sigma3

    def update(self, readings: SensorReadings, b_ref_eci_t: np.ndarray, sun_ref_eci: np.ndarray,
               q_oi_wxyz: np.ndarray, omega_oi_eci_rad_s: np.ndarray, *,
               mag_valid: bool = True) -> Navigation:
        """One control step: propagate, update when due, check health, return the Navigation.

        Parameters
        ----------
        readings : SensorReadings
            This step's measurements (body axes).
        b_ref_eci_t : ndarray (3,)
            [T] the onboard field model at the spacecraft, ECI.
        sun_ref_eci : ndarray (3,)
            Unit Sun direction from the onboard ephemeris, ECI.
        q_oi_wxyz : ndarray (4,)
            The onboard orbit frame O relative to ECI.
        omega_oi_eci_rad_s : ndarray (3,)
            [rad/s] the rate of O relative to ECI, ECI axes.
        mag_valid : bool
            False when the magnetometer is not to be used this step (the coils on).
        """
        gyro = readings.omega_body_rad_s.tolist()
        t = readings.t_s
        f = self.filter
        if f is None:
            self._try_initialise(readings, b_ref_eci_t, sun_ref_eci, mag_valid)
        else:
            dt = t - self._t_prev
            if not dt > 0.0:
                raise ValueError(f"attitude determination: t_s = {t!r} is not allowed: "
                                 f"expected a time after the previous step's {self._t_prev!r} s")
            p = self._prev_gyro
            # The mean of the samples at both ends: the rate over the step to second order.
            f.propagate((0.5 * (p[0] + gyro[0]), 0.5 * (p[1] + gyro[1]), 0.5 * (p[2] + gyro[2])), dt)
            self._count += 1
            due = self._count >= self._steps_per_update
            if (due or readings.star_solutions) and self.status != AD_DIVERGED:
                if due:
                    self._count = 0
                self._measure(readings, b_ref_eci_t, sun_ref_eci, mag_valid, with_vectors=due)
        self._prev_gyro = gyro
        self._t_prev = t
        return self._navigation(readings, gyro, q_oi_wxyz, omega_oi_eci_rad_s)

    def _rate_sigma3(self, f, rate) -> np.ndarray:
        """The rate estimate's 3-sigma: the filter's, or before it the prior bias and the noise."""
        p = self.params
        if f is None or self.status == AD_DIVERGED:
            white = p.gyro_noise_density_rad_s_rthz ** 2 / self.control_period_s
            return np.full(3, 3.0 * math.sqrt(p.initial_bias_sigma_rad_s ** 2 + white))
        return np.array(f.rate_sigma3(rate, self.control_period_s))

    # ------------------------------------------------------------ initialisation

    def _try_initialise(self, readings, b_ref_eci_t, sun_ref_eci, mag_valid) -> None:
        if readings.star_solutions:
            self._start_from_star(readings.star_solutions[0])
            return
        if not (readings.sun_valid and mag_valid):
            return
        sun_b = readings.sun_body.tolist()
        mag_b = readings.b_body_t.tolist()
        sun_r = sun_ref_eci.tolist()
        mag_r = b_ref_eci_t.tolist()
        if not (all(map(math.isfinite, sun_b + mag_b + sun_r + mag_r))):
            return
        if not (self._separated(sun_b, mag_b) and self._separated(sun_r, mag_r)):
            return
        p = self.params
        b = np.array((sun_b, mag_b))
        r = np.array((sun_r, mag_r))
        sig = (p.sun_sensor_sigma_rad, p.magnetometer_sigma_rad)
        self._start(quest(b, r, (sig[0] ** -2, sig[1] ** -2)), quest_covariance(b, sig))

    def _start_from_star(self, solution) -> None:
        """The filter from one head's solution, with its covariance, R = s_c^2 (I - z z^T) + s_r^2 z z^T."""
        p = self.params
        cov = head_covariance(solution.boresight_body, p.star_tracker_sigma_rad, p.star_tracker_roll_sigma_rad)
        self._start(tuple(solution.q_bi_wxyz.tolist()), cov)

    def _start(self, q_bi_wxyz, attitude_cov: np.ndarray) -> None:
        """The filter from attitude ``q_bi_wxyz`` and its covariance (3, 3); bias (and K) at their priors."""
        p = self.params
        carried = p.gyro_scale_factor_sigma > 0.0 or p.gyro_misalignment_sigma_rad > 0.0
        n = 15 if carried else 6
        sigma_c = p.magnetometer_correlated_sigma_rad
        mounts = self._mountings
        extra = 3 * self._field_correlated + self._coil_state + 3 * len(mounts)
        cov = np.zeros((n + extra, n + extra))
        cov[:3, :3] = attitude_cov + p.initial_attitude_sigma_rad ** 2 * np.eye(3)
        cov[3:6, 3:6] = p.initial_bias_sigma_rad_s ** 2 * np.eye(3)
        if carried:
            cov[6:15, 6:15] = np.diag(sensitivity_prior(p.gyro_scale_factor_sigma, p.gyro_misalignment_sigma_rad))
        if self._field_correlated:
            cov[n:n + 3, n:n + 3] = sigma_c ** 2 * np.eye(3)
        at = n + 3 * self._field_correlated
        if self._coil_state:
            cov[at, at] = p.coil_calibration_sigma ** 2
            at += 1
        for sigma in mounts.values():
            cov[at:at + 3, at:at + 3] = sigma ** 2 * np.eye(3)
            at += 3
        self.filter = MultiplicativeEKF(q_bi_wxyz, (0.0, 0.0, 0.0), cov, p.gyro_noise_density_rad_s_rthz,
                                        p.gyro_rate_random_walk_rad_s2_rthz, p.gyro_scale_sigma,
                                        sensitivity=(0.0,) * 9 if carried else None,
                                        correlated_error=(sigma_c, p.magnetometer_correlation_time_s,
                                                          p.magnetometer_correlation_turn_rad)
                                        if self._field_correlated else None,
                                        coil_calibration=(p.coil_calibration_sigma, p.coil_calibration_time_s)
                                        if self._coil_state else None,
                                        rate_scale_sigma=p.rate_scale_sigma, mounting_sigmas=mounts)
        self._count = 0
        self._assess()

    def _separated(self, u, v) -> bool:
        """|u x v| >= sin(min angle) |u| |v|: at least the least angle from (anti)parallel."""
        cx = u[1] * v[2] - u[2] * v[1]
        cy = u[2] * v[0] - u[0] * v[2]
        cz = u[0] * v[1] - u[1] * v[0]
        nu = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        nv = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        return math.sqrt(cx * cx + cy * cy + cz * cz) >= self._sin_min_angle * nu * nv > 0.0

    # ------------------------------------------------------------ updates and health

    def _measure(self, readings, b_ref_eci_t, sun_ref_eci, mag_valid, with_vectors: bool = True) -> None:
        """Propagate the covariance to now; update on the star solutions, and on the Sun and field if
        ``with_vectors``."""
        f = self.filter
        p = self.params
        f.propagate_covariance()
        vectors = []
        if with_vectors and readings.sun_valid:
            sun_b = readings.sun_body.tolist()
            if all(map(math.isfinite, sun_b)):
                vectors.append((sun_b, sun_ref_eci.tolist(), p.sun_sensor_sigma_rad)
                               + ((False, None, "sun") if "sun" in self._mountings else ()))
        if with_vectors and mag_valid:
            mag_b = readings.b_body_t.tolist()
            mag_r = b_ref_eci_t.tolist()
            if all(map(math.isfinite, mag_b + mag_r)) and any(mag_b) and any(mag_r):
                coil = readings.coil_field_body_t
                vectors.append((mag_b, mag_r, p.magnetometer_sigma_rad, self._field_correlated,
                                None if coil is None else coil.tolist())
                               + (("field",) if "field" in self._mountings else ()))
        attitudes = [(s.q_bi_wxyz.tolist(), s.boresight_body, p.star_tracker_sigma_rad,
                      p.star_tracker_roll_sigma_rad) for s in readings.star_solutions]
        nis, dof = f.update(vectors, attitudes)
        self.last_nis = (nis, dof)
        if dof:
            window = self._window
            window.append((nis, dof))
            self._window_nis += nis
            self._window_dof += dof
            if len(window) > p.divergence_window:
                old_nis, old_dof = window.popleft()
                self._window_nis -= old_nis
                self._window_dof -= old_dof
        self._assess()

    def _assess(self) -> None:
        """Set the status from the state, the covariance and the innovation window."""
        f = self.filter
        p = self.params
        att3, bias3 = f.sigma3()
        worst = max(att3)
        finite = math.isfinite(sum(f.q_bi) + sum(f.bias) + sum(att3) + sum(bias3))
        inconsistent = (len(self._window) >= p.divergence_window
                        and self._window_nis > p.divergence_nis_per_dof * self._window_dof)
        if self._field_correlated:  # a field error beyond its model: a fault taken into that state
            ex, ey, ez = f.direction_error
            limit = p.diverged_direction_error_sigmas * p.magnetometer_correlated_sigma_rad
            inconsistent = inconsistent or not ex * ex + ey * ey + ez * ez <= limit * limit
        if not finite or inconsistent or not worst <= p.diverged_sigma3_rad:
            self.status = AD_DIVERGED
            if not finite:  # keep the outputs finite: the estimate is flagged, not NaN
                f.q_bi, f.bias = _IDENTITY, (0.0, 0.0, 0.0)
                f.sensitivity = None if f.sensitivity is None else (0.0,) * 9
                f.direction_error = (0.0, 0.0, 0.0)
                f.coil_calibration = 0.0
                self._att_sigma3 = self._none_sigma3
                self._bias_sigma3 = self._none_bias_sigma3
                self._bias = _frozen((0.0, 0.0, 0.0))
                return
        elif worst <= p.fine_sigma3_rad:
            self.status = AD_FINE
        else:
            self.status = AD_COARSE
        self._att_sigma3, self._bias_sigma3 = _frozen(att3), _frozen(bias3)
        self._bias = _frozen(f.bias)

    # ------------------------------------------------------------ output

    def _navigation(self, readings, gyro, q_oi_wxyz, omega_oi_eci_rad_s) -> Navigation:
        f = self.filter
        if f is None:
            q, rate = _IDENTITY, gyro
        else:
            q, rate = f.q_bi, f.rate(gyro)
        # q_bo = conj(q_oi) q_bi and omega_oi in body axes = R(q_bi)^T omega_oi_eci, inline:
        # this runs every control step.
        ow, ox, oy, oz = q_oi_wxyz.tolist()
        w, x, y, z = q
        bo = (ow * w + ox * x + oy * y + oz * z, ow * x - ox * w - oy * z + oz * y,
              ow * y + ox * z - oy * w - oz * x, ow * z - ox * y + oy * x - oz * w)
        if bo[0] < 0.0:
            bo = (-bo[0], -bo[1], -bo[2], -bo[3])
        vx, vy, vz = omega_oi_eci_rad_s.tolist()
        tx, ty, tz = 2.0 * (z * vy - y * vz), 2.0 * (x * vz - z * vx), 2.0 * (y * vx - x * vy)
        return Navigation(
            readings.t_s,
            np.array(rate),
            readings.b_body_t, readings.sun_body, readings.sun_valid, readings.wheel_speed_rad_s,
            np.array(bo),
            np.array((vx + w * tx - y * tz + z * ty, vy + w * ty - z * tx + x * tz,
                      vz + w * tz - x * ty + y * tx)),
            np.array(q), self._bias, self._attitude_sigma3(f), self._bias_sigma3, self.status,
            self._rate_sigma3(f, rate),
            None if f is None or f.sensitivity is None else np.array(f.sensitivity).reshape(3, 3))

    def _attitude_sigma3(self, f) -> np.ndarray:
        """The attitude 3-sigma about the current body axes (turned since the last update)."""
        if f is None or self.status == AD_DIVERGED:
            return self._att_sigma3
        now = f.attitude_sigma3_now()
        return self._att_sigma3 if now is None else np.array(now)
