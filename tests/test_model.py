"""The MJCF model and its variants against Table 2 and independent closed forms."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.distance import pdist

from aosat_mj import constants
from aosat_mj.physics import model as mdl
from aosat_mj.truth.actuators import ReactionWheelParams
from aosat_mj.physics.bed import particle_radii_m
from aosat_mj.errors import ConfigError

# Paper Table 2: (mass kg, z cm); every component at x = y = 0.
TABLE_2 = {
    "chassis": (1.15, 0.0),
    "battery": (0.29, -14.0),
    "top_bottom_panels": (0.07, 0.0),
    "side_panels": (0.06, 0.0),
    "breakout_board_1": (0.06, -5.1),
    "daughter_board": (0.06, -7.1),
    "main_computer": (0.06, -7.6),
    "breakout_board_2": (0.06, -9.6),
    "power_distribution_board": (0.06, -11.0),
    "camera": (0.21, -2.5),
    "payload_chamber": (0.52, 5.0),
    "reaction_wheel": (0.12, -12.0),
    "regolith": (0.25, 14.0),
}

# Sums of a dozen doubles: a few ulps of the total.
FLOAT_SUM_TOL = 1e-12


@pytest.fixture(scope="module")
def stowed():
    return mdl.build_model(mdl.StowedRegolith())


def test_total_mass_is_table_2(stowed):
    props = mdl.mass_properties(stowed)
    assert props.mass_kg == pytest.approx(2.97, abs=FLOAT_SUM_TOL)
    assert props.mass_kg == pytest.approx(sum(m for m, _ in TABLE_2.values()), abs=FLOAT_SUM_TOL)


def test_centre_of_mass_matches_table_2_sum(stowed):
    # Each component's geoms keep its Table 2 centroid, so the system centre of
    # mass is exactly the point-mass sum of the table (the paper's Eq. 4 with
    # masses in the denominator): about z = -0.8 cm.
    masses, z_cm = np.array(list(TABLE_2.values())).T
    expected_z_m = (masses @ z_cm) / masses.sum() / 100
    props = mdl.mass_properties(stowed)
    np.testing.assert_allclose(props.com_body_m, [0, 0, expected_z_m], atol=FLOAT_SUM_TOL)
    assert expected_z_m == pytest.approx(-0.0079, abs=1e-4)


def _geom_inertia_about_own_centre(geom) -> np.ndarray:
    """Uniform solid, axes aligned with the geom frame (closed forms)."""
    m = geom.mass
    if geom.type == mujoco.mjtGeom.mjGEOM_BOX:
        a, b, c = 2 * np.asarray(geom.size)  # full edges
        return m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    if geom.type == mujoco.mjtGeom.mjGEOM_SPHERE:
        return 0.4 * m * geom.size[0] ** 2 * np.eye(3)
    raise AssertionError(f"no closed form for {geom.name}")


def test_composite_inertia_matches_parallel_axis_sum_over_geoms(stowed):
    """MuJoCo's system inertia against an independent sum over the spec's own geoms.

    Every mass-carrying geom is an axis-aligned box; the rotor has an explicit
    inertial. Both sides evaluate exact formulas in double precision, so they
    agree to rounding: 1e-12 of the largest moment.
    """
    spec = mdl.load_spec()

    def body_offset(body) -> np.ndarray:
        offset = np.zeros(3)
        while body.name != "world":
            assert np.allclose(body.quat, [1, 0, 0, 0])
            offset += body.pos
            body = body.parent
        return offset

    items = []  # (mass, centre in B, inertia about its own centre in B)
    for geom in spec.geoms:
        body = geom.parent
        if body.explicitinertial:
            continue
        assert np.allclose(geom.quat, [1, 0, 0, 0]), geom.name
        items.append((geom.mass, body_offset(body) + geom.pos, _geom_inertia_about_own_centre(geom)))
    rotor = spec.body("rw_rotor")
    items.append((rotor.mass, body_offset(rotor) + rotor.ipos, np.diag(rotor.inertia)))

    mass = sum(m for m, _, _ in items)
    com = sum(m * c for m, c, _ in items) / mass
    inertia = np.zeros((3, 3))
    for m, c, i_own in items:
        d = c - com
        inertia += i_own + m * (d @ d * np.eye(3) - np.outer(d, d))

    props = mdl.mass_properties(stowed)
    np.testing.assert_allclose(props.inertia_body_kgm2, inertia, rtol=0, atol=1e-12 * inertia.max())
    # Jzz is now the long axis's real value, not the paper's point-mass zero.
    assert props.inertia_body_kgm2[2, 2] > 5e-3


def test_wheel_matches_datasheet(stowed):
    # 0.015 N m s at 6000 rpm (RWP015 class): J = 0.015 / 628.3 rad/s.
    # docs/physics.md rounds that to 2.39e-5 (3 significant figures: 0.2 %).
    assert stowed.wheel_inertia_kgm2 == pytest.approx(0.015 / (6000 * math.pi / 30), rel=2e-3)
    assert stowed.wheel_max_torque_nm == 0.004
    assert stowed.wheel_max_speed_rpm == 6000
    # The MJCF's limits are the design values the truth model and [flight] default to.
    assert stowed.wheel_max_torque_nm == constants.WHEEL_MAX_TORQUE_NM == ReactionWheelParams().max_torque_nm
    assert stowed.wheel_max_speed_rpm == constants.WHEEL_MAX_SPEED_RPM == ReactionWheelParams().max_speed_rpm
    hinge = stowed.model.joint("rw_hinge")
    np.testing.assert_array_equal(hinge.axis, [1, 0, 0])


def test_gravity_off_and_only_particles_and_walls_collide(stowed):
    m = stowed.model
    np.testing.assert_array_equal(m.opt.gravity, 0)
    walls = {f"chamber_{s}" for s in ("px", "nx", "py", "ny", "pz", "nz")}
    for g in range(m.ngeom):
        name = m.geom(g).name
        if name in walls:
            assert (m.geom_contype[g], m.geom_conaffinity[g]) == (0, 2), name
        else:
            assert (m.geom_contype[g], m.geom_conaffinity[g]) == (0, 0), name


def test_sensor_sites_exist(stowed):
    for name in ("gyro", "magnetometer", "sun_sensor"):
        assert stowed.model.site(name).bodyid == stowed.bus_body_id


# --------------------------------------------------------------------------
# Loose particles
# --------------------------------------------------------------------------


@pytest.mark.parametrize("fill", ["top", "random"])
def test_particle_bed_mass_containment_and_no_overlap(fill):
    bed = mdl.LooseRegolith(count=400, radius_spread=0.3, fill=fill, seed=7)
    aosat = mdl.build_model(bed)
    m = aosat.model
    ids = aosat.particle_body_ids
    assert len(ids) == 400
    # Masses proportional to r^3, normalised: the bed is the regolith mass to rounding.
    assert m.body_mass[ids].sum() == pytest.approx(0.25, rel=1e-12)
    assert mdl.mass_properties(aosat).mass_kg == pytest.approx(2.97, rel=1e-12)
    # Particle bodies are compiled with the bus at the origin, unrotated: world = B.
    centres = m.body_pos[ids]
    radii = aosat.particle_radii_m
    np.testing.assert_array_equal(m.geom_size[m.body_geomadr[ids], 0], radii)
    assert np.all(aosat.chamber.contains(centres, radii))
    # No overlaps, and none even touching: the lattice keeps a clearance.
    gaps = pdist(centres) - pdist(radii[:, None], lambda a, b: a[0] + b[0])
    assert gaps.min() > 0
    # Each particle feels walls and other particles and nothing else.
    geoms = m.body_geomadr[ids]
    assert np.all(m.geom_contype[geoms] == 2) and np.all(m.geom_conaffinity[geoms] == 2)


def test_particle_radius_from_grain_density():
    bed = mdl.LooseRegolith(count=250, radius_spread=0.0, grain_density_kg_m3=3300.0)
    r = particle_radii_m(bed)
    # 250 equal spheres of 3300 kg/m^3 weighing 0.25 kg: r = (3 m / (4 pi rho N))^(1/3).
    expected = (3 * 0.25 / (4 * math.pi * 3300.0 * 250)) ** (1 / 3)
    np.testing.assert_allclose(r, expected, rtol=1e-12)


def test_top_fill_sits_where_the_block_was():
    aosat = mdl.build_model(mdl.LooseRegolith(count=300, seed=1))
    z = aosat.model.body_pos[aosat.particle_body_ids, 2]
    # Whole lattice layers from the +z wall down: with cells of 2 r_max (1.02),
    # 300 particles need ceil(300 / per_layer) layers below z = 15 cm.
    cell = 2 * aosat.particle_radii_m.max() * 1.02
    per_layer = int(0.09 / cell) ** 2
    depth = math.ceil(300 / per_layer) * cell
    assert z.max() < 0.15 and z.min() > 0.15 - depth
    # ... so the bed's centroid is near the stowed block's (z = 14 cm) and well
    # above the chamber's centre (z = 5 cm).
    assert abs(z.mean() - 0.14) < depth / 2


def test_same_seed_same_layout_and_other_seed_differs():
    a = mdl.build_model(mdl.LooseRegolith(count=100, seed=3, fill="random"))
    b = mdl.build_model(mdl.LooseRegolith(count=100, seed=3, fill="random"))
    c = mdl.build_model(mdl.LooseRegolith(count=100, seed=4, fill="random"))
    ids = a.particle_body_ids
    np.testing.assert_array_equal(a.model.body_pos[ids], b.model.body_pos[ids])
    np.testing.assert_array_equal(a.particle_radii_m, b.particle_radii_m)
    assert not np.array_equal(a.model.body_pos[ids], c.model.body_pos[ids])


def test_packing_that_cannot_fit_is_a_config_error():
    with pytest.raises(ConfigError, match=r"regolith.count = 100 .* at most \d+"):
        mdl.build_model(mdl.LooseRegolith(count=100, radius_m=0.02))


@pytest.mark.parametrize("field, value", [
    ("count", 0), ("count", -3), ("radius_m", -1e-3), ("radius_spread", 1.0),
    ("grain_density_kg_m3", 0.0), ("friction", -0.1), ("restitution", 1.5),
    ("fill", "bottom"), ("mass_kg", 0.0), ("mass_kg", -0.25),
    ("rolling_friction", -0.01), ("rolling_friction", 1.5), ("torsional_friction", -1.0),
    ("torsional_friction", 2.0), ("wall_friction", -0.5), ("wall_friction", 3.0),
])
def test_bad_particle_parameters_name_the_field(field, value):
    with pytest.raises(ConfigError, match=rf"\.{field} = "):
        mdl.LooseRegolith(**{field: value})


def test_rolling_resistance_makes_six_dimensional_contacts_scaled_by_each_radius():
    smooth = mdl.build_model(mdl.LooseRegolith(count=20, seed=1, rolling_friction=0.0, torsional_friction=0.0,
                                               wall_friction=1.0))  # the bed before calibration
    rough = mdl.build_model(mdl.LooseRegolith(count=20, seed=1, rolling_friction=0.3, torsional_friction=0.1))
    grains = rough.model.body_geomadr[rough.particle_body_ids]
    assert set(smooth.model.geom_condim[smooth.model.body_geomadr[smooth.particle_body_ids]]) == {3}
    assert set(rough.model.geom_condim[grains]) == {6}
    friction = rough.model.geom_friction[grains]
    np.testing.assert_allclose(friction[:, 0], 0.5, rtol=0)
    np.testing.assert_allclose(friction[:, 1], 0.1 * rough.particle_radii_m, rtol=1e-15)
    np.testing.assert_allclose(friction[:, 2], 0.3 * rough.particle_radii_m, rtol=1e-15)
    walls = (rough.model.geom_conaffinity == 2) & (rough.model.geom_contype == 0)
    assert walls.sum() == 6 and not rough.model.geom_friction[walls].any()  # the grain's own governs
    np.testing.assert_array_equal(smooth.model.geom_friction[walls][:, 0], 1.0)


def test_restitution_sets_damping_ratio():
    # Damped oscillator rebound: e = exp(-zeta pi / sqrt(1 - zeta^2)).
    for e in (0.1, 0.3, 0.8):
        zeta = mdl.LooseRegolith(restitution=e).dampratio
        assert math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)) == pytest.approx(e, rel=1e-12)


def test_regolith_mass_of_zero_or_less_is_rejected():
    for mass in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="regolith.mass_kg"):
            mdl.build_model(mdl.StowedRegolith(mass_kg=mass))


def test_payload_mass_is_variable():
    props = mdl.mass_properties(mdl.build_model(mdl.StowedRegolith(mass_kg=0.5)))
    assert props.mass_kg == pytest.approx(3.22, abs=FLOAT_SUM_TOL)


# --------------------------------------------------------------------------
# Inertia envelope
# --------------------------------------------------------------------------


def test_envelope_points_are_corners_edges_and_faces():
    chamber = mdl.chamber_from_spec(mdl.load_spec())
    points = mdl.envelope_points_body_m(chamber)
    assert points.shape == (26, 3)
    on_bound = np.isclose(points, chamber.min_body_m) | np.isclose(points, chamber.max_body_m)
    # corners: 3 coordinates on a bound; edge midpoints: 2; face centres: 1.
    assert sorted(np.bincount(on_bound.sum(axis=1), minlength=4)[1:]) == [6, 8, 12]


def test_envelope_matches_point_mass_closed_form():
    """Lumped regolith against the parallel-axis theorem on the rigid remainder.

    The point mass is a 1 mm sphere: its own inertia, 2/5 m r^2 = 1e-7 kg m^2,
    bounds the difference (3e-6 of Jxx).
    """
    m_reg = 0.25
    rigid = mdl.build_model(mdl.StowedRegolith())
    data = mujoco.MjData(rigid.model)
    mujoco.mj_kinematics(rigid.model, data)
    bodies = [b for b in range(1, rigid.model.nbody) if b not in rigid.regolith_body_ids]
    m_r, c_r, i_r = mdl.system_inertia_world(rigid.model, data, np.array(bodies))

    envelope = mdl.inertia_envelope(m_reg)
    assert len(envelope) == 26
    for point in envelope:
        p = point.regolith_at_body_m
        com = (m_r * c_r + m_reg * p) / (m_r + m_reg)
        inertia = i_r.copy()
        for m, x in ((m_r, c_r), (m_reg, p)):
            d = x - com
            inertia += m * (d @ d * np.eye(3) - np.outer(d, d))
        np.testing.assert_allclose(point.properties.com_body_m, com, atol=1e-12)
        np.testing.assert_allclose(point.properties.inertia_body_kgm2, inertia, atol=2e-7)


def test_principal_axes_and_tilt():
    # Lumped at an x-z edge: the product Jxz tilts the x and z principal axes
    # about y by theta with tan(2 theta) = 2 Jxz / (Jxx - Jzz), the closed form
    # for a 2 x 2 block.
    chamber = mdl.chamber_from_spec(mdl.load_spec())
    p = (chamber.max_body_m[0], 0.0, chamber.max_body_m[2])
    props = mdl.mass_properties(mdl.build_model(mdl.LumpedRegolith(p)))
    j = props.inertia_body_kgm2
    theta = 0.5 * math.atan2(2 * abs(j[0, 2]), j[0, 0] - j[2, 2])
    tilt = props.principal_axis_tilt_rad()
    assert tilt[0] == pytest.approx(theta, rel=1e-9)
    assert tilt[1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(props.principal_moments_kgm2) >= 0)
    np.testing.assert_allclose(props.principal_axes_body.T @ props.principal_axes_body, np.eye(3),
                               atol=1e-12)
