"""The control loop: MuJoCo steps the physics, the flight software flies it.

Each control step: fire due events, sense, control, actuate, set the
disturbance wrenches, then ``mj_step(model, data, nstep)``: MuJoCo runs the
``nstep`` physics steps of the control period in C. Records are written to
preallocated columns (``aosat_mj.records``); the ledger of a rigid
spacecraft, the derived records and the summary are computed, vectorised,
after the run.

Frames (docs/physics.md section 2): the MuJoCo world has ECI axes and its
origin at the system centre of mass at t = 0. The orbit is propagated
analytically outside MuJoCo, so MuJoCo integrates only the attitude motion
about the free-falling centre of mass; no 7.7 km/s ever enters the physics
engine.

Within a control period the magnetorquer torque m x B follows the attitude at
every integrator stage (``aosat_mj.coils``); the other external torques are
held in world axes, which at 35 rpm and 10 Hz turns them by up to 0.6 rad
against the body: a small error on torques of order 1e-7 N m.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from aosat_mj import actuators, disturbances, records as rec_schema
from aosat_mj.coils import MagnetorquerCoils, mean_rotation_applied
from aosat_mj.config import MODES, Scenario
from aosat_mj.constants import R_EARTH_EQ_M, RAD_S_PER_RPM
from aosat_mj.disturbances import DisturbanceModels
from aosat_mj.errors import SimulationError, UserCodeError, one_line
from aosat_mj.flight_software import build_coil_driver, build_flight_software, build_navigator
from aosat_mj.health import (
    MAX_ENERGY_GAIN_REL, BOOKS_CHECK_PERIOD_S, ConservationWatch, MujocoWarnings, check_contained, check_stable,
    check_step_rotation,
)
from aosat_mj.ledger import RigidLedger
from aosat_mj.loose_ledger import LooseLedger
from aosat_mj.model import AosatModel, LumpedRegolith, StowedRegolith, build_model
from aosat_mj.oracle import TruthNavigator
from aosat_mj.plugins import LawError
from aosat_mj.orbit_environment import OrbitEnvironment
from aosat_mj.rotations import cross3, quat_conj_mul_wxyz
from aosat_mj.sensors import SensorSuite
from aosat_mj.state import free_joint_adr, initial_motion, release, set_rigid_motion
from aosat_mj.summary import FlightLog, run_summary
from controllers.base import ZERO3, Controller, SensorReadings
from controllers.flight import as_flight_software
from controllers.smallmat import mat_vec3, norm3

_INTEGRATORS = {
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
_SOLVERS = {"Newton": mujoco.mjtSolver.mjSOL_NEWTON, "CG": mujoco.mjtSolver.mjSOL_CG,
            "PGS": mujoco.mjtSolver.mjSOL_PGS}
_CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


def set_physics_options(model: mujoco.MjModel, scenario: Scenario, n_particles: int) -> None:
    """Integrator, step and solver of the flown model: ``[physics]``, or ``[contacts]`` for a loose bed.

    NaN must stop the run, not silently reset it; nothing collides in a rigid model.
    """
    phys = scenario.physics
    model.opt.timestep = phys.timestep_s
    model.opt.integrator = _INTEGRATORS[phys.integrator]
    flags = mujoco.mjtDisableBit
    model.opt.disableflags |= flags.mjDSBL_AUTORESET
    if n_particles == 0:
        model.opt.disableflags |= flags.mjDSBL_CONTACT | flags.mjDSBL_CONSTRAINT
        return
    set_contact_options(model, scenario.contacts)


def set_contact_options(model: mujoco.MjModel, contacts) -> None:
    """Step, integrator and constraint solver of ``contacts`` (a ``[contacts]`` section)."""
    c = contacts
    model.opt.timestep = c.timestep_s
    model.opt.integrator = _INTEGRATORS[c.integrator]
    model.opt.solver = _SOLVERS[c.solver]
    model.opt.cone = _CONES[c.cone]
    model.opt.iterations = c.iterations
    model.opt.tolerance = c.tolerance


@dataclass
class RunResult:
    """What a run leaves: the records (arrays over time), the summary and the mode log."""

    records: dict[str, np.ndarray]
    summary: dict
    transitions: list[dict] = field(default_factory=list)
    error: str | None = None


class _Step:
    """One control step's state, passed between the loop's stages (one instance, reused)."""

    __slots__ = ("k", "t", "row", "rot_bi", "rot_ib", "com_body", "omega_body", "wheel_speed", "q_bi",
                 "b_eci", "b_body", "sun_body", "eclipse", "r_eci", "omega_world", "rotor_angle", "readings",
                 "dipole", "tau_mtq", "motor", "friction", "torques", "tau_couple", "rate")


class Simulator:
    """AOSAT-1 in orbit, flown by ``controller``.

    Parameters
    ----------
    scenario
        The validated configuration; with its seed it fixes the run.
    controller
        The flight software; by default the one the scenario names. Any
        ``controllers.base.Controller`` will do: one without a mode manager
        flies the modes the scenario's events command.
    aosat
        A prebuilt model variant (the scenario's regolith by default).
    """

    def __init__(self, scenario: Scenario, controller: Controller | None = None,
                 aosat: AosatModel | None = None):
        self.scenario = scenario
        self.flight = (build_flight_software(scenario) if controller is None
                       else as_flight_software(controller, scenario.initial.mode, build_navigator(scenario),
                                               build_coil_driver(scenario)))
        # The perfect estimator is handed the truth each step; the onboard one never is.
        navigator = self.flight.navigator
        self._oracle = navigator if isinstance(navigator, TruthNavigator) else None
        # The coils clip what the flight software realised only where their limit is the smaller.
        self._clip_dipole = np.any(np.asarray(scenario.magnetorquer.max_dipole_am2)
                                   < np.asarray(self.flight.coils.max_dipole_am2))
        seed = scenario.scenario.seed
        if aosat is None:
            aosat = build_model(_payload(scenario), fuse=True)
        self.control_period_s = scenario.physics.control_period_s
        self.nstep = scenario.physics.steps_per_control
        self.wheel = scenario.reaction_wheel
        self.rigid_ledger = RigidLedger(aosat)
        self._coils_on = False
        self._held_dipole = (ZERO3, ZERO3)  # the dipole [A m^2, B] and field [T, ECI] held
        self._bind_model(aosat)
        # The loose bed a release event will let go, built now: compiling is not free.
        self._release_aosat = (build_model(scenario.regolith.bed(seed), aosat.model_path, fuse=True)
                               if any(e.action == "release" for e in scenario.events) else None)
        self.environment = OrbitEnvironment(scenario, self.control_period_s)
        self.disturbances = DisturbanceModels(scenario.disturbances, disturbances.box_facets(aosat.bus_size_m))
        self.sensors = SensorSuite(scenario, seed)
        self._star_t_s = 0.0  # [s] when a star-tracker head last gave a solution (the start before the first)
        phys = scenario.physics
        self._max_rotation = phys.adaptive_reference_rate_rad_s * phys.timestep_s  # [rad] per step
        self._max_steps = 100 * self.nstep  # a guard against a runaway rate, far above any real one
        # A gyrostat's nutation rate is h_wheel / sqrt(J_yy J_zz) (Hughes 1986, ch. 7).
        j = self.rigid_ledger.inertia_body_kgm2
        self._wheel_nutation_per_rad_s = self.rigid_ledger.rotor_axial_kgm2 / math.sqrt(j[1, 1] * j[2, 2])
        self._next_event = 0
        self._mode, self._mode_index = self.flight.mode, MODES.index(self.flight.mode)
        self._release_log: dict | None = None
        self._impulse_eci_nms = np.zeros(3)  # [N m s] of the external torques so far
        self.books = ConservationWatch(phys.max_momentum_drift, MAX_ENERGY_GAIN_REL)
        self._books_every = max(1, round(BOOKS_CHECK_PERIOD_S / self.control_period_s))  # control steps
        self._max_rotation_per_step = phys.max_rotation_per_step_rad  # [rad]
        self._step = _Step()
        self.time_s = 0.0  # [s] time of the current control step
        self._flown = False
        self._set_initial_state()

    @property
    def mode(self) -> str:
        return self.flight.mode

    @property
    def gyro(self):
        """The gyro (a test may wrap its ``read`` to inject a fault)."""
        return self.sensors.gyro

    # ---------------------------------------------------------------- set-up

    def _bind_model(self, aosat: AosatModel) -> None:
        """Fly ``aosat``: copy its model, set the options, make the data, the coils and the ledger."""
        self.aosat = aosat
        # A copy: the simulator sets options, limits and the coils' gravity compensation,
        # which must not leak into another simulator built on the same AosatModel.
        self.model = m = copy.copy(aosat.model)
        set_physics_options(m, self.scenario, aosat.n_particles)
        self.data = mujoco.MjData(m)
        m.actuator_ctrlrange[aosat.wheel_actuator_id] = (-self.wheel.max_torque_nm, self.wheel.max_torque_nm)
        self.coils = MagnetorquerCoils(m, aosat.bus_body_id)
        self._rigid = aosat.n_particles == 0
        self.loose_ledger = None if self._rigid else LooseLedger(m, aosat, self.data, self.control_period_s)
        self._mass = self.loose_ledger.mass if self.loose_ledger else None
        # Rate-adaptive steps only for a rigid spacecraft: contacts need their fixed step.
        self._adaptive = self._rigid and self.scenario.physics.adaptive_step
        self._nstep_next = (self.nstep if self._rigid
                            else round(self.control_period_s / self.scenario.contacts.timestep_s))
        self._bus_qadr, self._bus_dadr = free_joint_adr(m, aosat.bus_body_id)

    def _set_initial_state(self) -> None:
        """Attitude and rates of the scenario, with the system centre of mass at rest at the origin."""
        env = {name: values[0] for name, values in self.environment.at_times(np.zeros(1)).items()}
        rot_bi, omega_body = initial_motion(self.scenario, env["rot_oi"], env["omega_oi_eci_rad_s"])
        set_rigid_motion(self.model, self.data, self.aosat, rot_bi, omega_body,
                         self.scenario.initial.wheel_speed_rpm * RAD_S_PER_RPM)

    def _release(self, t_s: float) -> None:
        """Let the stowed block go as the loose bed, the total angular momentum kept exactly."""
        old = (self.model, self.data, self.aosat)
        dipole, b = self._held_dipole
        self._bind_model(self._release_aosat)
        change = release(*old, self.rigid_ledger.inertia_body_kgm2, self.rigid_ledger.rotor_axial_kgm2,
                         self.model, self.data, self.aosat, self._mass)
        self.coils.set(dipole, b)
        self._release_log = {"t_s": t_s, "n_particles": int(self.aosat.n_particles),
                             "bus_rate_change_rad_s": change}

    # ---------------------------------------------------------------- the loop

    def run(self, duration_s: float | None = None, progress: bool = False,
            stop_on_mode: str | None = None) -> RunResult:
        """Fly for ``duration_s`` [s] (the scenario's by default) and return the records.

        ``stop_on_mode`` (the scenario's ``stop_on_mode`` by default) ends the run
        at the first control step after the mode has become that mode (e.g.
        "nominal": a de-tumble that is done). A run that goes unstable stops with
        ``result.error`` naming the time; the records up to then are kept.
        """
        if self._flown:
            raise RuntimeError("a Simulator flies once: build a new one for another run")
        self._flown = True
        duration = self.scenario.scenario.duration_s if duration_s is None else duration_s
        n_steps = max(1, round(duration / self.control_period_s))
        stop_on_mode = stop_on_mode or self.scenario.scenario.stop_on_mode or None
        decimation = self.scenario.recording.decimation
        n_rec = (n_steps + decimation - 1) // decimation + 1
        rec = rec_schema.allocate(n_rec)
        particles = rec_schema.ParticleSamples(n_rec, (self._release_aosat or self.aosat).n_particles)
        log = FlightLog(loose=self._release_aosat is not None or not self._rigid)
        bar = _progress_bar(n_steps) if progress else None
        wall0 = time.perf_counter()
        try:
            n_written = self._loop(n_steps, decimation, stop_on_mode, rec, particles, log, bar)
        finally:
            if bar is not None:
                bar.close()
        log.wall_time_s = time.perf_counter() - wall0
        log.impulse_eci_nms = self._impulse_eci_nms
        return self._finish(rec, n_written, particles, log)

    def _loop(self, n_steps, decimation, stop_on_mode, rec, particles, log, bar) -> int:
        """The control steps; the number of records written. A SimulationError ends it early."""
        start_mode = self.mode
        i_rec = 0
        with MujocoWarnings() as warnings:
            try:
                for k in range(n_steps + 1):
                    last = k == n_steps or (stop_on_mode is not None and self.mode == stop_on_mode
                                            and self.mode != start_mode)
                    recorded = k % decimation == 0 or last
                    tau_ext_world = self._control_step(k, rec, i_rec, recorded, apply=not last)
                    if recorded:
                        if not self._rigid and particles.due(i_rec, last):
                            particles.add(i_rec, *rec_schema.particles_body_state(
                                self.model, self.data, self.aosat.bus_body_id, self.aosat.particle_body_ids))
                        i_rec += 1
                    self._check_health(k, last)  # after the record: a stopped run keeps the bad state
                    if last:
                        log.ended_by = "duration" if k == n_steps else "stop_on_mode"
                        if bar is not None:  # a run stopped early fills its bar where it stopped
                            bar.total = bar.n = max(k, 1)
                            bar.refresh()
                        break
                    self._impulse_eci_nms += tau_ext_world * self.control_period_s
                    log.physics_steps += self._nstep_next
                    self._physics_step(k, warnings)
                    if bar is not None and k % 1000 == 999:
                        bar.update(1000)
            except SimulationError as exc:
                log.error = str(exc)
                log.ended_by = "user_code" if isinstance(exc, UserCodeError) else "unstable"
        return i_rec

    def _physics_step(self, k: int, warnings: list[str]) -> None:
        """MuJoCo's steps of one control period, then the health checks."""
        t_next = (k + 1) * self.control_period_s
        try:
            mujoco.mj_step(self.model, self.data, self._nstep_next)
        except (ValueError, mujoco.FatalError) as exc:  # an engine error (its arena full): the run stops
            raise SimulationError(f"the simulation stopped by t = {t_next:.3f} s: MuJoCo {one_line(exc)}") from None
        check_stable(self.data, t_next, warnings)
        if not self._rigid:
            check_contained(self.data, self.aosat, t_next)

    def _finish(self, rec, n_written, particles, log) -> RunResult:
        """Trim the records, add the rigid ledger and the derived records, and summarise."""
        if self.loose_ledger is not None:
            self.loose_ledger.flush(rec)
        records = {name: values[:n_written] for name, values in rec.items()}
        records.update(particles.arrays())
        # The rigid part of the run (all of it, or up to a release) has its ledger computed now.
        release_row = self._release_log["record"] if self._release_log else None
        n_rigid = n_written if release_row is None and self._rigid else (release_row or 0)
        if n_rigid:
            rigid = self.rigid_ledger.records({name: values[:n_rigid] for name, values in records.items()})
            for name, values in rigid.items():
                records[name][:n_rigid] = values
        rate = self.scenario.spin.spin_rate_rpm
        records.update(rec_schema.derived_records(records, self.environment, self.wheel.max_speed_rpm,
                                                  60.0 / rate if rate > 0 else 60.0))
        log.final_mode = self.mode
        log.transitions, log.refused = self.flight.transitions, self.flight.refused
        log.ledger_check = self.loose_ledger.check if self.loose_ledger else None
        log.momentum_drift_max = self.books.max_drift
        log.energy_gain_max = self.books.energy_gain_rel if log.loose else None
        if self._release_log is not None:
            log.release = {**{k: v for k, v in self._release_log.items() if k != "record"},
                           "t_s": float(records["t_s"][release_row])}
        summary = run_summary(self.scenario, records, log, self.environment.orbit.period_s,
                              self.control_period_s, self.rigid_ledger.rotor_axial_kgm2)
        return RunResult(records, summary, summary["mode_transitions"], log.error)

    def _fire_events(self, t: float, i_rec: int) -> None:
        """Fire every event due by ``t`` that has not fired yet (events are sorted)."""
        events = self.scenario.events
        while self._next_event < len(events) and events[self._next_event].t_s <= t + 1e-9:
            event = events[self._next_event]
            self._next_event += 1
            if event.action == "release":
                self._release(t)
                self._release_log["record"] = i_rec
            elif event.action == "mode":
                self.flight.command_mode(event.value, t)

    # ---------------------------------------------------------------- one control step

    def _control_step(self, k: int, rec: dict, i_rec: int, recorded: bool, apply: bool) -> np.ndarray:
        """Sense, control, actuate, set disturbances; write record row ``i_rec`` if ``recorded``;
        hold the commands over the next period if ``apply``.

        Returns the external torque on the system held over the period (world axes) [N m].
        """
        s = self._begin_step(k, i_rec)
        readings = self._sense(s)
        try:
            cmd = self.flight(readings)
        except LawError as exc:  # the user's code: the run ends here, its records kept
            raise UserCodeError(f"t = {s.t:.3f} s, mode {self.flight.mode}: {exc}") from None
        s.readings = readings
        if readings.star_solutions:
            self._star_t_s = s.t
        self._actuate(s, cmd)
        self._disturb(s)
        if apply:
            self._apply(s)
        if recorded:
            self._record(s, rec, i_rec)
        tau_ext_world = self._external_torque_world(s)
        if not self._rigid and apply:
            self.loose_ledger.hold(s.motor + s.friction, s.rotor_angle, s.wheel_speed, tau_ext_world,
                                   s.omega_world)
        return tau_ext_world

    def _check_health(self, k: int, last: bool) -> None:
        """The step's rotation against its limit; the books every 10 s of flight and at the end."""
        s = self._step
        step_s = self.control_period_s / self._nstep_next
        if not last and s.rate * step_s > self._max_rotation_per_step:  # the function says why
            check_step_rotation(s.t, s.rate, step_s, self._max_rotation_per_step)
        if k % self._books_every == 0 or last:
            self._check_books(s)

    def _check_books(self, s: _Step) -> None:
        """The momentum (and a loose bed's energy) against what the external torques explain."""
        if self._rigid:
            h, parts = self.rigid_ledger.momentum_eci_nms(s.rot_bi, s.omega_body, s.wheel_speed)
        else:
            h, parts, dissipated, energy = self.loose_ledger.books()
            if dissipated is not None:
                self.books.check_energy(s.t, dissipated, energy)
        self.books.check_momentum(s.t, h, self._impulse_eci_nms, parts)

    def _begin_step(self, k: int, i_rec: int) -> _Step:
        """Fire due events, read the environment's row and the bus's pose and rates."""
        s = self._step
        s.k, s.t = k, k * self.control_period_s
        self.time_s = s.t
        self._fire_events(s.t, i_rec)  # first: a release changes the model flown
        m, d, a = self.model, self.data, self.aosat
        s.row = self.environment.index(k)
        mujoco.mj_kinematics(m, d)
        s.rot_bi = d.xmat[a.bus_body_id].reshape(3, 3)
        s.rot_ib = s.rot_bi.T
        if self._rigid:
            s.com_body = self.rigid_ledger.com_body_m
        else:
            self._mass.update()
            s.com_body = self._mass.com_body_m
        s.omega_body = d.qvel[self._bus_dadr + 3:self._bus_dadr + 6].copy()
        s.wheel_speed = float(d.qvel[a.rotor_dof_id])
        if not self._rigid:
            s.omega_world = mat_vec3(s.rot_bi, s.omega_body)
            s.rotor_angle = self.loose_ledger.price_work(s.omega_world, s.wheel_speed)
        rows, i = self.environment.rows, s.row
        s.b_eci = rows["b_eci_t"][i]
        s.b_body = mat_vec3(s.rot_ib, s.b_eci)
        s.sun_body = mat_vec3(s.rot_ib, rows["sun_eci"][i])
        s.eclipse = bool(rows["eclipse"][i])
        s.r_eci = rows["r_eci_m"][i]
        s.q_bi = d.qpos[self._bus_qadr + 3:self._bus_qadr + 7]
        return s

    def _sense(self, s: _Step) -> SensorReadings:
        """What the sensors read at this step (the oracle, if it flies, is told the truth)."""
        rows, i = self.environment.rows, s.row
        if self._oracle is not None:
            self._oracle.set_truth(quat_conj_mul_wxyz(rows["q_oi_wxyz"][i], s.q_bi), s.q_bi.copy(),
                                   mat_vec3(s.rot_ib, rows["omega_oi_eci_rad_s"][i]))
        nadir = earth_radius = None
        if self.sensors.star_trackers:  # their Earth exclusion
            r = norm3(s.r_eci)
            nadir, earth_radius = mat_vec3(s.rot_ib, s.r_eci / -r), math.asin(min(1.0, R_EARTH_EQ_M / r))
        return self.sensors.read(
            t_s=s.t, omega_body_rad_s=s.omega_body, b_body_t=s.b_body, sun_body=s.sun_body,
            eclipse=s.eclipse, wheel_speed_rad_s=s.wheel_speed, dt_s=self.control_period_s,
            rot_bi=s.rot_bi, nadir_body=nadir, earth_angular_radius_rad=earth_radius,
            dipole_body_am2=self._held_dipole[0])

    def _actuate(self, s: _Step, cmd) -> None:
        """The coils' dipole and the motor torque the hardware gives for the command.

        The flight software's coil driver has realised the command as a dipole
        within the limits it knows; the coils clip it to their own where those are smaller.
        """
        dipole = cmd.dipole_body_am2
        if dipole is None or dipole is ZERO3:
            dipole = ZERO3
        elif self._clip_dipole:
            dipole = actuators.saturate_dipole(dipole, self.scenario.magnetorquer.max_dipole_am2)
        s.dipole = dipole if dipole is ZERO3 or any(dipole.tolist()) else ZERO3
        s.tau_mtq = actuators.magnetorquer_torque_body_nm(s.dipole, s.b_body)
        torque = actuators.wheel_motor_torque_nm(-cmd.wheel_torque_bus_nm, s.wheel_speed, self.wheel)
        s.motor = actuators.wheel_torque_within_headroom_nm(
            torque, s.wheel_speed, self.wheel, self.rigid_ledger.rotor_axial_kgm2,
            self.rigid_ledger.inertia_body_kgm2[0, 0], self.control_period_s)

    def _disturb(self, s: _Step) -> None:
        """The disturbance torques [N m, B], and the wrenches MuJoCo applies for them."""
        d, a = self.data, self.aosat
        rows, i = self.environment.rows, s.row
        xfrc = d.xfrc_applied
        if not self.scenario.disturbances.gravity_gradient:
            gg = ZERO3
            if not self._rigid:
                xfrc[a.bus_body_id] = 0.0
        elif self._rigid:
            # Rigid: the per-body wrenches would sum exactly to the rigid-body torque about
            # the centre of mass, and nothing else moves.
            gg = disturbances.gravity_gradient_torque_rigid_nm(mat_vec3(s.rot_ib, s.r_eci),
                                                               self.rigid_ledger.inertia_body_kgm2)
        else:  # each grain where it is, the rigid tree as one wrench on the bus
            gg = self._mass.gravity_gradient(s.r_eci, xfrc)
        drag, srp, res = self.disturbances.couples_body_nm(
            mat_vec3(s.rot_ib, rows["v_rel_eci_m_s"][i]), float(rows["density_kg_m3"][i]), s.sun_body,
            s.eclipse, s.b_body, s.com_body)
        s.torques = (gg, drag, srp, res)
        # Drag, SRP and the residual dipole act on the bus as couples: the orbit is
        # analytic, so their (1e-5 N) net forces are left out.
        s.tau_couple = drag + srp + res
        if self._rigid:
            s.tau_couple = s.tau_couple + gg
            xfrc[a.bus_body_id, 3:] = mat_vec3(s.rot_bi, s.tau_couple)
        else:
            xfrc[a.bus_body_id, 3:] += mat_vec3(s.rot_bi, s.tau_couple)

    def _apply(self, s: _Step) -> None:
        """Hold the commands over the control period: coils, motor, bearing friction, step size."""
        d, a = self.data, self.aosat
        s.rate = self._rotation_rate(s.omega_body, s.wheel_speed)
        if self._adaptive:
            self._nstep_next = self._adaptive_steps(s.rate)
        if s.dipole is not ZERO3 or self._coils_on:  # a zero dipole held: nothing to set
            self.coils.set(s.dipole, s.b_eci)
            self._coils_on = s.dipole is not ZERO3
        self._held_dipole = (s.dipole, s.b_eci)
        d.ctrl[a.wheel_actuator_id] = s.motor
        s.friction = actuators.wheel_friction_torque_nm(s.wheel_speed, self.wheel)
        d.qfrc_applied[a.rotor_dof_id] = s.friction

    def _record(self, s: _Step, rec: dict, i: int) -> None:
        """Write record row ``i``, in ``records.STEP_FIELDS`` order: this runs every recorded step."""
        gg, drag, srp, res = s.torques
        rec["t_s"][i] = s.t
        rec["q_bi_wxyz"][i] = s.q_bi
        rec["omega_bi_body_rad_s"][i] = s.omega_body
        rec["wheel_speed_rpm"][i] = s.wheel_speed / RAD_S_PER_RPM
        rec["wheel_torque_nm"][i] = s.motor
        rec["dipole_cmd_body_am2"][i] = s.dipole
        rec["dipole_law_body_am2"][i] = self.flight.coils.requested_body_am2
        rec["tau_mtq_body_nm"][i] = s.tau_mtq
        rec["tau_gg_body_nm"][i] = gg
        rec["tau_drag_body_nm"][i] = drag
        rec["tau_srp_body_nm"][i] = srp
        rec["tau_res_body_nm"][i] = res
        rec["b_body_t"][i] = s.b_body
        rec["sun_body"][i] = s.sun_body
        rec["eclipse"][i] = s.eclipse
        mode = self.flight.mode
        if mode is not self._mode:  # the index is looked up only when the mode changes
            self._mode, self._mode_index = mode, MODES.index(mode)
        rec["mode"][i] = self._mode_index
        readings, nav = s.readings, self.flight.navigation
        rec["b_meas_body_t"][i] = readings.b_body_t
        rec["sun_valid"][i] = readings.sun_valid
        rec["gyro_bias_rad_s"][i] = self.sensors.gyro.bias_rad_s
        rec["q_bi_est_wxyz"][i] = nav.q_bi_wxyz
        rec["omega_bi_est_body_rad_s"][i] = nav.omega_body_rad_s
        rec["gyro_bias_est_rad_s"][i] = nav.bias_rad_s
        rec["attitude_sigma3_rad"][i] = nav.attitude_sigma3_rad
        rec["gyro_bias_sigma3_rad_s"][i] = nav.bias_sigma3_rad_s
        rec["rate_sigma3_rad_s"][i] = nav.rate_sigma3_rad_s if nav.rate_sigma3_rad_s is not None else ZERO3
        if nav.gyro_sensitivity is not None:  # 0 (as preallocated) when not carried
            rec["gyro_sensitivity_est"][i] = nav.gyro_sensitivity
        rec["ad_status"][i] = nav.status
        rec["star_gap_s"][i] = s.t - self._star_t_s
        rec["r_eci_m"][i] = s.r_eci
        if not self._rigid:  # its ledger in blocks (a rigid one's after the run, RigidLedger.records)
            self.loose_ledger.keep(rec, i)

    def _external_torque_world(self, s: _Step) -> np.ndarray:
        """The external torque on the system over the period, world axes [N m], for the impulse."""
        gg = s.torques[0]
        tau_ext_body = s.tau_couple if self._rigid else s.tau_couple + gg
        tau_ext_world = mat_vec3(s.rot_bi, tau_ext_body)
        if s.dipole is not ZERO3:
            # The coils' torque turns with the body within the hold: its mean is (R A m) x B,
            # A the mean rotation over the period at the current rate.
            m_world = mat_vec3(s.rot_bi, mean_rotation_applied(s.omega_body, self.control_period_s, s.dipole))
            tau_ext_world = tau_ext_world + cross3(m_world, s.b_eci)
        return tau_ext_world

    def _rotation_rate(self, omega_body_rad_s: np.ndarray, wheel_speed_rad_s: float) -> float:
        """The fastest rotation in play [rad/s]: the bus rate plus the nutation the wheel's
        momentum drives, J_a |Omega| / sqrt(J_yy J_zz)."""
        wx, wy, wz = omega_body_rad_s.tolist()
        return math.sqrt(wx * wx + wy * wy + wz * wz) + self._wheel_nutation_per_rad_s * abs(wheel_speed_rad_s)

    def _adaptive_steps(self, rate: float) -> int:
        """Fewest equal physics steps in this control period that turn the body by <= theta_max.

        ``rate`` is ``_rotation_rate`` [rad/s]; theta_max = reference rate x
        ``physics.timestep_s`` (0.065 rad by default, about the converged 35 rpm
        x 0.01 s). The step is never longer than the control period. The timestep
        set here is the one MuJoCo uses for the next ``mj_step`` call.
        """
        nstep = min(self._max_steps, max(1, math.ceil(rate * self.control_period_s / self._max_rotation)))
        if nstep != self._nstep_next:
            self.model.opt.timestep = self.control_period_s / nstep
        return nstep


def _payload(scenario: Scenario):
    """The regolith variant the scenario starts with."""
    reg = scenario.regolith
    if reg.state == "loose":
        return reg.bed(scenario.scenario.seed)
    if reg.state == "lumped":
        return LumpedRegolith(tuple(reg.position_body_m), reg.mass_kg)
    return StowedRegolith(reg.mass_kg)


def _progress_bar(n_steps: int):
    from tqdm import tqdm

    return tqdm(total=n_steps, unit="step", delay=2.0, leave=False, mininterval=0.5)
