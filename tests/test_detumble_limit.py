"""The de-tumble limit (aosat_mj/apps/detumble_limit.py) against closed forms.

The bound is T with integral_0^T sqrt(3) m_max |B| dt = |H_0| - H_f. For a
constant |B| it is (|H_0| - H_f) / (sqrt(3) m_max |B|); for a linear |B| the
quadratic's root. And in a field fixed in the body, with B x H_hat along a
corner of the coils' box, the greedy law (controllers.momentum.MomentumBangBang)
attains it: the torque is then -sqrt(3) m_max |B| H_hat at every instant.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aosat_mj.loading import load_scenario
from aosat_mj.apps.detumble_limit import detumble_limit, momentum_bound_time_s
from controllers.momentum import MomentumBangBang, MomentumGains
from law_inputs import readings


def test_constant_field_closed_form():
    # 0.18 N m s down to 0 with 0.2 A m^2 in 30 uT: 0.18 / (sqrt(3) 0.2 3e-5) = 17,320.5 s.
    # Sampled every 10 s, linear between samples: exact but for rounding (1e-12).
    t = np.arange(0.0, 40_000.0, 10.0)
    got = momentum_bound_time_s(t, np.full_like(t, 3e-5), 0.18, 0.0, 0.2)
    assert got == pytest.approx(0.18 / (math.sqrt(3) * 0.2 * 3e-5), rel=1e-12)


def test_linear_field_closed_form():
    # |B| = b0 + c t: impulse sqrt(3) m (b0 T + c T^2 / 2) = need -> the quadratic's root;
    # the integrand is linear, so the trapezoid and the in-step root are exact (1e-12).
    b0, c, m, need = 2e-5, 1e-9, 0.2, 0.1
    t = np.linspace(0.0, 20_000.0, 7)
    got = momentum_bound_time_s(t, b0 + c * t, need + 1e-3, 1e-3, m)
    a = math.sqrt(3) * m
    expected = (-b0 + math.sqrt(b0 * b0 + 2 * c * need / a)) / c
    assert got == pytest.approx(expected, rel=1e-12)


def test_edge_cases():
    t = np.array([0.0, 1.0])
    assert momentum_bound_time_s(t, np.ones(2), 0.1, 0.2, 0.2) == 0.0  # already below
    assert momentum_bound_time_s(t, np.full(2, 1e-5), 1.0, 0.0, 0.2) is None  # not within the samples


def test_greedy_law_attains_the_bound_in_a_body_fixed_field():
    # A sphere J = 0.035 kg m^2 (H = J omega, no gyroscopic torque), B = B0 (1, -1, 0)/sqrt(2)
    # fixed in the body, omega along B x (1, 1, 1): then B x H_hat is along (1, 1, 1)'s corner
    # direction, the law's dipole is that corner and the torque -sqrt(3) m_max B0 H_hat.
    # |H| falls linearly; the time to 1e-3 of |H_0| is the bound's (rtol 1e-6: the ODE solver's).
    j, b0, m_max = 0.035, 3e-5, 0.2
    b = b0 * np.array([1.0, -1.0, 0.0]) / math.sqrt(2)
    axis = np.cross(b, [1.0, 1.0, 1.0])
    omega0 = 3.0 * axis / np.linalg.norm(axis)  # [rad/s]
    law = MomentumBangBang(MomentumGains(inertia_kgm2=(j, j, j), max_dipole_am2=m_max))

    def rhs(t, omega):
        m = law(readings(omega=omega, b=b)).dipole_body_am2
        return np.cross(m, b) / j

    h0 = j * 3.0
    stop = lambda t, omega: np.linalg.norm(omega) - 1e-3 * 3.0  # noqa: E731
    stop.terminal = True
    sol = solve_ivp(rhs, (0.0, 1e6), omega0, events=stop, rtol=1e-10, atol=1e-12, max_step=100.0)
    expected = momentum_bound_time_s(np.array([0.0, 1e6]), np.full(2, b0), h0, 1e-3 * h0, m_max)
    assert sol.t_events[0][0] == pytest.approx(expected, rel=1e-6)
    # The direction never turns: the torque stays along -H.
    np.testing.assert_allclose(sol.y[:, -1] / np.linalg.norm(sol.y[:, -1]), omega0 / 3.0, atol=1e-9)


def test_a_wheel_that_parks_momentum_lowers_the_bound_by_its_capacity():
    # The `detumble` scenario (35 rpm on each axis, 0.2 A m^2): 3.06 orbits for the coils alone;
    # a wheel that may end holding its capacity (2.4e-5 kg m^2 x 6000 rpm = 0.0151 N m s, 8 % of
    # |H_0| = 0.183 N m s) leaves 2.73 orbits. Both to the 0.005 orbit the table quotes.
    scenario = load_scenario("detumble")
    coils, parked = detumble_limit(scenario), detumble_limit(scenario, wheel_parks=True)
    assert coils["bound_time_orbits"] == pytest.approx(3.06, abs=0.005)
    assert parked["bound_time_orbits"] == pytest.approx(2.73, abs=0.005)
    assert parked["h_final_nms"] - coils["h_final_nms"] == pytest.approx(2.4e-5 * 6000 * math.pi / 30, rel=0.01)
