"""The simulator with a loose bed: conservation, the release, containment, the recording of the grains."""

from __future__ import annotations

import numpy as np
import pytest

from aosat_mj.outputs import recording
from aosat_mj.loading import load_scenario
from aosat_mj.physics.model import build_model, rerun_geometry
from aosat_mj.outputs.rerun_writer import write_rrd
from aosat_mj.simulator import Simulator

def test_loose_bed_conserves_momentum_and_only_dissipates():
    """100 loose particles in the chamber, the bus spinning at 1 rpm, nothing external.

    With the measured contact settings (implicitfast, CG, elliptic cone, 20 ms;
    scripts/bench_particles.py) the total angular momentum of bus, wheel and bed
    drifts up to 3e-7 per second (first order in the step): held to 2.5e-6 over
    5 s, an equivalent torque of 2e-9 N m, 1/25 of the gravity-gradient torque at
    1 rpm. Contacts are dissipative, so the kinetic energy may only fall (to 1e-9 of
    it, rounding of the ledger's sums).
    """
    from aosat_mj.physics.model import LooseRegolith

    scenario = load_scenario("tumble", ["disturbances.gravity_gradient=false", "disturbances.drag=false",
                                        "disturbances.srp=false", "initial.omega_body_rpm=[1,0,0]"],
                             duration_s=5.0)
    aosat = build_model(LooseRegolith(count=100, seed=2), fuse=True)
    result = Simulator(scenario, aosat=aosat).run()
    assert result.error is None
    rec = result.records
    h = rec["h_total_eci_nms"]
    assert np.linalg.norm(h[-1] - h[0]) / np.linalg.norm(h[0]) < 2.5e-6
    energy = rec["kinetic_energy_j"]
    assert np.max(energy) <= energy[0] * (1 + 1e-9)
    assert energy[-1] < energy[0]  # the bed settles: something was dissipated
    # The bed carries momentum of its own: the ledger keeps the parts apart.
    assert np.linalg.norm(rec["h_regolith_eci_nms"][-1]) > 0.05 * np.linalg.norm(h[-1])


def _release_scenario(tmp_path, extra: str = "") -> str:
    path = tmp_path / "release.toml"
    path.write_text("""
[scenario]
duration_s = 3.0
[physics]
timestep_s = 0.002
[initial]
omega_body_rpm = [1.0, 0.05, 0.0]
wheel_speed_rpm = -1000.0
[disturbances]
gravity_gradient = false
drag = false
srp = false
[regolith]
count = 60
[[events]]
t_s = 1.0
action = "release"
""" + extra)
    return str(path)


def test_release_conserves_angular_momentum_and_moves_the_bed_with_the_bus(tmp_path):
    """The stowed block becomes loose particles at t = 1 s, nothing external acting.

    The release is internal: the total angular momentum must not jump. The bed
    starts as a rigid part of the bus, so the bus rate is set to keep J omega +
    h_wheel = H with the bed's inertia; the jump is held to 1e-12 (rounding of
    one 3x3 solve). Before the release the rigid ledger applies, after it the
    per-body one: both describe the same H.
    """
    sim = Simulator(load_scenario(_release_scenario(tmp_path)))
    result = sim.run()
    assert result.error is None
    rec, s = result.records, result.summary
    i = int(np.searchsorted(rec["t_s"], 1.0))
    assert s["release"]["t_s"] == pytest.approx(1.0) and s["release"]["n_particles"] == 60
    h = rec["h_total_eci_nms"]
    assert np.linalg.norm(h[i] - h[i - 1]) <= 1e-12 * np.linalg.norm(h[i - 1])
    # The centre of mass moves with the bed (the particles sit lower than the block's 14 cm).
    assert rec["com_body_m"][i, 2] < rec["com_body_m"][i - 1, 2]
    # The bed holds its share of the momentum from the first loose record.
    assert np.linalg.norm(rec["h_regolith_eci_nms"][i]) > 0.05 * np.linalg.norm(h[i])
    # Every particle is still in the chamber at the end, in body axes. Soft contacts
    # let a sphere sink into a wall by a little (measured below 1 % of a radius,
    # scripts/bench_particles.py); 10 % is allowed.
    aosat = sim.aosat
    d = sim.data
    rot = d.xmat[aosat.bus_body_id].reshape(3, 3)
    p_body = (d.xpos[aosat.particle_body_ids] - d.xpos[aosat.bus_body_id]) @ rot
    assert np.all(aosat.chamber.contains(p_body, 0.9 * aosat.particle_radii_m))


@pytest.mark.parametrize("extra, names", [
    ('[[events]]\nt_s = 2.0\naction = "release"\n', "events"),
])
def test_release_twice_is_rejected(tmp_path, extra, names):
    from aosat_mj.errors import ConfigError

    with pytest.raises(ConfigError, match=names):
        load_scenario(_release_scenario(tmp_path, extra))


def test_release_of_a_loose_bed_is_rejected(tmp_path):
    from aosat_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="release"):
        load_scenario(_release_scenario(tmp_path), ['regolith.state="loose"'])


def test_a_particle_outside_the_chamber_stops_the_run_with_the_time(tmp_path):
    # Shrink the chamber the check uses (not the walls): the bed is then "outside".
    from dataclasses import replace

    sim = Simulator(load_scenario(_release_scenario(tmp_path)))
    small = replace(sim._release_aosat.chamber, max_body_m=sim._release_aosat.chamber.max_body_m - [0, 0, 0.05])
    sim._release_aosat = replace(sim._release_aosat, chamber=small)
    result = sim.run()
    assert result.error is not None and "left the payload chamber by t = 1.100 s" in result.error
    assert np.isfinite(result.records["h_total_eci_nms"]).all()


def test_loose_bed_is_recorded_for_rerun(tmp_path):
    """After the release the particles are sampled (body axes, speed relative to the bus).

    At the release they move with the bus as one rigid body: relative speed zero to
    rounding (1e-12 m/s against the 1e-2 m/s the rotation gives them).
    """
    from rerun.chunk import RrdReader

    sim = Simulator(load_scenario(_release_scenario(tmp_path)))
    rec = sim.run().records
    index, pos, speed = rec["particles_record_index"], rec["particles_body_m"], rec["particles_speed_rel_m_s"]
    vel = rec["particles_vel_rel_body_m_s"]
    assert pos.shape == vel.shape == (len(index), 60, 3) and speed.shape == (len(index), 60)
    # The velocity's magnitude is the speed, to float32's rounding (its components are rounded first).
    np.testing.assert_allclose(np.linalg.norm(vel.astype(float), axis=-1), speed, rtol=1e-6, atol=1e-12)
    assert rec["t_s"][index[0]] == pytest.approx(1.0)  # from the release on
    assert np.max(speed[0]) < 1e-12
    assert np.all(sim.aosat.chamber.contains(pos[0], 0.99 * sim.aosat.particle_radii_m))
    # The per-record Parquet table leaves the sampled particles out; npz keeps them.
    recording.write_parquet(tmp_path / "bed.parquet", rec)
    assert not any(k.startswith("particles_") for k in recording.read_parquet(tmp_path / "bed.parquet"))
    recording.write_npz(tmp_path / "bed.npz", rec)
    with np.load(tmp_path / "bed.npz") as npz:
        np.testing.assert_array_equal(npz["particles_body_m"], pos)
    path = tmp_path / "bed.rrd"
    write_rrd(path, rec, rerun_geometry(sim.aosat))
    temporal = {c.entity_path.lstrip("/") for c in RrdReader(path).stream().collect().stream()
                if not c.is_static}
    assert {"world/body/particles", "world/body/gravity/field", "world/body/gravity/grains"} <= temporal


def test_a_loose_bed_keeps_the_physics_clock_on_the_control_clock():
    # Loose beds step at contacts.timestep_s, not physics.timestep_s: each control
    # period must still advance MuJoCo's time by exactly one period (to rounding of
    # the sum of 0.025 s steps, 1e-12 s over 40 steps).
    scenario = load_scenario("tumble", ['regolith.state="loose"', "regolith.count=20",
                                        "initial.omega_body_rpm=[1,0,0]", "contacts.timestep_s=0.025",
                                        "regolith.solref_timeconst_s=0.05"], duration_s=1.0)
    sim = Simulator(scenario)
    result = sim.run()
    assert result.error is None
    assert sim.data.time == pytest.approx(1.0, abs=1e-12)
    assert result.summary["physics_steps"] == 40


def test_a_lumped_payload_flies_where_the_scenario_puts_it():
    # regolith.state = "lumped": the paper's point-mass placement (Eqs. 4-7). At a
    # chamber corner the centre of mass moves by m p / M (closed form, to rounding)
    # and the major axis swings about z (0.2 % between Jxx and Jyy: 42 deg, as the
    # `aosat-mj info --envelope` corner does).
    from aosat_mj.physics.model import LumpedRegolith, mass_properties

    corner = (0.045, 0.045, 0.15)
    sim = Simulator(load_scenario("tumble", ['regolith.state="lumped"',
                                             f"regolith.position_body_m={list(corner)}"], duration_s=1.0))
    rec = sim.run().records
    expected = mass_properties(build_model(LumpedRegolith(corner)))
    np.testing.assert_allclose(rec["com_body_m"][0], expected.com_body_m, atol=1e-12)
    np.testing.assert_allclose(rec["inertia_body_kgm2"][0], expected.inertia_body_kgm2, atol=1e-12)
    assert rec["major_axis_tilt_deg"][0] > 40.0
