"""What every scenario key may be: its range, or the words it may be, and for a safety limit its ceiling.

One table (``rules()``), read three ways: each section checks its values against it when
it is built (``check_fields``), ``aosat_mj.scenario_keys`` joins it with the sections'
dataclasses (type, default) into the list of every key that docs/keys.md shows, and the
fuzzer draws values at and just past every bound, for many seeds.

A key's unit comes from its name (``_s`` seconds, ``_rad_s`` rad/s, ``_kgm2`` kg m^2:
the project names units). What it may be is declared here, in ``_declared``, with the
reason where physics gives one; the numbers and their sources are in ``aosat_mj.limits``.
A rule that joins two keys (a perigee above 100 km, a period on the control grid, a bed
that fits its chamber) is its section's own ``__post_init__``'s, and names the key the
user wrote. A key with no rule
here is checked by the class that holds it, or takes any finite value of its type.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from aosat_mj import constants, limits
from aosat_mj.errors import require
from controllers.checks import POSITIVE, Bound


def check_value(path: str, value: Any) -> None:
    """ConfigError "PATH = VALUE is not allowed: expected ..." unless ``value`` is what key
    ``path`` may be (a key with no rule takes anything its type allows)."""
    rule = rules().get(path)
    if rule is None or value is None:  # None: an optional value not given
        return
    if isinstance(rule, tuple):
        require(value in rule, path, value, " or ".join(map(repr, rule)))
        return
    if hasattr(value, "tolist"):  # a NumPy array or scalar, from Python
        value = value.tolist()
    require(rule.allows(value), path, list(value) if isinstance(value, tuple) else value,
            rule.expected(path, value))


_RULES: dict | None = None


def rules() -> dict[str, Bound | tuple[str, ...]]:
    """What each key may be, ``{"section.name": rule}``: a Bound, or a tuple of the strings it may be."""
    global _RULES
    if _RULES is None:
        _RULES = _declared()
    return _RULES


def _declared() -> dict[str, Bound | tuple[str, ...]]:
    from aosat_mj.designs import DESIGN_NAMES
    from controllers.mode_manager import MODES

    # A 1U CubeSat's principal moments are ~2e-3 kg m^2, a 12U's ~0.2; the gains derived from
    # them stay normal numbers across this range.
    INERTIA = Bound(1e-6, 100.0, why="a chip-sat's to a small satellite's")
    angle = Bound(-limits.MAX_ANGLE_DEG, limits.MAX_ANGLE_DEG)
    altitude = Bound(limits.MIN_PERIGEE_ALTITUDE_KM, limits.MAX_ALTITUDE_KM, low_open=True,
                     why="above the atmosphere, inside the Earth's Hill sphere")
    return {
        "scenario.duration_s": POSITIVE,
        "scenario.seed": Bound(0, limits.SEED_MAX),
        "scenario.stop_on_mode": ("", *MODES),
        "scenario.design": DESIGN_NAMES,
        "orbit.altitude_km": altitude,
        "orbit.eccentricity": Bound(0.0, 1.0, high_open=True, why="a closed orbit"),
        "orbit.inclination_deg": Bound(0.0, 180.0),
        "orbit.raan_deg": angle,
        "orbit.arg_perigee_deg": angle,
        "orbit.arg_latitude_deg": angle,
        "physics.timestep_s": POSITIVE,
        "physics.control_period_s": POSITIVE,
        "physics.integrator": limits.INTEGRATORS,
        "physics.adaptive_reference_rate_rad_s": Bound(*limits.ADAPTIVE_RATE_RANGE_RAD_S),
        "physics.max_momentum_drift": Bound(
            0.0, limits.MAX_MOMENTUM_DRIFT_CEILING, low_open=True, ceiling=True,
            why="a run whose angular momentum drifts further from what the torques explain is not physics"),
        "physics.max_rotation_per_step_rad": Bound(
            0.0, limits.MAX_ROTATION_PER_STEP_CEILING_RAD, low_open=True, ceiling=True,
            why="past a radian a step, the integrator's error is of the order of the motion"),
        "contacts.timestep_s": POSITIVE,
        "contacts.integrator": limits.INTEGRATORS,
        "contacts.solver": ("CG", "Newton", "PGS"),
        "contacts.cone": ("elliptic", "pyramidal"),
        "contacts.iterations": Bound(1, limits.MAX_SOLVER_ITERATIONS),
        "contacts.tolerance": Bound(0.0, 1.0, low_open=True, why="a relative residual"),
        "initial.omega_body_rpm": Bound(-limits.MAX_BODY_RATE_RPM, limits.MAX_BODY_RATE_RPM),
        "initial.rate_frame": ("inertial", "orbit"),
        "initial.euler321_bo_deg": angle,
        "initial.mode": MODES,
        "initial.wheel_speed_rpm": Bound(-limits.MAX_WHEEL_SPEED_RPM, limits.MAX_WHEEL_SPEED_RPM,
                                         why="as reaction_wheel.max_speed_rpm"),
        "regolith.state": ("stowed", "lumped", "loose"),
        "regolith.mass_kg": Bound(limits.MIN_REGOLITH_MASS_KG, limits.MAX_REGOLITH_MASS_KG,
                                  why="a microgram to the chamber full of solid iron-nickel"),
        "regolith.count": Bound(1, limits.MAX_PARTICLES, why="beyond it a run costs hours"),
        "regolith.radius_m": Bound(1e-6, 0.045, why="dust to half the chamber's 90 mm width (the fit with "
                                   "the size spread is checked where a bed flies); none derives it from the "
                                   "grain density"),
        "regolith.radius_spread": Bound(0.0, 1.0, high_open=True),
        "regolith.grain_density_kg_m3": Bound(limits.MIN_GRAIN_DENSITY_KG_M3, limits.MAX_GRAIN_DENSITY_KG_M3,
                                              why="the lightest aerogels to osmium, the densest solid"),
        "regolith.friction": Bound(0.0, limits.MAX_FRICTION, why="dry rock on rock: 0.3-0.9"),
        "regolith.solref_timeconst_s": Bound(0.0, 1.0, low_open=True),
        "regolith.solref_dampratio": Bound(0.0, 100.0, low_open=True),
        "regolith.restitution": Bound(0.0, 1.0, low_open=True, high_open=True),
        "regolith.rolling_friction": Bound(0.0, limits.MAX_ROLLING_FRICTION,
                                           why="of the grain radius; 0.1-0.5 for angular grains"),
        "regolith.torsional_friction": Bound(0.0, limits.MAX_ROLLING_FRICTION, why="of the grain radius"),
        "regolith.wall_friction": Bound(0.0, limits.MAX_FRICTION, why="0: the grain's own governs"),
        "regolith.fill": ("top", "random"),
        "reaction_wheel.max_torque_nm": POSITIVE,
        "reaction_wheel.max_speed_rpm": Bound(0.0, limits.MAX_WHEEL_SPEED_RPM, low_open=True),
        "reaction_wheel.coulomb_friction_nm": Bound(0.0),
        "reaction_wheel.viscous_friction_nm_per_rad_s": Bound(0.0),
        "geomagnetic.model": limits.FIELD_MODELS,
        "geomagnetic.degree": Bound(1, limits.IGRF14_MAX_DEGREE, why="IGRF-14 has degrees 1 to 13"),
        "gyro.noise_density_rad_s_rthz": Bound(0.0, limits.MAX_GYRO_NOISE),
        "gyro.rate_random_walk_rad_s2_rthz": Bound(0.0, limits.MAX_GYRO_NOISE),
        "gyro.initial_bias_rad_s": Bound(-limits.MAX_GYRO_BIAS_RAD_S, limits.MAX_GYRO_BIAS_RAD_S),
        "gyro.initial_bias_sigma_rad_s": Bound(0.0, limits.MAX_GYRO_BIAS_RAD_S),
        "magnetometer.noise_sigma_t": Bound(0.0, limits.MAX_FIELD_ERROR_T),
        "magnetometer.bias_t": Bound(-limits.MAX_FIELD_ERROR_T, limits.MAX_FIELD_ERROR_T),
        "magnetometer.coil_coupling_t_per_am2": Bound(-limits.MAX_COUPLING_T_PER_AM2, limits.MAX_COUPLING_T_PER_AM2,
                                                      why="a 3x3 matrix row-major"),
        "sun_sensor.kind": limits.SUN_SENSOR_KINDS,
        # At most pi: with a 1 sigma of half a turn the reading is already anywhere on the sky.
        "sun_sensor.noise_sigma_rad": Bound(0.0, math.pi, why="none for the class's"),
        "sun_sensor.fov_half_angle_rad": Bound(1e-3, math.pi, why="a half-cone; none for 70 deg"),
        **{f"{head}.{name}": rule for head in limits.STAR_TRACKER_SECTIONS
           for name, rule in (("cross_boresight_sigma_rad", Bound(0.0, 0.1, why="1 sigma")),
                              ("roll_sigma_rad", Bound(0.0, 0.1, why="1 sigma")),
                              ("max_rate_rad_s", Bound(0.0, 100.0, why="across the boresight")),
                              ("sun_exclusion_rad", Bound(0.0, math.pi)),
                              ("earth_limb_exclusion_rad", Bound(0.0, math.pi)),
                              ("update_period_s", Bound(1e-3, 1e6)))},
        "magnetorquer.max_dipole_am2": POSITIVE,
        "disturbances.drag_cd": Bound(0.0, 10.0, why="free-molecular flow gives 2-4"),
        "disturbances.srp_specular": Bound(0.0, 1.0),
        "disturbances.srp_diffuse": Bound(0.0, 1.0),
        # A CubeSat's residual dipole is 1e-3 to 0.1 A m^2; 10 is fifty times its own coils.
        "disturbances.residual_dipole_am2": Bound(-10.0, 10.0),
        "recording.decimation": Bound(1, limits.MAX_DECIMATION),
        "recording.output_period_s": Bound(0.0, limits.MAX_OUTPUT_PERIOD_S, why="0: every recorded step"),
        "flight.altitude_km": altitude,
        # The B-dot gain takes the inclination plus the dipole's tilt, at most 180 deg.
        "flight.inclination_deg": Bound(0.0, 180.0 - math.degrees(constants.GEOMAGNETIC_DIPOLE_TILT_2025_RAD),
                                        why="with the geomagnetic dipole's 9.21 deg tilt, at most 180 deg"),
        "flight.j_min_kgm2": INERTIA,
        "flight.j_xx_kgm2": INERTIA,
        "flight.j_yy_kgm2": INERTIA,
        "flight.max_dipole_am2": POSITIVE,
        "flight.wheel_inertia_kgm2": POSITIVE,
        "flight.wheel_max_speed_rpm": Bound(0.0, limits.MAX_WHEEL_SPEED_RPM, low_open=True),
        # Drawn within 3 sigma per axis, these keep every seed's uploaded orbit above the Earth
        # and bound, down to the lowest allowed orbit: 3 sqrt(3) x 10 km is 52 km, and 52 m/s a
        # few per cent of the speed to escape.
        "flight.orbit_position_error_m": Bound(0.0, limits.MAX_UPLOAD_POSITION_ERROR_M,
                                               why="1 sigma per axis, drawn within 3 sigma"),
        "flight.orbit_velocity_error_m_s": Bound(0.0, limits.MAX_UPLOAD_VELOCITY_ERROR_M_S,
                                                 why="1 sigma per axis, drawn within 3 sigma"),
        "flight.field_degree": Bound(1, limits.IGRF14_MAX_DEGREE, why="IGRF-14 has degrees 1 to 13"),
        "flight.coil_interference": limits.COIL_INTERFERENCE,
        "flight.coil_calibration_error": Bound(-1.0, 1.0, why="relative"),
        "flight.duty_cycle_steps": Bound(2, 10_000, why="control periods"),
        **{f"{sensor}.{name}": rule for sensor in ("gyro", "magnetometer", "sun_sensor")
           for name, rule in (("misalignment_rad", Bound(-limits.MAX_MISALIGNMENT_RAD, limits.MAX_MISALIGNMENT_RAD)),
                              ("misalignment_sigma_rad", Bound(0.0, limits.MAX_MISALIGNMENT_RAD)),
                              ("scale_factor_error", Bound(-limits.MAX_SCALE_FACTOR_ERROR,
                                                           limits.MAX_SCALE_FACTOR_ERROR,
                                                           low_open=True, high_open=True)),
                              ("scale_factor_error_sigma", Bound(0.0, limits.MAX_SCALE_FACTOR_SIGMA)))},
        "controller.type": limits.CONTROLLER_TYPES,
        "controller.dipole_body_am2": Bound(why="the coils saturate it"),
        "controller.wheel_torque_bus_nm": Bound(why="the wheel saturates it"),
        "controller.law_budget_s": Bound(0.0, 3600.0, low_open=True, why="wall-clock time"),
    }


def check_section(section: str, values: Mapping[str, Any]) -> None:
    """Check each of a section's ``values`` ({name: value}) against its key's rule (ConfigError)."""
    for name, value in values.items():
        check_value(f"{section}.{name}", value)


def check_fields(section: str, obj: Any) -> None:
    """``check_section`` on a section dataclass's own field values, in field order."""
    check_section(section, {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
