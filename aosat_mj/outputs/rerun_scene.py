"""The column writer of a Rerun recording and its 3D scene: the spacecraft, its frames, its mass.

``ColumnWriter`` sends each entity's whole history as columns on the two decimated
timelines (3D frames and time series); ``log_geometry`` and ``log_3d`` write the scene of
``aosat_mj.outputs.rerun_writer``'s entity tree (its module docstring). Quaternions arrive scalar
first and leave scalar last through ``rerun_style.wxyz_to_xyzw``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import rerun as rr

from aosat_mj.outputs.rerun_style import (
    LEGEND_MARKDOWN, PRINCIPAL_AXES_STYLE, PRINCIPAL_AXIS_SCALE, REGOLITH_RGB, TIMELINE, XYZ_COLORS,
    principal_axes_body, rotation_z_to_xyzw, speed_colors_rgb, wxyz_to_xyzw,
)
from aosat_mj.rotations import quat_mul_wxyz


def time_column(t_ns: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=t_ns.astype("timedelta64[ns]"))


class ColumnWriter:
    """The stream, its two time columns and the entity paths written so far."""

    def __init__(self, rec: rr.RecordingStream, t_s: np.ndarray, idx_3d: np.ndarray, idx_series: np.ndarray):
        self.rec = rec
        # Rounded to whole nanoseconds here: rerun's own float conversion
        # truncates (0.3 s would become 299 999 999 ns).
        self.t_ns = np.round(t_s * 1e9).astype(np.int64)
        self.time_series = time_column(self.t_ns[idx_series])
        self.time_3d = time_column(self.t_ns[idx_3d])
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


def log_geometry(w: ColumnWriter, geometry: Mapping, scale_m: float) -> None:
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


def log_3d(w: ColumnWriter, a: Mapping[str, np.ndarray], geometry: Mapping, scale_m: float) -> None:
    """Time-varying 3D content, at the decimated records ``w.idx_3d``: the body and orbit frames,
    the field, Sun and nadir arrows, the mass state and the grains."""
    radius_m = 0.012 * scale_m
    _log_frames(w, a, scale_m, radius_m)
    _log_arrows(w, a, scale_m, radius_m)
    log_mass_3d(w, a, scale_m)
    _log_grains(w, a, geometry)


def _log_frames(w: ColumnWriter, a: Mapping[str, np.ndarray], scale_m: float, radius_m: float) -> None:
    """The body's attitude in ECI and, where recorded, the orbit frame's, with its axes."""
    rec, idx = w.rec, w.idx_3d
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


def _log_arrows(w: ColumnWriter, a: Mapping[str, np.ndarray], scale_m: float, radius_m: float) -> None:
    """The field, Sun (cleared in eclipse) and nadir directions, body axes."""
    idx = w.idx_3d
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


def _log_grains(w: ColumnWriter, a: Mapping[str, np.ndarray], geometry: Mapping) -> None:
    """The grains in body axes at the records they were sampled at, coloured by their speed."""
    rec, idx = w.rec, w.idx_3d
    if "particles_body_m" in a:
        if "particles_record_index" in a:  # sampled by the simulator at these records
            sampled = np.asarray(a["particles_record_index"], dtype=np.int64)
            keep = np.arange(len(sampled))
            time_p = time_column(w.t_ns[sampled])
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


def is_constant(x: np.ndarray) -> bool:
    """Every record (first axis) equal to the first, bit for bit (NaN never is)."""
    return bool(np.all(x == x[:1]))


def points_3d(w: ColumnWriter, path: str, pos_body_m: np.ndarray, color, label: str,
               radius_m: float) -> None:
    """One point per decimated frame, hidden where not finite; static if constant.

    Skipped (no entity) when no record is finite.
    """
    pos_body_m = np.asarray(pos_body_m, dtype=float)
    finite = np.all(np.isfinite(pos_body_m), axis=1)
    if not finite.any():
        return
    if finite.all() and is_constant(pos_body_m):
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


def log_mass_3d(w: ColumnWriter, a: Mapping[str, np.ndarray], scale_m: float) -> None:
    """System and regolith centres of mass, and the principal axes, in body axes.

    Static (logged once) where the records do not change at all, as in a
    stowed, rigid run: the .rrd then holds one row instead of one per frame.
    The test is exact equality, not np.allclose: a tolerance (allclose's
    rtol is 1e-5) could call a slowly settling bed constant, and that drift
    is what these arrows are there to show.
    """
    radius_m = 0.012 * scale_m
    if "com_body_m" in a:
        points_3d(w, "world/body/com", a["com_body_m"], (0, 0, 0), "CoM", 1.5 * radius_m)
    if "regolith_com_body_m" in a:
        points_3d(w, "world/body/regolith_com", a["regolith_com_body_m"], REGOLITH_RGB,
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
    if ok.all() and is_constant(inertia_kgm2) and is_constant(com_body_m):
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
