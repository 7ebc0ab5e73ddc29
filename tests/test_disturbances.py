"""Disturbance models, against closed forms and conservation laws.

Box identity used below: for a box centred at the origin, each face has
A_i c_i = (V / 2) n_i, so sum over the faces that meet a direction u of
A_i (n_i . u) c_i = (V / 2) u. Hence drag and absorbed-light forces act
through the geometric centre, and the torque about a centre of mass at
``com`` is exactly -com x F, for every direction u.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aosat_mj.truth.disturbances import (
    SOLAR_PRESSURE_N_M2,
    Facets,
    box_facets,
    drag_force_torque_body,
    gravity_gradient_torque_rigid_nm,
    residual_dipole_torque_body_nm,
    srp_force_torque_body,
)
from aosat_mj.errors import ConfigError
from aosat_mj.reference import gravity_gradient_per_body
from aosat_mj.truth.orbit import MU_EARTH_M3_S2, R_EARTH_EQ_M
from strategies import unit_vectors

R_400_KM_M = R_EARTH_EQ_M + 400e3
RHO_400_KM = 3.725e-12  # [kg/m^3] Vallado Table 8-4 at 400 km
V_ORBIT_M_S = 7670.0  # [m/s] circular speed at 400 km, rounded
BUS = box_facets((0.10, 0.10, 0.34))  # 3U: 0.10 x 0.10 x 0.34 m
A_X_M2 = 0.10 * 0.34  # [m^2] a +-x (or +-y) face
HALF_LENGTH_M = 0.17  # [m] largest moment arm on the bus

offsets_m = st.tuples(*[st.floats(-0.02, 0.02)] * 3).map(np.array)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_cluster(rng, n=40):
    """Bodies of a rigid cluster: masses, centres, own inertias (SPD, world axes)."""
    mass = rng.uniform(0.01, 0.3, n)
    x = rng.uniform(-0.17, 0.17, (n, 3)) * [0.3, 0.3, 1.0] + [0.001, -0.002, 0.003]
    a = rng.normal(size=(n, 3, 3)) * 1e-3
    inertia = a @ a.transpose(0, 2, 1) + 1e-6 * np.eye(3)
    return mass, x, inertia


def composite_inertia(mass, x, inertia, x_cm):
    """Inertia about the system CoM, by the parallel-axis theorem."""
    rho = x - x_cm
    shift = mass[:, None, None] * (np.sum(rho * rho, axis=1)[:, None, None] * np.eye(3)
                                   - rho[:, :, None] * rho[:, None, :])
    return np.sum(inertia + shift, axis=0)


# ---------------------------------------------------------------- gravity gradient


def test_per_body_gravity_gradient_sums_to_the_rigid_torque():
    # sum tau_k + sum rho_k x F_k = 3 mu / R^3 R_hat x J R_hat is an identity
    # (docs/physics.md section 5), so only rounding separates them: ~40 terms of
    # magnitude <= 3 n^2 |J|, each good to a few ulp; 1e-12 of that scale.
    rng = np.random.default_rng(3)
    mass, x, inertia = random_cluster(rng)
    x_cm = mass @ x / mass.sum()
    r = R_400_KM_M * random_rotation(rng)[:, 0]
    force, torque = gravity_gradient_per_body(r, x, x_cm, mass, inertia)
    total = torque.sum(axis=0) + np.cross(x - x_cm, force).sum(axis=0)
    j = composite_inertia(mass, x, inertia, x_cm)
    expected = gravity_gradient_torque_rigid_nm(r, j)
    scale = 3 * MU_EARTH_M3_S2 / R_400_KM_M**3 * np.linalg.norm(j)
    assert np.linalg.norm(expected) > 1e-3 * scale  # a generic, non-degenerate case
    np.testing.assert_allclose(total, expected, rtol=0, atol=1e-12 * scale)


def test_tidal_forces_sum_to_zero_about_the_true_centre_of_mass():
    # sum F_k = -(mu/R^3) (sum m_k rho_k - 3 (R_hat . sum m_k rho_k) R_hat) = 0
    # when x_cm is the mass-weighted mean; rounding of x_cm (~1e-17 m) leaves
    # ~1e-16 of the sum of |F_k|, hence 1e-12.
    rng = np.random.default_rng(4)
    mass, x, inertia = random_cluster(rng)
    x_cm = mass @ x / mass.sum()
    r = R_400_KM_M * random_rotation(rng)[:, 2]
    force, _ = gravity_gradient_per_body(r, x, x_cm, mass, inertia)
    assert np.linalg.norm(force.sum(axis=0)) <= 1e-12 * np.linalg.norm(force, axis=1).sum()
    # With x_cm off by delta, the sum is linear in delta (first order, exact here):
    # sum F = (mu M / R^3) (delta - 3 (R_hat . delta) R_hat).
    delta = np.array([1e-3, -2e-3, 0.5e-3])
    force_off, _ = gravity_gradient_per_body(r, x, x_cm + delta, mass, inertia)
    r_hat = r / np.linalg.norm(r)
    expected = MU_EARTH_M3_S2 * mass.sum() / R_400_KM_M**3 * (delta - 3 * (r_hat @ delta) * r_hat)
    np.testing.assert_allclose(force_off.sum(axis=0), expected, rtol=1e-9,
                               atol=1e-12 * np.linalg.norm(force, axis=1).sum())


def test_gravity_gradient_vanishes_along_a_principal_axis():
    # R along an eigenvector of J: J R_hat is parallel to R_hat. The eigenvectors
    # from eigh are good to ~1e-15 for well-separated moments, so 1e-12 of the
    # scale 3 n^2 |J|.
    rng = np.random.default_rng(5)
    mass, x, inertia = random_cluster(rng)
    x_cm = mass @ x / mass.sum()
    j = composite_inertia(mass, x, inertia, x_cm)
    scale = 3 * MU_EARTH_M3_S2 / R_400_KM_M**3 * np.linalg.norm(j)
    _, axes = np.linalg.eigh(j)
    for k in range(3):
        r = -R_400_KM_M * axes[:, k]
        assert np.linalg.norm(gravity_gradient_torque_rigid_nm(r, j)) < 1e-12 * scale
        force, torque = gravity_gradient_per_body(r, x, x_cm, mass, inertia)
        total = torque.sum(axis=0) + np.cross(x - x_cm, force).sum(axis=0)
        assert np.linalg.norm(total) < 1e-12 * scale


def test_gravity_gradient_closed_form_in_a_principal_plane():
    # J = diag(Jx, Jy, Jz), R_hat = (cos t, 0, sin t): R_hat x J R_hat =
    # (0, (Jx - Jz) sin t cos t, 0). With 3U-like moments the torque is
    # ~5e-8 N m at 45 deg. Rounding only: 1e-13 relative.
    jx, jy, jz = 0.030, 0.031, 0.005
    theta = np.deg2rad(35.0)
    r_hat = np.array([np.cos(theta), 0.0, np.sin(theta)])
    n2 = MU_EARTH_M3_S2 / R_400_KM_M**3
    expected = [0.0, 3 * n2 * (jx - jz) * np.sin(theta) * np.cos(theta), 0.0]
    j = np.diag([jx, jy, jz])
    rigid = gravity_gradient_torque_rigid_nm(R_400_KM_M * r_hat, j)
    np.testing.assert_allclose(rigid, expected, rtol=1e-13, atol=1e-22)
    # One body at the system CoM: no tidal force, and the same torque.
    force, torque = gravity_gradient_per_body(R_400_KM_M * r_hat, np.zeros((1, 3)), np.zeros(3),
                                              np.array([3.0]), j[None])
    assert np.array_equal(force, np.zeros((1, 3)))
    np.testing.assert_allclose(torque[0], expected, rtol=1e-13, atol=1e-22)
    assert 1e-8 < np.linalg.norm(expected) < 1e-7


def test_gravity_gradient_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="shapes"):
        gravity_gradient_per_body(np.array([R_400_KM_M, 0, 0]), np.zeros((2, 3)), np.zeros(3),
                                  np.ones(3), np.zeros((2, 3, 3)))


# ---------------------------------------------------------------- facets


def test_box_facets_of_the_3u_bus():
    # Total area 2 (0.1 x 0.1 + 2 x 0.1 x 0.34) = 0.156 m^2; A_i c_i = (V/2) n_i.
    assert BUS.count == 6
    assert BUS.areas_m2.sum() == pytest.approx(0.156, rel=1e-15)
    volume = 0.10 * 0.10 * 0.34
    np.testing.assert_allclose(BUS.areas_m2[:, None] * BUS.centroids_body_m,
                               0.5 * volume * BUS.normals_body, rtol=0, atol=1e-18)
    assert np.all(np.sum(BUS.normals_body * BUS.centroids_body_m, axis=1) > 0)  # outward
    assert np.array_equal(BUS.centroid_cross_normal_body_m, np.zeros((6, 3)))
    with pytest.raises(ValueError):
        BUS.areas_m2[0] = 1.0  # read-only


def test_bad_facets_are_config_errors():
    with pytest.raises(ConfigError, match="areas_m2"):
        Facets([[1.0, 0, 0]], [-1.0], [[0.05, 0, 0]])
    with pytest.raises(ConfigError, match="normals_body"):
        Facets([[2.0, 0, 0]], [1.0], [[0.05, 0, 0]])
    with pytest.raises(ConfigError, match="shapes"):
        Facets([[1.0, 0, 0]], [1.0, 2.0], [[0.05, 0, 0]])
    with pytest.raises(ConfigError, match="size_m"):
        box_facets((0.1, 0.0, 0.34))


# ---------------------------------------------------------------- drag

AXES_AND_DIAGONALS = [np.array(v, float) for v in
                      [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1),
                       (1, 1, 0), (1, 0, -1), (0, -1, 1), (1, 1, 1), (-1, 1, -1), (1, -1, -1)]]


@pytest.mark.parametrize("direction", AXES_AND_DIAGONALS, ids=str)
def test_drag_torque_is_zero_on_a_centred_box_along_axes_and_diagonals(direction):
    # Symmetric case: the centre of pressure is the geometric centre. Rounding:
    # |F| x 0.17 m x 1e-13.
    v = V_ORBIT_M_S * direction / np.linalg.norm(direction)
    force, torque = drag_force_torque_body(v, RHO_400_KM, BUS, np.zeros(3))
    assert np.linalg.norm(torque) <= 1e-13 * np.linalg.norm(force) * HALF_LENGTH_M


@settings(max_examples=100, deadline=None)
@given(direction=unit_vectors, com=offsets_m)
def test_drag_torque_is_minus_com_cross_force_for_any_direction(direction, com):
    # Box identity (module docstring); force = -q (projected area) v_hat, with the
    # projected area of a box sum_i A_i |v_hat_i| over one face per axis.
    force, torque = drag_force_torque_body(V_ORBIT_M_S * direction, RHO_400_KM, BUS, com)
    q = 0.5 * 2.2 * RHO_400_KM * V_ORBIT_M_S**2
    projected_m2 = np.abs(direction) @ [0.10 * 0.34, 0.10 * 0.34, 0.10 * 0.10]
    np.testing.assert_allclose(force, -q * projected_m2 * direction, rtol=1e-13, atol=1e-20)
    np.testing.assert_allclose(torque, -np.cross(com, force), rtol=0,
                               atol=1e-13 * np.linalg.norm(force) * HALF_LENGTH_M)


def test_drag_at_400_km_ram_along_x_with_the_stowed_centre_of_mass():
    # By hand: q = 1/2 Cd rho v^2 = 0.5 x 2.2 x 3.725e-12 x 7670^2 = 2.4105e-4 Pa;
    # only the +x face (A = 0.034 m^2, centroid (0.05, 0, 0)) meets the flow, so
    # F = (-q A, 0, 0) = (-8.196e-6, 0, 0) N, opposing the motion.
    # CoM at (0, 0, -0.008) m (regolith stowed, docs/physics.md section 1): arm
    # c - com = (0.05, 0, 0.008) m and tau = arm x F = (0, 0.008 F_x, 0) =
    # (0, -6.557e-8, 0) N m: the drag, acting 8 mm above the CoM, turns the
    # +z end backwards (toward -x), a rotation about -y.
    q = 0.5 * 2.2 * RHO_400_KM * V_ORBIT_M_S**2
    fx = -q * A_X_M2
    force, torque = drag_force_torque_body(np.array([V_ORBIT_M_S, 0.0, 0.0]), RHO_400_KM, BUS,
                                           np.array([0.0, 0.0, -0.008]))
    # Rounding only: 1e-13 relative.
    np.testing.assert_allclose(force, [fx, 0.0, 0.0], rtol=1e-13, atol=0)
    np.testing.assert_allclose(torque, [0.0, 0.008 * fx, 0.0], rtol=1e-13, atol=0)
    assert fx == pytest.approx(-8.196e-6, rel=1e-3)  # the hand value, 4 digits
    assert torque[1] == pytest.approx(-6.557e-8, rel=1e-3)
    # Magnitudes docs/physics.md expects: ~1e-5 N and ~1e-7 N m.
    assert 1e-6 < abs(fx) < 1e-4 and 1e-8 < abs(torque[1]) < 1e-6


def test_no_air_no_drag():
    for v, rho in ((np.zeros(3), RHO_400_KM), (np.array([V_ORBIT_M_S, 0, 0]), 0.0)):
        force, torque = drag_force_torque_body(v, rho, BUS, np.array([0.0, 0.0, -0.008]))
        assert np.array_equal(force, np.zeros(3)) and np.array_equal(torque, np.zeros(3))
    with pytest.raises(ConfigError, match="drag_cd"):
        drag_force_torque_body(np.array([1.0, 0, 0]), RHO_400_KM, BUS, np.zeros(3), cd=-1.0)


# ---------------------------------------------------------------- solar radiation pressure

ONE_FACE = Facets([[0.0, 0.0, 1.0]], [0.01], [[0.0, 0.0, 0.0]])  # 10 x 10 cm plate facing +z


def test_srp_is_zero_in_eclipse():
    force, torque = srp_force_torque_body(np.array([1.0, 0.3, 0.0]), BUS,
                                          np.array([0.0, 0.0, -0.008]), in_eclipse=True)
    assert np.array_equal(force, np.zeros(3)) and np.array_equal(torque, np.zeros(3))


def test_srp_absorbing_face_facing_the_sun_takes_p_a():
    # c_s = c_d = 0, Sun along the normal: F = -P A s_hat, |F| = P A = 4.54e-8 N.
    s_hat = np.array([0.0, 0.0, 1.0])
    force, _ = srp_force_torque_body(s_hat, ONE_FACE, np.zeros(3), specular=0.0, diffuse=0.0)
    np.testing.assert_allclose(force, -SOLAR_PRESSURE_N_M2 * 0.01 * s_hat, rtol=1e-15, atol=0)
    assert SOLAR_PRESSURE_N_M2 == pytest.approx(4.54e-6, rel=1e-3)
    # Tilted by 40 deg: the face intercepts A cos, the push stays along -s_hat.
    t = np.deg2rad(40.0)
    s_hat = np.array([np.sin(t), 0.0, np.cos(t)])
    force, _ = srp_force_torque_body(s_hat, ONE_FACE, np.zeros(3), specular=0.0, diffuse=0.0)
    np.testing.assert_allclose(force, -SOLAR_PRESSURE_N_M2 * 0.01 * np.cos(t) * s_hat,
                               rtol=1e-14, atol=1e-24)
    # Sun behind the face: nothing.
    force, _ = srp_force_torque_body(-s_hat, ONE_FACE, np.zeros(3), specular=0.0, diffuse=0.0)
    assert np.array_equal(force, np.zeros(3))


def test_srp_specular_and_diffuse_faces():
    # Purely specular (c_s = 1): F = -2 P A cos^2 n, along the normal whatever the Sun.
    # Purely diffuse (c_d = 1): F = -P A cos (s_hat + 2/3 n). Rounding: 1e-14.
    t = np.deg2rad(30.0)
    s_hat = np.array([0.0, np.sin(t), np.cos(t)])
    n = np.array([0.0, 0.0, 1.0])
    p_a = SOLAR_PRESSURE_N_M2 * 0.01
    force, _ = srp_force_torque_body(s_hat, ONE_FACE, np.zeros(3), specular=1.0, diffuse=0.0)
    np.testing.assert_allclose(force, -2 * p_a * np.cos(t) ** 2 * n, rtol=1e-14, atol=1e-24)
    force, _ = srp_force_torque_body(s_hat, ONE_FACE, np.zeros(3), specular=0.0, diffuse=1.0)
    np.testing.assert_allclose(force, -p_a * np.cos(t) * (s_hat + 2 / 3 * n),
                               rtol=1e-14, atol=1e-24)


@pytest.mark.parametrize("direction", AXES_AND_DIAGONALS, ids=str)
def test_srp_torque_is_zero_on_a_centred_box(direction):
    # Box identity for the -s_hat part; the -n_i part acts along c_i, through
    # the centre. Rounding: |F| x 0.17 m x 1e-13.
    s_hat = direction / np.linalg.norm(direction)
    force, torque = srp_force_torque_body(s_hat, BUS, np.zeros(3))
    assert np.linalg.norm(force) > 0
    assert np.linalg.norm(torque) <= 1e-13 * np.linalg.norm(force) * HALF_LENGTH_M


@settings(max_examples=100, deadline=None)
@given(direction=unit_vectors, com=offsets_m,
       c_s=st.floats(0.0, 0.5), c_d=st.floats(0.0, 0.5))
def test_srp_torque_is_minus_com_cross_force_for_any_sun(direction, com, c_s, c_d):
    # Same coefficients on every face: every part acts through the centre.
    force, torque = srp_force_torque_body(direction, BUS, com, specular=c_s, diffuse=c_d)
    np.testing.assert_allclose(torque, -np.cross(com, force), rtol=0,
                               atol=1e-13 * np.linalg.norm(force) * HALF_LENGTH_M)


def test_srp_on_the_bus_along_x_by_hand():
    # Only +x lit, cos = 1: F_x = -P A (1 - c_s + 2 c_s + 2 c_d / 3), with the
    # defaults 0.08 / 0.02: -P A x 1.09333 = -1.688e-7 N.
    force, torque = srp_force_torque_body(np.array([1.0, 0.0, 0.0]), BUS, np.zeros(3))
    expected = -SOLAR_PRESSURE_N_M2 * A_X_M2 * (1 + 0.08 + 2 * 0.02 / 3)
    np.testing.assert_allclose(force, [expected, 0.0, 0.0], rtol=1e-14, atol=0)
    assert np.array_equal(torque, np.zeros(3))


def test_srp_per_face_coefficients_and_bad_ones():
    # Per-face coefficients: make only the lit +x face specular.
    c_s = np.zeros(6)
    c_s[0] = 1.0
    force, _ = srp_force_torque_body(np.array([1.0, 0.0, 0.0]), BUS, np.zeros(3),
                                     specular=c_s, diffuse=0.0)
    np.testing.assert_allclose(force, [-2 * SOLAR_PRESSURE_N_M2 * A_X_M2, 0, 0], rtol=1e-14)
    for c_s, c_d in ((0.7, 0.5), (-0.1, 0.0), (np.zeros(5), 0.0)):
        with pytest.raises(ConfigError, match="specular, diffuse"):
            srp_force_torque_body(np.array([1.0, 0, 0]), BUS, np.zeros(3),
                                  specular=c_s, diffuse=c_d)


# ---------------------------------------------------------------- residual dipole


def test_residual_dipole_torque():
    # 0.01 A m^2 along y in 30 uT along z: y x z = x, 3e-7 N m.
    torque = residual_dipole_torque_body_nm(np.array([0.0, 0.01, 0.0]), np.array([0, 0, 3e-5]))
    np.testing.assert_allclose(torque, [3e-7, 0.0, 0.0], rtol=1e-15, atol=0)
    assert math.isclose(float(torque @ [0, 0, 3e-5]), 0.0, abs_tol=1e-30)
