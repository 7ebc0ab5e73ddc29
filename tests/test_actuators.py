"""Magnetorquer and reaction-wheel models, against closed forms.

Magnetorquer identities: for m = (B x tau)/|B|^2, m x B = tau - (tau.B_hat) B_hat
(the BAC-CAB rule), so a torque perpendicular to B is reproduced and the
parallel part is lost; m x B is perpendicular to B whatever m is.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aosat_mj.truth.actuators import (
    ReactionWheelParams,
    magnetorquer_dipole_from_torque,
    magnetorquer_torque_body_nm,
    saturate_dipole,
    wheel_friction_torque_nm,
    wheel_motor_torque_nm,
)
from aosat_mj.errors import ConfigError
from strategies import directions, fields_t

MAX_DIPOLE_AM2 = 0.2  # [A m^2] docs/physics.md section 6
B_BODY_T = np.array([2e-5, -3e-5, 1e-5])  # [T] |B| = 37 uT, a typical 400 km field

# Rounding of a cross product of O(1)-scaled factors is a few ulp (2.2e-16
# each) per component, so 1e-13 relative leaves two orders of margin.
REL_ROUNDING = 1e-13

# Components below 1e-15 N m are set to zero: squaring 1e-188 in np.linalg.norm
# underflows, which would test the test, not the model.
torque_component = (st.floats(-1e-4, 1e-4, allow_nan=False)
                    .map(lambda x: 0.0 if abs(x) < 1e-15 else x))
torques_nm = st.tuples(*[torque_component] * 3).map(np.array)
limits_am2 = st.one_of(
    st.floats(0.01, 1.0),
    st.tuples(*[st.floats(0.01, 1.0)] * 3).map(np.array),
)


# ---------------------------------------------------------------- magnetorquers


@settings(max_examples=200, deadline=None)
@given(b=fields_t(), tau=torques_nm, limit=limits_am2)
def test_torque_is_perpendicular_to_b_and_dipole_within_limits(b, tau, limit):
    # |tau| up to 1.7e-4 N m against at most ~6e-5 N m available (1 A m^2 x 60 uT)
    # makes most draws saturate, so the scaling is exercised.
    m = magnetorquer_dipole_from_torque(tau, b, limit)
    lim = np.broadcast_to(limit, 3)
    assert np.all(np.abs(m) <= lim)  # exact: the scaling clips its last ulp
    torque = magnetorquer_torque_body_nm(m, b)
    scale = np.linalg.norm(m) * np.linalg.norm(b) ** 2
    assert abs(torque @ b) <= REL_ROUNDING * scale
    # Scaling keeps the direction: m is a positive multiple (<= 1) of the raw law.
    m_raw = np.cross(b, tau) / (b @ b)
    if np.linalg.norm(m_raw) > 0:
        assert np.linalg.norm(np.cross(m, m_raw)) <= REL_ROUNDING * np.linalg.norm(m_raw) ** 2
        ratio = (m @ m_raw) / (m_raw @ m_raw)
        assert 0.0 < ratio <= 1.0 + REL_ROUNDING


@settings(max_examples=100, deadline=None)
@given(b=fields_t(), direction=directions)
def test_small_perpendicular_torque_is_reproduced_and_parallel_part_lost(b, direction):
    # tau_perp = 1e-6 N m across B needs |m| = |tau| / |B| <= 0.05 A m^2 at
    # 20 uT, below the 0.2 A m^2 limit, so no scaling: m x B = tau_perp to rounding.
    b_hat = b / np.linalg.norm(b)
    perp = np.cross(b_hat, direction)
    if np.linalg.norm(perp) < 1e-3:
        return  # direction nearly along B: no perpendicular part to test
    tau_perp = 1e-6 * perp / np.linalg.norm(perp)
    tau_parallel = 3e-6 * b_hat
    m = magnetorquer_dipole_from_torque(tau_perp + tau_parallel, b, MAX_DIPOLE_AM2)
    assert np.all(np.abs(m) < MAX_DIPOLE_AM2)
    torque = magnetorquer_torque_body_nm(m, b)
    np.testing.assert_allclose(torque, tau_perp, rtol=0, atol=REL_ROUNDING * 1e-5)


def test_torque_along_b_gives_no_dipole():
    # B x (a B) = 0 up to the rounding of the cross product (~1e-16 relative).
    tau = 2e-6 * B_BODY_T / np.linalg.norm(B_BODY_T)
    m = magnetorquer_dipole_from_torque(tau, B_BODY_T, MAX_DIPOLE_AM2)
    assert np.linalg.norm(m) < REL_ROUNDING * np.linalg.norm(tau) / np.linalg.norm(B_BODY_T)


def test_zero_field_gives_zero_dipole_without_nan():
    # Warnings are errors (pyproject), so a 0/0 would fail here too.
    m = magnetorquer_dipole_from_torque([1e-6, -2e-6, 3e-6], [0.0, 0.0, 0.0], MAX_DIPOLE_AM2)
    assert np.array_equal(m, np.zeros(3))
    assert np.array_equal(magnetorquer_torque_body_nm([0.1, 0.2, 0.3], np.zeros(3)), np.zeros(3))


def test_torque_closed_form():
    # x_hat x y_hat = z_hat: 0.1 A m^2 along x in 30 uT along y gives 3e-6 N m along z.
    torque = magnetorquer_torque_body_nm([0.1, 0.0, 0.0], [0.0, 3e-5, 0.0])
    np.testing.assert_allclose(torque, [0.0, 0.0, 3e-6], rtol=1e-15, atol=0)


def test_saturation_scales_the_whole_vector():
    # By hand: (0.4, -0.1, 0.05) against 0.2 on each axis -> scale 0.5.
    np.testing.assert_allclose(saturate_dipole([0.4, -0.1, 0.05], 0.2),
                               [0.2, -0.05, 0.025], rtol=1e-15)
    # Per-axis limits (0.2, 0.2, 0.01): z binds, scale 0.01 / 0.05 = 0.2.
    np.testing.assert_allclose(saturate_dipole([0.1, 0.0, -0.05], [0.2, 0.2, 0.01]),
                               [0.02, 0.0, -0.01], rtol=1e-15)
    # Inside the limits: untouched, bit for bit.
    m = np.array([0.1, -0.15, 0.199])
    assert np.array_equal(saturate_dipole(m, 0.2), m)


@pytest.mark.parametrize("bad", [0.0, -0.2, float("nan"), float("inf"), [0.2, 0.2],
                                 [0.2, 0.0, 0.2]])
def test_bad_dipole_limit_is_a_one_line_value_error(bad):
    with pytest.raises(ValueError, match=r"^actuators\.max_dipole_am2 = [^\n]*$"):
        magnetorquer_dipole_from_torque([1e-6, 0, 0], B_BODY_T, bad)


# ---------------------------------------------------------------- reaction wheel

WHEEL = ReactionWheelParams()
W_MAX = WHEEL.max_speed_rad_s


def test_wheel_defaults_and_max_speed():
    # 6000 rpm = 6000 * 2 pi / 60 = 200 pi rad/s.
    assert WHEEL.max_torque_nm == 0.004
    assert W_MAX == pytest.approx(200 * math.pi, rel=1e-15)


def test_wheel_command_is_clipped():
    assert wheel_motor_torque_nm(0.01, 0.0, WHEEL) == 0.004
    assert wheel_motor_torque_nm(-0.01, 100.0, WHEEL) == -0.004
    assert wheel_motor_torque_nm(0.001, -100.0, WHEEL) == 0.001


@pytest.mark.parametrize("speed_sign", [1.0, -1.0])
@pytest.mark.parametrize("speed_factor", [1.0, 1.05])
def test_wheel_gives_no_torque_past_max_speed_in_that_direction(speed_sign, speed_factor):
    w = speed_sign * speed_factor * W_MAX
    # Speeding up further: refused.
    assert wheel_motor_torque_nm(speed_sign * 0.002, w, WHEEL) == 0.0
    # Slowing down: passes, clipped as usual.
    assert wheel_motor_torque_nm(-speed_sign * 0.002, w, WHEEL) == -speed_sign * 0.002
    assert wheel_motor_torque_nm(-speed_sign * 0.01, w, WHEEL) == -speed_sign * 0.004


def test_wheel_just_below_max_speed_still_accelerates():
    assert wheel_motor_torque_nm(0.002, 0.999 * W_MAX, WHEEL) == 0.002


def test_wheel_nan_command_is_not_hidden():
    assert math.isnan(wheel_motor_torque_nm(float("nan"), 0.0, WHEEL))


def test_wheel_friction_opposes_the_speed():
    params = ReactionWheelParams(coulomb_friction_nm=5e-5, viscous_friction_nm_per_rad_s=1e-8)
    # -c sign(w) - b w, by hand.
    assert wheel_friction_torque_nm(100.0, params) == pytest.approx(-5e-5 - 1e-6, rel=1e-15)
    assert wheel_friction_torque_nm(-100.0, params) == pytest.approx(5e-5 + 1e-6, rel=1e-15)
    assert wheel_friction_torque_nm(0.0, params) == 0.0
    assert wheel_friction_torque_nm(100.0, WHEEL) == 0.0  # off by default


@pytest.mark.parametrize("field, value", [
    ("max_torque_nm", 0.0), ("max_torque_nm", float("nan")), ("max_speed_rpm", -1.0),
    ("coulomb_friction_nm", -1e-5), ("viscous_friction_nm_per_rad_s", float("inf")),
])
def test_bad_wheel_parameters_are_config_errors(field, value):
    with pytest.raises(ConfigError, match=rf"reaction_wheel\.{field} = "):
        ReactionWheelParams(**{field: value})
