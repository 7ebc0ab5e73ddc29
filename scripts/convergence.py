#!/usr/bin/env python3
"""Convergence study of the integrator and timestep for tumbling phases; prints JSON.

The torque-free 35 rpm tumble on all three axes (docs/physics.md section 10) is
flown through the Simulator with every disturbance and actuator off, for each
integrator and physics timestep, and compared at the end with a DOP853
(rtol 1e-11) integration of the gyrostat equations (aosat_mj.reference):
attitude error [rad], body-rate error [rad/s], ECI angular-momentum drift and
kinetic-energy drift (relative), and the wall time per simulated orbit.
Halve the step until the answer stops changing; docs/validation.md records the table.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from aosat_mj.loading import load_scenario
from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.physics.model import build_model, mass_properties
from aosat_mj.truth.orbit_environment import orbit_period_s
from aosat_mj.reference import attitude_error_rad, torque_free_gyrostat
from aosat_mj.simulator import Simulator

ORBIT_S = orbit_period_s(load_scenario("tumble").orbit)  # [s]
OMEGA0_RPM = 35.0
QUIET = ["disturbances.gravity_gradient=false", "disturbances.drag=false", "disturbances.srp=false",
         "gyro.perfect=true", "magnetometer.perfect=true", "sun_sensor.perfect=true"]


def run_case(integrator: str, dt: float, duration: float, reference) -> dict:
    control = 0.1 if abs(0.1 / dt - round(0.1 / dt)) < 1e-9 else dt * round(0.1 / dt)
    overrides = QUIET + [f"physics.timestep_s={dt}", f"physics.control_period_s={control}",
                         f'physics.integrator="{integrator}"', "recording.decimation=1000000"]
    scenario = load_scenario("tumble", overrides, duration_s=duration)
    sim = Simulator(scenario)
    t0 = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - t0
    row = {"integrator": integrator, "timestep_s": dt, "duration_s": duration,
           "wall_s_per_orbit": wall * ORBIT_S / duration, "error": result.error}
    if result.error:
        return row
    rec = result.records
    q_ref, w_ref = reference
    h, e = rec["h_total_eci_nms"], rec["kinetic_energy_j"]
    row.update({
        "attitude_error_rad": float(attitude_error_rad(rec["q_bi_wxyz"][-1], q_ref)),
        "rate_error_rad_s": float(np.linalg.norm(rec["omega_bi_body_rad_s"][-1] - w_ref)),
        "momentum_drift_rel": float(np.linalg.norm(h[-1] - h[0]) / np.linalg.norm(h[0])),
        "energy_drift_rel": float(abs(e[-1] - e[0]) / e[0]),
    })
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=ORBIT_S, help="simulated time [s] (one orbit)")
    parser.add_argument("--timesteps", type=float, nargs="+", default=[0.04, 0.02, 0.01, 0.005, 0.0025])
    parser.add_argument("--integrators", nargs="+", default=["RK4", "implicitfast", "Euler"])
    args = parser.parse_args(argv)

    aosat = build_model()
    inertia = mass_properties(aosat).inertia_body_kgm2
    omega0 = np.full(3, OMEGA0_RPM * RAD_S_PER_RPM)
    # The simulator starts from the orbit frame at the epoch; the reference from the same attitude.
    sim0 = Simulator(load_scenario("tumble", QUIET, duration_s=1.0))
    q0 = sim0.data.qpos[3:7].copy()
    q_ref, w_ref = torque_free_gyrostat(inertia, aosat.wheel_inertia_kgm2, omega0,
                                        np.array([0.0, args.duration]), q0_wxyz=q0)
    reference = (q_ref[-1], w_ref[-1])
    rows = []
    for integrator in args.integrators:
        for dt in args.timesteps if integrator == "RK4" else args.timesteps[-2:]:
            rows.append(run_case(integrator, dt, args.duration, reference))
    print(json.dumps({"case": f"torque-free {OMEGA0_RPM} rpm on all axes", "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
