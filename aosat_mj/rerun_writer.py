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
from aosat_mj.recording import atomic_write
from aosat_mj.records import STEP_CHANGE_KEYS, change_rows
from aosat_mj.rerun_estimation import log_estimation
from aosat_mj.rerun_style import (  # noqa: F401 (the helpers are re-exported for callers)
    DISTURBANCE_SERIES, MAX_FRAMES_3D, MAX_SERIES_POINTS, MOMENTUM_SERIES, PRINCIPAL_AXES_STYLE, PRINCIPAL_AXIS_SCALE,
    LEGEND_MARKDOWN, RECORD_SHAPES, REGOLITH_RGB, TIMELINE, XYZ_COLORS, blueprint, decimation_indices,
    principal_axes_body, rotation_z_to_xyzw, speed_colors_rgb, wxyz_to_xyzw,
)
from aosat_mj.rotations import quat_mul_wxyz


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


def _time_column(t_ns: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=t_ns.astype("timedelta64[ns]"))


class _Writer:
    """The stream, its two time columns and the entity paths written so far."""

    def __init__(self, rec: rr.RecordingStream, t_s: np.ndarray, idx_3d: np.ndarray, idx_series: np.ndarray):
        self.rec = rec
        # Rounded to whole nanoseconds here: rerun's own float conversion
        # truncates (0.3 s would become 299 999 999 ns).
        self.t_ns = np.round(t_s * 1e9).astype(np.int64)
        self.time_series = _time_column(self.t_ns[idx_series])
        self.time_3d = _time_column(self.t_ns[idx_3d])
        self.idx_3d = idx_3d
        self.idx_series = idx_series
        self.paths: set[str] = set()

    def series(self, path: str, values: np.ndarray, names: Sequence[str],
               colors: Sequence[tuple[int, int, int]], *, step: bool = False) -> None:
        """One Scalars point per series record (``idx_series``); shape (n,) or (n, len(names))."""
        values = np.asarray(values, dtype=np.float64)[self.idx_series]
        # MinMax: zoomed out to the whole run, a fast oscillation shows as its envelope, not its mean.
        self.rec.log(path, rr.SeriesLines(
            names=list(names), colors=list(colors), aggregation_policy=rr.components.AggregationPolicy.MinMax,
            interpolation_mode=rr.components.InterpolationMode.StepAfter if step else None,
        ), static=True, strict=True)
        self.rec.send_columns(path, indexes=[self.time_series],
                              columns=rr.Scalars.columns(scalars=values), strict=True)
        self.paths.add(path)

    def arrows_3d(self, path: str, vectors: np.ndarray, color, *, labels=None,
                  lengths=None, radius_m: float) -> None:
        """Arrows from the origin, one per decimated frame (``lengths`` 0 hides one).

        ``vectors`` has shape (m, 3), one row per shown arrow; ``labels`` is
        one label for all frames (static) or a list of one per shown arrow.
        """
        static = rr.Arrows3D.from_fields(colors=[color], radii=[radius_m],
                                         labels=[labels] if isinstance(labels, str) else None)
        self.rec.log(path, static, static=True, strict=True)
        columns = rr.Arrows3D.columns(
            vectors=np.asarray(vectors, dtype=np.float32),
            labels=None if labels is None or isinstance(labels, str) else list(labels))
        if lengths is not None:
            columns = columns.partition(lengths)
        self.rec.send_columns(path, indexes=[self.time_3d], columns=columns, strict=True)
        self.paths.add(path)


def _log_geometry(w: _Writer, geometry: Mapping, scale_m: float) -> None:
    """Static parts, in body axes under world/body (and ECI axes under world)."""
    rec = w.rec
    radius_m = 0.012 * scale_m
    eye3 = np.eye(3)
    rec.log("world/eci_axes", rr.Arrows3D(vectors=1.3 * scale_m * eye3, colors=XYZ_COLORS,
                                          radii=0.5 * radius_m, labels=["X_eci", "Y_eci", "Z_eci"],
                                          show_labels=False),
            static=True, strict=True)
    rec.log("world/body/axes", rr.Arrows3D(vectors=0.6 * scale_m * eye3, colors=XYZ_COLORS,
                                           radii=radius_m, labels=["x_b", "y_b", "z_b"], show_labels=False),
            static=True, strict=True)
    rec.log("legend", rr.TextDocument(LEGEND_MARKDOWN, media_type=rr.MediaType.MARKDOWN), static=True,
            strict=True)
    w.paths.update({"world/eci_axes", "world/body/axes", "legend"})
    if "bus_size_m" in geometry:
        half_m = 0.5 * np.asarray(geometry["bus_size_m"], dtype=float)
        # Translucent so that the chamber, wheel and particles show through.
        rec.log("world/body/bus", rr.Boxes3D(
            half_sizes=[half_m], colors=[(180, 180, 190, 60)],
            fill_mode=rr.components.FillMode.TransparentFillMajorWireframe),
            static=True, strict=True)
        w.paths.add("world/body/bus")
    if "chamber_min_body_m" in geometry and "chamber_max_body_m" in geometry:
        lo_m = np.asarray(geometry["chamber_min_body_m"], dtype=float)
        hi_m = np.asarray(geometry["chamber_max_body_m"], dtype=float)
        rec.log("world/body/chamber", rr.Boxes3D(
            centers=[0.5 * (lo_m + hi_m)], half_sizes=[0.5 * (hi_m - lo_m)],
            colors=[(200, 150, 60)], radii=0.25 * radius_m,
            fill_mode=rr.components.FillMode.MajorWireframe), static=True, strict=True)
        w.paths.add("world/body/chamber")
    if "wheel_pos_body_m" in geometry and "wheel_radius_m" in geometry:
        wheel_radius_m = float(geometry["wheel_radius_m"])
        axis = geometry.get("wheel_axis_body", (1.0, 0.0, 0.0))
        # Display thickness only: the records do not carry one.
        rec.log("world/body/wheel", rr.Cylinders3D(
            lengths=[0.3 * wheel_radius_m], radii=[wheel_radius_m],
            centers=[np.asarray(geometry["wheel_pos_body_m"], dtype=float)],
            quaternions=[rr.Quaternion(xyzw=rotation_z_to_xyzw(axis))],
            colors=[(90, 90, 100)], fill_mode=rr.components.FillMode.Solid),
            static=True, strict=True)
        w.paths.add("world/body/wheel")


def _log_3d(w: _Writer, a: Mapping[str, np.ndarray], geometry: Mapping, scale_m: float) -> None:
    """Time-varying 3D content, at the decimated records ``w.idx_3d``."""
    rec, idx = w.rec, w.idx_3d
    radius_m = 0.012 * scale_m
    rec.send_columns("world/body", indexes=[w.time_3d], columns=rr.Transform3D.columns(
        quaternion=wxyz_to_xyzw(a["q_bi_wxyz"][idx])), strict=True)
    w.paths.add("world/body")

    if "q_bo_wxyz" in a:
        q_bo = a["q_bo_wxyz"][idx]
        q_ob = q_bo * np.array([1.0, -1.0, -1.0, -1.0])  # conjugate = inverse (unit q)
        # R_oi = R_bi R_bo^T: the orbit frame seen from ECI.
        q_oi = quat_mul_wxyz(a["q_bi_wxyz"][idx], q_ob)
        rec.send_columns("world/orbit", indexes=[w.time_3d], columns=rr.Transform3D.columns(
            quaternion=wxyz_to_xyzw(q_oi)), strict=True)
        pale = [tuple(int(c + 0.55 * (255 - c)) for c in rgb) for rgb in XYZ_COLORS]
        rec.log("world/orbit/axes", rr.Arrows3D(
            vectors=1.0 * scale_m * np.eye(3), colors=pale, radii=0.5 * radius_m,
            labels=["o1 (along-track)", "o2 (-normal)", "o3 (nadir)"], show_labels=False), static=True,
            strict=True)
        w.paths.update({"world/orbit", "world/orbit/axes"})

    # Three lengths, so that the labels (at the arrows' middles) stay apart when two arrows align.
    length_m = {"b": 0.8 * scale_m, "sun": 1.0 * scale_m, "nadir": 1.2 * scale_m}
    if "b_body_t" in a:
        b_t = a["b_body_t"][idx].astype(float)
        b_norm_t = np.linalg.norm(b_t, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            b_unit = np.where(b_norm_t[:, None] > 0.0, b_t / b_norm_t[:, None], 0.0)
        w.arrows_3d("world/body/b_field", length_m["b"] * b_unit, (200, 0, 200), radius_m=radius_m,
                    labels=[f"B {1e6 * b:.1f} µT" for b in b_norm_t])
    if "sun_body" in a:
        sun = a["sun_body"][idx].astype(float)
        lengths = None
        if "eclipse" in a:
            lit = ~a["eclipse"][idx].astype(bool)
            # An empty batch at an eclipsed time clears the arrow until sunrise.
            sun, lengths = sun[lit], lit.astype(np.int64)
        w.arrows_3d("world/body/sun", length_m["sun"] * sun, (255, 190, 0), radius_m=radius_m,
                    labels="Sun", lengths=lengths)
    if "nadir_body" in a:
        w.arrows_3d("world/body/nadir", length_m["nadir"] * a["nadir_body"][idx], (0, 160, 160),
                    radius_m=radius_m, labels="nadir")
    _log_mass_3d(w, a, scale_m)
    if "particles_body_m" in a:
        if "particles_record_index" in a:  # sampled by the simulator at these records
            sampled = np.asarray(a["particles_record_index"], dtype=np.int64)
            keep = np.arange(len(sampled))
            time_p = _time_column(w.t_ns[sampled])
        else:
            keep, time_p = idx, w.time_3d
        pos_m = a["particles_body_m"][keep].astype(np.float32)
        m, p = pos_m.shape[:2]
        radius_p_m = float(geometry.get("particle_radius_m", 0.0015))
        rec.log("world/body/particles", rr.Points3D.from_fields(radii=[radius_p_m]),
                static=True, strict=True)
        if "particles_speed_rel_m_s" in a:
            speed_m_s = a["particles_speed_rel_m_s"][keep].astype(float)
            # One scale for the whole run, so that a colour means one speed throughout.
            top = np.nanmax(speed_m_s) if np.any(np.isfinite(speed_m_s)) else 0.0
            colors = speed_colors_rgb(speed_m_s, top if top > 0.0 else 1.0).reshape(m * p, 3)
        else:
            colors = np.broadcast_to(np.array([150, 110, 60], dtype=np.uint8), (m * p, 3))
        columns = rr.Points3D.columns(positions=pos_m.reshape(m * p, 3), colors=colors)
        rec.send_columns("world/body/particles", indexes=[time_p],
                         columns=columns.partition(np.full(m, p)), strict=True)
        w.paths.add("world/body/particles")


def _constant(x: np.ndarray) -> bool:
    """Every record (first axis) equal to the first, bit for bit (NaN never is)."""
    return bool(np.all(x == x[:1]))


def _points_3d(w: _Writer, path: str, pos_body_m: np.ndarray, color, label: str,
               radius_m: float) -> None:
    """One point per decimated frame, hidden where not finite; static if constant.

    Skipped (no entity) when no record is finite.
    """
    pos_body_m = np.asarray(pos_body_m, dtype=float)
    finite = np.all(np.isfinite(pos_body_m), axis=1)
    if not finite.any():
        return
    if finite.all() and _constant(pos_body_m):
        w.rec.log(path, rr.Points3D(positions=pos_body_m[:1], colors=[color], radii=[radius_m],
                                    labels=[label], show_labels=False), static=True, strict=True)
    else:
        w.rec.log(path, rr.Points3D.from_fields(colors=[color], radii=[radius_m],
                                                labels=[label], show_labels=False), static=True, strict=True)
        shown = finite[w.idx_3d]
        columns = rr.Points3D.columns(positions=pos_body_m[w.idx_3d][shown].astype(np.float32))
        if not shown.all():  # an empty batch clears the point at that frame
            columns = columns.partition(shown.astype(np.int64))
        w.rec.send_columns(path, indexes=[w.time_3d], columns=columns, strict=True)
    w.paths.add(path)


def _log_mass_3d(w: _Writer, a: Mapping[str, np.ndarray], scale_m: float) -> None:
    """System and regolith centres of mass, and the principal axes, in body axes.

    Static (logged once) where the records do not change at all, as in a
    stowed, rigid run: the .rrd then holds one row instead of one per frame.
    The test is exact equality, not np.allclose: a tolerance (allclose's
    rtol is 1e-5) could call a slowly settling bed constant, and that drift
    is what these arrows are there to show.
    """
    radius_m = 0.012 * scale_m
    if "com_body_m" in a:
        _points_3d(w, "world/body/com", a["com_body_m"], (0, 0, 0), "CoM", 1.5 * radius_m)
    if "regolith_com_body_m" in a:
        _points_3d(w, "world/body/regolith_com", a["regolith_com_body_m"], REGOLITH_RGB,
                   "regolith CoM", 1.2 * radius_m)
    if "inertia_body_kgm2" not in a or "com_body_m" not in a:
        return
    path = "world/body/principal_axes"
    inertia_kgm2 = a["inertia_body_kgm2"].astype(float)
    com_body_m = a["com_body_m"].astype(float)
    ok = np.all(np.isfinite(inertia_kgm2), axis=(1, 2)) & np.all(np.isfinite(com_body_m), axis=1)
    if not ok.any():
        return
    length_m = PRINCIPAL_AXIS_SCALE * scale_m
    names = [name for name, _ in PRINCIPAL_AXES_STYLE]
    colors = [rgb for _, rgb in PRINCIPAL_AXES_STYLE]
    if ok.all() and _constant(inertia_kgm2) and _constant(com_body_m):
        moments_kgm2, axes_body = principal_axes_body(inertia_kgm2[0])
        w.rec.log(path, rr.Arrows3D(
            origins=np.tile(com_body_m[0], (3, 1)), vectors=length_m * axes_body.T,
            colors=colors, radii=0.6 * radius_m,
            labels=[f"{n} {j:.4g} kg m^2" for n, j in zip(names, moments_kgm2)], show_labels=False),
            static=True, strict=True)
    else:
        w.rec.log(path, rr.Arrows3D.from_fields(colors=colors, radii=[0.6 * radius_m],
                                                labels=names, show_labels=False), static=True, strict=True)
        shown = ok[w.idx_3d]
        rows = w.idx_3d[shown]
        _, axes_body = principal_axes_body(inertia_kgm2[rows])  # (m, 3, 3), axes as columns
        columns = rr.Arrows3D.columns(
            origins=np.repeat(com_body_m[rows], 3, axis=0).astype(np.float32),
            vectors=(length_m * np.swapaxes(axes_body, 1, 2)).reshape(-1, 3).astype(np.float32))
        # Three arrows a frame; none (cleared) where the records are not finite.
        columns = columns.partition(3 * shown.astype(np.int64))
        w.rec.send_columns(path, indexes=[w.time_3d], columns=columns, strict=True)
    w.paths.add(path)


def _log_series(w: _Writer, a: Mapping[str, np.ndarray], mode_names: Sequence[str]) -> None:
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


def _log_mode(w: _Writer, mode, mode_names: Sequence[str]) -> None:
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
    w.rec.send_columns("events/mode", indexes=[_time_column(w.t_ns[changes])],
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

    ``write_rrd`` calls it on a temporary file; ``aosat_mj.run`` stages it with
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
            w = _Writer(rec, arrays["t_s"].astype(float), decimation_indices(n, max_frames_3d or n),
                        series_indices(arrays, n, max_series_points or n))
            _log_geometry(w, geometry, scale_m)
            _log_3d(w, arrays, geometry, scale_m)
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
