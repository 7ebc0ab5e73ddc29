"""Long physics checks of the simulator (``pytest -m slow``): one orbit of free tumble,
and the gravity-gradient pitch libration.

Tolerances and their reasons are stated in each test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aosat_mj.loading import scenario_from_dict
from aosat_mj.physics.model import build_model, mass_properties
from aosat_mj.truth.orbit import MU_EARTH_M3_S2, R_EARTH_EQ_M, orbital_period_s
from aosat_mj.simulator import Simulator

try:  # pytest's default (prepend) import mode puts tests/ on sys.path
    from test_simulator import (ATTITUDE_KNOWLEDGE_RAD, attitude_error_rad, run_against_reference,
                                tumble_scenario)
except ImportError:  # tests/ made a package
    from tests.test_simulator import (ATTITUDE_KNOWLEDGE_RAD, attitude_error_rad,
                                      run_against_reference, tumble_scenario)

pytestmark = pytest.mark.slow


def test_torque_free_tumble_one_orbit_at_2_5_ms():
    # The one-orbit check: 35 rpm on all axes, no torque, one orbit at 400 km
    # (5553.6 s), dt = 0.0025 s fixed. adaptive_step = false switches the
    # rate-adaptive rule off: at its default it takes 10-11 steps per 0.1 s at
    # 35 rpm whatever timestep_s says (test_timestep_setting_is_the_step_taken_at_35_rpm
    # in test_simulator.py). Measured: attitude 3.7e-5 rad and momentum drift
    # 2.6e-9 of |H| against DOP853 at rtol 1e-11 (~30 s simulation, ~10 s reference).
    period = orbital_period_s(R_EARTH_EQ_M + 400e3)
    np.testing.assert_allclose(period, 5553.6, atol=0.1)
    duration = round(period, 1)
    scenario = tumble_scenario(duration, physics={"timestep_s": 0.0025, "control_period_s": 0.1,
                                                  "adaptive_step": False})
    rec, omega_ref, q_ref, summary = run_against_reference(scenario)
    assert summary["physics_steps"] == round(duration / 0.0025)
    h = rec["h_total_eci_nms"]
    # RK4's momentum error at 2.5 ms is 256x below that at 10 ms (2.7e-6 per
    # orbit): 1e-8 of |H| = 0.18 N m s.
    drift = np.linalg.norm(h - h[0], axis=1) / np.linalg.norm(h[0])
    assert drift.max() < 1e-8
    energy = rec["kinetic_energy_j"]
    assert np.max(np.abs(energy - energy[0])) / energy[0] < 1e-8
    # Table 1 req. 2 (0.001 rad knowledge): the truth must be better than that.
    assert attitude_error_rad(rec["q_bi_wxyz"], q_ref).max() < ATTITUDE_KNOWLEDGE_RAD


# --------------------------------------------------------------------------
# Gravity-gradient pitch libration
# --------------------------------------------------------------------------


def zero_crossings_s(t_s, x):
    """Times [s] where x changes sign, by linear interpolation (x'' ~ -x vanishes there)."""
    i = np.flatnonzero(np.sign(x[:-1]) != np.sign(x[1:]))
    return t_s[i] - x[i] * (t_s[i + 1] - t_s[i]) / (x[i + 1] - x[i])


def libration_period_s(t_s, angle_rad):
    """Period [s] from a least-squares line through the zero crossings (half a period apart)."""
    crossings = zero_crossings_s(t_s, angle_rad)
    assert len(crossings) >= 3
    half_period = np.polyfit(np.arange(len(crossings)), crossings, 1)[0]
    return 2.0 * half_period


PITCH0_DEG = 1.5  # [deg] small offset about the orbit normal, at rest in the orbit frame

# Orbit frame O: o1 along-track, o2 = -orbit normal, o3 nadir; R_BO = Rz(yaw) Ry(pitch) Rx(roll).
# Body z (the minimum axis, 0.0064 kg m^2) goes along nadir in both cases.
CASES = {
    # Yaw 90 deg: body x = o2, body y = -o1. J_normal = J_xx > J_along = J_yy >
    # J_nadir = J_zz: the Lagrange region, stable in pitch and in roll/yaw. The
    # libration about o2 = body x is the 3-2-1 roll (index 2), exactly.
    "x-normal": {"euler_deg": (90.0, 0.0, PITCH0_DEG), "index": 2, "axes": (1, 0, 2),
                 "rotor_on_normal": True},
    # Zero Euler angles: body y = o2, the 3-2-1 pitch is the libration angle.
    # J_along = J_xx > J_normal = J_yy: roll/yaw are (weakly) unstable, but a motion
    # started in the plane stays in it to rounding for these 1.6 periods.
    "y-normal": {"euler_deg": (0.0, PITCH0_DEG, 0.0), "index": 1, "axes": (0, 1, 2),
                 "rotor_on_normal": False},
}


def libration_run(case, control_period_s, timestep_s, periods=1.6):
    aosat = build_model()
    inertia = np.diag(mass_properties(aosat).inertia_body_kgm2)
    along, normal, nadir = (inertia[i] for i in case["axes"])
    n = math.sqrt(MU_EARTH_M3_S2 / (R_EARTH_EQ_M + 400e3) ** 3)
    closed_form = 2 * math.pi / (n * math.sqrt(3 * (along - nadir) / normal))
    scenario = scenario_from_dict({
        "scenario": {"name": "libration", "duration_s": round(periods * closed_form)},
        "orbit": {"altitude_km": 400.0, "eccentricity": 0.0},
        # Fixed steps, so that the timestep named is the one taken.
        "physics": {"timestep_s": timestep_s, "control_period_s": control_period_s,
                    "adaptive_step": False},
        "initial": {"rate_frame": "orbit", "omega_body_rpm": [0.0, 0.0, 0.0],
                    "euler321_bo_deg": list(case["euler_deg"])},
        "disturbances": {"gravity_gradient": True, "drag": False, "srp": False}})
    result = Simulator(scenario).run()
    assert result.error is None
    return result.records, closed_form, (along, normal, nadir, n, aosat.wheel_inertia_kgm2)


@pytest.mark.parametrize("name", list(CASES))
def test_gravity_gradient_pitch_libration_period(name):
    case = CASES[name]
    rec, closed_form, (along, normal, nadir, n, ja) = libration_run(case, 1.0, 0.1)
    euler = rec["euler321_bo_rad"]
    angle = euler[:, case["index"]]
    period = libration_period_s(rec["t_s"], angle)
    # Small-amplitude closed form (Hughes 1986, ch. 9):
    # 2 pi / (n sqrt(3 (J_along - J_nadir) / J_normal)), about 3549 s. Within 1 %.
    assert abs(period / closed_form - 1) < 0.01, (period, closed_form)

    # Tighter, with the two effects the small-amplitude formula leaves out:
    # - J_normal * theta'' = -(3/2) n^2 (J_along - J_nadir) sin(2 theta) is a pendulum
    #   in 2 theta: the period grows by (2 theta0)^2 / 16 + 11 (2 theta0)^4 / 3072 (1.7e-4);
    # - with the wheel axis on the orbit normal, the free rotor keeps its absolute spin
    #   and does not librate: J_normal -> J_normal - J_a (-3.4e-4 on the period).
    # What is left is the 1 s hold of the torque (measured 1.1e-6, 5e-7 at 0.5 s): 1e-5.
    phi0 = 2 * math.radians(PITCH0_DEG)
    normal_eff = normal - ja if case["rotor_on_normal"] else normal
    refined = (2 * math.pi / (n * math.sqrt(3 * (along - nadir) / normal_eff))
               * (1 + phi0**2 / 16 + 11 * phi0**4 / 3072))
    assert abs(period / refined - 1) < 1e-5, (period, refined, closed_form)
    # A planar motion: the other two angles stay at their start to rounding.
    others = [i for i in range(3) if i != case["index"]]
    start = np.deg2rad(np.array(case["euler_deg"])[others])
    assert np.abs(euler[:, others] - start).max() < 1e-9  # [rad], measured 3e-14
    # Amplitude: the held torque lags by half a period and feeds the motion a
    # little (measured +0.4 % over the run at 1 s); within 1 %.
    np.testing.assert_allclose(np.abs(angle).max(), math.radians(PITCH0_DEG), rtol=0.01)

    # Converged in the step: halving the control period (and the step) moves the
    # measured period by 6e-7 relative; 2e-6 is held.
    rec_half, _, _ = libration_run(case, 0.5, 0.05)
    period_half = libration_period_s(rec_half["t_s"], rec_half["euler321_bo_rad"][:, case["index"]])
    assert abs(period_half / period - 1) < 2e-6
