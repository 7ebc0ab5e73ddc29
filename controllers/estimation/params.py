"""The attitude determination's own knowledge of its sensors and its tuning (section ``estimator``).

These are the flight software's numbers, separate from the sensor models they
approximate: a flight computer knows its gyro's data sheet, not its gyro.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

from controllers.checks import POSITIVE, Bound, changed_first, check_bounds, is_real, reject, store_floats

_SECTION = "estimator"
ESTIMATOR_TYPES = ("mekf", "truth")
# Bounds of what a sensor the filter models can be: a measurement sigma below a
# nanoradian is no sensor (the best star trackers reach a microradian), and gyro
# noise or bias terms above 0.1 rad/s/sqrt(Hz), 0.1 rad/s^2/sqrt(Hz) and 1 rad/s
# describe a broken gyro, as the simulation's own sensor bounds say.
_MIN_SIGMA_RAD = 1e-9
_MAX_GYRO_NOISE = 0.1
_MAX_BIAS_RAD_S = 1.0

# ADIS16460-class IMU (Analog Devices data sheet): angle random walk 0.12 deg/sqrt(h)
# -> 0.12 / 60 deg/s/sqrt(Hz); in-run bias stability 8 deg/h, taken as the bias
# wandering by that much in one hour (a rate random walk of 8 deg/h / sqrt(3600 s)).
_BIAS_STABILITY_RAD_S = math.radians(8.0 / 3600.0)  # 3.88e-5 rad/s


@dataclass(frozen=True)
class EstimatorParams:
    """Attitude determination: sensor knowledge, initial covariance, schedule and health check.

    ``type``: "mekf" (this package's filter) or "truth" (the simulation's oracle,
    which hands the flight software the true attitude: a reference for studies).
    ``magnetometer_sigma_rad`` is the error of the measured field *direction*
    against the onboard field model, not the sensor's noise alone: a 15 nT noise on
    a 20-50 uT field is 0.03-0.04 deg, but the onboard dipole departs from the real
    field by 10.8 deg RMS along a 400 km orbit (36 deg at worst, over the South
    Atlantic), and that error dominates. An onboard table of higher degree
    (``flight.field_degree``) earns a smaller figure: 6.5, 2.9, 1.35, 0.33 and
    0.10 deg RMS at degrees 2, 3, 4, 6 and 8, to which the coils' residual field
    and the orbit's drift add about a degree. Most of that error lasts minutes, and
    the filter carries it as three states (``magnetometer_correlated_sigma_rad``,
    2 deg for the default degree-8 table), leaving 1 deg as white; as white noise
    alone (2 deg) the filter claimed an attitude three times better than it had.
    With the dipole table (degree 1) use 10 deg, that table's RMS: with 5 deg
    the innovation test took the South Atlantic for a divergence in 5 of 40
    one-orbit runs.
    """

    type: str = "mekf"
    gyro_noise_density_rad_s_rthz: float = math.radians(0.12 / 60.0)  # [rad/s/sqrt(Hz)] 3.49e-5
    gyro_rate_random_walk_rad_s2_rthz: float = _BIAS_STABILITY_RAD_S / 60.0  # [rad/s^2/sqrt(Hz)]
    # [-] the gyro's scale-factor and misalignment error the state does not account for,
    # relative (1 sigma per axis): the filter adds this times the rate to its attitude noise
    # and to the rate's 3-sigma. With K carried (below) it is what K's estimate has not
    # learned: the references' systematic errors pull it. 3.5e-3 made the spin's attitude
    # and rate NEES 2-3.4 (docs/attitude_determination.md); without K, the ADIS16460's
    # +-1 deg and +-1 % read as 3 sigma give sqrt(5.8e-3^2 + 3.3e-3^2) = 6.7e-3.
    gyro_scale_sigma: float = 3.5e-3
    # [-] the same, as it enters the rate's 3-sigma alone, (s_r |omega|)^2 per axis: over 20
    # seeds of the spin in `knowledge` 2.2e-3 made the rate's NEES 3.0 where 3.5e-3 made it
    # 1.6 (the attitude's inflation also covers the references' systematic errors). Without
    # K carried set it equal to ``gyro_scale_sigma``.
    rate_scale_sigma: float = 2.2e-3
    # The gyro's sensitivity error K (scale factors and misalignments) carried in the state
    # when either prior is > 0: the 1 sigma the filter starts from, per diagonal element [-]
    # and per off-diagonal one [rad]. The ADIS16460's +-1 % and +-1 deg read as 3 sigma give
    # 3.3e-3 and 5.8e-3. A column of K is observable only while the body turns about its
    # axis: the spin axis's in the spin. 0 and 0: not carried.
    gyro_scale_factor_sigma: float = 0.01 / 3.0
    gyro_misalignment_sigma_rad: float = math.radians(1.0 / 3.0)
    # [rad] per axis across the field: the field direction's white error against the onboard
    # model (with the correlated error below carried; 2 deg was the whole of it without).
    magnetometer_sigma_rad: float = math.radians(1.0)
    # The field direction's time-correlated error against the onboard model (the table's
    # truncation, the orbit's drift, the magnetometer's bias and mounting, the coils'
    # residual), carried as three Gauss-Markov states in body axes when its sigma is > 0:
    # 1 sigma per axis [rad], correlation time [s] and correlation turn [rad] (the error's
    # inertial part turns in body axes with the body; 0: by time alone).
    magnetometer_correlated_sigma_rad: float = math.radians(2.0)
    magnetometer_correlation_time_s: float = 600.0
    magnetometer_correlation_turn_rad: float = 1.0
    # [rad] 1 sigma per axis of the magnetometer's mounting, a constant turn of its axes,
    # carried as three states of its own when > 0 (0: not carried). A mounting moves the
    # measured direction h by m x h: one turn as h sweeps round in body axes, which no one
    # displacement of h (the correlated error above) describes.
    magnetometer_mounting_sigma_rad: float = 0.0
    # The relative error of the coils' field that the flight software subtracts from the
    # magnetometer, carried as one more state where the software compensates it
    # (``flight.coil_interference``): a Gauss-Markov process of 1 sigma [-] and correlation
    # time [s]. The coils' field reaches half the Earth's at the magnetometer, so a 10 % error
    # turns the field by up to 3 deg while the dipole is held. It is the ground calibration's
    # error (5 % 1 sigma) and, where the coils saturate below the limit the software assumes,
    # their gain: a de-tumble's bang-bang dipole on coils of 0.155 A m^2 against the assumed
    # 0.2 reads as -0.3. Sigma 0: not carried.
    coil_calibration_sigma: float = 0.15
    coil_calibration_time_s: float = 600.0
    # [rad] per axis across the line of sight: the coarse Sun sensors' 3 deg
    sun_sensor_sigma_rad: float = math.radians(3.0)
    # [rad] 1 sigma per axis of the Sun sensors' mounting, a constant turn of their axes
    # carried as three states when > 0 (one unit, or the coarse set as one); 0: not carried.
    sun_sensor_mounting_sigma_rad: float = 0.0
    # [rad] a star-tracker head's error across its boresight and about it (1 sigma): the
    # NST class's data sheet, 6 and 40 arcsec.
    star_tracker_sigma_rad: float = 6.0 * math.pi / (180.0 * 3600.0)
    star_tracker_roll_sigma_rad: float = 40.0 * math.pi / (180.0 * 3600.0)
    initial_bias_sigma_rad_s: float = _BIAS_STABILITY_RAD_S  # [rad/s] per axis, 1 sigma
    # [rad] added in quadrature per axis to the static solution's attitude covariance.
    initial_attitude_sigma_rad: float = 0.0
    min_vector_angle_deg: float = 20.0  # [deg] least Sun-field angle for the static solution
    period_s: float = 1.0  # [s] covariance propagation and measurement updates
    fine_sigma3_rad: float = math.radians(1.0)  # [rad] AD_FINE: every axis's 3-sigma below this
    divergence_window: int = 60  # [updates] window of the innovation test
    # Mean NIS per degree of freedom over the window above this: diverged. A
    # consistent filter gives 1 (chi-square 99.9 % bound for 120 dof: 1.4); 9 leaves
    # room for onboard models up to three times worse than their sigma.
    divergence_nis_per_dof: float = 9.0
    diverged_sigma3_rad: float = math.pi  # [rad] an attitude 3-sigma beyond this: diverged
    # The field's correlated error estimated beyond this many of its sigmas: diverged. A
    # fault (a magnetometer bias of tens of uT) would otherwise be taken into that state,
    # the innovations would stay small and the attitude would be wrong unseen.
    diverged_direction_error_sigmas: float = 5.0

    _SIGMA: ClassVar[Bound] = Bound(_MIN_SIGMA_RAD, math.pi, why="1 sigma")
    BOUNDS: ClassVar[dict[str, Bound]] = {
        "gyro_noise_density_rad_s_rthz": Bound(0.0, _MAX_GYRO_NOISE),
        "gyro_rate_random_walk_rad_s2_rthz": Bound(0.0, _MAX_GYRO_NOISE),
        "gyro_scale_sigma": Bound(0.0, 0.1), "rate_scale_sigma": Bound(0.0, 0.1),
        "gyro_scale_factor_sigma": Bound(0.0, 0.1, why="0: not estimated"),
        "gyro_misalignment_sigma_rad": Bound(0.0, 0.1, why="0: not estimated"),
        "initial_attitude_sigma_rad": Bound(0.0, math.pi),
        "magnetometer_correlated_sigma_rad": Bound(0.0, math.pi, why="0: not carried"),
        "magnetometer_correlation_time_s": POSITIVE,
        "magnetometer_correlation_turn_rad": Bound(0.0, None, why="0: time alone"),
        "coil_calibration_sigma": Bound(0.0, 1.0, why="0: not carried"),
        "coil_calibration_time_s": POSITIVE,
        "magnetometer_sigma_rad": _SIGMA, "sun_sensor_sigma_rad": _SIGMA, "star_tracker_sigma_rad": _SIGMA,
        "sun_sensor_mounting_sigma_rad": Bound(0.0, 0.1, why="0: not carried"),
        "magnetometer_mounting_sigma_rad": Bound(0.0, 0.1, why="0: not carried"),
        "star_tracker_roll_sigma_rad": _SIGMA,
        "fine_sigma3_rad": Bound(_MIN_SIGMA_RAD, math.pi),
        "initial_bias_sigma_rad_s": Bound(0.0, _MAX_BIAS_RAD_S, low_open=True),
        "period_s": POSITIVE,
        "min_vector_angle_deg": Bound(1.0, 90.0, why="TRIAD needs 1 deg at least"),
        "divergence_window": Bound(1, None, why="updates"),
        "divergence_nis_per_dof": Bound(1.0, None, low_open=True, why="a consistent filter's mean is 1"),
        "diverged_direction_error_sigmas": Bound(1.0, None, why="sigmas of the correlated error"),
    }

    def __post_init__(self):
        if self.type not in ESTIMATOR_TYPES:
            reject(_SECTION, "type", self.type, "one of " + ", ".join(map(repr, ESTIMATOR_TYPES)))
        check_bounds(self, _SECTION)
        if not (is_real(self.diverged_sigma3_rad) and self.fine_sigma3_rad < self.diverged_sigma3_rad):
            named, other = changed_first(self, ("diverged_sigma3_rad", "fine_sigma3_rad"))
            reject(_SECTION, named, getattr(self, named), "fine_sigma3_rad < diverged_sigma3_rad "
                   f"({other} = {getattr(self, other)!r})")
        store_floats(self, [f.name for f in fields(self) if f.name not in ("type", "divergence_window")])
