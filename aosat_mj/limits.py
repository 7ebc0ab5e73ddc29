"""The bounds of the validation layer: what a scenario, a sweep and the command line may ask for.

Every number a user gives is checked once, on load (``aosat_mj.config``,
``aosat_mj.batch.sweep``, ``aosat_mj.apps.cli``), against a physical range where
physics gives one and against the bounds below where only the machine does:
a step count that fits, records that fit in memory, a seed numpy and the
results table take. Each bound says why it is where it is.
"""

from __future__ import annotations

import math

import numpy as np

from aosat_mj import constants
from aosat_mj.errors import ConfigError, require

# Integers: a seed is stored as an int64 in the results table; numpy's SeedSequence
# takes any integer >= 0.
SEED_MAX = 2**63 - 1
# Any other integer in a TOML or JSON file: TOML's own range (64-bit signed).
INT_ABS_MAX = 2**63 - 1

# [-] physics steps in one control period. 1e5 is a 1 MHz physics rate under a 10 Hz
# control loop, 1e4 times finer than the converged 10 ms step; beyond it MuJoCo's step
# count (a C int, 2^31) comes within reach of the adaptive step's 100x guard.
MAX_STEPS_PER_CONTROL = 100_000
# [-] relative slack for "an integer multiple": 0.1 s in 33321.6 s is 333216.00000000006
# periods in floating point; a time off the grid by a whole microsecond in 1e6 s is not.
GRID_RTOL = 1e-9
# Ceilings of the numerical-health limits (physics.max_momentum_drift, max_rotation_per_step_rad):
# a run past them is not physics, whatever the user allows.
MAX_MOMENTUM_DRIFT_CEILING = 0.1  # [-] of the momentum's scale
MAX_ROTATION_PER_STEP_CEILING_RAD = 1.0  # [rad] RK4's error on a 1 rad turn is ~1e-2 a step

# [B] records a run may hold in memory: the step and derived fields of every record
# (aosat_mj.records) and the particle samples. 2 GiB: a 1e6 s run at 10 Hz (about
# 8 GB) would not fit most laptops, a six-orbit tumble (0.2 GB) does.
MAX_RECORD_BYTES = 2 * 2**30

# [-] runs in one sweep (runs x grid points): each run's scenario is built and checked
# before the first flies, at about 2 ms a run; 1e5 runs validate in a few minutes.
MAX_SWEEP_RUNS = 100_000

# [rpm] per axis, for initial.omega_body_rpm: far above anything a CubeSat survives
# (the paper's tumble is 35 rpm), low enough that the adaptive step count stays finite.
MAX_BODY_RATE_RPM = 1e5
# [deg] an angle given as a value to be read modulo 360: more than one turn either way
# is a typo, and 1e300 deg modulo 360 means nothing in floating point.
MAX_ANGLE_DEG = 360.0
# [km] perigee altitude above the equatorial radius: below about 100 km (the Karman
# line) the orbit decays within a revolution and the drag model is not valid.
MIN_PERIGEE_ALTITUDE_KM = 100.0
# [km] semi-major axis altitude: the Earth's Hill sphere in the Sun's field is 1.5e6 km;
# beyond it the orbit is not the two-body Kepler orbit flown here.
MAX_ALTITUDE_KM = 1.5e6
# [-] regolith friction coefficient: dry rock on rock is 0.3-0.9; no dry granular
# contact exceeds 2 (MuJoCo's sliding friction has no upper limit of its own).
MAX_FRICTION = 2.0
# [-] rolling and torsional resistance, as a fraction of the grain radius: a grain
# whose contact torque reaches its radius times the normal force holds a 45 deg slope
# on its own; DEM calibrations of angular rock stay below 1.
MAX_ROLLING_FRICTION = 1.0
# [kg/m^3] the densest solid (osmium, 22,590 kg/m^3): grains are never denser.
MAX_GRAIN_DENSITY_KG_M3 = 22_600.0
MIN_GRAIN_DENSITY_KG_M3 = 0.1  # [kg/m^3] graphene aerogels are 0.16; below, a grain's radius overflows
MIN_GRAIN_INERTIA_KGM2 = 1e-14  # [kg m^2, kg] a grain's least: ten times MuJoCo's mjMINVAL
# [kg] regolith mass: the shipped chamber (90 x 90 x 200 mm, 1.62 L) full of solid
# iron-nickel (7,900 kg/m^3, the densest meteorite) holds 12.8 kg.
MAX_REGOLITH_MASS_KG = 12.8
# [kg] a microgram: MuJoCo gives a body lighter than mjMINVAL (1e-15 kg) no mass at all, and
# the records' regolith centre of mass is then 0 / 0.
MIN_REGOLITH_MASS_KG = 1e-9
# The ground's upload error, 1 sigma per ECI axis, drawn within 3 sigma: at most 3 sqrt(3) = 5.2
# sigma in all, which keeps the uploaded position of the lowest orbit (100 km) above the Earth.
MAX_UPLOAD_POSITION_ERROR_M = 1e4  # [m]; a fresh two-line element set is about 1 km
MAX_UPLOAD_VELOCITY_ERROR_M_S = 10.0  # [m/s]; 52 m/s at most against the 3.2 km/s to escape
# [-] lattice cells the loose bed's packing enumerates (aosat_mj.physics.model): about 100 B each,
# so 2e6 cells take 0.2 GB; a 0.46 mm particle in the shipped chamber reaches it.
MAX_LATTICE_CELLS = 2_000_000
# [-] MuJoCo solver iterations: 1e4 is 100 times the default and a run of days.
MAX_SOLVER_ITERATIONS = 10_000
# [-] recording.decimation: a record kept every 2^31 control steps is already one in 7 years.
MAX_DECIMATION = 2**31
# [s] recording.output_period_s: a row a day is already fewer than any study keeps.
MAX_OUTPUT_PERIOD_S = 86_400.0
# [rad/s] physics.adaptive_reference_rate_rad_s: the rotation per step is this rate times
# the timestep; below 1e-6 rad/s (a turn in 70 days) or above 1e4 rad/s (1e5 rpm) it
# only asks for a step count the guard then cuts.
ADAPTIVE_RATE_RANGE_RAD_S = (1e-6, 1e4)
# [rad/s/sqrt(Hz)] and [rad/s^2/sqrt(Hz)] gyro noise terms: a navigation-grade gyro has
# 1e-7, the ADIS16460 3.5e-5, a consumer MEMS part 1e-4; at 0.1 the white noise is
# already 0.3 rad/s at 10 Hz, a reading of noise and not of a rate.
MAX_GYRO_NOISE = 0.1
# [rad/s] gyro bias, fixed or 1 sigma: a raw MEMS turn-on bias is 0.002-0.01 rad/s;
# 1 rad/s (57 deg/s) is no longer a bias but a broken sensor.
MAX_GYRO_BIAS_RAD_S = 1.0
# [T] magnetometer noise and bias: 1 mT is twenty times the strongest geomagnetic field
# at the surface; a sensor that far off measures its own electronics.
MAX_FIELD_ERROR_T = 1e-3
# [rpm] a reaction wheel's top speed: the fastest rotors flown, flywheel energy stores, spin
# at 60,000 rpm.
MAX_WHEEL_SPEED_RPM = 1e5

# The loose bed: 3000 particles already run below real time (docs/performance.md);
# beyond 10,000 a run costs hours.
MAX_PARTICLES = 10000

# Sensor mounting: the model is of a small mounting error; a larger one is a wrong axis,
# not a tolerance.
MAX_MISALIGNMENT_RAD = 0.1  # [rad] 5.7 deg per component (fixed part and 1 sigma)
MAX_SCALE_FACTOR_ERROR = 0.5  # [-] fixed part; its 1 sigma at most 0.1
MAX_SCALE_FACTOR_SIGMA = 0.1  # [-]
MAX_COUPLING_T_PER_AM2 = 1e-2  # [T/(A m^2)] a magnetometer 2 mm from a point dipole

IGRF14_MAX_DEGREE = 13  # IGRF-14's coefficients go to degree 13

# The words a key may be (aosat_mj.keys); each module that reads one imports it from here.
FIELD_MODELS = ("igrf14", "dipole")  # geomagnetic.model
SUN_SENSOR_KINDS = ("fine", "fine_faces", "coarse", "ideal_full_sky")  # sun_sensor.kind
# The scenario sections of the star tracker's heads, in the order their streams are spawned.
STAR_TRACKER_SECTIONS = ("star_tracker", "star_tracker_2", "star_tracker_3")


def star_tracker_heads(scenario) -> tuple:
    """A scenario's star-tracker head sections, fitted or not, in ``STAR_TRACKER_SECTIONS`` order."""
    return tuple(getattr(scenario, section) for section in STAR_TRACKER_SECTIONS)


COIL_INTERFERENCE = ("compensate", "duty_cycle", "none")  # flight.coil_interference
CONTROLLER_TYPES = ("acs", "off", "constant", "python")  # controller.type
INTEGRATORS = ("RK4", "implicitfast", "Euler", "implicit")  # physics.integrator, contacts.integrator


def is_number(value) -> bool:
    """An int or float that is finite (a bool is not a number; an int too large for a float is not finite)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def field_bytes(fields) -> tuple[int, int]:
    """Bytes per record of ``fields`` (a records schema dict): (fixed, per particle)."""
    fixed = per_particle = 0
    for f in fields.values():
        size = np.dtype(f.dtype).itemsize * math.prod(n for n in f.shape if n is not None)
        if None in f.shape:
            per_particle += size
        else:
            fixed += size
    return fixed, per_particle


def record_bytes(n_records: int, n_particles: int) -> int:
    """Memory the records of a run hold [B]: step and derived fields, and the particle samples."""
    from aosat_mj import records

    step, _ = field_bytes(records.STEP_FIELDS)
    derived, _ = field_bytes(records.DERIVED_FIELDS)
    _, per_particle = field_bytes(records.PARTICLE_FIELDS)
    stride = max(records.PARTICLE_STRIDE_MIN, math.ceil(n_records / records.PARTICLE_SAMPLES_MAX))
    sample_rows = n_records // stride + 2 if n_particles else 0
    return n_records * (step + derived) + sample_rows * n_particles * per_particle


def grid_steps(name: str, value: float, period_s: float, period_name: str, minimum: int = 1) -> int:
    """``value / period_s`` when it is an integer >= ``minimum`` (to GRID_RTOL), else a ConfigError
    naming ``name`` with the nearest allowed values."""
    ratio = value / period_s
    n = round(ratio) if math.isfinite(ratio) else None
    if n is not None and n >= minimum and abs(ratio - n) <= GRID_RTOL * max(ratio, 1.0):
        return n
    if n is None:
        nearest = "a smaller value"
    else:
        lo, hi = max(math.floor(ratio), minimum), max(math.ceil(ratio), minimum)
        nearest = " or ".join(dict.fromkeys(f"{k * period_s:.12g}" for k in (lo, hi)))
    raise ConfigError(f"{name} = {value!r} is not allowed: expected a multiple of {period_name} = "
                      f"{period_s:g} s (the control grid), e.g. {nearest}")


def steps_per_period(name: str, period_s: float, step_name: str, step_s: float, default_step_s: float) -> int:
    """The physics steps in a control period: an integer in [1, MAX_STEPS_PER_CONTROL], or a ConfigError.

    Too many steps names the step when it is not its default (1e-300 s), else the period (1e9 s).
    """
    cap = MAX_STEPS_PER_CONTROL
    ratio = period_s / step_s
    too_many = not ratio <= 2 * cap or round(ratio) > cap  # inf fails the first: no round(inf)
    if too_many and step_s != default_step_s:
        require(False, step_name, step_s, f"a step >= {name} / {cap} = {period_s / cap:g} s")
    n = whole_steps(period_s, step_s)
    require(n is not None, name, period_s, f"an integer multiple of {step_name} = {step_s:g} s, 1 to {cap} of them")
    return n


def whole_steps(period_s: float, step_s: float) -> int | None:
    """How many steps of ``step_s`` make ``period_s``: an integer in [1, MAX_STEPS_PER_CONTROL]
    (to GRID_RTOL), or None when they do not."""
    cap = MAX_STEPS_PER_CONTROL
    ratio = period_s / step_s
    n = round(ratio) if ratio <= 2 * cap else None  # ratio may be inf: round() would overflow
    return n if n is not None and 1 <= n <= cap and abs(ratio - n) < GRID_RTOL * ratio else None


def epoch_year(epoch_utc: str, after_s: float = 0.0) -> float:
    """Decimal year of the epoch plus ``after_s`` [s]; a ConfigError naming orbit.epoch_utc
    unless it is an ISO 8601 time within the field model's years (IGRF-14: 2025-2030)."""
    from aosat_mj.constants import SECONDS_PER_DAY
    from aosat_mj.timescales import decimal_year_from_jd, julian_date_from_iso

    lo, hi = constants.IGRF14_EPOCH_YEAR, constants.IGRF14_VALID_UNTIL_YEAR
    try:
        year = float(decimal_year_from_jd(julian_date_from_iso(epoch_utc) + after_s / SECONDS_PER_DAY))
    except (ValueError, OverflowError):
        year = None
    require(year is not None and lo <= year <= hi, "orbit.epoch_utc", epoch_utc,
            f"an ISO 8601 UTC time such as '2027-01-01T12:00:00Z', the run within {lo:g}-{hi:g} "
            "(IGRF-14, the field model)" + (f"; the run would end in {year:.2f}" if after_s and year else ""))
    return year


def check_run_size(scenario) -> None:
    """A scenario's duration, events and the flight software's periods on the control grid, the wheel
    within its limit, the records within ``MAX_RECORD_BYTES`` (``aosat_mj.config``'s docstring)."""
    period, duration = scenario.physics.control_period_s, scenario.scenario.duration_s
    n_steps = grid_steps("scenario.duration_s", duration, period, "physics.control_period_s")
    for e in scenario.events:
        grid_steps("events.t_s", e.t_s, period, "physics.control_period_s", minimum=0)
    # The flight software's clocks tick on control steps: a period between two would fly as another.
    if scenario.estimator.type == "mekf":
        grid_steps("estimator.period_s", scenario.estimator.period_s, period, "physics.control_period_s")
    for head in star_tracker_heads(scenario):
        if head.enabled:
            grid_steps(f"{head.SECTION}.update_period_s", head.update_period_s, period, "physics.control_period_s")
    w_max = scenario.reaction_wheel.max_speed_rpm
    wheel = scenario.initial.wheel_speed_rpm
    require(abs(wheel) <= w_max, "initial.wheel_speed_rpm", wheel,
            f"a speed within reaction_wheel.max_speed_rpm = {w_max:g} rpm either way")
    n_records = (n_steps + scenario.recording.decimation - 1) // scenario.recording.decimation + 1
    loose = scenario.regolith.state == "loose" or any(e.action == "release" for e in scenario.events)
    size = record_bytes(n_records, scenario.regolith.count if loose else 0)
    if size > MAX_RECORD_BYTES:
        raise ConfigError(
            f"scenario.duration_s = {duration!r} is not allowed with recording.decimation = "
            f"{scenario.recording.decimation}: its {n_records} records would take {size / 2**30:.3g} GiB, over "
            f"the {MAX_RECORD_BYTES / 2**30:g} GiB cap; expected a duration <= "
            f"{duration * MAX_RECORD_BYTES / size:.6g} s, or a larger recording.decimation (>= "
            f"{math.ceil(scenario.recording.decimation * size / MAX_RECORD_BYTES)})")
    epoch_year(scenario.orbit.epoch_utc, after_s=duration)
