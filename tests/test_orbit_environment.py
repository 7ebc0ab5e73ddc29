"""The environment along the orbit is the tested pure functions, evaluated vectorised over a run's steps."""

import numpy as np

from aosat_mj.loading import load_scenario
from aosat_mj.constants import OMEGA_EARTH_RAD_S, SECONDS_PER_DAY
from aosat_mj.truth.environment import (
    air_velocity_relative_eci_m_s, magnetic_field_eci_t, sun_direction_eci,
)
from aosat_mj.truth.orbit import omega_orbit_eci_rad_s
from aosat_mj.truth.orbit_environment import CHUNK, OrbitEnvironment


def _sections(scenario):
    return scenario.orbit, scenario.geomagnetic

T_S = np.array([0.0, 0.1, 1234.5, 5553.6, 86400.0])  # [s] across an orbit and a day


def test_rows_are_the_pure_functions_at_each_time():
    # The vectorised rows against the scalar calls one time at a time: the same
    # arithmetic row by row, so they agree to rounding (1e-15 relative).
    env = OrbitEnvironment(*_sections(load_scenario("tumble")), 0.1)
    rows = env.at_times(T_S)
    for n, t in enumerate(T_S):
        r, v = env.orbit.state_eci(t)
        theta = env.gmst0_rad + OMEGA_EARTH_RAD_S * t
        b = magnetic_field_eci_t(r, theta, env.decimal_year, env.field)
        np.testing.assert_allclose(rows["b_eci_t"][n], b, rtol=1e-15, atol=1e-15 * np.linalg.norm(b))
        np.testing.assert_allclose(rows["v_rel_eci_m_s"][n], air_velocity_relative_eci_m_s(r, v),
                                   rtol=1e-15, atol=1e-12)
        np.testing.assert_allclose(rows["omega_oi_eci_rad_s"][n], omega_orbit_eci_rad_s(r, v),
                                   rtol=1e-15, atol=1e-20)
        np.testing.assert_allclose(rows["sun_eci"][n], sun_direction_eci(env.jd0 + t / SECONDS_PER_DAY),
                                   rtol=1e-15, atol=1e-15)


def test_chunks_cover_consecutive_steps():
    # Step k's row is the environment at k T, in whichever chunk it falls.
    env = OrbitEnvironment(*_sections(load_scenario("tumble")), 0.1)
    for k in (0, 1, CHUNK - 1, CHUNK, 3 * CHUNK + 7):
        i = env.index(k)
        np.testing.assert_array_equal(env.rows["r_eci_m"][i], env.at_times(np.array([0.1 * k]))["r_eci_m"][0])
