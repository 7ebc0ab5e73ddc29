"""The composition root of the flight software: a scenario in, what flies out.

The flight software knows what the scenario's ``[flight]`` section says (the
nominal inertia, the planned orbit, the coil and wheel limits), never the
truth model. The gains that are derived from that knowledge and that the
scenario leaves out (``bdot.k``, ``spin.inertia_xx_kgm2``,
``despin.inertia_xx_kgm2``, ``bdot_bang_bang.max_dipole_am2``) are filled in
here, once.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from aosat_mj.constants import GEOMAGNETIC_DIPOLE_TILT_2025_RAD, R_EARTH_EQ_M
from aosat_mj.orbit import mean_motion_rad_s
from controllers.base import ConstantController, OffController
from controllers.bdot import bdot_gain_avanzini
from controllers.flight import FlightSoftware, as_flight_software
from controllers.laws import ModeController, make_law
from controllers.mode_manager import ModeManager

if TYPE_CHECKING:
    from aosat_mj.config import FlightSection, Scenario


def bdot_gain_nms(flight: FlightSection) -> float:
    """The B-dot gain k* = 2 n (1 + sin xi_m) J_min [N m s] for what the flight software knows.

    n is the mean motion of the circular orbit at ``flight.altitude_km``;
    xi_m, the orbit's inclination to the geomagnetic equator, is taken at its
    upper bound, ``flight.inclination_deg`` plus the tilt of the IGRF-14
    dipole at 2025.0 (9.21 deg: the dipole turns with the Earth, so xi_m
    swings daily by +-tilt; the upper bound gives the larger gain);
    J_min = ``flight.j_min_kgm2``. Source: Avanzini and Giulietti, "Magnetic
    detumbling of a rigid spacecraft", J. Guidance, Control, and Dynamics
    35(4), 2012 (``controllers.bdot.bdot_gain_avanzini``). The defaults give
    2.6997e-5 N m s.
    """
    n = float(mean_motion_rad_s(R_EARTH_EQ_M + flight.altitude_km * 1e3))
    xi_m = math.radians(flight.inclination_deg) + GEOMAGNETIC_DIPOLE_TILT_2025_RAD
    return bdot_gain_avanzini(n, xi_m, flight.j_min_kgm2)


def flight_gains(scenario: Scenario) -> dict:
    """The gains of each law's section, with what is not given derived from ``[flight]``.

    Returns ``{"detumble", "bdot", "bdot_bang_bang", "nominal", "spin",
    "despin"}``: the scenario's sections, those with a field left None
    replaced by a copy with it filled in.
    """
    f = scenario.flight
    bdot, bang, spin, despin = scenario.bdot, scenario.bdot_bang_bang, scenario.spin, scenario.despin
    if bdot.k is None:
        bdot = dataclasses.replace(bdot, k=bdot_gain_nms(f))
    if bang.max_dipole_am2 is None:
        bang = dataclasses.replace(bang, max_dipole_am2=f.max_dipole_am2)
    if spin.inertia_xx_kgm2 is None:
        spin = dataclasses.replace(spin, inertia_xx_kgm2=f.j_xx_kgm2)
    if despin.inertia_xx_kgm2 is None:
        despin = dataclasses.replace(despin, inertia_xx_kgm2=f.j_xx_kgm2)
    return {"detumble": scenario.detumble, "bdot": bdot, "bdot_bang_bang": bang,
            "nominal": scenario.nominal, "spin": spin, "despin": despin}


def build_flight_software(scenario: Scenario) -> FlightSoftware:
    """What flies the scenario (``controller.type``), behind the ``FlightSoftware`` interface.

    "acs": the mode manager (thresholds from ``[mode_manager]``, the spin
    target from ``[spin]``, the wheel's top speed from ``[flight]``) with the
    law of each mode; "constant": fixed commands; "off": actuators off. The
    last two fly under a manager that takes every commanded mode.
    """
    c = scenario.controller
    if c.type == "acs":
        gains = flight_gains(scenario)
        detumble_section = {"pd": "detumble", "bdot_fd": "bdot", "bdot_gyro": "bdot",
                            "bdot_bang_bang": "bdot_bang_bang"}[c.detumble_law]
        laws = {
            "detumble": make_law("detumble", detumble=c.detumble_law, gains=gains[detumble_section]),
            "nominal": make_law("nominal", gains=gains["nominal"]),
            "spin": make_law("spin", gains=gains["spin"]),
            "despin": make_law("despin", gains=gains["despin"]),
        }
        manager = ModeManager(scenario.mode_manager, initial_mode=scenario.initial.mode,
                              spin_rate_rpm=scenario.spin.spin_rate_rpm,
                              wheel_max_speed_rpm=scenario.flight.wheel_max_speed_rpm)
        return FlightSoftware(manager, ModeController(laws))
    if c.type == "constant":
        controller = ConstantController(c.dipole_body_am2, c.wheel_torque_bus_nm)
    else:
        controller = OffController()
    return as_flight_software(controller, scenario.initial.mode)
