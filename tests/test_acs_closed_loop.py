"""Closed-loop ACS: the modes against the paper's requirements (Table 1, reqs. 3-6).

A test that fails because the physics says a requirement is not met is a
finding to report, not a tolerance to loosen.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from aosat_mj.config import Event
from aosat_mj.loading import load_scenario
from aosat_mj.errors import ConfigError
from aosat_mj.metrics import pointing_error_deg
from aosat_mj.simulator import Simulator

RPM = math.pi / 30.0
ORBIT_S = 5553.6


@pytest.fixture(scope="module")
def spin_run():
    return Simulator(load_scenario("spin")).run()


def test_spin_up_reaches_1_rpm_within_60_s_and_holds_within_2_percent(spin_run):
    # Req. 5 (1 rpm about body x) and req. 6 (steady within a minute).
    s, rec = spin_run.summary, spin_run.records
    assert spin_run.error is None
    assert s["spin_settle_time_s"] is not None and s["spin_settle_time_s"] <= 60.0
    t_spin = s["mode_transitions"][0]["t_s"]
    hold = rec["t_s"] >= t_spin + s["spin_settle_time_s"]
    wx = rec["omega_bo_body_rad_s"][hold, 0]
    assert np.all(np.abs(wx - RPM) <= 0.02 * RPM)
    assert s["spin_rate_rpm"] == pytest.approx(1.0, rel=0.02)
    # The spin law's time constant is J_xx / K1 = 0.035 / 7e-3 = 5 s, so the 2 % band
    # is reached after about 5 s ln(50) = 20 s; the paper reports "under 10 s".
    assert 10.0 < s["spin_settle_time_s"] < 30.0


def test_spin_is_paid_for_by_the_wheel(spin_run):
    # From rest the total momentum stays about zero: the wheel holds minus the bus's,
    # J_xx omega_x = -J_a Omega, so 1 rpm costs about 1470 rpm of wheel (docs/physics.md section 6).
    s = spin_run.summary
    assert 1300.0 < s["max_wheel_speed_rpm"] < 1600.0
    h = spin_run.records["h_total_eci_nms"]
    h_bus = spin_run.records["h_bus_eci_nms"]
    # The magnetorquers and the disturbances change H by far less than the bus's 3.7e-3 N m s.
    assert np.linalg.norm(h[-1]) < 0.02 * np.linalg.norm(h_bus[-1])


def test_despin_reaches_rest_within_60_s():
    result = Simulator(load_scenario("despin")).run()
    s = result.summary
    assert result.error is None
    assert s["despin_settle_time_s"] is not None and s["despin_settle_time_s"] <= 60.0
    # ... and the mode manager hands over to nominal once at rest for its hold.
    assert [tr["to"] for tr in s["mode_transitions"]] == ["despin", "nominal"]
    assert s["final_rate_bo_rad_s"] < 0.01


def test_detumble_from_a_moderate_rate_converges():
    # 3 rpm on each axis (0.54 rad/s, 1/12 of the paper's case) must come below
    # 0.01 rad/s well inside req. 3's 6 orbits: within 1.5 orbits for the momentum
    # law, its coils at the box's corners down to about 0.04 rad/s (measured 1.01
    # orbits); within four for the PD law, whose saturated torque acts at every
    # rate but whose attitude term holds the rate at 0.01-0.02 rad/s for orbits at
    # the end, the longer the better the estimate it acts on (measured 3.46 orbits
    # with the degree-8 onboard field, whose estimate is good to 0.01-0.07 rad
    # there; 2.48 with the dipole table); within two for B-dot, whose
    # Avanzini-Giulietti gain stops saturating below about 0.2 rad/s and then
    # decays exponentially (measured 1.56). The mode manager then holds 600 s
    # there and hands over to nominal.
    for law, orbits in (("momentum", 1.5), ("pd", 4.0), ("bdot_gyro", 2.0)):
        scenario = load_scenario("detumble", [f"controller.detumble_law={law}",
                                              "initial.omega_body_rpm=[3,3,3]"],
                                 duration_s=round((orbits + 0.2) * ORBIT_S, 1))  # on the 0.1 s grid
        s = Simulator(scenario).run().summary
        assert s["detumble_time_orbits"] is not None and s["detumble_time_orbits"] < orbits, law
        assert s["mode_transitions"][0]["to"] == "nominal", law


def test_sensor_fault_goes_to_safe_and_is_recorded():
    scenario = load_scenario("spin", duration_s=40.0)
    sim = Simulator(scenario)
    read = sim.gyro.read

    def failing(omega, dt):
        value = read(omega, dt)
        return value * np.nan if sim.time_s >= 20.0 else value

    sim.gyro.read = failing
    result = sim.run()
    assert result.error is None  # a sensor fault is the safe-mode path, not an error
    last = result.summary["mode_transitions"][-1]
    assert last["to"] == "safe" and "sensor fault" in last["reason"]
    assert last["t_s"] == pytest.approx(20.0)
    # Safe mode: actuators off.
    after = result.records["t_s"] > 20.0
    assert np.all(result.records["wheel_torque_nm"][after] == 0.0)
    assert np.all(result.records["dipole_cmd_body_am2"][after] == 0.0)


@pytest.mark.parametrize("overrides, names", [
    (["detumble.kd=-0.009"], "detumble.kd"),
    (["spin.k1=-7e-3"], "spin.k1"),
    (["spin.spin_rate_rpm=6.0"], "spin.spin_rate_rpm"),
    (["initial.mode=spinning"], "initial.mode"),
    (["controller.detumble_law=magic"], "controller.detumble_law"),
    (["mode_manager.spin_rate_rpm=2.0"], "spin_rate_rpm"),
])
def test_bad_acs_configuration_is_one_line_exit_2(overrides, names):
    args = [sys.executable, "-m", "aosat_mj", "run", "spin", "--duration", "1"]
    for o in overrides:
        args += ["--set", o]
    result = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aosat-mj: error:") and names in lines[0], result.stderr


def _scenario_file(tmp_path, events: str) -> str:
    path = tmp_path / "s.toml"
    path.write_text('[controller]\ntype = "acs"\n[initial]\nmode = "nominal"\n' + events)
    return str(path)


@pytest.mark.parametrize("events, names", [
    ('[[events]]\nt_s = 5.0\naction = "mode"\nvalue = "warp"\n', "events.value"),
    ('[[events]]\nt_s = 5.0\naction = "mode"\nvalue = "spin"\n'
     '[[events]]\nt_s = 5.0\naction = "mode"\nvalue = "safe"\n', "events"),
    ('[[events]]\nt_s = 5.0\naction = "mode"\nvalue = "despin"\n', "events"),
])
def test_bad_mode_timelines_are_rejected_before_the_run(tmp_path, events, names):
    with pytest.raises(ConfigError, match=names):
        load_scenario(_scenario_file(tmp_path, events))


_PD_LIMIT_CYCLES = pytest.mark.xfail(strict=True, reason=(
    "finding: with magnetorquers alone the paper's PD (Kp 9e-5, Kd 9e-3) does not enter the 5 deg "
    "cone from 90 deg off: the projection m = B x tau / |B|^2 loses the torque along B and the loop "
    "limit-cycles (after 4 orbits: 6.1 deg on the truth, 29.9 deg on the estimate). An ideal 3-axis "
    "torquer with the same gains enters the cone in about 0.1 orbit (paper: ~2)."))


@pytest.mark.slow
@pytest.mark.parametrize("law", [pytest.param("pd", marks=_PD_LIMIT_CYCLES), "wheel_pitch"])
def test_requirement_4_nominal_enters_and_holds_the_5_deg_cone_from_90_deg_off(law):
    # Req. 4 on the estimate, every disturbance on: enter the cone and stay in it to the end
    # of the 4 orbits (wheel_pitch measured: in at 290 s, 3.6 deg at worst over the last orbit).
    result = Simulator(load_scenario("nominal", [f"controller.nominal_law={law}"])).run()
    s, rec = result.summary, result.records
    assert s["time_in_cone_5deg_orbits"] is not None and s["time_in_cone_5deg_orbits"] < 1.0
    last_orbit = rec["t_s"] >= rec["t_s"][-1] - ORBIT_S
    assert np.max(pointing_error_deg(rec["q_bo_wxyz"][last_orbit])) < 5.0


_PD_HOVERS = pytest.mark.xfail(strict=True, reason=(
    "finding: in the IGRF-14 field the paper's PD law does not de-tumble from 35 rpm within the "
    "scenario's 12 orbits, on the estimate or on the truth: its Kp term keeps the rate hovering about "
    "0.01 rad/s (in the tilted dipole it took 7.95 orbits)"))


@pytest.mark.slow
@pytest.mark.parametrize("law", [pytest.param("pd", marks=_PD_HOVERS), "bdot_gyro", "momentum"])
def test_detumble_from_35_rpm_within_the_scenario_horizon(law):
    # The paper's case (35 rpm on each axis) with 0.2 A m^2 coils: below 0.01 rad/s within
    # the detumble scenario's 12 orbits (measured on the estimate: B-dot 7.33 orbits).
    scenario = load_scenario("detumble", [f"controller.detumble_law={law}", "recording.decimation=10"])
    s = Simulator(scenario).run(stop_on_mode="nominal").summary
    assert s["detumble_time_orbits"] is not None and s["detumble_time_orbits"] < 12.0


_R3_MISSED = pytest.mark.xfail(strict=True, reason=(
    "finding: the paper's laws miss requirement 3 (below 0.01 rad/s within 6 orbits from 35 rpm) "
    "with 0.2 A m^2 coils in the IGRF-14 field: B-dot takes 7.33 orbits, PD more than 12"))


@pytest.mark.slow
@pytest.mark.parametrize("law", [pytest.param("pd", marks=_R3_MISSED),
                                 pytest.param("bdot_gyro", marks=_R3_MISSED), "momentum"])
def test_requirement_3_detumble_from_35_rpm_within_6_orbits(law):
    # The momentum law measured 5.16 orbits (the proved bound: 3.06; the greedy law on the truth 5.13).
    scenario = load_scenario("detumble", [f"controller.detumble_law={law}", "recording.decimation=10"],
                             duration_s=6 * ORBIT_S)
    s = Simulator(scenario).run(stop_on_mode="nominal").summary
    assert s["detumble_time_orbits"] is not None and s["detumble_time_orbits"] <= 6.0


def test_spin_ledger_centrifugal_gravity_and_axes(spin_run):
    """The bed's milligravity at 1 rpm, against omega^2 r (docs/physics.md section 9).

    The stowed bed's centre is 14.8 cm from the system centre of mass, off the x axis:
    0.1047^2 x 0.148 = 1.62e-3 m/s^2. The transverse rates left by the magnetorquers
    (below 1 % of the spin) change it by under 2e-4 relative: held to 1e-3.
    """
    rec = spin_run.records
    rho = rec["regolith_com_body_m"][-1] - rec["com_body_m"][-1]
    wx = rec["omega_bi_body_rad_s"][-1, 0]
    expected = wx**2 * math.hypot(rho[1], rho[2])
    assert rec["bed_centrifugal_accel_m_s2"][-1] == pytest.approx(expected, rel=1e-3)
    assert expected == pytest.approx(1.62e-3, rel=0.01)
    # Stowed: the body axes are the principal axes, the wheel's margin is what is left to 6000 rpm.
    assert np.max(rec["major_axis_tilt_deg"]) < 1e-9
    np.testing.assert_allclose(rec["wheel_speed_margin_rpm"], 6000.0 - np.abs(rec["wheel_speed_rpm"]))
    # Coning of omega_BI from body x: at least the orbit rate's share, atan(n / omega)
    # = 0.62 deg (the inertial rate holds omega_OI too), and within the 10 deg fail-safe.
    n = 2 * math.pi / ORBIT_S
    assert math.degrees(math.atan2(n, RPM)) * 0.9 < rec["coning_deg"][-1] < 10.0


def test_spin_up_with_a_loose_bed_reaches_1_rpm_and_holds():
    # A first spin-stability check, small: 60 loose spheres from t = 0, the spin
    # scenario's command at 10 s. Req. 6 (steady within a minute) and 2 % on the hold,
    # with the bed shifting the inertia under the wheel law; no particle may leave the
    # chamber (the run would stop with an error).
    scenario = load_scenario("spin", ['regolith.state="loose"', "regolith.count=60"], duration_s=80.0)
    result = Simulator(scenario).run()
    s = result.summary
    assert result.error is None
    assert s["spin_settle_time_s"] is not None and s["spin_settle_time_s"] <= 60.0
    assert s["spin_rate_rpm"] == pytest.approx(1.0, rel=0.02)
    h = result.records["h_total_eci_nms"]
    assert np.linalg.norm(h[-1]) < 0.02 * np.linalg.norm(result.records["h_bus_eci_nms"][-1])


@pytest.mark.slow
def test_requirement_4_holds_with_the_regolith_released_in_nominal_pointing():
    # The bed let go inside the cone (in at about 414 s from 90 deg off): 100 loose grains
    # shift the inertia and knock the bus, and the wheel-pitch law keeps body z within the
    # 5 deg cone for the 1400 s after (measured: 2.7 deg at worst).
    scenario = load_scenario("nominal", ["regolith.count=100"], duration_s=2000.0)
    scenario = dataclasses.replace(scenario, events=(Event(t_s=600.0, action="release"),))
    result = Simulator(scenario).run()
    assert result.error is None and result.summary["final_mode"] == "nominal"
    rec = result.records
    after = rec["t_s"] >= 600.0
    assert np.max(pointing_error_deg(rec["q_bo_wxyz"][after])) < 5.0
