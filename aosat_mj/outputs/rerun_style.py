"""How a run looks in Rerun: colours, the quaternion order, decimation, principal axes and the blueprint.

Pure functions and constants; the writer (``aosat_mj.outputs.rerun_writer``) sends the data.
"""

from __future__ import annotations

import math

import numpy as np
import rerun.blueprint as rrb

from aosat_mj.records import FIELDS
from controllers.smallmat import norm3, sym_eig3

TIMELINE = "sim_time"  # duration timeline [s]
MAX_FRAMES_3D = 2000  # default cap on the 3D frames (see write_rrd)
MAX_SERIES_POINTS = 20_000  # default cap on the strided time-series points (see write_rrd)
PRINCIPAL_AXIS_SCALE = 0.3  # principal-axis arrow / longest bus edge: 0.1 m on the 3U bus

RED, GREEN, BLUE = (230, 57, 70), (56, 176, 0), (58, 110, 230)
XYZ_COLORS = [RED, GREEN, BLUE]
REGOLITH_RGB = (160, 120, 60)
DISTURBANCE_SERIES = {  # record key -> (entity name, series colour)
    "tau_gg_body_nm": ("gg", (160, 82, 45)),
    "tau_drag_body_nm": ("drag", (0, 150, 150)),
    "tau_srp_body_nm": ("srp", (230, 160, 0)),
    "tau_res_body_nm": ("res", (150, 60, 180)),
}
MOMENTUM_SERIES = {
    "h_total_eci_nms": ("total", (20, 20, 20)),
    "h_bus_eci_nms": ("bus", BLUE),
    "h_wheel_eci_nms": ("wheel", RED),
    "h_regolith_eci_nms": ("regolith", REGOLITH_RGB),
}
# Principal axes, eigh order (ascending moment); colours apart from the body
# axes (red, green, blue), B (magenta), Sun (amber) and nadir (teal).
PRINCIPAL_AXES_STYLE = (("minor", (150, 150, 255)), ("intermediate", (255, 140, 0)),
              ("major", (120, 0, 60)))
# Trailing shape of each record after the time axis, from the record schema; None is
# "any" (the particle count P).
RECORD_SHAPES: dict[str, tuple] = {name: f.shape for name, f in FIELDS.items()}
# Viridis at six stops, so that particle colours need no matplotlib.
VIRIDIS_RGB = np.array([[68, 1, 84], [65, 68, 135], [42, 120, 142],
                         [34, 168, 132], [122, 209, 81], [253, 231, 37]], dtype=float)


def wxyz_to_xyzw(q_wxyz):
    """Reorder quaternions from scalar-first (MuJoCo) to scalar-last (Rerun).

    Parameters
    ----------
    q_wxyz : array_like of shape (..., 4)
        Quaternions (w, x, y, z).

    Returns
    -------
    ndarray of shape (..., 4)
        The same quaternions as (x, y, z, w); values are not normalised.
    """
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def decimation_indices(n: int, max_frames: int) -> np.ndarray:
    """Indices of at most about ``max_frames`` evenly strided records.

    Stride ceil(n / max_frames); the last record is always kept, so the 3D
    view ends on the final state (hence up to ``max_frames + 1`` indices).
    """
    if max_frames < 1:
        raise ValueError(f"max_frames = {max_frames!r}: must be >= 1")
    stride = max(1, math.ceil(n / max_frames))
    return np.unique(np.r_[np.arange(0, n, stride), n - 1])


def speed_colors_rgb(speed_m_s, speed_max_m_s: float) -> np.ndarray:
    """Viridis colours for speeds, 0 (dark blue) to ``speed_max_m_s`` (yellow).

    Parameters
    ----------
    speed_m_s : array_like
        Speeds [m/s], any shape; NaN maps to grey.
    speed_max_m_s : float
        Speed at the top of the scale [m/s], > 0.

    Returns
    -------
    ndarray of uint8, shape (*speed_m_s.shape, 3)
    """
    s = np.asarray(speed_m_s, dtype=float)
    frac = np.clip(s / speed_max_m_s, 0.0, 1.0)
    stops = np.linspace(0.0, 1.0, len(VIRIDIS_RGB))
    rgb = np.stack([np.interp(frac, stops, VIRIDIS_RGB[:, c]) for c in range(3)], axis=-1)
    rgb[np.isnan(s)] = 128.0
    return np.round(rgb).astype(np.uint8)


def principal_axes_body(inertia_body_kgm2) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments and axes of inertia tensors, each axis signed for display.

    Parameters
    ----------
    inertia_body_kgm2 : array_like of shape (..., 3, 3)
        Symmetric inertia tensors [kg m^2], body axes.

    Returns
    -------
    moments_kgm2 : ndarray of shape (..., 3)
        Principal moments [kg m^2], ascending: minor, intermediate, major.
    axes_body : ndarray of shape (..., 3, 3)
        Column k is the unit axis of ``moments_kgm2[..., k]``, body axes.

    Notes
    -----
    An eigenvector's sign is arbitrary, and may flip from one
    tensor to the next; each axis is signed here so that its largest-magnitude
    component is positive, so that arrows do not flip between records. Two
    cases stay ambiguous, by nature: two equal moments (any axis in their
    plane is principal) and an axis with two components of equal magnitude
    (rounding picks the one that decides the sign).
    """
    moments_kgm2, axes_body = sym_eig3(np.asarray(inertia_body_kgm2, dtype=float))
    row = np.argmax(np.abs(axes_body), axis=-2)[..., None, :]  # (..., 1, 3): per column
    largest = np.take_along_axis(axes_body, row, axis=-2)
    return moments_kgm2, np.where(largest < 0.0, -axes_body, axes_body)


def rotation_z_to_xyzw(axis) -> np.ndarray:
    """Quaternion (xyzw) of the shortest rotation taking +z onto ``axis``.

    Rerun's cylinders have their axis along their local z.
    """
    a = np.asarray(axis, dtype=float)
    a = a / norm3(a)
    z = np.array([0.0, 0.0, 1.0])
    cos_angle = float(a[2])
    if cos_angle < -1.0 + 1e-12:  # antiparallel: any perpendicular axis, half a turn
        return np.array([1.0, 0.0, 0.0, 0.0])
    # Half-angle form: q = (z x a, 1 + z.a), normalised; exact for a = z too.
    q = np.r_[np.cross(z, a), 1.0 + cos_angle]
    return q / math.sqrt(float((q * q).sum()))


LEGEND_MARKDOWN = """\
**Labelled:** B (magenta, |B| in its label); Sun (amber, gone in eclipse); nadir (teal).

**By colour** (hover or select one for its name): body axes x_b (the spin axis), y_b, z_b (red, \
green, blue, on the bus); ECI axes X, Y, Z (thin red, green, blue, at the \
origin); orbit frame o1 along-track, o2 minus the orbit normal, o3 nadir (pale red, green, blue); \
principal axes of the system inertia from its centre of mass: minor (lavender), intermediate \
(orange), major (maroon); system centre of mass (black point); regolith centre of mass (brown \
point); grains coloured by their speed relative to the bus (viridis: slow purple, fast yellow).
"""
#: What every time series shows when it opens: the whole run, on the time axis and in the data.
WHOLE_RUN = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())


def blueprint(paths: set[str]) -> rrb.Blueprint:
    """3D view (with the legend and the mode log under it) left, time-series grids right.

    Only views whose entities were logged are included. Every time series opens on
    the whole run (``WHOLE_RUN``), not on the viewer's default window at the cursor.
    """
    def view(name: str, *entities: str):
        present = [e for e in entities if e in paths]
        if not present:
            return None
        return rrb.TimeSeriesView(name=name, origin="/", contents=present,
                                  time_ranges=rrb.VisibleTimeRange(TIMELINE, range=WHOLE_RUN),
                                  axis_x=rrb.TimeAxis(view_range=WHOLE_RUN))

    main = [
        view("Body rates [rad/s]", "timeseries/rates/omega_bi", "timeseries/rates/omega_bo"),
        view("Coning, spin axis from x_b [deg]", "timeseries/rates/coning_deg"),
        view("Euler 3-2-1, body to orbit [deg]", "timeseries/euler/euler321_bo"),
        view("Wheel speed [rpm]", "timeseries/wheel/speed_rpm"),
        view("Wheel torque [N m]", "timeseries/wheel/torque_nm"),
        view("Magnetorquer torque [N m]", "timeseries/torques/mtq"),
        view("Disturbance torques [N m]",
             *[f"timeseries/torques/{name}" for name, _ in DISTURBANCE_SERIES.values()]),
        view("Mode", "timeseries/mode"),
        view("|h| in ECI [N m s]", *[f"timeseries/momentum/{n}" for n, _ in MOMENTUM_SERIES.values()]),
        view("Kinetic energy [J]", "timeseries/energy/kinetic_j"),
    ]
    extra = [
        view("Dipole command [A m^2]", "timeseries/magnetorquer/dipole_cmd"),
        view("B, body axes [µT]", "timeseries/environment/b_body_ut"),
        view("Eclipse", "timeseries/environment/eclipse"),
        view("Centre of mass, body [mm]", "timeseries/mass/com_body_mm"),
        view("Inertia diagonal, body [kg m^2]", "timeseries/mass/inertia_diag_kgm2"),
        view("Major principal axis from x_b [deg]", "timeseries/mass/major_axis_tilt_deg"),
    ]
    estimation = [
        view("Attitude error and its 3 sigma [deg]", "timeseries/estimation/attitude_error_deg",
             "timeseries/estimation/attitude_error_deg_sigma3",
             "timeseries/estimation/attitude_error_deg_minus_sigma3"),
        view("Rate error and its 3 sigma [rad/s]", "timeseries/estimation/rate_error",
             "timeseries/estimation/rate_error_sigma3", "timeseries/estimation/rate_error_minus_sigma3"),
        view("Gyro bias, estimated and true [rad/s]", "timeseries/estimation/bias_est",
             "timeseries/estimation/bias_true"),
        view("Attitude determination status", "timeseries/estimation/status"),
        view("Time since the last star-tracker solution [s]", "timeseries/estimation/star_gap_s"),
    ]
    main, extra = [v for v in main if v], [v for v in extra if v]
    estimation = [v for v in estimation if v]
    left = [rrb.Spatial3DView(name="Attitude in ECI", origin="world")]
    if "legend" in paths:
        left.append(rrb.TextDocumentView(name="Legend", origin="legend"))
    if "events/mode" in paths:
        left.append(rrb.TextLogView(name="Mode changes", origin="events"))
    tabs = [rrb.Grid(*main, name="Attitude control")] if main else []
    if estimation:
        tabs.append(rrb.Grid(*estimation, name="Attitude determination"))
    if extra:
        tabs.append(rrb.Grid(*extra, name="Environment and mass"))
    left_part = rrb.Vertical(*left, row_shares=[4, 1, 1][:len(left)])
    if not tabs:
        return rrb.Blueprint(left_part, collapse_panels=True)
    return rrb.Blueprint(rrb.Horizontal(left_part, rrb.Tabs(*tabs, active_tab=0),
                                        column_shares=[2, 3]), collapse_panels=True)
