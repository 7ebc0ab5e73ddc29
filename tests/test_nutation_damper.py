"""The coils' nutation damper for a spin about any body axis (controllers.nutation_damper)."""

from __future__ import annotations

import numpy as np
import pytest

from aosat_mj.loading import load_scenario
from aosat_mj.science.nutation import exponential_rate, nutation_angle_rad
from aosat_mj.rotations import quat_to_matrix_wxyz
from aosat_mj.simulator import Simulator
from controllers.base import Navigation
from controllers.nutation_damper import NutationDamper, make


def _nav(omega):
    z3 = np.zeros(3)
    return Navigation(t_s=0.0, omega_body_rad_s=np.asarray(omega, float), b_body_t=np.array([2e-5, 0.0, 0.0]),
                      sun_body=z3, sun_valid=False, wheel_speed_rad_s=0.0, q_bo_wxyz=np.array([1.0, 0, 0, 0]),
                      omega_oi_body_rad_s=z3, q_bi_wxyz=np.array([1.0, 0, 0, 0]), bias_rad_s=z3,
                      attitude_sigma3_rad=z3, bias_sigma3_rad_s=z3)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_law_asks_for_minus_k_j_times_the_rate_across_the_spin_axis_and_nothing_along_it(axis):
    law = NutationDamper(axis, 3e-3, 0.034)
    omega = np.array([0.01, -0.02, 0.03])
    across = omega.copy()
    across[axis] = 0.0
    cmd = law(_nav(omega))
    np.testing.assert_allclose(cmd.torque_body_nm, -3e-3 * 0.034 * across, rtol=1e-15, atol=0.0)
    assert cmd.torque_body_nm[axis] == 0.0 and cmd.wheel_torque_bus_nm == 0.0


@pytest.mark.parametrize("params, words", [([3, 1e-3, 0.03], "parameters[0] = 3"),
                                           ([2, -1e-3, 0.03], "parameters[1] = -0.001"),
                                           ([2, 1e-3, float("nan")], "parameters[2] = nan"),
                                           ([2, 1e-3], "expected [axis, k_n, J_t]")])
def test_bad_parameters_name_the_one_at_fault(params, words):
    class Scenario:
        class controller:
            parameters = params
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        make(Scenario)


def test_it_takes_the_nutation_of_a_minor_axis_spin_away_through_the_coils():
    # Rigid, stowed: about z the nutation holds without the law (no sink); with it, it decays
    # at k_n times the share of the torque the coils can realise across the field (1/2 to 1).
    k_n = 3e-3
    law = ['controller.type="python"', 'controller.factory="controllers.nutation_damper:make"',
           f"controller.parameters=[2, {k_n}, 0.035]"]
    sets = ['initial.mode="off"', "initial.omega_body_rpm=[0.05, 0.0, 1.0]", "disturbances.gravity_gradient=false",
            "disturbances.drag=false", "disturbances.srp=false"]

    def nutation(extra):
        rec = Simulator(load_scenario("tumble", sets + extra, duration_s=600.0, seed=1)).run().records
        return rec["t_s"], nutation_angle_rad(rec["h_total_eci_nms"], quat_to_matrix_wxyz(rec["q_bi_wxyz"])[:, :, 2])

    t, theta = nutation(law)
    rate = exponential_rate(t[100:], theta[100:])
    assert -k_n < rate < -0.5 * k_n
    _, free = nutation(['controller.type="off"'])  # the tumble scenario's own
    assert abs(free[-1] / free[0] - 1.0) < 1e-3
