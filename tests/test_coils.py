"""The coils' held dipole turns with the body: its mean over a hold, against the closed form and quadrature."""

import math

import numpy as np
import pytest

from aosat_mj.physics.coils import mean_rotation_applied


@pytest.mark.parametrize("theta", [1e-3, 0.3, 0.64, 2.0, 2 * math.pi])
def test_mean_of_a_vector_turning_about_z_is_the_closed_form(theta):
    # x turned about z by phi = omega t, averaged over phi in [0, theta]:
    # (sin theta / theta, (1 - cos theta) / theta, 0). Rounding only: 1e-14.
    period_s = 0.1
    omega = np.array([0.0, 0.0, theta / period_s])
    mean = mean_rotation_applied(omega, period_s, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(mean, [math.sin(theta) / theta, (1 - math.cos(theta)) / theta, 0.0],
                               rtol=0, atol=1e-14)


def test_mean_about_any_axis_matches_quadrature():
    # Any axis and vector, against the mean of Rodrigues' rotation over 2001
    # Simpson nodes (error ~ theta^5 / n^4, far below the 1e-12 asked).
    rng = np.random.default_rng(5)
    for _ in range(5):
        omega, v, period_s = rng.normal(size=3) * 3.0, rng.normal(size=3), 0.1
        k = omega / np.linalg.norm(omega)
        phi = np.linalg.norm(omega) * period_s * np.linspace(0.0, 1.0, 2001)
        turned = (np.outer(np.cos(phi), v) + np.outer(np.sin(phi), np.cross(k, v))
                  + np.outer(1 - np.cos(phi), k * (k @ v)))
        w = np.ones(2001)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        expected = (w @ turned) / w.sum()
        np.testing.assert_allclose(mean_rotation_applied(omega, period_s, v), expected, atol=1e-12)


def test_no_rotation_leaves_the_vector():
    v = np.array([0.1, -0.2, 0.3])
    assert mean_rotation_applied(np.zeros(3), 0.1, v) is v
