"""Scenarios: TOML files validated once into frozen dataclasses.

A scenario file has one table per section below; every key is optional and
has a documented default. An unknown section or key, a value of the wrong
type or out of range is a ``ConfigError`` naming ``section.key``, the value
and what is allowed. ``--set section.key=value`` overrides use the same path.

Every number is checked once, on load, before anything is computed: a float
must be finite (no field takes NaN or infinity), an integer lies within its
bounds, and a value has a physical range where physics gives one (an orbit
whose perigee is above 100 km, an inclination in [0, 180] deg, a friction
coefficient in [0, 2]); the bounds and their reasons are in
``aosat_mj.limits``. ``orbit.epoch_utc`` is a string or a TOML datetime with
its zone (``2027-01-01T12:00:00Z``).

The control grid. A run is flown in whole control periods
(``physics.control_period_s``, 0.1 s by default), so ``scenario.duration_s``
(``--duration``) must be a whole number of periods and every event's ``t_s``
must fall on a control step (to a relative 1e-9): ``--duration 0.26`` is
refused, with the nearest allowed values (0.2 or 0.3), rather than flown as
0.3 s. A run's records must fit in 2 GiB (step and derived fields of
``aosat_mj.records`` for each recorded step, ``duration_s / control_period_s /
recording.decimation`` of them, plus the particle samples): a longer run
raises ``recording.decimation`` or is split.

A ``Scenario`` is plain data: what only building the flight software can check (a
factory, the derived gains) is checked where a scenario is loaded, once
(``aosat_mj.loading``). Shipped scenarios live in ``aosat_mj/scenarios/NAME.toml``.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from aosat_mj import constants, limits
from aosat_mj.truth.actuators import ReactionWheelParams
from aosat_mj.physics.bed import LooseRegolith
from aosat_mj.errors import ConfigError
from aosat_mj.errors import require as _require
from aosat_mj.flight_config import ControllerSection, FlightSection
from aosat_mj.truth.geomagnetic import FieldParams
from aosat_mj.keys import check_fields
from aosat_mj.sensors import (
    GyroParams, MagnetometerParams, SecondStarTrackerParams, StarTrackerParams, SunSensorParams, ThirdStarTrackerParams,
)
from controllers.checks import changed_first
from controllers.estimation import EstimatorParams
from controllers.laws import (
    BangBangBdotGains, BdotGains, DespinGains, DetumblePDGains, MomentumGains, NominalPDGains, PointingGains,
    SpinGains,
)
from controllers.mode_manager import MODES, ModeManager, ModeManagerParams


@dataclass(frozen=True)
class ScenarioSection:
    """What the run is."""

    name: str = "custom"
    description: str = ""
    duration_s: float = 600.0  # [s] simulated time, at most
    seed: int = 0  # master seed: sensor noise, particle layout
    stop_on_mode: str = ""  # end the run once the mode becomes this one ("" never)
    # the named design flown (aosat_mj.designs): its values lie under the scenario's own
    design: str = "paper"

    def __post_init__(self):
        check_fields("scenario", self)


@dataclass(frozen=True)
class OrbitSection:
    """Keplerian orbit at the epoch (docs/physics.md section 3): ISS-like by default."""

    altitude_km: float = constants.ISS_ALTITUDE_KM  # [km] of the semi-major axis above the equatorial radius
    eccentricity: float = 0.0
    inclination_deg: float = constants.ISS_INCLINATION_DEG  # [deg]
    raan_deg: float = 0.0  # [deg]
    arg_perigee_deg: float = 0.0  # [deg]
    arg_latitude_deg: float = 0.0  # [deg] at the epoch (mean anomaly + argument of perigee)
    epoch_utc: str = "2027-01-01T12:00:00Z"

    def __post_init__(self):
        check_fields("orbit", self)
        # The perigee above the atmosphere: (R + h) (1 - e) - R > 100 km. A circular orbit's
        # perigee is its altitude, checked above (and not in the name of the eccentricity).
        a_km = constants.R_EARTH_EQ_M / 1e3 + self.altitude_km
        e_max = 1 - (constants.R_EARTH_EQ_M / 1e3 + limits.MIN_PERIGEE_ALTITUDE_KM) / a_km
        if not (self.eccentricity == 0.0 or self.eccentricity < e_max):
            if changed_first(self, ("eccentricity", "altitude_km"))[0] == "altitude_km":
                _require(False, "orbit.altitude_km", self.altitude_km,
                         "an altitude that puts the perigee above 100 km at orbit.eccentricity = "
                         f"{self.eccentricity:g}")
            _require(False, "orbit.eccentricity", self.eccentricity,
                     f"a value < {e_max:.6g}, so that with orbit.altitude_km = {self.altitude_km:g} the perigee "
                     "is above 100 km")
        limits.epoch_year(self.epoch_utc)



@dataclass(frozen=True)
class PhysicsSection:
    """Integration (docs/validation.md, "Integrator and timestep")."""

    timestep_s: float = 0.01  # [s] converged for a 35 rpm tumble with RK4
    control_period_s: float = 0.1  # [s] an integer multiple of timestep_s
    integrator: str = "RK4"
    # Rate-adaptive steps for a rigid spacecraft: what converges is the rotation per step,
    # so timestep_s is the step at the reference rate and each control period is cut into
    # the fewest equal steps that turn the body by at most reference rate x timestep_s
    # (longer steps when slower, shorter when faster). False: every step is timestep_s.
    adaptive_step: bool = True
    # [rad/s] 35 rpm on each axis (6.35 rad/s, the convergence case) plus 2 % for its wheel's
    # nutation, so that this case takes exactly timestep_s steps.
    adaptive_reference_rate_rad_s: float = 6.5
    # Numerical health, watched as the run flies (aosat_mj.physics.health: the defaults' reasons).
    # [-] largest drift of the total angular momentum from what the external torques explain
    max_momentum_drift: float = 1e-2
    # [rad] largest rotation of the bus in one physics step
    max_rotation_per_step_rad: float = 0.5

    def __post_init__(self):
        check_fields("physics", self)
        limits.steps_per_period("physics.control_period_s", self.control_period_s, "physics.timestep_s",
                                self.timestep_s, PhysicsSection.timestep_s)

    @property
    def steps_per_control(self) -> int:
        return round(self.control_period_s / self.timestep_s)


@dataclass(frozen=True)
class ContactsSection:
    """Integration and constraint solver while loose particles fly (rigid phases ignore it).

    Defaults chosen by measurement (scripts/bench_particles.py, docs/validation.md): the cheapest
    choice that conserves the angular momentum of a loose bed spinning about body x
    (1e-7 per second), keeps penetration below 10 % of a radius and converges within
    its iterations. implicitfast is first order: once the bus nutates it drifts as the
    rigid spacecraft does on it, 5.7e-6 per second with a 0.1 rpm transverse rate at
    10 ms (an equivalent torque of 2e-8 N m, below the gravity gradient's 5e-8),
    halving with the step. RK4 conserves that, but with the solver's residual in its
    accelerations only Newton keeps it, at 5x the cost.
    """

    # [s] physics step while particles fly, fixed (contacts need it). 10 ms by measurement
    # (docs/physics.md section 10): at 20 ms grains sink into the walls in a 4 rpm de-spin.
    timestep_s: float = 0.01
    integrator: str = "implicitfast"  # RK4 with CG drifts 5e-5 in 2 s (the solver's residual)
    solver: str = "CG"  # Newton costs 2-4x at 1000 particles, PGS 6-8x
    cone: str = "elliptic"
    iterations: int = 100  # 10 hits its limit on 16-100 % of steps
    tolerance: float = 1e-8

    def __post_init__(self):
        check_fields("contacts", self)


@dataclass(frozen=True)
class InitialSection:
    """State at t = 0."""

    omega_body_rpm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rpm] body axes
    rate_frame: str = "inertial"  # omega_body_rpm is omega_BI ("inertial") or omega_BO ("orbit")
    euler321_bo_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [deg] yaw, pitch, roll of B in O
    wheel_speed_rpm: float = 0.0  # [rpm] rotor relative to the bus
    mode: str = "off"

    def __post_init__(self):
        check_fields("initial", self)


@dataclass(frozen=True)
class RegolithSection:
    """The payload: stowed as one block, lumped as a point mass anywhere in the chamber
    (the paper's placement-uncertainty method, Eqs. 4-7; ``aosat-mj info --envelope``),
    or loose particles (from t = 0, or after a ``release`` event). The bed's parameters
    are those of ``aosat_mj.physics.bed.LooseRegolith``."""

    state: str = "stowed"  # "stowed", "lumped" or "loose"
    mass_kg: float = LooseRegolith.mass_kg  # [kg] Table 2
    # [m] body axes, for "lumped": where the point mass sits; by default the stowed
    # block's centroid (Table 2: z = +14 cm)
    position_body_m: tuple[float, float, float] = (0.0, 0.0, 0.14)
    # The loose bed's, with their units and sources in LooseRegolith.
    count: int = LooseRegolith.count
    radius_m: float | None = LooseRegolith.radius_m
    radius_spread: float = LooseRegolith.radius_spread
    grain_density_kg_m3: float = LooseRegolith.grain_density_kg_m3
    friction: float = LooseRegolith.friction
    solref_timeconst_s: float = LooseRegolith.solref_timeconst_s
    solref_dampratio: float = LooseRegolith.solref_dampratio
    restitution: float | None = LooseRegolith.restitution
    rolling_friction: float = LooseRegolith.rolling_friction
    torsional_friction: float = LooseRegolith.torsional_friction
    wall_friction: float = LooseRegolith.wall_friction
    fill: str = LooseRegolith.fill

    def __post_init__(self):
        check_fields("regolith", self)
        from aosat_mj.physics.model import _chamber_of

        p = [float(v) for v in self.position_body_m]
        _require(bool(_chamber_of(None).contains(np.array([p]))[0]), "regolith.position_body_m", p,
                 "a point inside the chamber, x and y in [-0.045, 0.045] m, z in [-0.05, 0.15] m")

        # Validates the bed's parameters, naming them regolith.*; whether it fits the chamber
        # is the scenario's to check, where a bed flies (Scenario.__post_init__).
        self.bed(seed=0)

    def bed(self, seed: int) -> LooseRegolith:
        """The loose bed these parameters describe, seeded."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if f.name not in ("state", "position_body_m")}
        return LooseRegolith(seed=seed, **fields)


@dataclass(frozen=True)
class MagnetorquerSection:
    """Three orthogonal coils along the body axes (docs/physics.md section 6)."""

    max_dipole_am2: float = constants.MAX_DIPOLE_AM2  # [A m^2] per axis, typical 3U (the paper gives none)

    def __post_init__(self):
        check_fields("magnetorquer", self)


@dataclass(frozen=True)
class DisturbancesSection:
    """External torques, each switchable (docs/physics.md section 5)."""

    gravity_gradient: bool = True
    drag: bool = True
    srp: bool = True
    drag_cd: float = 2.2  # [-] free-molecular flat plate
    srp_specular: float = 0.08  # [-] cover-glassed solar cells (aosat_mj.truth.disturbances)
    srp_diffuse: float = 0.02  # [-]
    residual_dipole_am2: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [A m^2] body axes

    def __post_init__(self):
        check_fields("disturbances", self)
        named, other = changed_first(self, ("srp_specular", "srp_diffuse"))
        _require(self.srp_specular + self.srp_diffuse <= 1, f"disturbances.{named}", getattr(self, named),
                 f"specular + diffuse <= 1 (disturbances.{other} = {getattr(self, other)!r})")


@dataclass(frozen=True)
class RecordingSection:
    """What is kept of the run."""

    decimation: int = 1  # keep every n-th control step in memory: the summary and every output see these
    # [s] the rows written to records.parquet / .npz: the first at or after each multiple, with
    # every mode or eclipse change kept exactly; 0: every kept step. The summary is computed
    # before, from every kept step, so it does not depend on this (--full-rate: 0).
    output_period_s: float = 1.0

    def __post_init__(self):
        check_fields("recording", self)


@dataclass(frozen=True)
class Event:
    """Something that happens at ``t_s``: ``action = "mode"`` switches to ``value``;
    ``action = "release"`` turns the stowed regolith block into the loose bed."""

    t_s: float
    action: str
    value: str = ""

    def __post_init__(self):
        _require(self.t_s >= 0 and math.isfinite(self.t_s), "events.t_s", self.t_s, "a time >= 0 s")
        _require(self.action in ("mode", "release"), "events.action", self.action, '"mode" or "release"')
        if self.action == "mode":
            _require(self.value in MODES, "events.value", self.value, " or ".join(map(repr, MODES)))


@dataclass(frozen=True)
class Scenario:
    """A whole run configuration. With the seed it fixes the run bit for bit."""

    scenario: ScenarioSection = field(default_factory=ScenarioSection)
    orbit: OrbitSection = field(default_factory=OrbitSection)
    physics: PhysicsSection = field(default_factory=PhysicsSection)
    contacts: ContactsSection = field(default_factory=ContactsSection)
    initial: InitialSection = field(default_factory=InitialSection)
    regolith: RegolithSection = field(default_factory=RegolithSection)
    magnetorquer: MagnetorquerSection = field(default_factory=MagnetorquerSection)
    reaction_wheel: ReactionWheelParams = field(default_factory=ReactionWheelParams)
    disturbances: DisturbancesSection = field(default_factory=DisturbancesSection)
    geomagnetic: FieldParams = field(default_factory=FieldParams)
    gyro: GyroParams = field(default_factory=GyroParams)
    magnetometer: MagnetometerParams = field(default_factory=MagnetometerParams)
    sun_sensor: SunSensorParams = field(default_factory=SunSensorParams)
    star_tracker: StarTrackerParams = field(default_factory=StarTrackerParams)
    star_tracker_2: SecondStarTrackerParams = field(default_factory=SecondStarTrackerParams)
    star_tracker_3: ThirdStarTrackerParams = field(default_factory=ThirdStarTrackerParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    controller: ControllerSection = field(default_factory=ControllerSection)
    flight: FlightSection = field(default_factory=FlightSection)
    detumble: DetumblePDGains = field(default_factory=DetumblePDGains)
    bdot: BdotGains = field(default_factory=BdotGains)
    bdot_bang_bang: BangBangBdotGains = field(default_factory=BangBangBdotGains)
    momentum: MomentumGains = field(default_factory=MomentumGains)
    nominal: NominalPDGains = field(default_factory=NominalPDGains)
    pointing: PointingGains = field(default_factory=PointingGains)
    spin: SpinGains = field(default_factory=SpinGains)
    despin: DespinGains = field(default_factory=DespinGains)
    mode_manager: ModeManagerParams = field(default_factory=ModeManagerParams)
    recording: RecordingSection = field(default_factory=RecordingSection)
    events: tuple[Event, ...] = ()

    def __post_init__(self):
        limits.check_run_size(self)
        releases = [e for e in self.events if e.action == "release"]
        if releases and (self.regolith.state != "stowed" or len(releases) > 1):
            raise ConfigError(f"events: a release at t_s = {releases[-1].t_s} is not allowed: expected "
                              "one release, of regolith stowed at the start (regolith.state = \"stowed\")")
        if releases and releases[0].t_s >= self.scenario.duration_s:
            raise ConfigError(f"events.t_s = {releases[0].t_s} of the release is not allowed: expected a "
                              f"time before the run's end, scenario.duration_s = {self.scenario.duration_s} s")
        if releases or self.regolith.state == "loose":
            from aosat_mj.physics.model import check_bed_fits

            # The grains fit the chamber (for every seed: the lattice's capacity depends on the
            # largest radius only); a stowed or lumped payload that never goes loose has no grains.
            check_bed_fits(self.regolith.bed(seed=0))
            c, period = self.contacts, self.physics.control_period_s
            _require(limits.whole_steps(period, c.timestep_s) is not None, "contacts.timestep_s", c.timestep_s,
                     f"a divisor of physics.control_period_s = {period:g} s, at most "
                     f"{limits.MAX_STEPS_PER_CONTROL} steps in it")
            _require(self.regolith.solref_timeconst_s >= 2 * c.timestep_s - 1e-12,
                     "regolith.solref_timeconst_s", self.regolith.solref_timeconst_s,
                     f">= 2 contacts.timestep_s = {2 * c.timestep_s:g} s (MuJoCo would clamp it silently)")
        if self.controller.type == "acs":
            try:
                ModeManager.check_sequence(self.initial.mode, [(e.t_s, e.value) for e in self.events
                                                               if e.action == "mode"])
            except ValueError as exc:
                raise ConfigError(f"events: {exc}") from None

    def to_dict(self) -> dict:
        """Plain nested dict (TOML/JSON-able), the inverse of ``scenario_from_dict``."""
        out = dataclasses.asdict(self)
        out["events"] = [dataclasses.asdict(e) for e in self.events]
        return out


#: The scenario's sections by TOML table name (``[orbit]``, ``[bdot]``, ...), as dataclass
#: fields; ``SECTIONS[name].default_factory`` is the section's class. ``events`` is a list.
SECTIONS = {f.name: f for f in dataclasses.fields(Scenario) if f.name != "events"}


# --------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------


def _coerce(path: str, value: Any, default: Any, annotation: str = "") -> Any:
    """Check ``value`` against the type of the field's default and convert it.

    Every number must be finite (no field takes NaN or infinity) and every
    integer fit 64 bits; the field's own range is its section's to check. A field
    whose default is None takes what its ``annotation`` (the dataclass field's type,
    as text) says: a list where it is a tuple, a number where it is a float.
    """
    if isinstance(default, bool):
        _require(isinstance(value, bool), path, value, "true or false")
        return value
    if isinstance(default, int):
        _require(isinstance(value, int) and not isinstance(value, bool) and abs(value) <= limits.INT_ABS_MAX,
                 path, value, "an integer (64-bit)")
        return value
    if isinstance(default, float) or default is None:  # None: an optional number, e.g. bdot.k
        if default is None and value is None:  # JSON's null (scenario.json): not given
            return None
        wants_list = "tuple" in annotation
        if default is None and (wants_list or isinstance(value, (list, tuple))):
            # an optional vector: its section checks the length
            _require(isinstance(value, (list, tuple)) and all(map(limits.is_number, value)), path, value,
                     "a list of finite numbers, e.g. [2e-4]")
            return tuple(float(x) for x in value)
        _require(limits.is_number(value), path, value, "a finite number")
        return float(value)
    if isinstance(default, str):
        if isinstance(value, datetime.datetime) and path.endswith("_utc"):
            return _utc_text(path, value)
        if isinstance(value, (datetime.date, datetime.time)) and path.endswith("_utc"):
            _require(False, path, value, "a date and a time of day with its zone, e.g. 2027-01-01T12:00:00Z "
                                         "(a TOML date or time alone does not say which instant)")
        _require(isinstance(value, str), path, value, "a string")
        return value
    if isinstance(default, tuple):
        ok = isinstance(value, (list, tuple)) and len(value) == len(default) and all(map(limits.is_number, value))
        _require(ok, path, value, f"a list of {len(default)} finite numbers")
        return tuple(float(x) for x in value)
    raise TypeError(f"unsupported field type at {path}")


def _utc_text(path: str, moment: datetime.datetime) -> str:
    """A TOML datetime (``2027-01-01T12:00:00Z``) as the ISO 8601 UTC text the field holds."""
    _require(moment.tzinfo is not None, path, moment.isoformat(),
             "a time with its zone, e.g. 2027-01-01T12:00:00Z (a local time is not guessed)")
    return moment.astimezone(datetime.timezone.utc).isoformat().replace("+00:00", "Z")


def section_from_dict(name: str, cls: type, table: Any) -> Any:
    """The section ``cls`` built from the TOML table ``[name]``, every value checked.

    Raises ConfigError (one line naming the key, the value and what is allowed)
    for an unknown key, a value of the wrong type or a value the section refuses.
    """
    _require(isinstance(table, Mapping), name, table, "a table")
    defaults = cls()
    annotations = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    known = set(annotations)
    kwargs = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"unknown key {name}.{key}: allowed keys of [{name}] are "
                              + ", ".join(sorted(known)))
        kwargs[key] = _coerce(f"{name}.{key}", value, getattr(defaults, key), annotations[key])
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        message = " ".join(str(exc).split())
        raise ConfigError(message if message.startswith(f"{name}.") else f"[{name}]: {message}") from None


def event_from_dict(i: int, table: Any) -> Event:
    """The ``i``-th ``[[events]]`` table as an Event; ConfigError names what is wrong."""
    _require(isinstance(table, Mapping), f"events[{i}]", table, "a table")
    unknown = set(table) - {"t_s", "action", "value"}
    if unknown:
        raise ConfigError(f"unknown key events.{sorted(unknown)[0]}: allowed keys of [[events]] "
                          "are action, t_s, value")
    if "t_s" not in table or "action" not in table:
        raise ConfigError(f"events[{i}] = {dict(table)!r} is not allowed: expected t_s and action")
    t = _coerce("events.t_s", table["t_s"], 0.0)
    return Event(t, _coerce("events.action", table["action"], ""),
                 _coerce("events.value", table.get("value", ""), ""))


# Where the loaders went: ``from aosat_mj.config import load_scenario`` names the new home.
_MOVED = ("scenario_from_dict", "builtin_scenarios", "load_scenario_dict", "parse_override", "apply_overrides",
          "load_scenario")


def __getattr__(name: str):
    if name in _MOVED:
        raise ImportError(f"aosat_mj.config.{name} has moved: from aosat_mj.loading import {name}"
                          + (" (or from aosat_mj import load_scenario)" if name == "load_scenario" else ""))
    raise AttributeError(f"module 'aosat_mj.config' has no attribute {name!r}")
