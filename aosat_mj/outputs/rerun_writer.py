"""Rerun recording (.rrd) of a finished simulation run.

The writer reads the record arrays that the simulator emits and never
touches the simulator: logging watches, it never steers.
Everything is sent column by column (``send_columns``), so a run of 60 000
records is written in well under a second; no viewer is ever spawned.

Frames and conventions
----------------------
``world`` is ECI. ``world/body`` carries the attitude q_bi (body to ECI) as
a Transform3D, so everything logged under it is in body axes and turns with
the bus. Quaternions arrive MuJoCo-style, scalar first (wxyz); Rerun wants
scalar last (xyzw), and ``rerun_style.wxyz_to_xyzw`` is the only place that converts.
Time is the duration timeline ``sim_time`` [s].

Entity tree
-----------
3D, decimated to at most ``max_frames_3d`` frames (see ``write_rrd``)::

    world/eci_axes            Arrows3D, static: ECI X, Y, Z
    world/orbit               Transform3D q_oi = q_bi (x) conj(q_bo) (if q_bo_wxyz)
    world/orbit/axes          Arrows3D, static: o1 (along-track), o2, o3 (nadir)
    world/body                Transform3D, rotation q_bi
    world/body/bus            Boxes3D, static: the 3U bus
    world/body/axes           Arrows3D, static: body x (red), y (green), z (blue)
    world/body/wheel          Cylinders3D, static: the reaction wheel
    world/body/chamber        Boxes3D, static, wireframe: the payload chamber
    world/body/com            Points3D: system centre of mass (black)
    world/body/regolith_com   Points3D: the regolith's centre of mass, where finite
    world/body/principal_axes Arrows3D: minor, intermediate, major axis of the
                              system inertia, from the system CoM (needs com_body_m)
    world/body/particles      Points3D: regolith particles, coloured by speed
    world/body/gravity/field  Arrows3D: the apparent gravity on a grid in the chamber (loose bed)
    world/body/gravity/grains Points3D: the grains, coloured by the gravity each feels
    world/body/b_field        Arrows3D: B direction, fixed length, |B| in the label
    world/body/sun            Arrows3D: Sun direction, empty (hidden) in eclipse
    world/body/nadir          Arrows3D: nadir direction
    legend                    TextDocument, static: what each arrow and point is

Only B, the Sun and nadir draw their labels (drawn at the arrows' middles, the
body axes' labels would sit on theirs); the other arrows and points carry theirs
for a hover or a selection (and the viewer's "show labels" toggle), and the legend
names them by colour.

Time series, decimated to at most ``max_series_points`` points (see ``write_rrd``),
every record where the mode or the eclipse changes kept, and the one before it::

    timeseries/rates/omega_bi, .../omega_bo      [rad/s], x y z
    timeseries/rates/coning_deg                  [deg], spin axis from body x
    timeseries/euler/euler321_bo                 [deg], yaw pitch roll
    timeseries/wheel/speed_rpm, .../torque_nm    [rpm], [N m]
    timeseries/torques/mtq                       [N m], x y z
    timeseries/torques/{gg,drag,srp,res}         [N m], x y z
    timeseries/mode                              mode index
    timeseries/momentum/{total,bus,wheel,regolith}  |h| [N m s], ECI
    timeseries/energy/kinetic_j                  [J]
    timeseries/magnetorquer/dipole_cmd           [A m^2], x y z
    timeseries/environment/b_body_ut             [uT], x y z
    timeseries/environment/eclipse               1 in eclipse, 0 in sunlight
    timeseries/mass/com_body_mm                  [mm], x y z
    timeseries/mass/inertia_diag_kgm2            [kg m^2], Ixx Iyy Izz
    timeseries/mass/major_axis_tilt_deg          [deg], major principal axis from body x
    events/mode                                  TextLog, one line per mode change

A record key that is absent is skipped, with its entity and its view.

The centre-of-mass points and the principal axes are logged once, as static
data, when their records are bit-for-bit the same at every record (a stowed,
rigid run broadcasts one value), and at the decimated 3D frames otherwise.
"""

from __future__ import annotations

import errno
import os
import uuid
from collections.abc import Mapping, Sequence

import numpy as np
import rerun as rr

from aosat_mj.errors import one_line
from aosat_mj.outputs.recording import atomic_write
from aosat_mj.records import STEP_CHANGE_KEYS, change_rows
from aosat_mj.outputs.rerun_estimation import log_estimation
from aosat_mj.outputs.rerun_gravity import log_gravity
from aosat_mj.outputs.rerun_scene import ColumnWriter, log_3d, log_geometry, time_column
from aosat_mj.outputs.rerun_style import (
    DISTURBANCE_SERIES, MAX_FRAMES_3D, MAX_SERIES_POINTS, MOMENTUM_SERIES, PRINCIPAL_AXES_STYLE, RECORD_SHAPES,
    XYZ_COLORS, blueprint, decimation_indices,
)


def _check_records(records: Mapping[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int]:
    """Arrays of the known keys, shapes checked; unknown keys are ignored."""
    for key in ("t_s", "q_bi_wxyz"):
        if key not in records:
            raise KeyError(f"records lacks {key!r}, which write_rrd needs")
    arrays = {key: np.asarray(records[key]) for key in RECORD_SHAPES if key in records}
    t_s = arrays["t_s"]
    if t_s.ndim != 1 or t_s.size == 0:
        raise ValueError(f"t_s has shape {t_s.shape}: must be (n,) with n >= 1")
    n = t_s.size
    if not np.all(np.isfinite(t_s)):
        raise ValueError(f"t_s is not finite at record {int(np.argmin(np.isfinite(t_s)))}")
    if np.any(np.diff(t_s) < 0.0):
        k = int(np.argmax(np.diff(t_s) < 0.0))
        raise ValueError(f"t_s goes back in time at record {k + 1}: "
                         f"{t_s[k]!r} s then {t_s[k + 1]!r} s")
    # Particles may be sampled at fewer records than the rest: particles_record_index (m,).
    n_particles_rows = (len(arrays["particles_record_index"]) if "particles_record_index" in arrays
                        else n)
    for key, trailing in RECORD_SHAPES.items():
        if key not in arrays:
            continue
        shape = arrays[key].shape
        rows = n_particles_rows if key.startswith("particles_") else n
        ok = (len(shape) == 1 + len(trailing) and shape[0] == rows
              and all(want is None or got == want for got, want in zip(shape[1:], trailing)))
        if not ok:
            want = "(" + ", ".join(["n"] + ["P" if d is None else str(d) for d in trailing]) + ")"
            raise ValueError(f"records[{key!r}] has shape {shape}: expected {want} with n = {n}")
    if "particles_speed_rel_m_s" in arrays and "particles_body_m" in arrays:
        if arrays["particles_speed_rel_m_s"].shape[1] != arrays["particles_body_m"].shape[1]:
            raise ValueError("particles_speed_rel_m_s and particles_body_m disagree on P: "
                             f"{arrays['particles_speed_rel_m_s'].shape} vs "
                             f"{arrays['particles_body_m'].shape}")
    return arrays, n


def _log_series(w: ColumnWriter, a: Mapping[str, np.ndarray], mode_names: Sequence[str]) -> None:
    """Time series at every record, and the mode-change text log."""
    xyz = ["x", "y", "z"]
    for key, path in (("omega_bi_body_rad_s", "timeseries/rates/omega_bi"),
                      ("omega_bo_body_rad_s", "timeseries/rates/omega_bo")):
        if key in a:
            tag = path.rsplit("/", 1)[1]
            w.series(path, a[key], [f"{tag} {c} [rad/s]" for c in xyz], XYZ_COLORS)
    if "coning_deg" in a:
        w.series("timeseries/rates/coning_deg", a["coning_deg"],
                 ["coning, spin axis from x_b [deg]"], [(60, 60, 60)])
    if "euler321_bo_rad" in a:
        w.series("timeseries/euler/euler321_bo", np.rad2deg(a["euler321_bo_rad"]),
                 ["yaw [deg]", "pitch [deg]", "roll [deg]"], XYZ_COLORS[::-1])
    if "wheel_speed_rpm" in a:
        w.series("timeseries/wheel/speed_rpm", a["wheel_speed_rpm"], ["wheel speed [rpm]"],
                 [(60, 60, 60)])
    if "wheel_torque_nm" in a:
        w.series("timeseries/wheel/torque_nm", a["wheel_torque_nm"], ["wheel torque [N m]"],
                 [(60, 60, 60)])
    if "tau_mtq_body_nm" in a:
        w.series("timeseries/torques/mtq", a["tau_mtq_body_nm"],
                 [f"mtq {c} [N m]" for c in xyz], XYZ_COLORS)
    for key, (name, color) in DISTURBANCE_SERIES.items():
        if key in a:
            # One colour per torque; x y z shaded dark to light.
            shades = [tuple(int(c + f * (255 - c)) for c in color) for f in (0.0, 0.35, 0.6)]
            w.series(f"timeseries/torques/{name}", a[key],
                     [f"{name} {c} [N m]" for c in xyz], shades)
    if "mode" in a:
        _log_mode(w, a["mode"], mode_names)
    log_estimation(w, a)
    for key, (name, color) in MOMENTUM_SERIES.items():
        if key in a:
            w.series(f"timeseries/momentum/{name}", np.linalg.norm(a[key], axis=1),
                     [f"|h_{name}| [N m s]"], [color])
    if "kinetic_energy_j" in a:
        w.series("timeseries/energy/kinetic_j", a["kinetic_energy_j"], ["kinetic energy [J]"],
                 [(60, 60, 60)])
    if "dipole_cmd_body_am2" in a:
        w.series("timeseries/magnetorquer/dipole_cmd", a["dipole_cmd_body_am2"],
                 [f"m_cmd {c} [A m^2]" for c in xyz], XYZ_COLORS)
    if "b_body_t" in a:
        w.series("timeseries/environment/b_body_ut", 1e6 * a["b_body_t"].astype(float),
                 [f"B {c} [µT]" for c in xyz], XYZ_COLORS)
    if "eclipse" in a:
        w.series("timeseries/environment/eclipse", a["eclipse"].astype(float),
                 ["eclipse (1 = in shadow)"], [(40, 40, 40)], step=True)
    if "com_body_m" in a:
        w.series("timeseries/mass/com_body_mm", 1e3 * a["com_body_m"].astype(float),
                 [f"CoM {c} [mm]" for c in xyz], XYZ_COLORS)
    if "inertia_body_kgm2" in a:
        w.series("timeseries/mass/inertia_diag_kgm2",
                 np.diagonal(a["inertia_body_kgm2"], axis1=1, axis2=2),
                 ["Ixx [kg m^2]", "Iyy [kg m^2]", "Izz [kg m^2]"], XYZ_COLORS)
    if "major_axis_tilt_deg" in a:
        w.series("timeseries/mass/major_axis_tilt_deg", a["major_axis_tilt_deg"],
                 ["major axis from x_b [deg]"], [PRINCIPAL_AXES_STYLE[2][1]])


def _mode_name(k: int, mode_names: Sequence[str]) -> str:
    return mode_names[k] if 0 <= k < len(mode_names) else f"mode {k}"


def series_indices(arrays: Mapping[str, np.ndarray], n: int, max_points: int) -> np.ndarray:
    """The records the time series keep: strided (``decimation_indices``) and each step change.

    A change of ``mode`` or ``eclipse`` at record k keeps records k - 1 and
    k, so that a step-after series switches at its exact time.
    """
    keep = [decimation_indices(n, max_points)]
    keep += [change_rows(arrays[key]) for key in STEP_CHANGE_KEYS if key in arrays]
    return np.unique(np.concatenate(keep))


def _log_mode(w: ColumnWriter, mode, mode_names: Sequence[str]) -> None:
    mode = np.asarray(mode)
    if not (np.issubdtype(mode.dtype, np.integer) or np.issubdtype(mode.dtype, np.bool_)):
        if not np.all(mode == np.round(mode)):  # also catches NaN
            raise ValueError("records['mode'] must hold integers (indices into mode_names)")
    mode = mode.astype(np.int64)
    w.series("timeseries/mode", mode, ["mode"], [(40, 40, 40)], step=True)
    changes = np.flatnonzero(np.r_[True, mode[1:] != mode[:-1]])
    texts = [f"mode {_mode_name(int(mode[k]), mode_names)} ({mode[k]})" if j == 0 else
             f"mode {_mode_name(int(mode[k - 1]), mode_names)} -> "
             f"{_mode_name(int(mode[k]), mode_names)} ({mode[k]})"
             for j, k in enumerate(changes)]
    w.rec.send_columns("events/mode", indexes=[time_column(w.t_ns[changes])],
        columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)), strict=True)
    w.paths.add("events/mode")


def write_rrd(path: str | os.PathLike, records: Mapping[str, np.ndarray],
              geometry: Mapping, *, application_id: str = "aosat-mj",
              recording_name: str | None = None,
              max_frames_3d: int | None = MAX_FRAMES_3D,
              max_series_points: int | None = MAX_SERIES_POINTS) -> None:
    """Write a Rerun recording of a run's records to ``path`` (.rrd), atomically.

    Written beside the target and renamed into place: an interrupted write never
    leaves a half-written recording where a good one was. The arguments are
    ``rrd_writer``'s.
    """
    atomic_write(path, rrd_writer(records, geometry, application_id=application_id,
                                  recording_name=recording_name, max_frames_3d=max_frames_3d,
                                  max_series_points=max_series_points))


def rrd_writer(records: Mapping[str, np.ndarray], geometry: Mapping, *, application_id: str = "aosat-mj",
               recording_name: str | None = None, max_frames_3d: int | None = MAX_FRAMES_3D,
               max_series_points: int | None = MAX_SERIES_POINTS):
    """A function ``write(path)`` that saves a Rerun recording of a run's records to ``path``.

    ``write_rrd`` calls it on a temporary file; ``aosat_mj.apps.run`` stages it with
    the run's other outputs (``recording.StagedFiles``). The records are checked
    here, before anything is written.

    Reads arrays only; no viewer is started. Time series get every k-th
    record, k = ceil(n / max_series_points), plus the last, plus every record
    where the mode or the eclipse state changes and the one before it, so that
    each transition is drawn at its exact time (the mode log has every change
    in any case). The 3D content (attitude transform, B / Sun / nadir arrows,
    centres of mass, principal axes, particles) is decimated to every k-th record,
    k = ceil(n / max_frames_3d), plus the last record, so that the 3D part
    stays light (particles are n x P x 3) however long the run.

    Parameters
    ----------
    records : mapping of str to ndarray
        Record arrays, first dimension n, in time order (``t_s`` non-decreasing).
        ``t_s`` (n,) [s] and ``q_bi_wxyz`` (n, 4) (body to ECI, scalar first)
        are required; every other key listed in the module docstring is
        optional and skipped when absent. Keys not known here are ignored.
        ``com_body_m`` and ``regolith_com_body_m`` (n, 3) are [m] from the
        bus origin in body axes; ``inertia_body_kgm2`` is the system inertia
        [kg m^2] about the system CoM, body axes; its principal axes are drawn
        from ``com_body_m`` and need it.
        Shapes are checked: ``q_*_wxyz`` (n, 4), vectors (n, 3),
        ``inertia_body_kgm2`` (n, 3, 3), ``particles_body_m`` (n, P, 3),
        ``particles_speed_rel_m_s`` (n, P), scalars (n,).
    geometry : mapping
        Static body-axes geometry, each entry optional: ``bus_size_m`` (3,)
        full edges [m]; ``chamber_min_body_m``, ``chamber_max_body_m`` (3,)
        [m]; ``wheel_pos_body_m`` (3,) [m], ``wheel_radius_m`` [m],
        ``wheel_axis_body`` (3,) (default +x); ``mode_names`` list of str,
        index -> name; ``particle_radius_m`` display radius [m] (1.5 mm).
    application_id : str
        Rerun application id; the viewer keys its blueprints on it.
    recording_name : str, optional
        Name shown in the viewer.
    max_frames_3d : int or None
        Cap on the decimated 3D frames (one more for the last record); None:
        every record.
    max_series_points : int or None
        Cap on the strided time-series points (the kept transitions come on
        top); None: every record. The default, 20 000, is ten points per
        pixel of a wide plot.

    Notes
    -----
    The blueprint is sent as the active and default one, so the file opens
    laid out: the 3D view (and mode log) on the left, a grid of time-series
    views on the right. Each call gets a fresh random recording id; without
    it, every stream of a process shares one id and the viewer would merge
    recordings written by one process.
    """
    arrays, n = _check_records(records)
    mode_names = list(geometry.get("mode_names", []))
    bus_size_m = np.asarray(geometry.get("bus_size_m", (0.1, 0.1, 0.34)), dtype=float)
    scale_m = float(np.max(bus_size_m))  # display lengths of arrows scale with the bus

    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
    if not rec.is_enabled():
        # RERUN=off in the environment would otherwise give an empty file.
        raise RuntimeError("rerun logging is disabled (RERUN=off?): cannot write a recording")

    def write(tmp: str) -> None:
        try:
            write_recording(tmp)
        except RuntimeError as exc:  # Rerun's file writer does not say why it stopped
            cause = _writer_os_error(tmp, exc)
            if cause is None:
                raise
            raise cause from None

    def write_recording(tmp: str) -> None:
        rec.save(tmp)
        try:
            if recording_name is not None:
                rec.send_recording_name(recording_name)
            w = ColumnWriter(rec, arrays["t_s"].astype(float), decimation_indices(n, max_frames_3d or n),
                        series_indices(arrays, n, max_series_points or n))
            log_geometry(w, geometry, scale_m)
            log_3d(w, arrays, geometry, scale_m)
            log_gravity(w, arrays, geometry)
            _log_series(w, arrays, mode_names)
            rec.send_blueprint(blueprint(w.paths), make_active=True, make_default=True)
            rec.flush()
        finally:
            rec.disconnect()

    return write


_FULL_DISK_BYTES = 1 << 20  # [B] free space under which a failed write is taken for a full disk


def _writer_os_error(path: str, exc: RuntimeError) -> OSError | None:
    """The OSError behind a failure of Rerun's file writer, which raises a bare RuntimeError
    ("File-writer thread shut down prematurely"): ENOSPC where the folder has no room
    left, EIO for any other failure of the writer; None for a RuntimeError of another kind.
    As an OSError it becomes the run's ``OutputError`` (exit 4; a batch flies it again on
    ``--resume``)."""
    try:
        st = os.statvfs(os.path.dirname(os.path.abspath(path)))
        full = st.f_bavail * st.f_frsize < _FULL_DISK_BYTES
    except (OSError, AttributeError):  # no statvfs (Windows): not known to be full
        full = False
    if full:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)
    if "writer" in str(exc).lower():
        return OSError(errno.EIO, f"the Rerun file writer stopped ({one_line(exc)})", path)
    return None
