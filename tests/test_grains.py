"""The bed's grains against closed forms: a lone grain on a slope, and a grain sliding on a
wall of the spinning chamber in the rotating frame (aosat_mj.apps.grain_lab).

Every case flies the project's grain contact (the bed's friction, rolling and
torsional resistance, solref) with the project's contact options (implicitfast,
CG, elliptic cone, 10 ms), under the bed's centrifugal gravity at 1 rpm.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from aosat_mj.physics.bed import LooseRegolith
from aosat_mj.config import ContactsSection
from aosat_mj.apps.grain_lab import SpinningChamber, bed_gravity_m_s2, incline, incline_motion
from aosat_mj.apps.repose import chamber_surface, surface_bins, tilt_test

G = bed_gravity_m_s2()  # [m/s^2] about 1.7e-3 at 1 rpm


def grain(friction=0.5, rolling=0.0):
    return LooseRegolith(count=100, friction=friction, rolling_friction=rolling, torsional_friction=rolling,
                         wall_friction=0.0)  # the grain's own coefficients govern the plane


def free_roll(theta):
    """A sphere rolling without slipping and without resistance: (5/7) g sin theta."""
    return 5.0 / 7.0 * G * math.sin(theta)


def elliptic_cone_acceleration(theta, mu, mu_r):
    """Down-slope acceleration [m/s^2] of a sphere (J = 2/5 m r^2) whose sliding and rolling
    friction share MuJoCo's elliptic cone |(F / mu, M / (mu_r r))| <= N.

    At rest while tan theta <= (mu^-2 + mu_r^-2)^-1/2: the friction F = m g sin theta
    and the torque M = F r that hold it lie in the cone. Beyond, the contact slips at
    u = v - omega r and rolls at omega; maximal dissipation in the cone sets
    (F / mu, M / (mu_r r)) proportional to -(mu u, mu_r r omega), and a slip ratio
    k = u / (omega r) that stays constant makes both constant:
    F = N mu^2 k / D, M / r = N mu_r^2 / D, D = sqrt(mu^2 k^2 + mu_r^2),
    a = g sin theta - F / m, r alpha = (F - M / r) / (2/5 m), with a = (1 + k) r alpha.
    """
    s, c = math.sin(theta), math.cos(theta)
    if math.tan(theta) <= (mu**-2 + mu_r**-2) ** -0.5:
        return 0.0

    def accelerations(k):  # per unit g: (a, r alpha)
        d = math.hypot(mu * k, mu_r)
        f, m = c * mu * mu * k / d, c * mu_r * mu_r / d
        return s - f, (f - m) / 0.4

    k = brentq(lambda k: accelerations(k)[0] - (1.0 + k) * accelerations(k)[1], 1e-12, 1e9)
    return G * accelerations(k)[0]


# ---------------------------------------------------------------- a sphere that rolls freely (condim 3)


@pytest.mark.parametrize("slope_deg", [5.0, 20.0, 40.0])
def test_a_smooth_sphere_rolls_down_any_slope_at_five_sevenths_g_sin_theta(slope_deg):
    # The bed before rolling resistance: no slope holds it. Tolerance 1e-3: the fit over 20 s
    # and the soft contact's sinking (1e-4 of a radius) move it by below 1e-4 (measured).
    motion = incline_motion(*incline(grain(), slope_deg, G))
    assert motion.acceleration_m_s2 == pytest.approx(free_roll(math.radians(slope_deg)), rel=1e-3)
    assert abs(motion.slip_speed_m_s) < 1e-5  # rolling, not sliding (speeds reach 1e-2 m/s)


@pytest.mark.parametrize("slope_deg, rolls", [(15.0, True), (40.0, False), (60.0, False)])
def test_a_smooth_sphere_slides_past_tan_theta_of_seven_halves_mu(slope_deg, rolls):
    # Rolling needs the friction (2/7) m g sin theta <= mu N: tan theta <= 3.5 mu = 0.35
    # (19.3 deg) for mu = 0.1; past it the sphere slides at g (sin theta - mu cos theta).
    theta, mu = math.radians(slope_deg), 0.1
    motion = incline_motion(*incline(grain(friction=mu), slope_deg, G))
    want = free_roll(theta) if rolls else G * (math.sin(theta) - mu * math.cos(theta))
    assert motion.acceleration_m_s2 == pytest.approx(want, rel=1e-3)
    assert (abs(motion.slip_speed_m_s) < 1e-5) == rolls


# ---------------------------------------------------------------- rolling resistance (condim 6)

CASES = [(0.5, 0.2), (0.5, 0.5), (0.2, 0.4)]  # (friction, rolling and torsional friction)


@pytest.mark.parametrize("mu, mu_r", CASES)
def test_a_rough_grain_holds_below_the_elliptic_cone_threshold(mu, mu_r):
    # At 0.8 of the threshold only the soft contact's creep moves it: measured 1e-5 of the
    # free-rolling acceleration; 1e-3 allowed.
    theta = 0.8 * math.atan((mu**-2 + mu_r**-2) ** -0.5)
    motion = incline_motion(*incline(grain(mu, mu_r), math.degrees(theta), G))
    assert abs(motion.acceleration_m_s2) < 1e-3 * free_roll(theta)


@pytest.mark.parametrize("mu, mu_r", CASES)
@pytest.mark.parametrize("above", [1.2, 1.6, 2.5])
def test_a_rough_grain_above_the_threshold_accelerates_as_the_elliptic_cone_says(mu, mu_r, above):
    # Tolerance 3 %: measured 0.0-1.9 % over these cases. MuJoCo's soft friction (its
    # regularisation of the cone) lets a slipping contact pass slightly less than the bound.
    theta = above * math.atan((mu**-2 + mu_r**-2) ** -0.5)
    motion = incline_motion(*incline(grain(mu, mu_r), math.degrees(theta), G))
    assert motion.acceleration_m_s2 == pytest.approx(elliptic_cone_acceleration(theta, mu, mu_r), rel=0.03)
    assert motion.acceleration_m_s2 < free_roll(theta) or motion.slip_speed_m_s > 0


def test_the_pyramidal_cone_bounds_the_sum_and_holds_less():
    # The pyramid's edges n +- mu_i t_i bound |F| / mu + |M| / (mu_r r) <= N: at rest
    # tan theta <= 1 / (1/mu + 1/mu_r) = 1/7 (8.1 deg) for (0.5, 0.2), not the ellipse's 10.5 deg.
    mu, mu_r = 0.5, 0.2
    threshold = math.atan(1.0 / (1.0 / mu + 1.0 / mu_r))
    pyramid = ContactsSection(cone="pyramidal")
    below = incline_motion(*incline(grain(mu, mu_r), math.degrees(0.9 * threshold), G, pyramid))
    above = incline_motion(*incline(grain(mu, mu_r), math.degrees(1.1 * threshold), G, pyramid))
    assert abs(below.acceleration_m_s2) < 1e-3 * free_roll(0.9 * threshold)
    assert above.acceleration_m_s2 > 0.05 * free_roll(1.1 * threshold)


# ---------------------------------------------------------------- the spinning chamber's rotating frame


def slide_on_the_far_wall(y0_m_s, omega, z_centre, radius, mu, duration_s, t_eval, coriolis=True):
    """y(t) [m] of a sphere launched along body y on the chamber's far wall, rotating frame.

    The wall is the plane z = z_wall at distance z_wall from the spin axis (x); the
    centre runs at z_centre = z_wall - r. In the frame spinning at omega about x the
    grain feels the centrifugal omega^2 (0, y, z) and the Coriolis -2 omega x v: moving
    along +y, the wall's normal force is N / m = omega^2 z_centre - 2 omega v. While the
    contact slips (u = v - w r, w the grain's rate about x relative to the frame) the
    friction is -mu N sign(u), with J dw/dt = -r F; once rolling, F = -(2/7) m omega^2 y.
    """
    j = 0.4 * radius * radius  # J / m
    sign = math.copysign(1.0, y0_m_s)  # of the slip, until it ends

    def slipping(t, s):
        y, v, w = s
        f = -mu * (omega * omega * z_centre - (2.0 * omega * v if coriolis else 0.0)) * sign
        return [v, omega * omega * y + f, -radius * f / j]

    def rolled(t, s):
        return s[1] - s[2] * radius
    rolled.terminal = True
    slip = solve_ivp(slipping, (0.0, duration_s), [0.0, y0_m_s, 0.0], events=rolled, dense_output=True,
                     rtol=1e-10, atol=1e-14)
    t_roll = slip.t[-1]
    y = np.where(t_eval <= t_roll, slip.sol(np.minimum(t_eval, t_roll))[0], np.nan)
    if t_roll < duration_s:
        y_r, v_r, _ = slip.y[:, -1]
        roll = solve_ivp(lambda t, s: [s[1], 5.0 / 7.0 * omega * omega * s[0]], (t_roll, duration_s), [y_r, v_r],
                         dense_output=True, rtol=1e-10, atol=1e-14)
        late = t_eval > t_roll
        y[late] = roll.sol(t_eval[late])[0]
    return y


@pytest.fixture(scope="module")
def far_wall_slides():
    """MuJoCo's y(t) for a grain launched at +-2 mm/s along the far wall of the chamber at 1 rpm."""
    runs = {}
    for v0 in (2e-3, -2e-3):
        chamber = SpinningChamber(LooseRegolith(count=1, mass_kg=0.0025, friction=0.05, rolling_friction=0.0,
                                                   torsional_friction=0.0, wall_friction=0.0))
        r = float(chamber.radii_m[0])
        z_centre = chamber.chamber_body_m.max_body_m[2] - chamber.axis_body_m[2] - r
        chamber.set_grain(0, (0.0, 0.0, z_centre), (0.0, v0, 0.0))
        y = []
        for _ in range(1000):
            chamber.step(0.01)
            y.append(chamber.grain_positions_spin_m()[0, 1])
        runs[v0] = (np.array(y), chamber.omega_rad_s, z_centre, r)
    return runs


T_SLIDE = 0.01 * np.arange(1, 1001)  # [s]: 10 s, before the grain meets a side wall


def test_a_grain_sliding_on_the_spinning_wall_follows_the_rotating_frame_equations(far_wall_slides):
    # A 5.6 mm grain (mu 0.05) launched at 2 mm/s slips, slowed by friction and pulled
    # outwards by the centrifugal force along the wall, 18-20 mm in 10 s. Tolerance 0.2 mm
    # (1 % of the travel): MuJoCo's soft contact sinks 1-4 um; measured 0.03 mm.
    for v0, (y, omega, z_centre, r) in far_wall_slides.items():
        want = slide_on_the_far_wall(v0, omega, z_centre, r, 0.05, 10.0, T_SLIDE)
        assert np.max(np.abs(y - want)) < 2e-4, v0


def test_the_coriolis_force_on_the_wall_makes_the_two_directions_differ(far_wall_slides):
    # Against the spin (+y here) the Coriolis force lifts the grain off the wall (N 25 % lower),
    # with it presses it on: the first travels 1.9 mm further in 10 s. Without the Coriolis term the
    # equations would miss MuJoCo by 1 mm, five times the tolerance above: the test can tell.
    (y_plus, omega, z_centre, r), (y_minus, *_) = far_wall_slides[2e-3], far_wall_slides[-2e-3]
    asymmetry = y_plus[-1] + y_minus[-1]
    want = (slide_on_the_far_wall(2e-3, omega, z_centre, r, 0.05, 10.0, T_SLIDE)[-1]
            + slide_on_the_far_wall(-2e-3, omega, z_centre, r, 0.05, 10.0, T_SLIDE)[-1])
    assert asymmetry == pytest.approx(want, rel=0.05) and want > 1.5e-3
    no_coriolis = slide_on_the_far_wall(2e-3, omega, z_centre, r, 0.05, 10.0, T_SLIDE, coriolis=False)
    assert np.max(np.abs(y_plus - no_coriolis)) > 5 * 2e-4


# ---------------------------------------------------------------- the settled bed's free surface


def test_a_frictionless_bed_settles_to_the_centrifugal_equipotential():
    # 1000 frictionless grains settle on the far wall at 1 rpm. The level surfaces of the
    # centrifugal field are cylinders about the spin axis: the surface's distance from the
    # axis rho_s(phi) has no curvature in phi, where a flat surface at distance a would have
    # a / 2 (a / cos phi). Measured: curvature 0.002-0.006 m/rad^2 against the plane's 0.071;
    # allowed a quarter of the plane's. Frictionless spheres still hold a slope of about
    # 6 deg by their geometry alone (Peyneau and Roux, "Frictionless bead packs have
    # macroscopic friction, but no dilatancy", Physical Review E 78, 011307, 2008);
    # measured 6.2 deg, allowed 9 deg.
    chamber = SpinningChamber(LooseRegolith(count=1000, friction=0.0, rolling_friction=0.0, torsional_friction=0.0,
                                            wall_friction=0.0))
    chamber.step(50.0)
    surface = chamber_surface(chamber, surface_bins(chamber))
    used = surface.used
    assert used.sum() >= 10  # bins across the bed, clear of the side walls
    curvature, _, a = np.polyfit(surface.phi_rad[used], surface.rho_m[used], 2)
    assert abs(curvature) < 0.25 * a / 2
    assert abs(surface.slope_deg) < 9.0
    speeds = np.linalg.norm(chamber.grain_velocities_spin_m_s(), axis=1)
    assert np.sqrt(np.mean(speeds**2)) < 2e-4  # [m/s] settled: 0.1 mm/s against 3 mm/s at the start


# ---------------------------------------------------------------- the calibration


def _repose(seed: int):
    return tilt_test(LooseRegolith(count=1000, seed=seed), settle_s=20.0, tilt_rate_deg_s=0.25,
                     max_tilt_deg=66.0)


@pytest.mark.slow
def test_the_default_bed_holds_the_angle_of_repose_of_angular_grains():
    # The repose test (aosat_mj.apps.repose) on 1000 grains of the default bed: Kleinhans et al.
    # (Journal of Geophysical Research 116, E11004, 2011) measured about 40 deg for angular
    # grains in rotating drums from 0.1 to 1 g. One seed is one realisation of a chaotic bed
    # (an ulp moves seed 0 by 7 deg), so the calibration is held on the mean of seeds 0-3:
    # this release gave 33.7, 42.8, 40.9 and 38.4 deg (mean 39.0, sd 3.9, so the mean's
    # standard error is 2.0 deg). Tolerance 3 deg, 1.5 standard errors. About 7 min on 2 cores.
    import concurrent.futures
    import multiprocessing

    with concurrent.futures.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        runs = list(pool.map(_repose, range(4)))
    assert np.mean([r.repose_angle_deg for r in runs]) == pytest.approx(40.0, abs=3.0)
    for run in runs:  # each held, then failed, inside the test's window
        assert 40.0 <= run.failure_tilt_deg <= 60.0
