"""The flight software's own ephemeris against the truth models, closed forms and conservation."""

import math

import numpy as np
import pytest

from aosat_mj.truth import environment
from aosat_mj.truth.orbit import OrbitElements, TwoBodyOrbit, omega_orbit_eci_rad_s, rot_orbit_to_eci
from aosat_mj.rotations import matrix_to_quat_wxyz
from controllers import ephemeris
from controllers.ephemeris import (
    MU_EARTH_M3_S2, SUN_ACCURACY_DEG, KeplerOrbit, OnboardEphemeris, sun_direction_eci,
)

EPOCH_JD = environment.julian_date(2027, 1, 1, 12)
DAY_S = 86400.0
# The IGRF-14 2025.0 dipole as a degree-1 table [nT] (g[n, m], h[n, m]).
G1_NT = np.array([[0.0, 0.0], [-29350.0, -1410.3]])
H1_NT = np.array([[0.0, 0.0], [0.0, 4545.5]])
CIRCULAR = OrbitElements.circular(400e3, math.radians(51.6), raan_rad=0.7, arg_latitude_rad=0.3)
ORBITS = {  # perigee above the surface for each
    "circular": CIRCULAR,
    "e=0.01": OrbitElements(6800e3, 0.01, math.radians(51.6), 0.7, 1.9, 0.3),
    "e=0.1": OrbitElements(7500e3, 0.1, math.radians(97.4), 4.0, 1.9, 2.5),
}


def truth_state0(elements):
    r, v = TwoBodyOrbit(elements).state_eci(0.0)
    return r, v


def onboard(elements, dr=np.zeros(3), dv=np.zeros(3), period_s=0.1, chunk=4096):
    r0, v0 = truth_state0(elements)
    return OnboardEphemeris(EPOCH_JD, r0 + dr, v0 + dv, G1_NT, H1_NT, period_s, chunk)


def angle_deg(a, b):
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


@pytest.mark.parametrize("name", ORBITS)
def test_zero_upload_error_flies_the_truth_orbit_for_a_day(name):
    # Same orbit from its state vector: only rounding differs. n t reaches ~100 rad, whose
    # last bit (1e-14 rad) is 1e-7 m on a 7000 km orbit; a from vis-viva carries 1e-16
    # relative. 1e-5 m and 1e-8 m/s leave a hundredfold margin; a wrong formula is off by km.
    truth = TwoBodyOrbit(ORBITS[name])
    eph = onboard(ORBITS[name])
    t = np.linspace(0.0, DAY_S, 5001)
    r, v = eph.orbit.state_eci(t)
    r_true, v_true = truth.state_eci(t)
    assert np.abs(r - r_true).max() < 1e-5
    assert np.abs(v - v_true).max() < 1e-8
    assert eph.orbit.eccentricity == pytest.approx(ORBITS[name].eccentricity, abs=1e-12)
    assert eph.orbit.semi_major_axis_m == pytest.approx(ORBITS[name].semi_major_axis_m, rel=1e-13)


def test_kepler_conserves_energy_and_angular_momentum_and_closes_after_a_period():
    # Two-body motion keeps v^2/2 - mu/r and r x v exactly; the f and g functions do so to
    # rounding (1e-13 relative: a few operations on 1e-16 numbers, times |r|/a <= 1.1).
    r0, v0 = truth_state0(ORBITS["e=0.1"])
    orbit = KeplerOrbit(r0, v0)
    t = np.random.default_rng(3).uniform(-10 * DAY_S, 10 * DAY_S, 2000)
    r, v = orbit.state_eci(t)
    energy = 0.5 * np.sum(v * v, axis=1) - MU_EARTH_M3_S2 / np.linalg.norm(r, axis=1)
    h0 = np.cross(r0, v0)
    assert np.abs(energy / orbit.specific_energy_j_kg - 1.0).max() < 1e-13
    assert np.abs(np.cross(r, v) - h0).max() / np.linalg.norm(h0) < 1e-13
    # After whole periods the state repeats: 1e-6 m is the rounding of n k P (k <= 15 turns).
    k = np.arange(1.0, 16.0)
    r_k, v_k = orbit.state_eci(k * orbit.period_s)
    assert np.abs(r_k - r0).max() < 1e-6
    assert np.abs(v_k - v0).max() < 1e-9


def test_along_track_velocity_error_drifts_as_clohessy_wiltshire():
    # An along-track dv on a circular orbit: da = 2 dv / n, and in the truth's orbit frame
    # radial x = (2 dv / n)(1 - cos nt), along-track y = (4 dv / n) sin nt - 3 dv t
    # (Clohessy-Wiltshire), which at whole orbits is -3 pi da per orbit. Neglected: terms
    # of order dv/v (1.3e-5) and y/a (4e-3) times the first-order ones; and the curvature of
    # the along-track arc, y^2 / (2 a) in the radial direction.
    dv = 0.1  # [m/s]
    r0, v0 = truth_state0(CIRCULAR)
    eph = onboard(CIRCULAR, dv=dv * v0 / np.linalg.norm(v0))
    truth = TwoBodyOrbit(CIRCULAR)
    n, a = truth.mean_motion_rad_s, CIRCULAR.semi_major_axis_m
    da = eph.orbit.semi_major_axis_m - a
    assert da == pytest.approx(2.0 * dv / n, rel=3.0 * dv / np.linalg.norm(v0))
    t = np.linspace(0.0, DAY_S, 2001)
    r_true, v_true = truth.state_eci(t)
    diff = eph.orbit.state_eci(t)[0] - r_true
    rot = rot_orbit_to_eci(r_true, v_true)
    along, radial = np.sum(diff * rot[:, :, 0], axis=1), -np.sum(diff * rot[:, :, 2], axis=1)
    y_cw = 4.0 * dv / n * np.sin(n * t) - 3.0 * dv * t
    x_cw = 2.0 * dv / n * (1.0 - np.cos(n * t))
    y_max = np.abs(y_cw).max()
    assert np.abs(along - y_cw).max() < 5e-3 * y_max
    assert np.abs(radial - x_cw).max() < y_max**2 / a + 5e-3 * np.abs(x_cw).max()
    whole = np.arange(1, 16) * truth.period_s
    r_w, v_w = truth.state_eci(whole)
    along_w = (np.sum((eph.orbit.state_eci(whole)[0] - r_w) * v_w, axis=1)
               / np.linalg.norm(v_w, axis=1))
    np.testing.assert_allclose(along_w, -3.0 * np.pi * da * np.arange(1, 16), rtol=5e-3)


def test_upload_error_spreads_along_track_as_the_semi_major_axis_error_predicts():
    # 1 km and 1 m/s per axis (1 sigma): only the radial position and the along-track
    # velocity errors change a (da = 2 dr + 2 dv_t / n on a circular orbit), and the
    # along-track error after time t is -(3/2) n t da plus terms of order 1 km. Over 400
    # draws the sample's standard deviation is within 3.5 % (1 sigma) of the true one: 15 %.
    rng = np.random.default_rng(12)
    r0, v0 = truth_state0(CIRCULAR)
    truth = TwoBodyOrbit(CIRCULAR)
    n = truth.mean_motion_rad_s
    r_true, v_true = truth.state_eci(np.array([DAY_S]))
    along_hat = v_true[0] / np.linalg.norm(v_true[0])
    along = [float((KeplerOrbit(r0 + rng.normal(0.0, 1e3, 3), v0 + rng.normal(0.0, 1.0, 3))
                    .state_eci(np.array([DAY_S]))[0][0] - r_true[0]) @ along_hat)
             for _ in range(400)]
    sigma_da = math.hypot(2.0 * 1e3, 2.0 * 1.0 / n)
    assert np.std(along) == pytest.approx(1.5 * n * DAY_S * sigma_da, rel=0.15)


@pytest.mark.parametrize("name", ORBITS)
def test_orbit_frame_and_rate_are_the_truths(name):
    # The frame and its rate are one implementation (controllers.astrodynamics, checked against
    # closed forms in test_orbit.py). Through the onboard ephemeris with no upload error its
    # Kepler orbit agrees to 1e-5 m in 7e6 m, so the frame to 1e-12 and the rate to 1e-12 relative.
    truth = TwoBodyOrbit(ORBITS[name])
    t = np.linspace(0.0, DAY_S, 1001)
    r, v = truth.state_eci(t)
    rows = onboard(ORBITS[name]).at_times(t)
    rot_true = rot_orbit_to_eci(r, v)
    np.testing.assert_allclose(rows["rot_oi"], rot_true, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows["q_oi_wxyz"], matrix_to_quat_wxyz(rot_true), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows["omega_oi_eci_rad_s"], omega_orbit_eci_rad_s(r, v),
                               rtol=1e-12, atol=1e-20)


def test_quaternion_of_any_rotation_is_scipys():
    # Shepperd's method against scipy's, scalar-positive, on random rotations and on the
    # turns by pi about each axis (where 1 + trace = 0): rounding, 1e-15.
    from scipy.spatial.transform import Rotation

    rots = np.concatenate([Rotation.random(2000, random_state=4).as_matrix(),
                           np.diag([1.0, -1.0, -1.0])[None], np.diag([-1.0, 1.0, -1.0])[None],
                           np.diag([-1.0, -1.0, 1.0])[None], np.eye(3)[None]])
    q = ephemeris.matrix_to_quat_wxyz(rots)
    q_ref = Rotation.from_matrix(rots).as_quat(scalar_first=True)
    same_sign = np.where(np.sum(q * q_ref, axis=1) < 0.0, -1.0, 1.0)[:, None]  # w = 0: either sign
    np.testing.assert_allclose(q, same_sign * q_ref, rtol=0, atol=1e-15)
    assert np.all(q[:, 0] >= 0.0)


def test_one_matrix_on_floats_is_the_rows_form_bit_for_bit():
    # quat_from_matrix runs Shepperd's terms and cases on one matrix of Python floats: the
    # same operations in the same order as the rows' form, so the same bits, ties included
    # (the turns by pi, where two of the four 4 q_i^2 are equal).
    from scipy.spatial.transform import Rotation

    from controllers.astrodynamics import quat_from_matrix

    rots = np.concatenate([Rotation.random(5000, random_state=5).as_matrix(),
                           np.diag([1.0, -1.0, -1.0])[None], np.diag([-1.0, 1.0, -1.0])[None],
                           np.diag([-1.0, -1.0, 1.0])[None], np.eye(3)[None],
                           Rotation.from_rotvec([[0.0, 0.0, math.pi / 2]]).as_matrix()])
    rows = ephemeris.matrix_to_quat_wxyz(rots)
    one = np.array([quat_from_matrix(r) for r in rots])
    assert np.array_equal(one, rows)
    assert quat_from_matrix(rots[7].tolist()) == tuple(rows[7])  # nested lists as well


def test_sun_is_within_its_stated_accuracy_of_the_truth_2025_to_2030():
    # Both are low-precision formulas of the Almanac (rounded to 0.001 deg in the onboard
    # form); the onboard one is stated to 0.01 deg.
    jd = np.linspace(environment.julian_date(2025, 1, 1), environment.julian_date(2030, 1, 1),
                     20001)
    s = sun_direction_eci(jd)
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, rtol=0, atol=1e-15)
    assert angle_deg(s, environment.sun_direction_eci(jd)).max() < SUN_ACCURACY_DEG


def test_eclipse_prediction_is_the_truths_cylinder():
    # One cylinder (controllers.astrodynamics; closed form in test_environment.py). Along a
    # day, with the onboard Sun (within 0.001 deg of the truth's, which moves a shadow boundary
    # by well under a second), sampled each second, the prediction and the truth may differ at
    # most once per shadow entry or exit.
    truth = TwoBodyOrbit(CIRCULAR)
    t = np.arange(0.0, DAY_S, 1.0)
    r, _ = truth.state_eci(t)
    s_true = environment.sun_direction_eci(EPOCH_JD + t / DAY_S)
    truth_shadow = environment.in_eclipse_cylindrical(r, s_true)
    predicted = onboard(CIRCULAR).at_times(t)["eclipse"]
    crossings = np.count_nonzero(np.diff(truth_shadow.astype(int)))
    assert 20 <= crossings and np.count_nonzero(predicted != truth_shadow) <= crossings


def test_degree_one_field_is_the_truths_tilted_dipole():
    # The degree-1 IGRF synthesis is the tilted dipole B0 (a/r)^3 [3 (m.r) r - m]; the two
    # are different formulas, so they agree to rounding (1e-13 of |B|), not bit for bit.
    eph = onboard(ORBITS["e=0.1"])
    t = np.linspace(0.0, DAY_S, 2001)
    rows = eph.at_times(t)
    theta = eph.gmst0_rad + environment.OMEGA_EARTH_RAD_S * t
    b_true = environment.magnetic_field_eci_t(rows["r_eci_m"], theta, 2025.0)
    err = np.linalg.norm(rows["b_eci_t"] - b_true, axis=1) / np.linalg.norm(b_true, axis=1)
    assert err.max() < 1e-13


def test_chunked_rows_are_at_times_on_the_grid_off_it_and_backwards():
    # The same functions on the same times: equal to rounding (vectorised kernels may round
    # the last bit differently for arrays of other lengths), 1e-12 relative.
    period = 0.1
    eph = onboard(ORBITS["e=0.01"], period_s=period, chunk=64)

    def check(t):
        i = eph.row(t)
        assert abs(eph.rows["t_s"][i] - t) <= ephemeris.TIME_TOLERANCE_S
        direct = eph.at_times(np.array([t]))
        for key, value in direct.items():
            np.testing.assert_allclose(eph.rows[key][i], value[0], rtol=1e-12, atol=1e-20,
                                       err_msg=f"{key} at t = {t}")

    for k in range(0, 200, 7):  # across three chunk boundaries
        check(k * period)
    rows = eph.rows
    assert eph.row(199 * period) == 199 - 192 and eph.rows is rows  # no recomputation in a chunk
    assert eph.row(192 * period + 1e-9) == 0  # within the time tolerance of the grid
    for t in (0.05, 0.05 + 3 * period, 12.34, 1.0, 0.0, -7.3, 5 * DAY_S):  # off grid, backwards
        check(t)


@pytest.mark.parametrize("field, kwargs, expected", [
    ("r0_eci_m", {"r0": [np.nan, 0.0, 7e6]}, "finite ECI position"),
    ("r0_eci_m", {"r0": [6000e3, 0.0, 0.0]}, "above the Earth's surface"),
    ("v0_eci_m_s", {"v0": [0.0, 11.0e3, 0.0]}, "bound (elliptic) orbit"),
    ("v0_eci_m_s", {"v0": [7.0e3, 0.0, 0.0]}, "not along r0"),
    ("v0_eci_m_s", {"v0": [0.0, np.inf, 0.0]}, "finite ECI velocity"),
    ("control_period_s", {"period": 0.0}, "> 0 s"),
    ("control_period_s", {"period": -0.1}, "> 0 s"),
    ("epoch_jd", {"epoch": float("nan")}, "Julian date"),
    ("g_nt", {"g": [[0.0]]}, "degree n >= 1"),
    ("h_nt", {"h": np.zeros((3, 3))}, "the shape of g_nt"),
    ("chunk", {"chunk": 0}, "integer >= 1"),
])
def test_bad_input_is_a_one_line_error_naming_it(field, kwargs, expected):
    args = {"epoch": EPOCH_JD, "r0": [7e6, 0.0, 0.0], "v0": [0.0, 7.5e3, 0.0], "g": G1_NT,
            "h": H1_NT, "period": 0.1, "chunk": 4096} | kwargs
    with pytest.raises(ValueError) as info:
        OnboardEphemeris(args["epoch"], args["r0"], args["v0"], args["g"], args["h"],
                         args["period"], args["chunk"])
    message = str(info.value)
    assert message.startswith(f"ephemeris.{field} = ") and "is not allowed: expected" in message
    assert expected in message and "\n" not in message


def test_bad_time_is_a_one_line_error():
    eph = onboard(CIRCULAR)
    with pytest.raises(ValueError, match=r"^ephemeris\.t_s = nan is not allowed"):
        eph.row(float("nan"))
    with pytest.raises(ValueError, match=r"^ephemeris\.t_s = .* is not allowed: expected a finite"):
        eph.at_times(np.array([0.0, np.inf]))


# Vallado, Crawford, Hujsak and Kelso, "Revisiting Spacetrack Report #3" (AIAA 2006-6753),
# verification set: satellite 00005 and its published TEME states at 0 and 360 min.
TLE_00005 = ("1 00005U 58002B   00179.78495062  .00000023  00000-0  28098-4 0  4753",
             "2 00005  34.2682 348.7242 1859667 331.7664  19.3264 10.82419157413667")
TLE_00005_EPOCH_JD = 2451723.28495062  # 2000 day 179.78495062 (UTC)
VALLADO_00005_KM = {0.0: ((7022.46529266, -1400.08296755, 0.03995155),
                          (1.893841015, 6.405893759, 4.534807250)),
                    360.0: ((-7154.03120202, -3783.17682504, -3536.19412294),
                            (4.741887409, -4.151817765, -2.093935425))}


def test_tle_orbit_reproduces_vallados_sgp4_verification_states():
    # The epoch as one double is good to 40 us (0.3 m at 7.6 km/s): 1 m and 1 mm/s.
    pytest.importorskip("sgp4")
    eph = OnboardEphemeris.from_tle(TLE_00005_EPOCH_JD, *TLE_00005, G1_NT, H1_NT, 60.0, chunk=16)
    for minutes, (r_km, v_km_s) in VALLADO_00005_KM.items():
        i = eph.row(60.0 * minutes)
        np.testing.assert_allclose(eph.rows["r_eci_m"][i], 1e3 * np.array(r_km), rtol=0, atol=1.0)
        np.testing.assert_allclose(eph.rows["v_eci_m_s"][i], 1e3 * np.array(v_km_s), rtol=0,
                                   atol=1e-3)
    # The onboard clock need not start at the set's epoch: one hour later is 60 min on.
    later = OnboardEphemeris.from_tle(TLE_00005_EPOCH_JD + 1.0 / 24.0, *TLE_00005, G1_NT, H1_NT,
                                      60.0)
    np.testing.assert_allclose(later.at_times(np.array([0.0]))["r_eci_m"],
                               eph.at_times(np.array([3600.0]))["r_eci_m"], rtol=0, atol=1.0)


def test_bad_tle_is_a_one_line_error():
    pytest.importorskip("sgp4")
    with pytest.raises(ValueError, match=r"^ephemeris\.tle = .* is not allowed: expected a two"):
        OnboardEphemeris.from_tle(EPOCH_JD, "1 garbage", "2 garbage", G1_NT, H1_NT, 0.1)
