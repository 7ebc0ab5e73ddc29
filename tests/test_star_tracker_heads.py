"""Two star-tracker heads fused in the filter: a 1 rpm spin in which the Earth blinds each head in turn,
and the recommended design flown.

The truth is kinematic (``estimation_truth``): the body spins at 1 rpm about x, and
x stays fixed in ECI, in the plane of a 400 km circular orbit. A head on +x and one
on -x each have the Earth within their exclusion for about half the orbit: the
real ``StarTracker`` heads decide when, from the true geometry, and the real
``AttitudeDetermination`` fuses what they give. With a 15 deg limb margin a head
is blinded when nadir lies within 70.2 + 15 = 85.2 deg of its boresight, so the
two (boresights 180 deg apart) cannot be blinded at once. The gyro carries the
ADIS16460's scale-factor and misalignment errors, which the filter carries in its
state: at 1 rpm they are up to 6e-4 rad/s of rate error.

Requirement 2 (attitude to 1e-3 rad) is asserted on the largest error from 10 s
on (the static start's 0.2 rad error is gone after the first few solutions): the
filter must hold it through every single head's gap, not on a percentile.
Requirement 1 (rates to 1e-3 rad/s) is asserted on the 99th percentile after
600 s, the time the sensitivity states take to converge.
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aosat_mj.loading import load_scenario
from aosat_mj.sensors import SecondStarTrackerParams, StarTracker, StarTrackerParams
from aosat_mj.simulator import Simulator
from controllers.base import SensorReadings
from controllers.estimation import AttitudeDetermination, EstimatorParams
from estimation_truth import ORBIT_RATE_RAD_S, SPIN_RATE_RAD_S, attitude_error_body, kinematic_truth

DT = 0.1  # [s] the control period
R_ORBIT_M = 6778.137e3
EARTH_RADIUS_RAD = math.asin(6378.137e3 / R_ORBIT_M)  # 70.2 deg seen from 400 km
LIMB_RAD = math.radians(15.0)
SUN_ECI = np.array([0.0, 0.6, 0.8])  # 53 deg from both boresights: the Sun never blinds them
# The ADIS16460's limits (+-1 %, +-1 deg) as 3 sigma, in the truth and in the filter's prior.
SCALE_SIGMA, MISALIGNMENT_SIGMA = 0.01 / 3.0, math.radians(1.0 / 3.0)
PARAMS = EstimatorParams(gyro_scale_factor_sigma=SCALE_SIGMA, gyro_misalignment_sigma_rad=MISALIGNMENT_SIGMA)


def heads(seed: int):
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2)]
    return (StarTracker(StarTrackerParams(enabled=True, boresight_body=(-1.0, 0.0, 0.0),
                                          earth_limb_exclusion_rad=LIMB_RAD), rngs[0], head=0),
            StarTracker(SecondStarTrackerParams(enabled=True, earth_limb_exclusion_rad=LIMB_RAD), rngs[1], head=1))


def fly(seed: int, duration_s: float = 5554.0, fitted=(0, 1)):
    """The spin for one orbit with the heads ``fitted`` (0: -x, 1: +x); per step the attitude and
    rate errors, which heads gave a solution, and nadir in body axes."""
    rng = np.random.default_rng(seed)
    k_true = np.diag(SCALE_SIGMA * rng.standard_normal(3))
    k_true += MISALIGNMENT_SIGMA * rng.standard_normal((3, 3)) * (1.0 - np.eye(3))
    truth = kinematic_truth(rng, duration_s, DT, SPIN_RATE_RAD_S, noise_density=PARAMS.gyro_noise_density_rad_s_rthz,
                            rate_random_walk=PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                            bias_sigma_rad_s=PARAMS.initial_bias_sigma_rad_s,
                            mag_sigma_rad=PARAMS.magnetometer_sigma_rad, sun_sigma_rad=PARAMS.sun_sensor_sigma_rad,
                            q0=Rotation.identity(), sensitivity=k_true)
    # The spin's x, held fixed in ECI by the truth's constant body rate about it (to 7e-3 rad
    # over the orbit from the 5e-4 rad/s transverse rates), lies in the orbit plane x-y.
    rot = Rotation.from_quat(np.concatenate([truth.q_bi[:, 1:], truth.q_bi[:, :1]], axis=1))
    phase = ORBIT_RATE_RAD_S * truth.t_s
    nadir_eci = -np.stack([np.cos(phase), np.sin(phase), np.zeros_like(phase)], axis=1)
    nadir_body, sun_body_true = rot.inv().apply(nadir_eci), rot.inv().apply(SUN_ECI)
    rot_bi = rot.as_matrix()
    omega_true = np.asarray(SPIN_RATE_RAD_S)
    ad, trackers = AttitudeDetermination(PARAMS, DT), [h for h in heads(seed) if h.head in fitted]
    q_oi, w_oi = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, ORBIT_RATE_RAD_S])
    q_est, rate_est, seen = [], [], []
    for k, t in enumerate(truth.t_s):
        solutions = tuple(s for s in (h.read(float(t), rot_bi[k], omega_true, sun_body_true[k], False, nadir_body[k],
                                             EARTH_RADIUS_RAD) for h in trackers) if s is not None)
        readings = SensorReadings(float(t), truth.gyro_rad_s[k], truth.mag_body_t[k], truth.sun_body[k],
                                  bool(truth.sun_valid[k]), 0.0, solutions)
        nav = ad.update(readings, truth.b_ref_eci_t[k], truth.sun_ref_eci[k], q_oi, w_oi)
        q_est.append(nav.q_bi_wxyz)
        rate_est.append(nav.omega_body_rad_s)
        seen.append([any(s.head == i for s in solutions) for i in range(2)])
    att = np.linalg.norm(attitude_error_body(np.array(q_est), truth.q_bi), axis=1)
    rate = np.linalg.norm(np.array(rate_est) - omega_true, axis=1)
    return truth.t_s, att, rate, np.array(seen), nadir_body


def test_each_head_is_blinded_in_turn_and_the_filter_holds_requirement_2_through_every_gap():
    t, att, rate, seen, nadir_body = fly(seed=3)
    due = np.isclose(t % 1.0, 0.0) | np.isclose(t % 1.0, 1.0)  # the heads' 1 Hz solutions
    solution = seen[due]
    # Each head is blinded for a long stretch of the orbit: the Earth within 85.2 deg of it.
    for i, boresight in enumerate((-1.0, 1.0)):
        blinded = boresight * nadir_body[due, 0] > math.cos(EARTH_RADIUS_RAD + LIMB_RAD)
        assert 0.4 < blinded.mean() < 0.5
        np.testing.assert_array_equal(solution[:, i], ~blinded)
    # ... and never both: some head gives a solution every second.
    assert solution.any(axis=1).all()
    assert att[t >= 10.0].max() < 1e-3  # requirement 2 at every step
    assert np.percentile(rate[t >= 600.0], 99) < 1e-3  # requirement 1


def test_one_head_alone_loses_requirement_2_in_its_gap():
    # The +x head alone: in its 40-minute gap the gyro carries the attitude, and the error
    # grows past requirement 2 (the two-head flight above, same seed, never does).
    t, att, _, seen, _ = fly(seed=3, fitted=(1,))
    due = np.isclose(t % 1.0, 0.0) | np.isclose(t % 1.0, 1.0)
    assert np.diff(np.flatnonzero(seen[due, 1])).max() > 2400  # [s] its longest gap
    assert att[t >= 10.0].max() > 1e-3


@pytest.mark.parametrize("seed", [1, 2])
def test_recommended_design_flown_learns_the_gyro_and_meets_requirements_1_and_2(seed):
    # The `spin` scenario (nominal, spin-up at 10 s, 1 rpm) for 20 minutes on the recommended
    # design: the spin-up's changing rate separates K omega from the bias, and the spin axis's
    # column of K (its scale factor and the two misalignments into y and z) converges to the
    # drawn truth within a tenth of the prior's 1 sigma (5.8e-4; 4 seeds gave at most 2.7e-4).
    sim = Simulator(load_scenario("spin", ["scenario.design=recommended"], duration_s=1200.0, seed=seed))
    result = sim.run()
    k_true = np.asarray(sim.sensors.gyro.mounting) - np.eye(3)
    k_est = result.records["gyro_sensitivity_est"][-1]
    np.testing.assert_allclose(k_est[:, 0], k_true[:, 0], rtol=0, atol=0.1 * MISALIGNMENT_SIGMA)
    assert result.summary["rate_knowledge_met"] and result.summary["attitude_knowledge_met"]
