"""Shared helpers of the simulator tests: an outside reference, written without the code under test."""

from __future__ import annotations

import math

import numpy as np

from aosat_mj.loading import scenario_from_dict
from aosat_mj.physics.model import build_model, mass_properties
from aosat_mj.records import STEP_FIELDS
from aosat_mj.reference import torque_free_gyrostat
from aosat_mj.simulator import Simulator

RPM = math.pi / 30.0  # [rad/s per rpm]
TUMBLE_RPM = 35.0  # [rpm] on each body axis, the paper's de-tumble case
# Table 1, requirement 2: attitude knowledge to 0.001 rad. The simulated truth
# must be better than what the flight software is asked to know.
ATTITUDE_KNOWLEDGE_RAD = 1e-3
RECORD_FIELDS = {name: f.shape for name, f in STEP_FIELDS.items()}
DERIVED_FIELDS = {"q_bo_wxyz": (4,), "omega_bo_body_rad_s": (3,), "euler321_bo_rad": (3,),
                  "nadir_body": (3,)}
NO_DISTURBANCES = {"gravity_gradient": False, "drag": False, "srp": False}


# --------------------------------------------------------------------------
# Helpers: an outside reference, written without the code under test
# --------------------------------------------------------------------------


def system_inertia_and_rotor():
    """System inertia about the CoM in body axes [kg m^2] and rotor axial inertia [kg m^2]."""
    aosat = build_model()
    return mass_properties(aosat).inertia_body_kgm2, aosat.wheel_inertia_kgm2


def gyrostat_reference(inertia_kgm2, rotor_axial_kgm2, omega0_body_rad_s, q0_wxyz, t_eval_s,
                       wheel_speed0_rad_s=0.0, rtol=1e-11):
    """Torque-free gyrostat by DOP853 (aosat_mj.reference: scipy, not MuJoCo).

    Returns body rates (N, 3) [rad/s], q_BI (N, 4) and the rotor's absolute axial
    momentum a [N m s].
    """
    q, omega = torque_free_gyrostat(inertia_kgm2, rotor_axial_kgm2,
                                    np.asarray(omega0_body_rad_s, float), t_eval_s,
                                    q0_wxyz=np.asarray(q0_wxyz, float),
                                    wheel_speed0_rad_s=wheel_speed0_rad_s, rtol=rtol, atol=1e-14)
    a = rotor_axial_kgm2 * (float(omega0_body_rad_s[0]) + wheel_speed0_rad_s)
    return omega, q, a


def quat_to_matrix(q_wxyz):
    """Body-to-reference rotation matrices (N, 3, 3) of scalar-first quaternions (N, 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q_wxyz, float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def tumble_scenario(duration_s, **sections):
    """35 rpm on every body axis, actuators off, every disturbance off; default physics."""
    data = {
        "scenario": {"name": "torque-free", "duration_s": duration_s},
        "initial": {"omega_body_rpm": [TUMBLE_RPM] * 3, "rate_frame": "inertial"},
        "disturbances": dict(NO_DISTURBANCES),
    }
    for name, table in sections.items():
        data.setdefault(name, {}).update(table)
    return scenario_from_dict(data)


def run_against_reference(scenario):
    """Run ``scenario``, and the DOP853 gyrostat from its first record at the record times."""
    result = Simulator(scenario).run()
    assert result.error is None
    rec = result.records
    inertia, ja = system_inertia_and_rotor()
    omega_ref, q_ref, _ = gyrostat_reference(inertia, ja, rec["omega_bi_body_rad_s"][0],
                                             rec["q_bi_wxyz"][0], rec["t_s"],
                                             rec["wheel_speed_rpm"][0] * RPM)
    return rec, omega_ref, q_ref, result.summary
