"""The flight software's knowledge ([flight]) and the composition root (aosat_mj/flight_software.py).

What the flight software assumes is configuration, separate from the truth it
approximates: a sweep of ``flight.*`` retunes it, a change of the truth model
([orbit], [regolith], [magnetorquer], [reaction_wheel]) does not.
"""

import inspect
import json
import math

import numpy as np
import pytest

from aosat_mj import constants
from aosat_mj.config import FlightSection, Scenario
from aosat_mj.loading import load_scenario, scenario_from_dict
from aosat_mj.errors import ConfigError
from aosat_mj.flight_software import bdot_gain_nms, build_flight_software, flight_gains
from controllers.base import AD_DIVERGED, ConstantController, OffController
from controllers.coil_command import CoilDriver
from controllers.flight import FlightSoftware, as_flight_software
from law_inputs import RPM, AlignedNavigator, sensor_readings

MU_M3_S2 = 3.986004418e14  # [m^3/s^2] WGS 84, written out: the test's own expectation
R_EQ_M = 6378.137e3  # [m] WGS 84
# Tilt of the IGRF-14 dipole at 2025.0, atan(sqrt(g11^2 + h11^2) / |g10|), by hand.
TILT_RAD = math.atan(math.hypot(1410.3, 4545.5) / 29350.0)
REL = 1e-15  # a handful of correctly rounded operations, evaluated in another order
BDOT = ["controller.type=acs", "controller.detumble_law=bdot_gyro"]


def avanzini_k(altitude_km, inclination_deg=51.6, j_min_kgm2=6.37e-3):
    """k* = 2 n (1 + sin xi_m) J_min (Avanzini and Giulietti 2012), by hand [N m s]."""
    n = math.sqrt(MU_M3_S2 / (R_EQ_M + altitude_km * 1e3) ** 3)
    return 2 * n * (1 + math.sin(math.radians(inclination_deg) + TILT_RAD)) * j_min_kgm2


def detumble_gain(overrides):
    law = build_flight_software(load_scenario("detumble", BDOT + overrides)).laws.laws["detumble"]
    return law.gains.k


def test_default_bdot_gain_follows_avanzini_for_aosat1():
    # n = sqrt(mu/a^3), a = 6378.137 + 400 km: n = 1.13137e-3 rad/s; xi_m = 51.6 + 9.2106 deg;
    # sin(60.8106 deg) = 0.872871; k = 2 * 1.13137e-3 * 1.872871 * 6.37e-3 = 2.69969e-5 N m s
    # (six digits: rel 1e-5), and the closed form at rounding level.
    flight = FlightSection()
    assert (flight.altitude_km, flight.inclination_deg, flight.j_min_kgm2) == (400.0, 51.6, 6.37e-3)
    assert math.sqrt(MU_M3_S2 / (R_EQ_M + 400e3) ** 3) == pytest.approx(1.13137e-3, rel=1e-5)
    assert constants.GEOMAGNETIC_DIPOLE_TILT_2025_RAD == pytest.approx(math.radians(9.2106), rel=1e-5)
    assert bdot_gain_nms(flight) == pytest.approx(2.69969e-5, rel=1e-5)
    assert bdot_gain_nms(flight) == pytest.approx(avanzini_k(400.0), rel=REL)
    # Bit for bit the gain flown before it was configuration (the golden runs fly the PD law,
    # so this is where a change of the float expression would show).
    assert bdot_gain_nms(flight) == 2.6996876091081012e-05
    assert detumble_gain([]) == bdot_gain_nms(flight)


@pytest.mark.parametrize("altitude_km", [300.0, 400.0, 550.0, 800.0])
def test_a_sweep_of_the_flight_altitude_retunes_the_bdot_gain(altitude_km):
    k = detumble_gain([f"flight.altitude_km={altitude_km}"])
    assert k == pytest.approx(avanzini_k(altitude_km), rel=REL)
    # k scales as n, i.e. as a^(-3/2): 1e-14 for the power and the ratio.
    a, a0 = R_EQ_M + altitude_km * 1e3, R_EQ_M + 400e3
    assert k / detumble_gain([]) == pytest.approx((a0 / a) ** 1.5, rel=1e-14)


def test_the_flight_inclination_and_inertia_retune_the_bdot_gain():
    k = detumble_gain(["flight.inclination_deg=97.5", "flight.j_min_kgm2=0.01"])
    assert k == pytest.approx(avanzini_k(400.0, 97.5, 0.01), rel=REL)


@pytest.mark.parametrize("truth", [
    ["orbit.altitude_km=600", "orbit.inclination_deg=97.5"],
    ["regolith.state=lumped", "regolith.position_body_m=[0.04, -0.04, 0.14]", "regolith.mass_kg=0.4"],
    ["magnetorquer.max_dipole_am2=0.1", "reaction_wheel.max_speed_rpm=3000"],
])
def test_the_truth_model_does_not_retune_the_flight_software(truth):
    # A dispersion of the true orbit, inertia, coils or wheel: the same gains, bit for bit.
    nominal = flight_gains(load_scenario("detumble", BDOT))
    dispersed = flight_gains(load_scenario("detumble", BDOT + truth))
    assert dispersed == nominal
    manager = build_flight_software(load_scenario("detumble", BDOT + truth)).manager
    assert manager.wheel_max_speed_rpm == 6000.0


def test_derived_gains_come_from_flight_unless_given():
    s = load_scenario("spin", ["spin.profile=ramp", "flight.j_xx_kgm2=0.04",
                               "flight.max_dipole_am2=0.3", "flight.altitude_km=500"])
    gains = flight_gains(s)
    assert gains["spin"].inertia_xx_kgm2 == gains["despin"].inertia_xx_kgm2 == 0.04
    assert gains["bdot_bang_bang"].max_dipole_am2 == 0.3
    assert gains["bdot"].k == pytest.approx(avanzini_k(500.0), rel=REL)
    # Given explicitly, a gain is flown as given, whatever [flight] says.
    s = load_scenario("spin", ["flight.j_xx_kgm2=0.04", "flight.altitude_km=500", "bdot.k=1e-5",
                               "spin.inertia_xx_kgm2=0", "bdot_bang_bang.max_dipole_am2=0.1"])
    gains = flight_gains(s)
    assert (gains["bdot"].k, gains["spin"].inertia_xx_kgm2, gains["despin"].inertia_xx_kgm2,
            gains["bdot_bang_bang"].max_dipole_am2) == (1e-5, 0.0, 0.04, 0.1)
    # The scenario keeps what it was given: None is "derive it".
    assert s.despin.inertia_xx_kgm2 is None and Scenario().bdot.k is None


def test_the_mode_manager_takes_the_spin_target_and_the_flight_wheel_limit():
    s = load_scenario("spin", ["spin.spin_rate_rpm=2.5", "flight.wheel_max_speed_rpm=4000"])
    fsw = build_flight_software(s)
    fsw.navigator = AlignedNavigator()
    assert (fsw.manager.spin_rate_rpm, fsw.manager.wheel_max_speed_rpm) == (2.5, 4000.0)
    # Flown: at 2.5 rpm with the wheel at 96 % of 4000 rpm, the fail-safe hands over to despin.
    fsw.command_mode("nominal", 0.0)
    fsw.command_mode("spin", 0.0)
    fsw(sensor_readings(omega=(2.5 * RPM, 0.0, 0.0), t=0.1, wheel=0.96 * 4000 * RPM))
    assert fsw.mode == "despin" and "of 4000 rpm" in fsw.transitions[-1]["reason"]


@pytest.mark.parametrize("override, start", [
    ("flight.altitude_km=50", "flight.altitude_km = 50.0 is not allowed: expected a number in (100, 1.5e+06] km"),
    ("flight.altitude_km=nan", "flight.altitude_km = nan is not allowed"),
    ("flight.inclination_deg=-1",
     "flight.inclination_deg = -1.0 is not allowed: expected a number in [0, 170.789] deg"),
    ("flight.inclination_deg=175", "flight.inclination_deg = 175.0 is not allowed"),
    ("flight.j_min_kgm2=0", "flight.j_min_kgm2 = 0.0 is not allowed: expected a number in [1e-06, 100] kg m^2"),
    ("flight.j_xx_kgm2=-0.035", "flight.j_xx_kgm2 = -0.035 is not allowed"),
    ("flight.max_dipole_am2=inf", "flight.max_dipole_am2 = inf is not allowed"),
    ("flight.wheel_max_speed_rpm=0", "flight.wheel_max_speed_rpm = 0.0 is not allowed"),
    ('flight.j_min_kgm2="big"', "flight.j_min_kgm2 = 'big' is not allowed: expected a finite number"),
    ("flight.mu_m3_s2=4e14", "unknown key flight.mu_m3_s2: allowed keys of [flight] are"),
    ("spin.spin_rate_rpm=0", "spin.spin_rate_rpm = 0.0 is not allowed: expected a spin target > 0 rpm"),
    ("bdot.k=-1e-5", "bdot.k = -1e-05 is not allowed: expected a number > 0 N m s"),
])
def test_bad_flight_values_are_one_line_errors(override, start):
    with pytest.raises(ConfigError) as err:
        load_scenario("spin", [override])
    message = str(err.value)
    assert message.startswith(start) and "\n" not in message, message


def test_the_scenario_round_trips_through_json_with_derived_gains_left_out():
    # scenario.json holds null where a gain is to be derived; read back, the same scenario.
    s = load_scenario("spin", ["flight.altitude_km=450", "bdot.k=2e-5"])
    again = scenario_from_dict(json.loads(json.dumps(s.to_dict())))
    assert again == s and again.spin.inertia_xx_kgm2 is None and again.bdot.k == 2e-5


# ---------------------------------------------------------------- one interface for every controller


class Spy:
    """A plain controller that remembers the mode it was flown in."""

    def __init__(self):
        self.modes = []

    def __call__(self, readings, mode):
        self.modes.append(mode)
        return OffController()(readings, mode)


def test_a_plain_controller_flies_every_commanded_mode():
    spy = Spy()
    fsw = as_flight_software(spy, "off", AlignedNavigator(), CoilDriver(0.2))
    assert fsw.mode == "off" and fsw.transitions == [] and fsw.refused == []
    fsw(sensor_readings(t=0.0))
    # off -> spin the ACS would refuse; a plain controller has no mode manager to refuse it.
    assert fsw.command_mode("spin", 1.0) and fsw.command_mode("spin", 1.5)
    fsw(sensor_readings(t=2.0))
    assert fsw.command_mode("detumble", 3.0)
    fsw(sensor_readings(omega=(math.nan, 0, 0), t=4.0))  # no fault path either: it only flies
    assert spy.modes == ["off", "spin", "detumble"]
    assert fsw.transitions == [
        {"t_s": 1.0, "from": "off", "to": "spin", "reason": "commanded"},
        {"t_s": 3.0, "from": "spin", "to": "detumble", "reason": "commanded"}]
    assert fsw.refused == [] and fsw.mode == "detumble"
    with pytest.raises(ValueError, match="mode = 'warp' is not allowed"):
        fsw.command_mode("warp", 5.0)


def test_flight_software_is_passed_through_and_plain_types_are_wrapped():
    acs = build_flight_software(load_scenario("spin"))
    assert as_flight_software(acs, "off", AlignedNavigator(), CoilDriver(0.2)) is acs and acs.mode == "nominal"
    for scenario, inner in ((Scenario(), OffController),
                            (load_scenario("wheel-step"), ConstantController)):
        fsw = build_flight_software(scenario)
        assert isinstance(fsw, FlightSoftware) and type(fsw.laws) is inner
        assert fsw.mode == scenario.initial.mode
    constant = build_flight_software(load_scenario("wheel-step"))
    constant.navigator = AlignedNavigator()
    cmd = constant(sensor_readings())
    c = load_scenario("wheel-step").controller
    assert cmd.wheel_torque_bus_nm == c.wheel_torque_bus_nm
    assert np.array_equal(cmd.dipole_body_am2, c.dipole_body_am2)


def test_every_law_finds_its_gains_among_the_flight_gains():
    # The composition root hands each law its section's gains (the law's default gains
    # name their section): every de-tumble and nominal law has one that flight_gains fills.
    from controllers.laws import DETUMBLE_LAWS, NOMINAL_LAWS, gains_section

    gains = flight_gains(load_scenario("detumble"))
    for name, cls in {**DETUMBLE_LAWS, **{f"nominal {k}": v for k, v in NOMINAL_LAWS.items()}}.items():
        section = gains_section(cls)
        assert section in gains, name
        assert type(gains[section]) is type(inspect.signature(cls).parameters["gains"].default), name


class _DivergedNavigator(AlignedNavigator):
    """A navigator that reports divergence, and counts its resets."""

    def __init__(self):
        self.resets = 0

    def update(self, r, magnetometer_fresh=True):
        return super().update(r, magnetometer_fresh)._replace(status=AD_DIVERGED)

    def reset(self):
        self.resets += 1


@pytest.mark.parametrize("mode, resets", [("detumble", 1), ("nominal", 0)])
def test_a_divergence_in_detumble_starts_the_attitude_determination_over(mode, resets):
    # In de-tumble (flown on the rates) a diverged estimate is reset, so that the hand-over
    # to nominal finds a new one; in an attitude mode the mode manager takes it to safe instead.
    fs = build_flight_software(load_scenario("detumble" if mode == "detumble" else "nominal"))
    fs.navigator = _DivergedNavigator()
    fs(sensor_readings(t=0.1))
    assert fs.navigator.resets == resets
    assert fs.mode == ("detumble" if mode == "detumble" else "safe")
