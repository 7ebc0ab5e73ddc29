"""What the flight software is told: the ``[flight]`` and ``[controller]`` sections.

``[flight]`` holds what the flight software assumes of the spacecraft and its
orbit (the nominal design, the planned orbit, the uploaded state vector's
error, its onboard field model), ``[controller]`` what flies. Both are
validated once, on load, like every section (``aosat_mj.config``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from aosat_mj import constants
from aosat_mj.errors import ConfigError
from aosat_mj.errors import require as _require
from aosat_mj.keys import check_fields
from controllers.laws import DETUMBLE_LAWS, NOMINAL_LAWS

_NAME = r"[A-Za-z_]\w*"
#: A user's factory (``aosat_mj.plugins``): "package.module:name" or "some/file.py:name".
FACTORY_PATTERN = re.compile(rf"^(?:{_NAME}(?:\.{_NAME})*|[^:]+\.py):{_NAME}$")
ALLOWED = '"package.module:name" or "path/to/file.py:name"'
#: The modes whose law can be the user's own (``controller.<mode>_law = "python"``).
USER_LAW_MODES = ("detumble", "nominal", "spin", "despin")


def check_factory_text(spec: str, field: str = "controller.factory") -> None:
    """Raise ConfigError unless ``spec`` has the factory's form (nothing is imported)."""
    if not FACTORY_PATTERN.match(spec):
        raise ConfigError(f"{field} = {spec!r} is not allowed: expected {ALLOWED}")




@dataclass(frozen=True)
class FlightSection:
    """What the flight software assumes: the nominal design and the planned orbit.

    Separate from the truth it approximates ([orbit], [magnetorquer],
    [reaction_wheel], the MJCF model): a dispersion of the true inertia or
    orbit does not retune the flight software, a change here does, on purpose.
    The composition root (aosat_mj.flight_software) derives from it the gains
    that the scenario does not give: ``bdot.k`` (Avanzini and Giulietti's
    closed form, from the orbit, the geomagnetic inclination and J_min),
    ``spin.inertia_xx_kgm2`` and ``despin.inertia_xx_kgm2`` (J_xx) and
    ``bdot_bang_bang.max_dipole_am2``; the mode manager's wheel fail-safes
    take ``wheel_max_speed_rpm``. Defaults: the nominal design
    (aosat_mj.constants).

    The onboard models (``controllers.ephemeris``): the orbit is propagated
    from a state vector the ground uploads at the epoch, the true one plus a
    Gaussian error of ``orbit_position_error_m`` and
    ``orbit_velocity_error_m_s`` (1 sigma per ECI axis, within 3 sigma, drawn from the
    scenario's seed). The defaults, 1 km and 0.1 m/s, are of the quality of a
    fresh two-line element set (an assumption: AOSAT-1 carries no GPS
    receiver): the semi-major axis is then off by about 2 dv / n = 180 m and
    the along-track error grows by about 1.7 km an orbit. The onboard field is
    the IGRF-14 to ``field_degree`` (1: the tilted dipole) at the epoch.

    The magnetometer reads the coils' own field (``magnetometer``'s coupling
    matrix). ``coil_interference`` says how the software copes:
    "compensate" subtracts C m with its calibration of C, off by
    ``coil_calibration_error`` (relative); "duty_cycle" switches the coils off
    for one control period in every ``duty_cycle_steps`` and uses the reading
    that follows; "none" takes the reading as it is.
    """

    altitude_km: float = constants.ISS_ALTITUDE_KM  # [km] circular orbit the B-dot gain assumes
    inclination_deg: float = constants.ISS_INCLINATION_DEG  # [deg] its inclination to the equator
    j_min_kgm2: float = constants.AOSAT1_J_MIN_KGM2  # [kg m^2] minimum principal moment (B-dot gain)
    j_xx_kgm2: float = constants.AOSAT1_J_XX_KGM2  # [kg m^2] about the spin axis (ramp feed-forward)
    j_yy_kgm2: float = constants.AOSAT1_J_YY_KGM2  # [kg m^2] about body y (the momentum laws' H = J omega)
    max_dipole_am2: float = constants.MAX_DIPOLE_AM2  # [A m^2] per coil, the limit the laws assume
    wheel_max_speed_rpm: float = constants.WHEEL_MAX_SPEED_RPM  # [rpm] the wheel fail-safes' top speed
    wheel_inertia_kgm2: float = constants.WHEEL_INERTIA_KGM2  # [kg m^2] rotor (pointing: the wheel's momentum)
    orbit_position_error_m: float = 1000.0  # [m] 1 sigma per ECI axis of the uploaded position
    orbit_velocity_error_m_s: float = 0.1  # [m/s] 1 sigma per ECI axis of the uploaded velocity
    field_degree: int = 8  # degree of the onboard IGRF-14 field (1: the tilted dipole)
    coil_interference: str = "compensate"  # "compensate", "duty_cycle" or "none"
    coil_calibration_error: float = 0.05  # [-] relative error of the coupling the software subtracts
    duty_cycle_steps: int = 10  # control periods per duty cycle, the first with the coils off

    def __post_init__(self):
        check_fields("flight", self)


#: The spin and de-spin modes' shipped law (Eqs. 17-18: the wheel drives the bus rate).
WHEEL_RATE_LAW = "wheel_rate"


@dataclass(frozen=True)
class ControllerSection:
    """What flies.

    ``acs``: the flight software, the mode manager with the law of each mode
    (gains in [detumble], [bdot], [bdot_bang_bang], [nominal], [spin], [despin],
    thresholds in [mode_manager], what it assumes of the spacecraft in [flight]);
    any mode's law can be your own, ``<mode>_law = "python"`` with
    ``<mode>_factory`` (``aosat_mj.plugins``), flying under the same mode manager.
    ``off``: actuators off; ``constant``: fixed commands; ``python``: your own
    whole controller, made by ``factory``, under a manager that takes every
    commanded mode and makes no transition of its own (no fail-safes).
    """

    type: str = "off"
    # for "acs": "momentum" (meets Table 1 req. 3), "momentum_bang_bang", "pd" (paper Eq. 14),
    # "bdot_fd", "bdot_gyro", "bdot_bang_bang", or "python" (detumble_factory)
    detumble_law: str = "momentum"
    # for "acs": "wheel_pitch" (meets req. 4), "pd" (paper Eq. 14) or "python" (nominal_factory)
    nominal_law: str = "wheel_pitch"
    spin_law: str = WHEEL_RATE_LAW  # for "acs": "wheel_rate" (paper Eqs. 17-18, [spin]) or "python"
    despin_law: str = WHEEL_RATE_LAW  # for "acs": "wheel_rate" (paper Eqs. 17-18, [despin]) or "python"
    detumble_factory: str = ""  # for detumble_law = "python": "package.module:name" or "file.py:name"
    nominal_factory: str = ""  # for nominal_law = "python"
    spin_factory: str = ""  # for spin_law = "python"
    despin_factory: str = ""  # for despin_law = "python"
    dipole_body_am2: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [A m^2] for "constant"
    wheel_torque_bus_nm: float = 0.0  # [N m] for "constant": torque on the bus about +x (paper's tau_rw)
    factory: str = ""  # for "python": "package.module:name" or "file.py:name", called as name(scenario)
    parameters: tuple[float, ...] | None = None  # for "python" laws: numbers the factories read, in their order
    law_budget_s: float = 1.0  # [s] wall-clock time a user's law may take in one call

    def __post_init__(self):
        check_fields("controller", self)
        if self.type == "python":
            check_factory_text(self.factory)
        else:
            _require(self.factory == "", "controller.factory", self.factory,
                     f'"" unless controller.type = "python" (it is {self.type!r})')
        laws = {"detumble": DETUMBLE_LAWS, "nominal": NOMINAL_LAWS, "spin": (WHEEL_RATE_LAW,),
                "despin": (WHEEL_RATE_LAW,)}
        for mode in USER_LAW_MODES:
            law, factory = getattr(self, f"{mode}_law"), getattr(self, f"{mode}_factory")
            _require(law in (*laws[mode], "python"), f"controller.{mode}_law", law,
                     " or ".join(map(repr, (*laws[mode], "python"))))
            if law == "python":
                _require(self.type == "acs", f"controller.{mode}_law", law,
                         f'a shipped law unless controller.type = "acs" (it is {self.type!r}): a whole '
                         'controller of your own is controller.type = "python"')
                check_factory_text(factory, f"controller.{mode}_factory")
            else:
                _require(factory == "", f"controller.{mode}_factory", factory,
                         f'"" unless controller.{mode}_law = "python" (it is {law!r})')
