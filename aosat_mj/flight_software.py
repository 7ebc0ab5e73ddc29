"""The composition root of the flight software: a scenario in, what flies out.

The flight software knows what the scenario's ``[flight]`` section says (the
nominal inertia, the planned orbit, the coil and wheel limits), never the
truth model. The gains that are derived from that knowledge and that the
scenario leaves out (``bdot.k``, ``spin.inertia_xx_kgm2``,
``despin.inertia_xx_kgm2``, ``bdot_bang_bang.max_dipole_am2``, the
``momentum`` section's rate, inertia and coil limit) are filled in
here, once.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from typing import TYPE_CHECKING

from aosat_mj.constants import GEOMAGNETIC_DIPOLE_TILT_2025_RAD, R_EARTH_EQ_M
from controllers.base import ConstantController, OffController
from controllers.coil_command import CoilDriver
from controllers.ephemeris import OnboardEphemeris
from controllers.estimation import AttitudeDetermination
from controllers.navigation import OnboardNavigator
from controllers.bdot import bdot_gain_avanzini
from controllers.momentum import MomentumGains, momentum_gain_per_s
from aosat_mj.truth.environment import decimal_year_from_jd, julian_date_from_iso
from aosat_mj.truth.geomagnetic import igrf14_coefficients
from aosat_mj.oracle import TruthNavigator
from aosat_mj.plugins import build_user_controller, build_user_law
from aosat_mj.truth.orbit import TwoBodyOrbit, mean_motion_rad_s
from aosat_mj.truth.orbit_environment import orbit_elements
from controllers.flight import FlightSoftware, Navigator, as_flight_software
from controllers.laws import DETUMBLE_LAWS, NOMINAL_LAWS, ModeController, gains_section, make_law
from controllers.mode_manager import ModeManager

if TYPE_CHECKING:
    from aosat_mj.config import FlightSection, Scenario


def _gain_orbit(flight: FlightSection) -> tuple[float, float]:
    """(n [rad/s], xi_m [rad]) the derived de-tumble gains assume (``bdot_gain_nms``)."""
    n = float(mean_motion_rad_s(R_EARTH_EQ_M + flight.altitude_km * 1e3))
    return n, math.radians(flight.inclination_deg) + GEOMAGNETIC_DIPOLE_TILT_2025_RAD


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
    return bdot_gain_avanzini(*_gain_orbit(flight), flight.j_min_kgm2)


def momentum_gains(flight: FlightSection, gains: MomentumGains) -> MomentumGains:
    """The momentum laws' gains with what is not given taken from ``flight``.

    k = 2 n (1 + sin xi_m) with n and xi_m as in ``bdot_gain_nms``; the
    inertia (j_xx, j_yy, j_min), J_min taken about body z (the long axis);
    the coil limit ``flight.max_dipole_am2``.
    """
    fill = {}
    if gains.k_per_s is None:
        fill["k_per_s"] = momentum_gain_per_s(*_gain_orbit(flight))
    if gains.inertia_kgm2 is None:
        fill["inertia_kgm2"] = (flight.j_xx_kgm2, flight.j_yy_kgm2, flight.j_min_kgm2)
    if gains.max_dipole_am2 is None:
        fill["max_dipole_am2"] = flight.max_dipole_am2
    return dataclasses.replace(gains, **fill) if fill else gains


def flight_gains(scenario: Scenario) -> dict:
    """The gains of each law's section, with what is not given derived from ``[flight]``.

    Returns ``{"detumble", "bdot", "bdot_bang_bang", "momentum", "nominal",
    "spin", "despin"}``: the scenario's sections, those with a field left
    None replaced by a copy with it filled in.
    """
    f = scenario.flight
    bdot, bang, spin, despin = scenario.bdot, scenario.bdot_bang_bang, scenario.spin, scenario.despin
    if bdot.k is None:
        bdot = dataclasses.replace(bdot, k=bdot_gain_nms(f))
    if bang.max_dipole_am2 is None:
        bang = dataclasses.replace(bang, max_dipole_am2=f.max_dipole_am2)
    momentum = momentum_gains(f, scenario.momentum)
    pointing = scenario.pointing
    if pointing.wheel_inertia_kgm2 is None:
        pointing = dataclasses.replace(pointing, wheel_inertia_kgm2=f.wheel_inertia_kgm2)
    if spin.inertia_xx_kgm2 is None:
        spin = dataclasses.replace(spin, inertia_xx_kgm2=f.j_xx_kgm2)
    if spin.axis_hold_inertia_kgm2 is None:
        spin = dataclasses.replace(spin, axis_hold_inertia_kgm2=(f.j_xx_kgm2, f.j_yy_kgm2, f.j_min_kgm2))
    if despin.inertia_xx_kgm2 is None:
        despin = dataclasses.replace(despin, inertia_xx_kgm2=f.j_xx_kgm2)
    return {"detumble": scenario.detumble, "bdot": bdot, "bdot_bang_bang": bang, "momentum": momentum,
            "nominal": scenario.nominal, "pointing": pointing, "spin": spin, "despin": despin}


def build_flight_software(scenario: Scenario) -> FlightSoftware:
    """What flies the scenario (``controller.type``), behind the ``FlightSoftware`` interface.

    "acs": the mode manager (thresholds from ``[mode_manager]``, the spin
    target from ``[spin]``, the wheel's top speed from ``[flight]``) with the
    law of each mode (a user's own where ``<mode>_law = "python"``); "python":
    what ``controller.factory`` makes (``aosat_mj.plugins``); "constant": fixed commands; "off": actuators off.
    The last three fly under a manager that takes every commanded mode
    (unless the factory returns a whole ``FlightSoftware``).
    """
    c = scenario.controller
    if c.type == "acs":
        gains = flight_gains(scenario)
        shipped = {
            "detumble": lambda: make_law("detumble", detumble=c.detumble_law,
                                         gains=gains[gains_section(DETUMBLE_LAWS[c.detumble_law])]),
            "nominal": lambda: make_law("nominal", nominal=c.nominal_law,
                                        gains=gains[gains_section(NOMINAL_LAWS[c.nominal_law])]),
            "spin": lambda: make_law("spin", gains=gains["spin"]),
            "despin": lambda: make_law("despin", gains=gains["despin"]),
        }
        laws = {mode: build_user_law(scenario, mode) if getattr(c, f"{mode}_law") == "python" else make()
                for mode, make in shipped.items()}
        manager = ModeManager(scenario.mode_manager, initial_mode=scenario.initial.mode,
                              spin_rate_rpm=scenario.spin.spin_rate_rpm,
                              wheel_max_speed_rpm=scenario.flight.wheel_max_speed_rpm)
        return FlightSoftware(manager, ModeController(laws), build_navigator(scenario), build_coil_driver(scenario))
    if c.type == "python":
        controller = build_user_controller(scenario)
    elif c.type == "constant":
        controller = ConstantController(c.dipole_body_am2, c.wheel_torque_bus_nm)
    else:
        controller = OffController()
    return as_flight_software(controller, scenario.initial.mode, build_navigator(scenario),
                              build_coil_driver(scenario))


def build_coil_driver(scenario: Scenario) -> CoilDriver:
    """The magnetorquer driver: the coil limit the software assumes and how it copes with the coils' field.

    Its calibration of the coupling matrix is the magnetometer's true one
    times (1 + ``flight.coil_calibration_error``): a ground calibration, with
    its error.
    """
    f = scenario.flight
    coupling = np.reshape(scenario.magnetometer.coil_coupling_t_per_am2, (3, 3))
    return CoilDriver(f.max_dipole_am2, f.coil_interference, coupling * (1.0 + f.coil_calibration_error),
                      f.duty_cycle_steps)


#: The seed stream of the ground's upload error (the sensors draw from streams 0-3).
UPLOAD_STREAM = 16


def uploaded_state(scenario: Scenario) -> tuple[float, np.ndarray, np.ndarray]:
    """The state vector the ground uploads: epoch [JD], ECI position [m] and velocity [m/s].

    The true state at the epoch plus a Gaussian error of
    ``flight.orbit_position_error_m`` and ``flight.orbit_velocity_error_m_s``
    per ECI axis, drawn from the scenario's seed (its own stream, so that no
    sensor setting shifts it) and kept within 3 sigma, so that every seed's state
    is an orbit (``limits.MAX_UPLOAD_*``).
    """
    jd0 = julian_date_from_iso(scenario.orbit.epoch_utc)
    r, v = TwoBodyOrbit(orbit_elements(scenario.orbit)).state_eci(np.zeros(1))
    rng = np.random.default_rng(np.random.SeedSequence(scenario.scenario.seed, spawn_key=(UPLOAD_STREAM,)))
    f = scenario.flight
    return (jd0, r[0] + f.orbit_position_error_m * np.clip(rng.standard_normal(3), -3.0, 3.0),
            v[0] + f.orbit_velocity_error_m_s * np.clip(rng.standard_normal(3), -3.0, 3.0))


def build_navigator(scenario: Scenario) -> Navigator:
    """What tells the flight software its attitude (``estimator.type``).

    "mekf": the onboard navigation (``controllers.navigation.OnboardNavigator``):
    the ephemeris propagated from the uploaded state vector, with the IGRF-14
    to ``flight.field_degree`` at the epoch as its field, and the attitude
    determination of ``[estimator]``. "truth": the simulation's oracle
    (``aosat_mj.oracle.TruthNavigator``).
    """
    if scenario.estimator.type == "truth":
        return TruthNavigator()
    jd0, r0, v0 = uploaded_state(scenario)
    g, h = igrf14_coefficients(float(decimal_year_from_jd(jd0)), scenario.flight.field_degree)
    period = scenario.physics.control_period_s
    return OnboardNavigator(OnboardEphemeris(jd0, r0, v0, g, h, period),
                            AttitudeDetermination(scenario.estimator, period,
                                                  coil_compensated=scenario.flight.coil_interference == "compensate"))
