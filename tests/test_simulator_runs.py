"""The simulator's runs: drag and shadow in flight, recordings, determinism, events and instability."""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict

import numpy as np
import pytest

from aosat_mj.outputs import recording
from aosat_mj.config import MODES
from aosat_mj.loading import load_scenario, scenario_from_dict
from aosat_mj.physics.model import build_model, mass_properties, rerun_geometry
from aosat_mj.truth.orbit import MU_EARTH_M3_S2, OMEGA_EARTH_RAD_S, R_EARTH_EQ_M
from aosat_mj.outputs.rerun_writer import write_rrd
from aosat_mj.simulator import Simulator
from controllers.base import OffController
from simulation_helpers import DERIVED_FIELDS, RECORD_FIELDS, quat_to_matrix, tumble_scenario

# --------------------------------------------------------------------------
# 6. Drag in the simulator (the drag model itself: test_disturbances.py)
# --------------------------------------------------------------------------


def test_drag_torque_at_400_km_in_the_simulator():
    # Equatorial circular orbit at 400 km: the air turns with the Earth in the
    # orbit plane, so v_rel = sqrt(mu/a) - omega_E a = 7174 m/s along o1 exactly,
    # and with B = O (zero Euler angles) body x meets the flow head on. Only the
    # +x face (0.10 x 0.34 m, centroid x = +5 cm) is hit; about the CoM at z = -0.79 cm
    # the force -q A x_hat gives tau = (0.05, 0, -z_c) x (-q A, 0, 0) = (0, q A z_c, 0),
    # about -y since z_c < 0: 5.67e-8 N m.
    scenario = scenario_from_dict({
        "scenario": {"duration_s": 1.0},
        "orbit": {"altitude_km": 400.0, "inclination_deg": 0.0},
        "initial": {"euler321_bo_deg": [0.0, 0.0, 0.0]},
        "disturbances": {"gravity_gradient": False, "drag": True, "srp": False, "drag_cd": 2.2}})
    rec = Simulator(scenario).run().records
    z_c = mass_properties(build_model()).com_body_m[2]
    assert -0.0080 < z_c < -0.0078  # [m] docs/physics.md section 1: about -0.8 cm
    a = R_EARTH_EQ_M + 400e3
    v_rel = math.sqrt(MU_EARTH_M3_S2 / a) - OMEGA_EARTH_RAD_S * a
    rho = 3.725e-12  # [kg/m^3] Vallado Table 8-4 at its 400 km band base
    q = 0.5 * 2.2 * rho * v_rel**2
    expected = np.array([0.0, q * 0.10 * 0.34 * z_c, 0.0])
    # Vallado's table is discontinuous at 400 km by 3e-5 relative (the 350-400 km
    # band ends at 3.7251e-12), and |r| = a to rounding may sit on either side:
    # 1e-4 relative. The zero components are rounding of v_rel_body (~1e-16).
    tau = rec["tau_drag_body_nm"][0]
    np.testing.assert_allclose(tau[1], expected[1], rtol=1e-4)
    assert tau[1] < 0 and 5.5e-8 < -tau[1] < 5.8e-8
    assert np.abs(tau[[0, 2]]).max() < 1e-12 * abs(tau[1])


# --------------------------------------------------------------------------
# 7. Solar pressure and the Earth's shadow
# --------------------------------------------------------------------------


def test_srp_is_zero_in_eclipse_and_not_in_sunlight():
    # Slow rotation, 1 s control: the default orbit and epoch enter the shadow
    # at about 535 s.
    scenario = scenario_from_dict({
        "scenario": {"duration_s": 700.0},
        "physics": {"timestep_s": 0.1, "control_period_s": 1.0},
        "initial": {"omega_body_rpm": [0.1, 0.2, 0.3]},
        "disturbances": {"gravity_gradient": False, "drag": False, "srp": True}})
    rec = Simulator(scenario).run().records
    eclipse = rec["eclipse"]
    assert eclipse.any() and not eclipse.all()
    srp = np.linalg.norm(rec["tau_srp_body_nm"], axis=1)
    assert np.all(rec["tau_srp_body_nm"][eclipse] == 0.0)
    # Sunlit: ~1e-9 N m (0.034 m^2 x 4.5e-6 Pa x a ~1 cm arm, docs/physics.md section 5).
    assert srp[~eclipse].min() > 1e-11
    # The shadow flags are the cylindrical model (docs/physics.md section 5), recomputed here
    # from the recorded orbit and Sun direction: r.s < 0 and |r - (r.s) s| < R_E.
    r = rec["r_eci_m"]
    sun = np.einsum("nij,nj->ni", quat_to_matrix(rec["q_bi_wxyz"]), rec["sun_body"])
    along = np.sum(r * sun, axis=1)
    off_axis = np.linalg.norm(r - along[:, None] * sun, axis=1)
    np.testing.assert_array_equal(eclipse, (along < 0) & (off_axis < R_EARTH_EQ_M))


# --------------------------------------------------------------------------
# 8. Recordings
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_tumble():
    sim = Simulator(load_scenario("tumble", duration_s=20.0))
    return sim, sim.run()


def expected_columns():
    """Flat column names of every record field, built from the layout rules alone."""
    names = []
    for field, shape in {**RECORD_FIELDS, **DERIVED_FIELDS}.items():
        if shape == ():
            names.append(field)
        elif shape == (4,):
            names += [f"{field}_{c}" for c in "wxyz"]
        elif shape == (3,):
            names += [f"{field}_{c}" for c in "xyz"]
        else:
            assert shape == (3, 3)
            names += [f"{field}_{a}{b}" for a in "xyz" for b in "xyz"]
    return names


def test_records_hold_every_field_with_its_shape(short_tumble):
    _, result = short_tumble
    rec = result.records
    n = len(rec["t_s"])
    assert n == 201
    for field, shape in {**RECORD_FIELDS, **DERIVED_FIELDS}.items():
        assert rec[field].shape == (n, *shape), field
        if field not in ("mode", "eclipse"):
            assert np.all(np.isfinite(rec[field])), field


def test_parquet_round_trip(short_tumble, tmp_path):
    import pyarrow.parquet as pq

    _, result = short_tumble
    path = tmp_path / "records.parquet"
    recording.write_parquet(path, result.records, {"summary": result.summary})
    columns = recording.read_parquet(path)
    assert set(expected_columns()) <= set(columns)
    flat = recording.flatten_records(result.records)
    for name in expected_columns():
        np.testing.assert_array_equal(columns[name], flat[name], err_msg=name)
    # Spot checks against the unflattened records, exact (Parquet stores float64).
    np.testing.assert_array_equal(columns["q_bi_wxyz_w"], result.records["q_bi_wxyz"][:, 0])
    np.testing.assert_array_equal(columns["omega_bi_body_rad_s_z"],
                                  result.records["omega_bi_body_rad_s"][:, 2])
    np.testing.assert_array_equal(columns["inertia_body_kgm2_xz"],
                                  result.records["inertia_body_kgm2"][:, 0, 2])
    np.testing.assert_array_equal(columns["eclipse"], result.records["eclipse"])
    np.testing.assert_array_equal(columns["mode"], result.records["mode"])
    meta = pq.read_schema(path).metadata
    assert json.loads(meta[b"summary"])["n_records"] == len(result.records["t_s"])


def _rrd_entities(path):
    from rerun.chunk import RrdReader

    chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().collect().stream():
        chunks[chunk.entity_path.lstrip("/")].append((chunk.is_static, chunk.to_record_batch()))
    return chunks


def test_rrd_of_a_run_opens_with_rerun(short_tumble, tmp_path):
    sim, result = short_tumble
    path = tmp_path / "run.rrd"
    write_rrd(path, result.records, rerun_geometry(sim.aosat))
    chunks = _rrd_entities(path)
    wanted = ["world/body", "world/body/bus", "world/body/b_field", "world/body/sun",
              "world/body/nadir", "world/orbit",
              "timeseries/rates/omega_bi", "timeseries/rates/omega_bo",
              "timeseries/euler/euler321_bo", "timeseries/wheel/speed_rpm",
              "timeseries/wheel/torque_nm", "timeseries/torques/mtq", "timeseries/torques/gg",
              "timeseries/torques/drag", "timeseries/torques/srp", "timeseries/torques/res",
              "timeseries/mode", "timeseries/momentum/total", "timeseries/momentum/bus",
              "timeseries/momentum/wheel", "timeseries/momentum/regolith",
              "timeseries/energy/kinetic_j", "timeseries/magnetorquer/dipole_cmd",
              "timeseries/environment/b_body_ut", "timeseries/environment/eclipse",
              "timeseries/mass/com_body_mm", "timeseries/mass/inertia_diag_kgm2"]
    missing = [e for e in wanted if e not in chunks]
    assert not missing
    # One point per record on the time series, and the attitude as logged.
    times, quats = [], []
    for is_static, batch in chunks["world/body"]:
        if not is_static and "Transform3D:quaternion" in batch.schema.names:
            times += batch.column("sim_time").cast("int64").to_pylist()
            quats += [row[0] for row in batch.column("Transform3D:quaternion").to_pylist()]
    order = np.argsort(times)
    q_xyzw = np.array(quats)[order]
    # Rerun stores float32, hence 1e-7 on unit quaternions; scalar last.
    np.testing.assert_allclose(q_xyzw[:, 3], result.records["q_bi_wxyz"][:, 0], atol=1e-7)
    np.testing.assert_allclose(q_xyzw[:, :3], result.records["q_bi_wxyz"][:, 1:], atol=1e-7)
    n_points = sum(batch.num_rows for is_static, batch in chunks["timeseries/wheel/speed_rpm"]
                   if not is_static)
    assert n_points == len(result.records["t_s"])


# --------------------------------------------------------------------------
# 9-10. Determinism, and logging that never steers
# --------------------------------------------------------------------------


class GyroSpy:
    """The off controller, keeping what the gyro read."""

    def __init__(self):
        self.omega = []

    def __call__(self, readings, mode):
        self.omega.append(readings.omega_body_rad_s.copy())
        return OffController()(readings, mode)


def _run_with_spy(seed, duration_s=10.0, overrides=()):
    spy = GyroSpy()
    scenario = load_scenario("tumble", list(overrides), duration_s=duration_s, seed=seed)
    return Simulator(scenario, controller=spy).run(), np.array(spy.omega)


def _assert_records_identical(a, b):
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key, strict=True)


def test_same_seed_same_run_bit_for_bit():
    (first, gyro_first), (second, gyro_second) = _run_with_spy(3), _run_with_spy(3)
    _assert_records_identical(first.records, second.records)
    np.testing.assert_array_equal(gyro_first, gyro_second)
    ignore = {"wall_time_s", "real_time_factor"}
    assert ({k: v for k, v in first.summary.items() if k not in ignore}
            == {k: v for k, v in second.summary.items() if k not in ignore})


# What a seed draws: the sensors' readings and the estimate made from them.
SEEDED_RECORDS = {"b_meas_body_t", "sun_valid", "gyro_bias_rad_s", "q_bi_est_wxyz", "omega_bi_est_body_rad_s",
                  "gyro_bias_est_rad_s", "attitude_sigma3_rad", "gyro_bias_sigma3_rad_s", "rate_sigma3_rad_s",
                  "ad_status", "attitude_error_body_rad", "attitude_error_rad", "rate_error_body_rad_s",
                  "gyro_bias_error_rad_s", "gyro_sensitivity_est"}


def test_other_seed_other_noise_same_physics():
    # The gyro's mounting errors off (they are drawn per seed too, and at 35 rpm a
    # 0.3 deg misalignment alone moves a reading by 0.02 rad/s), and the filter told so
    # (its estimate of them would move the rate as much): the noise remains.
    quiet = ["gyro.misalignment_sigma_rad=0", "gyro.scale_factor_error_sigma=0",
             "estimator.gyro_scale_factor_sigma=0", "estimator.gyro_misalignment_sigma_rad=0"]
    (first, gyro_first), (other, gyro_other) = _run_with_spy(3, overrides=quiet), _run_with_spy(4, overrides=quiet)
    # Gyro white noise is 3.5e-5 / sqrt(0.1 s) = 1.1e-4 rad/s per sample, the bias
    # 3.9e-5 rad/s (1 sigma) and the bias estimates differ too: two seeds must differ
    # at every sample (identical draws would be a seeding bug), by about 2e-4 rad/s.
    assert np.all(np.any(gyro_first != gyro_other, axis=1))
    assert 1e-5 < np.std(gyro_first - gyro_other) < 1e-3
    # The off controller ignores the sensors: the physics is the same bit for bit.
    physics = {key: value for key, value in first.records.items() if key not in SEEDED_RECORDS}
    _assert_records_identical(physics, {key: other.records[key] for key in physics})
    assert any(not np.array_equal(first.records[key], other.records[key]) for key in SEEDED_RECORDS)
    assert other.summary["seed"] == 4


def test_decimation_never_changes_the_physics():
    # 20.5 s: 205 control steps, so the last record (always kept) is not on
    # the decimation grid.
    full = Simulator(load_scenario("tumble", duration_s=20.5)).run().records
    thin = Simulator(load_scenario("tumble", ["recording.decimation=10"],
                                   duration_s=20.5)).run().records
    keep = np.r_[np.arange(0, 205, 10), 205]
    np.testing.assert_array_equal(thin["t_s"], full["t_s"][keep])
    assert set(thin) == set(full)
    # Statistics over neighbouring samples (a window mean, a time derivative) are
    # computed from the records kept, so they may differ; every state may not.
    windowed = {"wobble_deg", "bed_tangential_accel_m_s2"}
    for key in set(full) - windowed:
        np.testing.assert_array_equal(thin[key], full[key][keep], err_msg=key, strict=True)


# --------------------------------------------------------------------------
# 11. Events
# --------------------------------------------------------------------------


def test_commanded_mode_event_switches_at_its_time(tmp_path):
    path = tmp_path / "event.toml"
    path.write_text(
        '[scenario]\nname = "event"\nduration_s = 10.0\n'
        '[disturbances]\ngravity_gradient = false\ndrag = false\nsrp = false\n'
        '[[events]]\nt_s = 5.0\naction = "mode"\nvalue = "safe"\n')
    result = Simulator(load_scenario(str(path))).run()
    assert result.error is None
    t, mode = result.records["t_s"], result.records["mode"]
    np.testing.assert_array_equal(mode[t < 5.0 - 1e-9], MODES.index("off"))
    np.testing.assert_array_equal(mode[t >= 5.0 - 1e-9], MODES.index("safe"))
    transitions = result.summary["mode_transitions"]
    assert len(transitions) == 1
    (entry,) = transitions
    assert entry["from"] == "off" and entry["to"] == "safe" and entry["reason"] == "commanded"
    assert entry["t_s"] == pytest.approx(5.0, abs=1e-9)
    assert result.summary["final_mode"] == "safe"
    assert result.transitions == transitions


# --------------------------------------------------------------------------
# 12. Instability
# --------------------------------------------------------------------------


def test_unstable_run_stops_with_the_time_and_keeps_finite_records():
    # MuJoCo's explicit Euler at 0.1 s on the 35 rpm tumble (omega dt = 0.6 rad)
    # blows up within seconds (docs/physics.md section 10). The books and the rotation
    # limit, which would stop it first (test_numerical_health.py) and which a scenario
    # cannot lift past their ceilings, are lifted here inside the simulator, so that the
    # state itself goes non-finite and the last guard is the one tested.
    scenario = tumble_scenario(600.0, physics={"timestep_s": 0.1, "control_period_s": 0.1,
                                               "integrator": "Euler"})
    sim = Simulator(scenario)
    sim._rotation.limit_rad = math.inf
    sim.books.max_momentum_drift = math.inf
    result = sim.run()
    assert result.error is not None
    match = re.search(r"t = (\d+\.\d+) s", result.error)
    assert match, result.error
    t_error = float(match.group(1))
    rec = result.records
    assert 0.0 < t_error < 600.0
    assert 0 < len(rec["t_s"]) < 6001
    # Records stop at the last good control instant, one period before the
    # step that failed.
    np.testing.assert_allclose(rec["t_s"][-1], t_error - 0.1, atol=1e-9)
    for key, values in rec.items():
        if key not in ("mode", "eclipse"):
            assert np.all(np.isfinite(values)), key
    assert result.summary["error"] == result.error
    assert result.summary["duration_s"] == rec["t_s"][-1]


# --------------------------------------------------------------------------
# The recipe for a finer step (docs/validation.md)
# --------------------------------------------------------------------------


def test_timestep_setting_is_the_step_taken_at_35_rpm():
    # docs/validation.md ("Integrator and timestep"): "runs that need that phase to 1e-3 rad
    # per orbit set physics.timestep_s=0.0025". At 35 rpm on all axes the step
    # must then be 2.5 ms: 40 RK4 steps per 0.1 s control period. With the
    # rate-adaptive rule at its default 0.0635 rad per step the simulator takes
    # ceil(|omega| 0.1 s / 0.0635 rad) = 10 or 11 steps (~9.4 ms) instead:
    # measured over one torque-free orbit, 592 528 steps, an attitude error of
    # 2.9e-2 rad and a momentum drift of 2.0e-6, where a true 2.5 ms step gives
    # 3.7e-5 rad and 2.6e-9 (test_simulator_slow.py). Halving timestep_s at
    # 35 rpm changes nothing, so the convergence test of docs/physics.md section 10
    # ("halve it until the answer stops changing") passes vacuously, and the
    # summary reports a physics_timestep_s that was not used.
    scenario = load_scenario("tumble", ["physics.timestep_s=0.0025"], duration_s=10.0)
    summary = Simulator(scenario).run().summary
    assert summary["physics_timestep_s"] == 0.0025
    assert summary["physics_steps"] == round(10.0 / 0.0025)
