"""Rerun writer: the .rrd read back with rerun's own chunk reader.

rerun 0.41 has no ``rerun.dataframe``; ``rerun.chunk.RrdReader`` streams the
chunks of a file, each convertible to a pyarrow RecordBatch.
"""

from collections import defaultdict

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader

from aosat_mj.outputs.rerun_style import (
    PRINCIPAL_AXIS_SCALE, decimation_indices, principal_axes_body, speed_colors_rgb, wxyz_to_xyzw,
)
from aosat_mj.outputs.rerun_writer import write_rrd
from aosat_mj.rotations import quat_mul_wxyz

N = 500
P = 8  # particles
GEOMETRY = {
    "bus_size_m": np.array([0.10, 0.10, 0.34]),
    "chamber_min_body_m": np.array([-0.04, -0.04, 0.00]),
    "chamber_max_body_m": np.array([0.04, 0.04, 0.15]),
    "wheel_pos_body_m": np.array([0.0, 0.0, -0.12]),
    "wheel_radius_m": 0.02,
    "wheel_axis_body": np.array([1.0, 0.0, 0.0]),
    "mode_names": ["detumble", "spin_up", "hold"],
}
SERIES = [
    "timeseries/rates/omega_bi", "timeseries/rates/omega_bo", "timeseries/euler/euler321_bo",
    "timeseries/wheel/speed_rpm", "timeseries/wheel/torque_nm", "timeseries/torques/mtq",
    "timeseries/torques/gg", "timeseries/torques/drag", "timeseries/torques/srp",
    "timeseries/torques/res", "timeseries/mode", "timeseries/momentum/total",
    "timeseries/momentum/bus", "timeseries/momentum/wheel", "timeseries/momentum/regolith",
    "timeseries/energy/kinetic_j", "timeseries/magnetorquer/dipole_cmd",
    "timeseries/environment/b_body_ut", "timeseries/environment/eclipse",
    "timeseries/mass/com_body_mm", "timeseries/mass/inertia_diag_kgm2",
    "timeseries/mass/major_axis_tilt_deg", "timeseries/rates/coning_deg",
]
WORLD = [
    "world/body", "world/body/bus", "world/body/axes", "world/body/wheel", "world/body/chamber",
    "world/body/com", "world/body/regolith_com", "world/body/principal_axes",
    "world/body/particles", "world/body/b_field", "world/body/sun",
    "world/body/nadir", "world/eci_axes", "world/orbit", "world/orbit/axes",
]


def spin_records(n=N, particles=True):
    """A 2 rad/s spin about body x with a 0.05 rad nutation wobble, 0.1 s apart.

    q_bi = q_x(spin) (x) q_y(wobble) in closed form; the other arrays are
    only plausible numbers of the right shapes.
    """
    t_s = 0.1 * np.arange(n)
    spin, wobble = 2.0 * t_s, 0.05 * np.sin(0.7 * t_s)
    c1, s1, c2, s2 = np.cos(spin / 2), np.sin(spin / 2), np.cos(wobble / 2), np.sin(wobble / 2)
    q_bi = np.stack([c1 * c2, s1 * c2, c1 * s2, s1 * s2], axis=1)
    omega = np.stack([np.full(n, 2.0), 0.035 * np.cos(0.7 * t_s), 0.1 * np.sin(wobble)], axis=1)
    rng = np.random.default_rng(7)
    vec = rng.normal(size=(n, 3))
    unit = vec / np.linalg.norm(vec, axis=1, keepdims=True)
    records = {
        "t_s": t_s, "q_bi_wxyz": q_bi, "q_bo_wxyz": q_bi,
        "omega_bi_body_rad_s": omega, "omega_bo_body_rad_s": omega - [0.0, 0.0011, 0.0],
        "euler321_bo_rad": np.stack([wobble, 0 * t_s, np.angle(np.exp(1j * spin))], axis=1),
        "wheel_speed_rpm": 3000.0 + t_s, "wheel_torque_nm": 1e-4 * np.sin(t_s),
        "dipole_cmd_body_am2": 0.1 * vec, "tau_mtq_body_nm": 1e-6 * vec,
        "tau_gg_body_nm": 1e-8 * vec, "tau_drag_body_nm": 1e-9 * vec,
        "tau_srp_body_nm": 1e-10 * vec, "tau_res_body_nm": 1e-9 * vec,
        "b_body_t": 3e-5 * unit, "sun_body": unit, "nadir_body": -unit,
        "eclipse": np.sin(0.1 * t_s) > 0.5,
        "mode": np.minimum(np.arange(n) // 200, 2),
        "com_body_m": 1e-3 * vec,
        "regolith_com_body_m": 2e-3 * vec[::-1] + [0.0, 0.0, 0.08],
        "inertia_body_kgm2": np.tile(np.diag([0.010, 0.030, 0.031]), (n, 1, 1)),
        "h_bus_eci_nms": 0.02 * vec, "h_wheel_eci_nms": 0.01 * vec,
        "h_regolith_eci_nms": 1e-4 * vec, "h_total_eci_nms": np.tile([0.02, 0.0, 0.0], (n, 1)),
        "kinetic_energy_j": 0.02 + 0 * t_s,
        "major_axis_tilt_deg": 0.01 * t_s, "coning_deg": np.rad2deg(np.abs(wobble)),
    }
    if particles:
        records["particles_body_m"] = 0.03 * rng.uniform(-1, 1, size=(n, P, 3))
        records["particles_speed_rel_m_s"] = rng.uniform(0, 0.2, size=(n, P))
    return records


def read_chunks(path):
    """entity path (no leading '/') -> list of (is_static, RecordBatch)."""
    chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().collect().stream():
        chunks[chunk.entity_path.lstrip("/")].append((chunk.is_static, chunk.to_record_batch()))
    return chunks


def temporal_column(chunks, entity, column):
    """(sim_time [ns] (k,), list of k per-row value lists) of one component."""
    times, values = [], []
    for is_static, batch in chunks[entity]:
        if not is_static and column in batch.schema.names:
            times += batch.column("sim_time").cast("int64").to_pylist()
            values += batch.column(column).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[k] for k in order]


@pytest.fixture(scope="module")
def full_rrd(tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "spin.rrd"
    records = spin_records()
    write_rrd(path, records, GEOMETRY, recording_name="spin test")
    return path, records, read_chunks(path)


def test_every_entity_is_written(full_rrd):
    _, _, chunks = full_rrd
    missing = [e for e in WORLD + SERIES + ["events/mode"] if e not in chunks]
    assert not missing


def test_scalar_series_have_one_point_per_record(full_rrd):
    _, records, chunks = full_rrd
    t_ns = np.round(records["t_s"] * 1e9).astype(np.int64)
    for entity in SERIES:
        times, values = temporal_column(chunks, entity, "Scalars:scalars")
        assert len(np.unique(times)) == N, entity
        np.testing.assert_array_equal(times, t_ns)
    # Vectors become three series per entity, in x y z order.
    _, rates = temporal_column(chunks, "timeseries/rates/omega_bi", "Scalars:scalars")
    np.testing.assert_allclose(rates, records["omega_bi_body_rad_s"], rtol=0, atol=0)
    _, euler_deg = temporal_column(chunks, "timeseries/euler/euler321_bo", "Scalars:scalars")
    np.testing.assert_allclose(euler_deg, np.rad2deg(records["euler321_bo_rad"]), rtol=1e-15)


def test_attitude_is_logged_scalar_last(full_rrd):
    _, records, chunks = full_rrd
    times, quats = temporal_column(chunks, "world/body", "Transform3D:quaternion")
    assert len(times) == N  # n <= 2000: no decimation
    q_xyzw = np.array([row[0] for row in quats])
    # Stored as float32, hence 1e-7 on unit quaternions.
    np.testing.assert_allclose(q_xyzw[:, :3], records["q_bi_wxyz"][:, 1:], atol=1e-7)
    np.testing.assert_allclose(q_xyzw[:, 3], records["q_bi_wxyz"][:, 0], atol=1e-7)


def test_known_quaternion_and_orbit_frame(tmp_path):
    # q_bi with four distinct components; q_bo = identity makes the orbit
    # frame coincide with the body, so world/orbit must log q_bi too.
    q_wxyz = np.array([0.9, 0.1, 0.3, -0.2]) / np.linalg.norm([0.9, 0.1, 0.3, -0.2])
    records = {"t_s": np.array([0.0, 1.0]), "q_bi_wxyz": np.tile(q_wxyz, (2, 1)),
               "q_bo_wxyz": np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))}
    write_rrd(tmp_path / "q.rrd", records, {})
    chunks = read_chunks(tmp_path / "q.rrd")
    expected_xyzw = np.r_[q_wxyz[1:], q_wxyz[0]]
    for entity in ("world/body", "world/orbit"):
        _, quats = temporal_column(chunks, entity, "Transform3D:quaternion")
        np.testing.assert_allclose(quats[0][0], expected_xyzw, atol=1e-7)


def test_missing_optional_keys_are_skipped(tmp_path):
    minimal = {"t_s": np.arange(5.0), "q_bi_wxyz": np.tile([1.0, 0, 0, 0], (5, 1))}
    write_rrd(tmp_path / "min.rrd", minimal, {})
    chunks = read_chunks(tmp_path / "min.rrd")
    assert set(chunks) - {"__properties"} == {"world/body", "world/body/axes", "world/eci_axes", "legend"}

    records = spin_records(n=50, particles=False)
    for key in ("mode", "eclipse", "tau_srp_body_nm", "q_bo_wxyz", "b_body_t"):
        del records[key]
    write_rrd(tmp_path / "some.rrd", records, {"bus_size_m": GEOMETRY["bus_size_m"]})
    chunks = read_chunks(tmp_path / "some.rrd")
    for absent in ("timeseries/mode", "events/mode", "timeseries/torques/srp", "world/orbit",
                   "world/body/b_field", "world/body/particles", "world/body/wheel"):
        assert absent not in chunks
    # Without eclipse flags the Sun arrow is shown at every record.
    times, vectors = temporal_column(chunks, "world/body/sun", "Arrows3D:vectors")
    assert len(times) == 50 and all(len(v) == 1 for v in vectors)


def test_sun_arrow_is_empty_in_eclipse(full_rrd):
    _, records, chunks = full_rrd
    _, vectors = temporal_column(chunks, "world/body/sun", "Arrows3D:vectors")
    shown = np.array([len(v) for v in vectors])
    np.testing.assert_array_equal(shown, ~records["eclipse"])
    assert records["eclipse"].any() and not records["eclipse"].all()


def test_3d_is_decimated_and_short_series_are_not(tmp_path):
    records = spin_records()
    write_rrd(tmp_path / "dec.rrd", records, GEOMETRY, max_frames_3d=40)
    chunks = read_chunks(tmp_path / "dec.rrd")
    t_ns = np.round(records["t_s"] * 1e9).astype(np.int64)
    stride = 13  # ceil(500 / 40)
    for entity, column in (("world/body", "Transform3D:quaternion"),
                           ("world/body/nadir", "Arrows3D:vectors"),
                           ("world/body/particles", "Points3D:positions")):
        times, _ = temporal_column(chunks, entity, column)
        np.testing.assert_array_equal(times, t_ns[np.r_[np.arange(0, N, stride), N - 1]])
    _, positions = temporal_column(chunks, "world/body/particles", "Points3D:positions")
    assert all(len(frame) == P for frame in positions)
    times, _ = temporal_column(chunks, "timeseries/wheel/speed_rpm", "Scalars:scalars")
    assert len(times) == N


def test_series_are_decimated_with_every_step_change_kept(tmp_path):
    # 500 records at most 40 points: every 13th, the last, and at each change of the mode
    # (records 200 and 400) or the eclipse the record before and the one at it, so that a
    # step-after plot switches at the exact time; the values are the records' own.
    records = spin_records(particles=False)
    write_rrd(tmp_path / "s.rrd", records, GEOMETRY, max_series_points=40)
    chunks = read_chunks(tmp_path / "s.rrd")
    t_ns = np.round(records["t_s"] * 1e9).astype(np.int64)
    changes = [k for key in ("mode", "eclipse") for k in np.flatnonzero(np.diff(records[key].astype(int))) + 1]
    assert 200 in changes and 400 in changes and len(changes) > 2
    kept = np.unique(np.r_[np.arange(0, N, 13), N - 1, [k - 1 for k in changes], changes])
    for entity in ("timeseries/mode", "timeseries/wheel/speed_rpm", "timeseries/environment/eclipse"):
        times, values = temporal_column(chunks, entity, "Scalars:scalars")
        np.testing.assert_array_equal(times, t_ns[kept])
    times, values = temporal_column(chunks, "timeseries/wheel/speed_rpm", "Scalars:scalars")
    np.testing.assert_array_equal(np.concatenate(values), records["wheel_speed_rpm"][kept])
    # The mode log is not decimated, and None keeps every record.
    times, _ = temporal_column(chunks, "events/mode", "TextLog:text")
    np.testing.assert_array_equal(times, t_ns[[0, 200, 400]])
    write_rrd(tmp_path / "all.rrd", records, GEOMETRY, max_series_points=None, max_frames_3d=None)
    chunks = read_chunks(tmp_path / "all.rrd")
    for entity, column in (("timeseries/wheel/speed_rpm", "Scalars:scalars"),
                           ("world/body", "Transform3D:quaternion")):
        times, _ = temporal_column(chunks, entity, column)
        np.testing.assert_array_equal(times, t_ns)


def test_mode_changes_are_logged_with_names(full_rrd):
    _, records, chunks = full_rrd
    times, texts = temporal_column(chunks, "events/mode", "TextLog:text")
    assert [t[0] for t in texts] == ["mode detumble (0)", "mode detumble -> spin_up (1)",
                                     "mode spin_up -> hold (2)"]
    np.testing.assert_array_equal(times, np.round(records["t_s"][[0, 200, 400]] * 1e9))


def test_blueprint_is_sent(full_rrd):
    path, _, _ = full_rrd
    reader = RrdReader(path)
    assert [b.application_id for b in reader.blueprints()] == ["aosat-mj"]
    summary = reader.stream(store=reader.blueprints()[0]).collect().summary()
    # 3D view, legend, mode text log, 10 + 6 time-series views.
    assert summary.count("ViewBlueprint:class_identifier") == 19


@pytest.mark.parametrize("key, bad", [("q_bi_wxyz", np.zeros((N, 3))),
                                      ("omega_bi_body_rad_s", np.zeros((N - 1, 3))),
                                      ("t_s", 0.1 * np.arange(N)[::-1])])
def test_bad_records_fail_loudly(tmp_path, key, bad):
    records = spin_records(particles=False)
    records[key] = bad
    with pytest.raises(ValueError, match=key):
        write_rrd(tmp_path / "bad.rrd", records, GEOMETRY)


def test_quaternion_helpers_agree_with_mujoco():
    # MuJoCo's own mju_mulQuat is the authority for the product convention;
    # exact up to float64 rounding, hence 1e-15.
    rng = np.random.default_rng(3)
    q1, q2 = (q / np.linalg.norm(q) for q in rng.normal(size=(2, 4)))
    expected = np.zeros(4)
    mujoco.mju_mulQuat(expected, q1, q2)
    np.testing.assert_allclose(quat_mul_wxyz(q1, q2), expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(wxyz_to_xyzw([[1.0, 2.0, 3.0, 4.0]]), [[2.0, 3.0, 4.0, 1.0]])


@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -2.0],
                                  [0.3, -0.5, 0.8]])
def test_wheel_cylinder_axis_is_the_wheel_axis(axis):
    # Rerun cylinders lie along their local z; the logged rotation must take
    # z onto the wheel axis (checked with MuJoCo's rotation, 1e-15 rounding).
    from aosat_mj.outputs.rerun_style import rotation_z_to_xyzw

    q_xyzw = rotation_z_to_xyzw(axis)
    z_rotated = np.zeros(3)
    mujoco.mju_rotVecQuat(z_rotated, np.array([0.0, 0.0, 1.0]), np.r_[q_xyzw[3], q_xyzw[:3]])
    np.testing.assert_allclose(z_rotated, np.asarray(axis) / np.linalg.norm(axis), atol=1e-15)


def test_decimation_and_colour_helpers():
    np.testing.assert_array_equal(decimation_indices(10, 20), np.arange(10))
    np.testing.assert_array_equal(decimation_indices(10, 3), [0, 4, 8, 9])
    rgb = speed_colors_rgb([0.0, 1.0, 5.0, np.nan], 1.0)
    np.testing.assert_array_equal(rgb, [[68, 1, 84], [253, 231, 37], [253, 231, 37],
                                        [128, 128, 128]])


# ---------------------------------------------------------------- mass properties

# float32 storage: a value survives to half an ulp, 2**-24 relative; 1.2e-7 leaves room.
F32_RTOL = 1.2e-7
BUS_SCALE_M = float(np.max(GEOMETRY["bus_size_m"]))  # arrow lengths scale with the bus


def static_column(chunks, entity, column):
    """The instances of one component in the static chunks of an entity, as one list."""
    values = []
    for is_static, batch in chunks[entity]:
        if is_static and column in batch.schema.names:
            for row in batch.column(column).to_pylist():
                values += row
    return values


def rotation_z(angle_rad):
    """(n, 3, 3) rotations about z by ``angle_rad`` (n,)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    zero, one = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1),
                     np.stack([zero, zero, one], -1)], -2)


def turning_records(n=40):
    """Inertia diag(0.031, 0.030, 0.010) turned about z by 0 to 0.5 rad, CoM drifting.

    The principal axes are then known in closed form: major R e_x, intermediate
    R e_y, minor e_z (R the rotation about z), each with its largest component
    positive for angles under 45 deg; record 0 is the unturned diagonal tensor.
    """
    angle_rad = np.linspace(0.0, 0.5, n)
    rot = rotation_z(angle_rad)
    inertia = rot @ np.diag([0.031, 0.030, 0.010]) @ np.swapaxes(rot, 1, 2)
    return angle_rad, rot, {
        "t_s": 0.5 * np.arange(n), "q_bi_wxyz": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        "com_body_m": np.stack([1e-4 * np.arange(n), np.zeros(n), np.full(n, 0.01)], 1),
        "inertia_body_kgm2": inertia,
    }


def test_principal_axes_helper_signs_and_reconstructs():
    rng = np.random.default_rng(11)
    a = rng.normal(size=(200, 3, 3))
    inertia = 0.01 * (a @ np.swapaxes(a, 1, 2)) + 1e-3 * np.eye(3)  # symmetric positive definite
    moments, axes = principal_axes_body(inertia)
    assert np.all(np.diff(moments, axis=1) >= 0.0)  # ascending: minor, intermediate, major
    largest = np.take_along_axis(axes, np.argmax(np.abs(axes), axis=1)[:, None, :], axis=1)
    assert np.all(largest > 0.0)
    # Orthonormal and A diag(J) A^T = inertia, to float64 rounding of O(0.1) numbers: 1e-15.
    np.testing.assert_allclose(np.swapaxes(axes, 1, 2) @ axes, np.tile(np.eye(3), (200, 1, 1)),
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(axes @ (moments[:, :, None] * np.swapaxes(axes, 1, 2)), inertia,
                               rtol=0, atol=1e-15 * np.max(np.abs(inertia)))
    # A diagonal tensor with Jxx largest: the major axis is +x exactly.
    _, axes = principal_axes_body(np.diag([0.031, 0.030, 0.010]))
    np.testing.assert_array_equal(axes[:, 2], [1.0, 0.0, 0.0])


def test_centres_of_mass_are_the_records(full_rrd):
    _, records, chunks = full_rrd
    t_ns = np.round(records["t_s"] * 1e9).astype(np.int64)
    for entity, key in (("world/body/com", "com_body_m"),
                        ("world/body/regolith_com", "regolith_com_body_m")):
        times, pos = temporal_column(chunks, entity, "Points3D:positions")
        np.testing.assert_array_equal(times, t_ns)  # n <= 2000: every record
        assert all(len(frame) == 1 for frame in pos)
        np.testing.assert_allclose([frame[0] for frame in pos], records[key], rtol=F32_RTOL, atol=0)
    assert static_column(chunks, "world/body/com", "Points3D:labels") == ["CoM"]
    assert static_column(chunks, "world/body/regolith_com", "Points3D:labels") == ["regolith CoM"]
    for key, entity in (("major_axis_tilt_deg", "timeseries/mass/major_axis_tilt_deg"),
                        ("coning_deg", "timeseries/rates/coning_deg")):
        _, values = temporal_column(chunks, entity, "Scalars:scalars")
        np.testing.assert_array_equal(np.ravel(values), records[key])  # float64, exact


def test_principal_axes_are_signed_unit_eigenvectors_from_the_com(tmp_path):
    angle_rad, rot, records = turning_records()
    write_rrd(tmp_path / "axes.rrd", records, GEOMETRY)
    chunks = read_chunks(tmp_path / "axes.rrd")
    entity = "world/body/principal_axes"
    times, vectors = temporal_column(chunks, entity, "Arrows3D:vectors")
    _, origins = temporal_column(chunks, entity, "Arrows3D:origins")
    np.testing.assert_array_equal(times, np.round(records["t_s"] * 1e9))
    assert static_column(chunks, entity, "Arrows3D:labels") == ["minor", "intermediate", "major"]
    v = np.asarray(vectors)  # (n, 3 arrows, 3): minor, intermediate, major
    length_m = PRINCIPAL_AXIS_SCALE * BUS_SCALE_M
    # Every arrow starts at the system CoM of its record.
    np.testing.assert_allclose(origins, np.repeat(records["com_body_m"][:, None], 3, 1),
                               rtol=F32_RTOL, atol=0)
    # Length and orthogonality: float32 vectors of 0.1 m, so 1e-7 relative (1e-8 m).
    np.testing.assert_allclose(np.linalg.norm(v, axis=2), length_m, rtol=F32_RTOL * 3)
    gram = np.einsum("nik,njk->nij", v, v) / length_m**2
    np.testing.assert_allclose(gram, np.tile(np.eye(3), (len(v), 1, 1)), rtol=0, atol=3e-7)
    # Closed form (turning_records): major R e_x, intermediate R e_y, minor +z; each
    # is an eigenvector of the logged tensor (checked against eigh's own, up to sign).
    expected = np.stack([np.tile([0.0, 0.0, 1.0], (len(v), 1)), rot[:, :, 1], rot[:, :, 0]], 1)
    np.testing.assert_allclose(v / length_m, expected, rtol=0, atol=3e-7)
    _, eigh_axes = np.linalg.eigh(records["inertia_body_kgm2"])
    np.testing.assert_allclose(np.abs(np.einsum("nkj,njk->nk", v / length_m, eigh_axes)), 1.0,
                               rtol=0, atol=3e-7)
    # Record 0 is diagonal with Jxx largest: the major arrow is +x.
    np.testing.assert_allclose(v[0, 2], [length_m, 0.0, 0.0], rtol=F32_RTOL, atol=0)
    # No arrow flips from one record to the next (the turn is 0.013 rad a record).
    assert np.all(np.einsum("nkj,nkj->nk", v[1:], v[:-1]) > 0.99 * length_m**2)


def test_rigid_run_logs_mass_properties_once_as_static(tmp_path):
    n = 30
    com_m, reg_m = np.array([0.001, -0.002, 0.03]), np.array([0.0, 0.0, 0.09])
    inertia = np.array([[0.031, 1e-4, 0.0], [1e-4, 0.030, 0.0], [0.0, 0.0, 0.010]])
    records = {"t_s": np.arange(n, dtype=float), "q_bi_wxyz": np.tile([1.0, 0, 0, 0], (n, 1)),
               "com_body_m": np.tile(com_m, (n, 1)), "regolith_com_body_m": np.tile(reg_m, (n, 1)),
               "inertia_body_kgm2": np.tile(inertia, (n, 1, 1))}
    write_rrd(tmp_path / "rigid.rrd", records, GEOMETRY)
    chunks = read_chunks(tmp_path / "rigid.rrd")
    for entity in ("world/body/com", "world/body/regolith_com", "world/body/principal_axes"):
        assert all(is_static for is_static, _ in chunks[entity]), entity
    np.testing.assert_allclose(static_column(chunks, "world/body/com", "Points3D:positions"),
                               [com_m], rtol=F32_RTOL)
    np.testing.assert_allclose(static_column(chunks, "world/body/regolith_com",
                                             "Points3D:positions"), [reg_m], rtol=F32_RTOL)
    moments, axes = principal_axes_body(inertia)
    length_m = PRINCIPAL_AXIS_SCALE * BUS_SCALE_M
    entity = "world/body/principal_axes"
    np.testing.assert_allclose(static_column(chunks, entity, "Arrows3D:vectors"),
                               length_m * axes.T, rtol=0, atol=F32_RTOL * length_m)
    np.testing.assert_allclose(static_column(chunks, entity, "Arrows3D:origins"),
                               np.tile(com_m, (3, 1)), rtol=F32_RTOL)
    assert static_column(chunks, entity, "Arrows3D:labels") == [
        f"{name} {j:.4g} kg m^2" for name, j in zip(("minor", "intermediate", "major"), moments)]
    assert axes[0, 2] > 0.99  # Jxx largest (with a small product): major near +x


def test_non_finite_centres_and_inertia_are_hidden(tmp_path):
    _, _, records = turning_records(n=10)
    records["regolith_com_body_m"] = np.tile([0.0, 0.0, 0.09], (10, 1))
    records["regolith_com_body_m"][[2, 5]] = np.nan
    records["inertia_body_kgm2"][7, 0, 1] = np.nan
    write_rrd(tmp_path / "nan.rrd", records, GEOMETRY)
    chunks = read_chunks(tmp_path / "nan.rrd")
    _, pos = temporal_column(chunks, "world/body/regolith_com", "Points3D:positions")
    np.testing.assert_array_equal([len(frame) for frame in pos], [1, 1, 0, 1, 1, 0, 1, 1, 1, 1])
    _, vectors = temporal_column(chunks, "world/body/principal_axes", "Arrows3D:vectors")
    np.testing.assert_array_equal([len(frame) for frame in vectors], [3] * 7 + [0] + [3] * 2)
    # No finite record at all: no entity.
    records["regolith_com_body_m"][:] = np.nan
    write_rrd(tmp_path / "nan2.rrd", records, GEOMETRY)
    assert "world/body/regolith_com" not in read_chunks(tmp_path / "nan2.rrd")


def test_run_without_particles_writes_mass_properties(tmp_path):
    records = spin_records(n=60, particles=False)
    write_rrd(tmp_path / "nop.rrd", records, GEOMETRY)
    chunks = read_chunks(tmp_path / "nop.rrd")
    assert "world/body/particles" not in chunks
    for entity in ("world/body/com", "world/body/regolith_com", "world/body/principal_axes",
                   "timeseries/mass/major_axis_tilt_deg", "timeseries/rates/coning_deg"):
        assert entity in chunks, entity
    _, vectors = temporal_column(chunks, "world/body/principal_axes", "Arrows3D:vectors")
    assert len(vectors) == 60 and all(len(frame) == 3 for frame in vectors)


def test_every_time_series_opens_on_the_whole_run():
    """The blueprint object: each time-series view queries and shows the whole run, not a window at the
    time cursor (the viewer's default would show the last minute or so)."""
    import rerun.blueprint as rrb

    from aosat_mj.outputs.rerun_style import TIMELINE, WHOLE_RUN, blueprint

    paths = {"timeseries/rates/omega_bi", "timeseries/wheel/speed_rpm", "timeseries/mode",
             "timeseries/estimation/rate_error", "timeseries/mass/com_body_mm", "events/mode", "legend"}
    views = []

    def walk(node):
        if isinstance(node, rrb.TimeSeriesView):
            views.append(node)
        for child in getattr(node, "contents", None) or ():
            if not isinstance(child, str):
                walk(child)

    walk(blueprint(paths).root_container)
    assert len(views) == 5
    infinite = 3  # the union variant of rerun's TimeRangeBoundary.infinite()

    def kinds(time_range):  # the (start, end) boundary variants of a TimeRange struct array
        return time_range.field("start").type_codes.to_pylist() + time_range.field("end").type_codes.to_pylist()

    for view in views:
        visible = view.properties["VisibleTimeRanges"].ranges.as_arrow_array()
        assert visible.field("timeline").to_pylist() == [TIMELINE]
        assert kinds(visible.field("range")) == [infinite, infinite]
        assert kinds(view.properties["TimeAxis"].view_range.as_arrow_array()) == [infinite, infinite]
    assert WHOLE_RUN.start.kind == "infinite"


def test_the_3d_view_draws_only_a_handful_of_labels(full_rrd):
    """Only B, the Sun and nadir draw their labels: the rest carry them hidden, and the legend names
    them (docs/viewer.png: the default layout in the web viewer)."""
    path, _, _ = full_rrd
    chunks = read_chunks(path)
    drawn, hidden = set(), set()
    for entity, chunk_list in chunks.items():
        if not entity.startswith("world"):
            continue
        text = " ".join(str(c) for c in chunk_list)
        if "labels" in text:
            (hidden if "show_labels" in text and "false" in text.lower() else drawn).add(entity)
    assert drawn == {"world/body/b_field", "world/body/sun", "world/body/nadir"}
    assert {"world/body/axes", "world/eci_axes", "world/orbit/axes", "world/body/principal_axes"} <= hidden
    assert "legend" in chunks


def test_estimation_tab_shows_each_error_beside_its_3_sigma_and_the_star_gap(tmp_path):
    records = spin_records(n=60, particles=False)
    records["rate_error_body_rad_s"] = 1e-4 * np.ones((60, 3))
    records["rate_sigma3_rad_s"] = 3e-4 * np.ones((60, 3))
    records["attitude_error_body_rad"] = 1e-3 * np.ones((60, 3))
    records["attitude_sigma3_rad"] = 3e-3 * np.ones((60, 3))
    records["star_gap_s"] = np.arange(60) % 7 * 1.0
    write_rrd(tmp_path / "est.rrd", records, GEOMETRY)
    chunks = read_chunks(tmp_path / "est.rrd")
    for entity in ("rate_error", "rate_error_sigma3", "rate_error_minus_sigma3", "attitude_error_deg",
                   "attitude_error_deg_sigma3", "attitude_error_deg_minus_sigma3", "star_gap_s"):
        assert f"timeseries/estimation/{entity}" in chunks, entity
    # An estimator that gives no rate 3-sigma (zeros) and no solution ever (the gap the time
    # since the start): no band, no gap.
    records["rate_sigma3_rad_s"][:] = 0.0
    records["star_gap_s"] = records["t_s"] - records["t_s"][0]
    write_rrd(tmp_path / "none.rrd", records, GEOMETRY)
    chunks = read_chunks(tmp_path / "none.rrd")
    assert "timeseries/estimation/rate_error" in chunks
    assert "timeseries/estimation/rate_error_sigma3" not in chunks
    assert "timeseries/estimation/star_gap_s" not in chunks
