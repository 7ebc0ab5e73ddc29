"""The record schema: every array a run leaves, its shape, unit and meaning, in one place.

Three kinds of field:

- **step** fields are written by the simulator at each recorded control step;
- **derived** fields are computed from them, vectorised, after the run
  (``derived_records``);
- **particle** fields sample the loose bed at their own, sparser records
  (``particles_record_index``).

The Parquet and npz writers (``aosat_mj.outputs.recording``) and the Rerun writer
(``aosat_mj.outputs.rerun_writer``) read names, shapes and components from here.
Frames: ``_eci`` is ECI, ``_body`` the bus axes B; quaternions are scalar
first (``_wxyz``); ``q_bi`` turns body vectors into ECI.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from aosat_mj.rotations import euler321_from_matrix, quat_conj_wxyz, quat_mul_wxyz, quat_to_matrix_wxyz
from controllers.smallmat import sym_eig3
from controllers import elementwise
from controllers.base import AD_STATUS_NAMES
from controllers.mode_manager import MODES


@dataclass(frozen=True)
class Field:
    """One record: trailing shape after the time axis (None: the particle count P), dtype, meaning.

    ``doc`` ends with the unit in brackets, ``[rad/s]``; a record without one is
    dimensionless (quaternions, unit vectors, flags). ``names``: what each value of
    an enumerated record means, value k the k-th name.
    """

    shape: tuple[int | None, ...]
    doc: str
    dtype: type = float
    names: tuple[str, ...] | None = None

    @property
    def components(self) -> tuple[str, ...]:
        """Column suffixes of a flat table: w x y z, x y z, xx ... zz; () for a scalar."""
        return components_of(self.shape)

    @property
    def unit(self) -> str:
        """The unit of ``doc``'s last bracket, or "1" (dimensionless)."""
        found = re.findall(r"\[([^\]]+)\]", self.doc)
        return found[-1] if found else "1"


def components_of(shape: tuple) -> tuple[str, ...]:
    """Column suffixes for a record of trailing ``shape``, as the flat tables name them."""
    if shape == ():
        return ()
    if shape == (4,):
        return ("w", "x", "y", "z")
    if shape == (3,):
        return ("x", "y", "z")
    if shape == (3, 3):
        return tuple(a + b for a in "xyz" for b in "xyz")
    if len(shape) == 1 and shape[0] is not None:
        return tuple(str(i) for i in range(shape[0]))
    return ()  # a per-particle array: no flat columns


STEP_FIELDS: dict[str, Field] = {
    "t_s": Field((), "time since the epoch [s]"),
    "q_bi_wxyz": Field((4,), "attitude, body to ECI"),
    "omega_bi_body_rad_s": Field((3,), "bus rate relative to ECI, body axes [rad/s]"),
    "wheel_speed_rpm": Field((), "rotor speed relative to the bus about +x [rpm]"),
    "wheel_torque_nm": Field((), "motor torque on the rotor about +x [N m]; the bus feels minus it"),
    "dipole_cmd_body_am2": Field((3,), "magnetorquer dipole applied: the coil driver's, within the coils' "
                                       "limits [A m^2]"),
    "dipole_law_body_am2": Field((3,), "magnetorquer dipole the law asked for, before the coil driver scaled "
                                       "it into the coils' box (a torque as B x tau / |B|^2) [A m^2]"),
    "tau_mtq_body_nm": Field((3,), "magnetorquer torque m x B at the step [N m]"),
    "tau_gg_body_nm": Field((3,), "gravity-gradient torque [N m]"),
    "tau_drag_body_nm": Field((3,), "aerodynamic torque [N m]"),
    "tau_srp_body_nm": Field((3,), "solar radiation pressure torque [N m]"),
    "tau_res_body_nm": Field((3,), "residual-dipole torque [N m]"),
    "b_body_t": Field((3,), "true geomagnetic field, body axes [T]"),
    "sun_body": Field((3,), "true Sun direction, body axes (unit)"),
    "eclipse": Field((), "in the Earth's shadow", bool),
    "mode": Field((), "ACS mode", np.int16, MODES),
    "b_meas_body_t": Field((3,), "magnetometer reading, coils' field and errors included [T]"),
    "sun_valid": Field((), "the Sun sensor has a reading (in sunlight and in its field of view)", bool),
    "gyro_bias_rad_s": Field((3,), "true gyro bias, body axes [rad/s]"),
    "q_bi_est_wxyz": Field((4,), "estimated attitude, body to ECI"),
    "omega_bi_est_body_rad_s": Field((3,), "estimated rate: the gyro corrected by the estimated bias "
                                            "(and scale factor, when carried) [rad/s]"),
    "gyro_bias_est_rad_s": Field((3,), "estimated gyro bias, body axes [rad/s]"),
    "attitude_sigma3_rad": Field((3,), "3-sigma attitude error the estimator claims, body axes [rad]"),
    "gyro_bias_sigma3_rad_s": Field((3,), "3-sigma bias error the estimator claims [rad/s]"),
    "rate_sigma3_rad_s": Field((3,), "3-sigma rate error the estimator claims, body axes [rad/s]; 0 when "
                                     "it gives none"),
    "gyro_sensitivity_est": Field((3, 3), "estimated gyro sensitivity error K, reading (I + K) omega + bias: "
                                          "scale factors on the diagonal, misalignments off it [-]; 0 when "
                                          "the filter does not carry it"),
    "ad_status": Field((), "attitude determination's status", np.int8, AD_STATUS_NAMES),
    "star_gap_s": Field((), "time since the last star-tracker solution from any head, since the start "
                            "before the first (and throughout with no head fitted) [s]"),
    "com_body_m": Field((3,), "system centre of mass, body axes from the bus origin [m]"),
    "inertia_body_kgm2": Field((3, 3), "system inertia about its centre of mass, body axes [kg m^2]"),
    "h_bus_eci_nms": Field((3,), "bus angular momentum about the system CoM, ECI [N m s]"),
    "h_wheel_eci_nms": Field((3,), "wheel angular momentum about the system CoM, ECI [N m s]"),
    "h_regolith_eci_nms": Field((3,), "regolith angular momentum about the system CoM, ECI [N m s]"),
    "h_total_eci_nms": Field((3,), "total angular momentum about the system CoM, ECI [N m s]"),
    "kinetic_energy_j": Field((), "kinetic energy about the system CoM [J]"),
    "kinetic_energy_bus_j": Field((), "the bus's part of it [J]"),
    "kinetic_energy_wheel_j": Field((), "the wheel's part of it [J]"),
    "kinetic_energy_regolith_j": Field((), "the regolith's part of it [J]"),
    "energy_dissipated_bed_j": Field((), "work in less the rise in kinetic energy since the bed "
                                         "went loose [J]; 0 while stowed"),
    "r_eci_m": Field((3,), "orbit position [m]"),
    "regolith_com_body_m": Field((3,), "regolith centre of mass, body axes from the bus origin [m]"),
}

DERIVED_FIELDS: dict[str, Field] = {
    "q_bo_wxyz": Field((4,), "attitude, body to orbit frame O, w >= 0"),
    "attitude_error_body_rad": Field((3,), "estimate less truth: rotation vector of q_true* q_est, "
                                           "body axes [rad]"),
    "attitude_error_rad": Field((), "angle between the estimated and true attitude [rad]"),
    "rate_error_body_rad_s": Field((3,), "estimated less true omega_BI, body axes [rad/s]"),
    "gyro_bias_error_rad_s": Field((3,), "estimated less true gyro bias [rad/s]"),
    "omega_bo_body_rad_s": Field((3,), "bus rate relative to O, body axes [rad/s]"),
    "euler321_bo_rad": Field((3,), "yaw, pitch, roll of B relative to O [rad]"),
    "nadir_body": Field((3,), "nadir direction, body axes (unit)"),
    "principal_moments_kgm2": Field((3,), "principal moments, ascending [kg m^2]"),
    "major_axis_tilt_deg": Field((), "major principal axis from body x [deg]"),
    "coning_deg": Field((), "rate vector omega_BI from body x [deg]"),
    "coning_bo_deg": Field((), "rate vector omega_BO from body x [deg], as the fail-safe sees it"),
    "wheel_speed_margin_rpm": Field((), "wheel speed limit less |wheel speed| [rpm]"),
    "wobble_deg": Field((), "body x from its mean inertial direction over a spin period [deg]"),
    "bed_centrifugal_accel_m_s2": Field((), "centrifugal gravity at the bed's centre [m/s^2]"),
    "bed_gravity_direction_error_deg": Field((), "that gravity from the ideal radial direction [deg]"),
    "bed_tangential_accel_m_s2": Field((), "tangential (Euler) acceleration at the bed's centre [m/s^2]"),
}

PARTICLE_FIELDS: dict[str, Field] = {
    "particles_record_index": Field((), "record row of each particle sample", np.int64),
    "particles_body_m": Field((None, 3), "particle centres, body axes from the bus origin [m]",
                              np.float32),
    "particles_speed_rel_m_s": Field((None,), "particle speed relative to the bus [m/s]", np.float32),
    "particles_vel_rel_body_m_s": Field((None, 3), "particle velocity relative to the bus, body axes [m/s]",
                                        np.float32),
}

FIELDS: dict[str, Field] = {**STEP_FIELDS, **DERIVED_FIELDS, **PARTICLE_FIELDS}

# Particle samples: every 5th record (0.5 s at 10 Hz: the grains move mm/s), at most ~2000.
PARTICLE_STRIDE_MIN = 5
PARTICLE_SAMPLES_MAX = 2000


def allocate(n_rows: int) -> dict[str, np.ndarray]:
    """Zeroed step-field columns for ``n_rows`` records."""
    return {name: np.zeros((n_rows, *f.shape), dtype=f.dtype) for name, f in STEP_FIELDS.items()}


class ParticleSamples:
    """The loose bed's particle samples, preallocated: (rows, P, 3) positions and velocities."""

    def __init__(self, n_records: int, n_particles: int):
        self.stride = max(PARTICLE_STRIDE_MIN, math.ceil(n_records / PARTICLE_SAMPLES_MAX))
        rows = n_records // self.stride + 2 if n_particles else 0
        self._pos = np.full((rows, n_particles, 3), np.nan, dtype=np.float32)
        self._speed = np.full((rows, n_particles), np.nan, dtype=np.float32)
        self._vel = np.full((rows, n_particles, 3), np.nan, dtype=np.float32)
        self._index: list[int] = []

    def due(self, i_rec: int, last: bool) -> bool:
        return i_rec % self.stride == 0 or last

    def add(self, i_rec: int, pos_body_m: np.ndarray, vel_rel_body_m_s: np.ndarray,
            speed_m_s: np.ndarray) -> None:
        n = len(self._index)
        self._pos[n], self._vel[n], self._speed[n] = pos_body_m, vel_rel_body_m_s, speed_m_s
        self._index.append(i_rec)

    def arrays(self) -> dict[str, np.ndarray]:
        """The particle fields, or {} when no sample was taken."""
        n = len(self._index)
        if not n:
            return {}
        return {"particles_record_index": np.array(self._index), "particles_body_m": self._pos[:n],
                "particles_speed_rel_m_s": self._speed[:n], "particles_vel_rel_body_m_s": self._vel[:n]}


# ---------------------------------------------------------------- derived records


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between the rows of ``a`` and ``b`` (n, 3) [deg]; NaN where either is zero."""
    norm = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    ok = norm > 0
    cos = np.divide(np.sum(a * b, axis=1), norm, out=np.full(len(a), np.nan), where=ok)
    # atan2 of |a x b| and a.b keeps small angles accurate, where arccos loses them.
    sin = np.divide(np.linalg.norm(np.cross(a, b), axis=1), norm, out=np.full(len(a), np.nan), where=ok)
    angle = np.full(len(a), np.nan)
    angle[ok] = np.rad2deg(elementwise.arctan2(sin[ok], cos[ok]))
    return angle


def wobble_deg(axis_eci: np.ndarray, t_s: np.ndarray, window_s: float) -> np.ndarray:
    """Wobble of a body axis about its mean inertial direction [deg], (n,).

    ``axis_eci`` (n, 3) is the unit axis (body x) in ECI at times ``t_s`` (n,)
    [s], equally spaced. Its mean direction at each time is the normalised mean
    over a centred window of ``window_s`` (one spin period: any coning about a
    fixed direction averages out over it), shortened at the ends of the run.
    For a pure spin about body x the axis is fixed and the wobble is zero; for
    a torque-free axisymmetric body coning at half-angle theta about its
    momentum it is theta.
    """
    n = len(t_s)
    if n < 2:
        return np.zeros(n)
    half = max(1, int(round(0.5 * window_s / float(t_s[1] - t_s[0]))))
    csum = np.vstack([np.zeros((1, 3)), np.cumsum(axis_eci, axis=0)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    mean = csum[hi] - csum[lo]
    return angle_deg(axis_eci, mean)


def _cone_deg(omega: np.ndarray) -> np.ndarray:
    return np.rad2deg(elementwise.arctan2(np.linalg.norm(omega[:, 1:], axis=1), omega[:, 0]))


def attitude_error(q_true_wxyz: np.ndarray, q_est_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The estimate's error: the rotation vector of dq = q_true* q_est in body axes [rad], (N, 3),
    and its angle [rad], (N,), in [0, pi]; the sign of dq is taken with w >= 0."""
    dq = quat_mul_wxyz(quat_conj_wxyz(q_true_wxyz), q_est_wxyz)
    dq *= np.where(dq[:, :1] < 0, -1.0, 1.0)
    vec_norm = np.linalg.norm(dq[:, 1:], axis=1)
    angle = 2.0 * elementwise.arctan2(vec_norm, dq[:, 0])
    # angle / sin(angle / 2), which tends to 2 as the error vanishes.
    scale = np.where(vec_norm > 1e-12, angle / np.where(vec_norm > 1e-12, vec_norm, 1.0), 2.0)
    return dq[:, 1:] * scale[:, None], angle


def derived_records(records: dict[str, np.ndarray], environment, wheel_max_speed_rpm: float,
                    wobble_window_s: float) -> dict[str, np.ndarray]:
    """The derived fields of a run, computed vectorised from its step fields.

    ``environment`` is the run's ``OrbitEnvironment``; ``wobble_window_s`` one
    period of the spin target [s].
    """
    t = records["t_s"]
    if len(t) == 0:
        return {}
    env = environment.at_times(t)
    q_bi = records["q_bi_wxyz"]
    q_bo = quat_mul_wxyz(quat_conj_wxyz(env["q_oi_wxyz"]), q_bi)
    q_bo *= np.where(q_bo[:, :1] < 0, -1.0, 1.0)
    rot_bi = quat_to_matrix_wxyz(q_bi)
    omega_oi_body = np.einsum("nji,nj->ni", rot_bi, env["omega_oi_eci_rad_s"])
    r = env["r_eci_m"]
    omega = records["omega_bi_body_rad_s"]
    omega_bo = omega - omega_oi_body
    moments, axes = sym_eig3(records["inertia_body_kgm2"])
    major = axes[:, :, 2]  # ascending: the major axis is the last column
    # The gravity the bed feels in the bus: centrifugal -omega x (omega x rho) and tangential
    # -omega_dot x rho at its centre, rho from the system CoM (the spin axis passes through it).
    rho = records["regolith_com_body_m"] - records["com_body_m"]
    centrifugal = -np.cross(omega, np.cross(omega, rho))
    omega_dot = np.gradient(omega, t, axis=0) if len(t) > 1 else np.zeros_like(omega)
    # A perfect spin about body x pulls the bed straight out from the axis, along rho_yz.
    ideal = rho * np.array([0.0, 1.0, 1.0])
    att_err_body, att_err = attitude_error(q_bi, records["q_bi_est_wxyz"])
    return {
        "q_bo_wxyz": q_bo,
        "attitude_error_body_rad": att_err_body,
        "attitude_error_rad": att_err,
        "rate_error_body_rad_s": records["omega_bi_est_body_rad_s"] - omega,
        "gyro_bias_error_rad_s": records["gyro_bias_est_rad_s"] - records["gyro_bias_rad_s"],
        "omega_bo_body_rad_s": omega_bo,
        "euler321_bo_rad": euler321_from_matrix(quat_to_matrix_wxyz(q_bo)),
        "nadir_body": np.einsum("nji,nj->ni", rot_bi, -r / np.linalg.norm(r, axis=1)[:, None]),
        "principal_moments_kgm2": moments,
        "major_axis_tilt_deg": np.rad2deg(elementwise.arctan2(np.linalg.norm(major[:, 1:], axis=1),
                                                     np.abs(major[:, 0]))),
        "coning_deg": _cone_deg(omega),
        "coning_bo_deg": _cone_deg(omega_bo),
        "wheel_speed_margin_rpm": wheel_max_speed_rpm - np.abs(records["wheel_speed_rpm"]),
        "wobble_deg": wobble_deg(rot_bi[:, :, 0], t, wobble_window_s),
        "bed_centrifugal_accel_m_s2": np.linalg.norm(centrifugal, axis=1),
        "bed_gravity_direction_error_deg": angle_deg(centrifugal, ideal),
        "bed_tangential_accel_m_s2": np.linalg.norm(np.cross(omega_dot, rho), axis=1),
    }


#: Records whose every change an output keeps at its exact step (``change_rows``).
STEP_CHANGE_KEYS = ("mode", "eclipse")


def change_rows(values: np.ndarray) -> np.ndarray:
    """Rows k - 1 and k for each k where ``values`` (n,) changes, so that a step is kept exactly."""
    values = np.asarray(values)
    k = np.flatnonzero(values[1:] != values[:-1]) + 1
    return np.concatenate([k - 1, k])


def output_rows(t_s: np.ndarray, period_s: float, keep: tuple[np.ndarray, ...] = ()) -> np.ndarray:
    """The record rows an output keeps: the first at or after each multiple of ``period_s``.

    Plus the first and last rows, each row in ``keep`` (arrays whose value
    change at row k keeps rows k - 1 and k: the mode, the eclipse, so that
    every transition is at its exact time). ``period_s`` <= 0 keeps every row.
    Sorted, unique indices into ``t_s`` (n,) [s].
    """
    n = len(t_s)
    if period_s <= 0.0 or n <= 2:
        return np.arange(n)
    bins = np.floor(t_s / period_s + 1e-9)  # t on the control grid: 1e-9 absorbs its rounding
    rows = [np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]]), np.array([n - 1])]
    rows += [change_rows(values) for values in keep]
    return np.unique(np.concatenate(rows))


def thinned(records: dict[str, np.ndarray], period_s: float) -> dict[str, np.ndarray]:
    """The records an output writes at ``period_s`` [s] (``output_rows``); the same dict if every row.

    Mode and eclipse changes are kept exactly, and so is every row a particle
    sample refers to, with ``particles_record_index`` renumbered to the kept rows.
    """
    t = records["t_s"]
    index = records.get("particles_record_index")
    keep = tuple(records[k] for k in STEP_CHANGE_KEYS if k in records)
    rows = output_rows(t, period_s, keep)
    if index is not None and len(index):
        rows = np.union1d(rows, index)
    if len(rows) == len(t):
        return records
    n = len(t)
    out = {k: (v[rows] if k not in PARTICLE_FIELDS and np.ndim(v) and len(v) == n else v)
           for k, v in records.items()}
    if index is not None and len(index):
        out["particles_record_index"] = np.searchsorted(rows, index)
    return out
