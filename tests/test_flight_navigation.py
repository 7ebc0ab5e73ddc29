"""The flight software's navigation and coil driver, and the estimate closing the loop.

The coil driver realises commands as the coils will carry them and keeps their
field out of the magnetometer (hand-computed cases, exact: the arithmetic is a
few products). The ground's upload is the true state plus its stated error
(exact at zero error; its spread a chi-square bound). In the closed loop the
oracle gives an error of exactly zero, the estimate a bounded one, and a
diverged estimate sends the spacecraft to safe mode.
"""

import math

import numpy as np
import pytest

from aosat_mj.loading import load_scenario
from aosat_mj.flight_software import build_navigator, uploaded_state
from aosat_mj.metrics import knowledge_metrics
from aosat_mj.oracle import TruthNavigator
from aosat_mj.truth.orbit import TwoBodyOrbit
from aosat_mj.truth.orbit_environment import orbit_elements
from aosat_mj.records import attitude_error
from aosat_mj.simulator import Simulator
from controllers.base import AD_COARSE, AD_FINE, AD_NONE, ActuatorCommand
from controllers.coil_command import CoilDriver
from controllers.navigation import OnboardNavigator

B_T = np.array([2e-5, -3e-5, 1e-5])
C = np.diag([-1.0, -1.0, 2.0]) * 3e-5  # [T/(A m^2)]


# ---------------------------------------------------------------- the coil driver


def test_a_torque_is_realised_with_the_field_the_software_knows_and_remembered():
    driver = CoilDriver(0.2, "compensate", C)
    tau = np.array([1e-7, 2e-7, -1e-7])
    cmd = driver.realise(ActuatorCommand(torque_body_nm=tau, wheel_torque_bus_nm=1e-4), B_T)
    # m = B x tau / |B|^2, small enough to need no scaling; the wheel torque passes through.
    expected = np.cross(B_T, tau) / (B_T @ B_T)
    np.testing.assert_allclose(cmd.dipole_body_am2, expected, rtol=1e-15)
    assert cmd.torque_body_nm is None and cmd.wheel_torque_bus_nm == 1e-4
    # The next reading is cleaned of C m exactly (to rounding of the sum).
    reading = B_T + C @ expected
    np.testing.assert_allclose(driver.clean(reading), B_T, rtol=0, atol=1e-20)


def test_a_dipole_is_scaled_into_the_box_and_zero_passes_untouched():
    driver = CoilDriver(0.2)
    cmd = driver.realise(ActuatorCommand(dipole_body_am2=np.array([0.4, -0.1, 0.0])), B_T)
    np.testing.assert_array_equal(cmd.dipole_body_am2, [0.2, -0.05, 0.0])  # direction kept
    off = ActuatorCommand(dipole_body_am2=np.zeros(3), wheel_torque_bus_nm=2e-4)
    assert driver.realise(off, B_T) is off
    # "none": the reading is used as it is, coils or not.
    assert driver.clean(B_T) is B_T


def test_the_duty_cycle_measures_with_the_coils_off_and_holds_the_command():
    driver = CoilDriver(0.2, "duty_cycle", duty_cycle_steps=4)
    calls = []

    def fly():
        calls.append(len(calls))
        return driver.realise(ActuatorCommand(dipole_body_am2=np.array([0.1, 0.0, 0.0]),
                                              wheel_torque_bus_nm=1e-4 * len(calls)), B_T)

    dipoles, wheel = [], []
    for k in range(9):
        cmd = driver.cycle(k, fly)
        dipoles.append(cmd.dipole_body_am2[0])
        wheel.append(cmd.wheel_torque_bus_nm)
    # Steps 3 and 7 are off (the last of each cycle of 4); the readings at 0, 4 and 8
    # are clean, the laws fly there only, and the command is held in between.
    assert dipoles == [0.1, 0.1, 0.1, 0.0, 0.1, 0.1, 0.1, 0.0, 0.1]
    assert len(calls) == 3 and [driver.fresh(k) for k in range(9)] == [
        True, False, False, False, True, False, False, False, True]
    assert wheel == [1e-4 * 1] * 4 + [1e-4 * 2] * 4 + [1e-4 * 3]


def test_a_bad_coil_strategy_is_one_line():
    with pytest.raises(ValueError, match=r"^flight\.coil_interference = 'x' is not allowed"):
        CoilDriver(0.2, "x")


# ---------------------------------------------------------------- the upload and the navigator


def test_the_upload_is_the_true_state_plus_its_stated_error():
    exact = load_scenario("nominal", ["flight.orbit_position_error_m=0", "flight.orbit_velocity_error_m_s=0"])
    _, r0, v0 = uploaded_state(exact)
    r, v = TwoBodyOrbit(orbit_elements(exact.orbit)).state_eci(np.zeros(1))
    np.testing.assert_array_equal(r0, r[0])
    np.testing.assert_array_equal(v0, v[0])
    # Over 200 seeds the position error / sigma is chi-square with 600 dof: its mean
    # within 1 +- 4 sqrt(2/600) (a 4-sigma bound, a false alarm below 1e-4).
    sq = [np.sum(((uploaded_state(load_scenario("nominal", seed=s))[1] - r[0]) / 1000.0) ** 2)
          for s in range(200)]
    assert abs(np.mean(sq) / 3 - 1) < 4 * math.sqrt(2 / 600)


def test_the_scenario_names_the_navigator():
    assert isinstance(build_navigator(load_scenario("nominal", ["estimator.type=truth"])), TruthNavigator)
    onboard = build_navigator(load_scenario("nominal"))
    assert isinstance(onboard, OnboardNavigator)
    # The onboard field table has the degree the flight section gives it.
    assert build_navigator(load_scenario("nominal", ["flight.field_degree=8"])).ephemeris is not None


# ---------------------------------------------------------------- errors and metrics


def test_the_attitude_error_is_the_rotation_between_estimate_and_truth():
    rng = np.random.default_rng(7)
    q = rng.standard_normal((50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    angle = rng.uniform(1e-9, 3.0, 50)
    axis = rng.standard_normal((50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    dq = np.c_[np.cos(angle / 2), axis * np.sin(angle / 2)[:, None]]
    w1, v1 = q[:, :1], q[:, 1:]
    w2, v2 = dq[:, :1], dq[:, 1:]
    est = np.c_[w1 * w2 - np.sum(v1 * v2, axis=1, keepdims=True),
                w1 * v2 + w2 * v1 + np.cross(v1, v2)]
    vec, ang = attitude_error(q, -est)  # the sign of a quaternion is no error
    # Rounding of a few products: 1e-12 rad.
    np.testing.assert_allclose(ang, angle, atol=1e-12)
    np.testing.assert_allclose(vec, axis * angle[:, None], atol=1e-12)


def test_knowledge_metrics_count_only_records_with_an_estimate():
    n = 100
    records = {"rate_error_body_rad_s": np.zeros((n, 3)), "attitude_error_rad": np.full(n, 2e-4),
               "mode": np.full(n, 2, np.int16), "eclipse": np.r_[np.zeros(60, bool), np.ones(40, bool)],
               "ad_status": np.full(n, AD_FINE, np.int8)}
    records["rate_error_body_rad_s"][:, 0] = 5e-4
    records["ad_status"][:10] = AD_NONE  # identity attitude, pi error: not an estimate
    records["attitude_error_rad"][:10] = math.pi
    records["ad_status"][10:20] = AD_COARSE
    modes = ("off", "detumble", "nominal", "spin", "despin", "safe")
    m = knowledge_metrics(records, modes)
    assert m["attitude_error_p99_rad"] == pytest.approx(2e-4, rel=1e-12)
    assert m["rate_error_rms_rad_s"] == pytest.approx(5e-4, rel=1e-12)
    assert m["estimate_unavailable_fraction"] == 0.1
    assert m["attitude_error_p99_nominal_eclipse"] == pytest.approx(2e-4, rel=1e-12)
    assert m["attitude_error_p99_spin_sun"] is None  # no spin records
    # Met to the letter, but 10 % of the time without an estimate: not met.
    assert m["attitude_knowledge_met"] is False and m["rate_knowledge_met"] is False


def test_star_availability_counts_records_past_one_period_and_a_half():
    # 1 Hz records, a 1 s head: a gap of 1 s is a current solution, 2 s or more is not.
    n = 10
    records = {"rate_error_body_rad_s": np.zeros((n, 3)), "attitude_error_rad": np.zeros(n),
               "mode": np.array([2] * 6 + [3] * 4, np.int16), "eclipse": np.zeros(n, bool),
               "ad_status": np.full(n, AD_FINE, np.int8),
               "star_gap_s": np.array([4.0, 0.0, 1.0, 2.0, 3.0, 0.0, 1.0, 1.0, 5.0, 0.0])}
    modes = ("off", "detumble", "nominal", "spin", "despin", "safe")
    m = knowledge_metrics(records, modes, star_period_s=1.0)
    assert m["star_unavailable_fraction_nominal"] == pytest.approx(3 / 6)  # 4, 2 and 3 s
    assert m["star_unavailable_fraction_spin"] == pytest.approx(1 / 4)
    assert m["star_gap_max_s"] == 5.0
    assert knowledge_metrics(records, modes)["star_gap_max_s"] is None  # no head fitted


# ---------------------------------------------------------------- the closed loop


def test_the_oracle_flies_the_truth_and_the_estimate_its_own():
    truth = Simulator(load_scenario("spin", ["estimator.type=truth"], duration_s=120.0)).run()
    assert np.all(truth.records["attitude_error_rad"] < 1e-12)  # the same quaternion, normalised
    est = Simulator(load_scenario("spin", duration_s=120.0)).run()
    err = est.records["attitude_error_rad"]
    status = est.records["ad_status"]
    estimated = (status == AD_COARSE) | (status == AD_FINE)
    # The onboard dipole is off the IGRF-14 truth by up to tens of degrees: the
    # estimate's error is far from zero, but within its claimed 3 sigma most of the
    # time (not always: the model error is not white).
    assert np.min(err[estimated]) > 1e-4
    inside = err[estimated] <= np.linalg.norm(est.records["attitude_sigma3_rad"][estimated], axis=1)
    assert estimated.any() and np.mean(inside) > 0.5
    # The spin flies on the estimate and still meets requirements 5 and 6.
    assert est.summary["spin_settle_time_s"] <= 60.0
    assert abs(est.summary["spin_rate_rpm"] - 1.0) <= 0.02


def test_a_diverged_estimate_sends_the_spacecraft_to_safe_mode():
    # A magnetometer bias of 40 uT on each axis: the measured field is nothing like the
    # onboard model, the innovations blow up and the filter declares itself diverged.
    result = Simulator(load_scenario("nominal", ["magnetometer.bias_t=[4e-5,4e-5,4e-5]"],
                                     duration_s=1200.0)).run()
    reasons = [t["reason"] for t in result.summary["mode_transitions"]]
    assert reasons == ["attitude determination diverged"]
    assert result.summary["final_mode"] == "safe"


def test_a_35_rpm_tumble_is_no_divergence():
    # At 3.7 rad/s the gyro's misalignment (1/3 deg) alone errs by 0.02 rad/s across
    # the axes: a filter that did not allow for it in its process noise declared itself
    # diverged within a minute (measured at 60 s), and the hand-over to nominal then
    # went straight to safe. The estimate is poor at such rates, and says so.
    result = Simulator(load_scenario("detumble", ["controller.detumble_law=bdot_gyro"], duration_s=180.0)).run()
    status = result.records["ad_status"]
    assert not np.any(status == 3)
    assert np.all(status[result.records["t_s"] > 30.0] == AD_COARSE)
