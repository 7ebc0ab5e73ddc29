"""The control loop: MuJoCo steps the physics, the flight software flies it.

Each control step: fire due events, sense, control, actuate, set the
disturbance wrenches, then the physics object (``aosat_mj.physics``: rigid, or
with the bed loose) runs MuJoCo's ``nstep`` physics steps of the control period
in C. Records are written to preallocated columns (``aosat_mj.records``); the
ledger of a rigid spacecraft, the derived records and the summary are computed,
vectorised, after the run.

Frames (docs/physics.md section 2): the MuJoCo world has ECI axes and its
origin at the system centre of mass at t = 0. The orbit is propagated
analytically outside MuJoCo, so MuJoCo integrates only the attitude motion
about the free-falling centre of mass; no 7.7 km/s ever enters the physics
engine.

Within a control period the magnetorquer torque m x B follows the attitude at
every integrator stage (``aosat_mj.physics.coils``); the other external torques are
held in world axes, which at 35 rpm and 10 Hz turns them by up to 0.6 rad
against the body: a small error on torques of order 1e-7 N m.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from aosat_mj import records as rec_schema
from aosat_mj.truth import actuators, disturbances
from aosat_mj.physics.coils import mean_rotation_applied
from aosat_mj.config import MODES, Scenario
from aosat_mj.constants import R_EARTH_EQ_M, RAD_S_PER_RPM
from aosat_mj.truth.disturbances import DisturbanceModels
from aosat_mj.errors import SimulationError, UserCodeError
from aosat_mj.flight_software import build_coil_driver, build_flight_software, build_navigator
from aosat_mj.physics.health import (
    MAX_ENERGY_GAIN_REL, BOOKS_CHECK_PERIOD_S, ConservationWatch, MujocoWarnings, StepRotationWatch,
)
from aosat_mj.physics.ledger import RigidLedger
from aosat_mj.physics.model import AosatModel, build_model, starting_payload
from aosat_mj.oracle import TruthNavigator
from aosat_mj.plugins import LawError
from aosat_mj.truth.orbit_environment import OrbitEnvironment
from aosat_mj.physics import build_physics
from aosat_mj.physics.base import PhysicsSettings
from aosat_mj.rotations import cross3, quat_conj_mul_wxyz
from aosat_mj.sensors import sensor_suite
from aosat_mj.physics.state import initial_motion
from aosat_mj.summary import FlightLog, run_summary
from controllers.base import ZERO3, Controller, SensorReadings
from controllers.flight import as_flight_software
from controllers.smallmat import mat_vec3, norm3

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
                 "b_eci", "b_body", "sun_body", "eclipse", "r_eci", "readings",
                 "dipole", "tau_mtq", "motor", "friction", "torques", "tau_couple", "tau_ext_body", "rate")


@dataclass
class _Flight:
    """A run in progress: its plan, the next control step and record row, and what it keeps."""

    n_steps: int
    decimation: int
    start_mode: str
    stop_on_mode: str | None
    rec: dict
    particles: object
    log: FlightLog
    bar: object
    wall0: float
    k: int = 0  # the next control step
    i_rec: int = 0  # the next record row
    ended: bool = False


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
            aosat = build_model(starting_payload(scenario.regolith, seed), fuse=True)
        self.control_period_s = scenario.physics.control_period_s
        self.nstep = scenario.physics.steps_per_control
        self.wheel = scenario.reaction_wheel
        self.rigid_ledger = RigidLedger(aosat)
        self._held_dipole = (ZERO3, ZERO3)  # the dipole [A m^2, B] and field [T, ECI] held
        settings = PhysicsSettings(scenario.physics, scenario.contacts, self.wheel.max_torque_nm,
                                   self.control_period_s)
        self.physics = build_physics(aosat, settings, self.rigid_ledger)
        # Rows recorded rigid, for the ledger computed after the run: None, all of them.
        self._rigid_rows = None if aosat.n_particles == 0 else 0
        # The loose bed a release event will let go, built now: compiling is not free.
        self._release_aosat = (build_model(scenario.regolith.bed(seed), aosat.model_path, fuse=True)
                               if any(e.action == "release" for e in scenario.events) else None)
        self.environment = OrbitEnvironment(scenario.orbit, scenario.geomagnetic, self.control_period_s)
        self.disturbances = DisturbanceModels(scenario.disturbances, disturbances.box_facets(aosat.bus_size_m))
        self.sensors = sensor_suite(scenario, seed)
        self._star_t_s = 0.0  # [s] when a star-tracker head last gave a solution (the start before the first)
        phys = scenario.physics
        self._rotation = StepRotationWatch(phys.max_rotation_per_step_rad, self.rigid_ledger.inertia_body_kgm2,
                                           self.rigid_ledger.rotor_axial_kgm2)
        self._next_event = 0
        self._mode, self._mode_index = self.flight.mode, MODES.index(self.flight.mode)
        self._release_log: dict | None = None
        self._impulse_eci_nms = np.zeros(3)  # [N m s] of the external torques so far
        self.books = ConservationWatch(phys.max_momentum_drift, MAX_ENERGY_GAIN_REL)
        self._books_every = max(1, round(BOOKS_CHECK_PERIOD_S / self.control_period_s))  # control steps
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

    # The physics object's model, data and spacecraft, for inspection (they change at a release).
    model = property(lambda self: self.physics.model)
    data = property(lambda self: self.physics.data)
    aosat = property(lambda self: self.physics.aosat)

    # ---------------------------------------------------------------- set-up

    def _set_initial_state(self) -> None:
        """Attitude and rates of the scenario, with the system centre of mass at rest at the origin."""
        env = {name: values[0] for name, values in self.environment.at_times(np.zeros(1)).items()}
        rot_bi, omega_body = initial_motion(self.scenario.initial, env["rot_oi"], env["omega_oi_eci_rad_s"])
        self.physics.set_motion(rot_bi, omega_body, self.scenario.initial.wheel_speed_rpm * RAD_S_PER_RPM)

    def _release(self, i_rec: int) -> None:
        """Let the stowed block go as the loose bed, the total angular momentum kept exactly."""
        self.physics, change = self.physics.release(self._release_aosat, *self._held_dipole)
        self._rigid_rows = i_rec  # the release's own row is the first loose one
        self._release_log = {"n_particles": int(self.physics.aosat.n_particles), "bus_rate_change_rad_s": change}

    # ---------------------------------------------------------------- the loop

    def run(self, duration_s: float | None = None, progress: bool = False,
            stop_on_mode: str | None = None) -> RunResult:
        """Fly for ``duration_s`` [s] (the scenario's by default) and return the records.

        ``stop_on_mode`` (the scenario's ``stop_on_mode`` by default) ends the run
        at the first control step after the mode has become that mode (e.g.
        "nominal": a de-tumble that is done). A run that goes unstable stops with
        ``result.error`` naming the time; the records up to then are kept.

        The same as ``start``, then ``advance`` and ``step_physics`` in turn until
        ``advance`` says the run has ended, then ``finish``: the steps a batch of
        worlds (``aosat_mj.worlds``) takes for each of its worlds.
        """
        self.start(duration_s, progress, stop_on_mode)
        try:
            with MujocoWarnings() as warnings:
                while self.advance():
                    self.step_physics(warnings)
        finally:
            self._close_bar()
        return self.finish()

    def start(self, duration_s: float | None = None, progress: bool = False,
              stop_on_mode: str | None = None) -> None:
        """Allocate the records and the flight log of a run (``run``'s parameters)."""
        if self._flown:
            raise RuntimeError("a Simulator flies once: build a new one for another run")
        self._flown = True
        duration = self.scenario.scenario.duration_s if duration_s is None else duration_s
        n_steps = max(1, round(duration / self.control_period_s))
        decimation = self.scenario.recording.decimation
        n_rec = (n_steps + decimation - 1) // decimation + 1
        self._flight_state = _Flight(
            n_steps=n_steps, decimation=decimation, start_mode=self.mode,
            stop_on_mode=stop_on_mode or self.scenario.scenario.stop_on_mode or None,
            rec=rec_schema.allocate(n_rec),
            particles=rec_schema.ParticleSamples(n_rec, (self._release_aosat or self.aosat).n_particles),
            log=FlightLog(loose=self._release_aosat is not None or self._rigid_rows == 0),
            bar=_progress_bar(n_steps) if progress else None, wall0=time.perf_counter())

    def advance(self) -> bool:
        """The next control step, up to the physics: True when the physics is to fly the period
        after it (``step_physics``), False when the run has ended (its duration, its stop mode or
        a ``SimulationError``, which the flight log keeps)."""
        f = self._flight_state
        if f.ended:
            return False
        k, log = f.k, f.log
        try:
            last = k == f.n_steps or (f.stop_on_mode is not None and self.mode == f.stop_on_mode
                                      and self.mode != f.start_mode)
            recorded = k % f.decimation == 0 or last
            tau_ext_world = self._control_step(k, f.rec, f.i_rec, recorded, apply=not last)
            if recorded:
                self.physics.sample_particles(f.particles, f.i_rec, last)
                f.i_rec += 1
            self._check_health(k, last)  # after the record: a stopped run keeps the bad state
        except SimulationError as exc:
            return self._end(exc)
        if last:
            log.ended_by = "duration" if k == f.n_steps else "stop_on_mode"
            if f.bar is not None:  # a run stopped early fills its bar where it stopped
                f.bar.total = f.bar.n = max(k, 1)
                f.bar.refresh()
            f.ended = True
            return False
        self._impulse_eci_nms += tau_ext_world * self.control_period_s
        log.physics_steps += self.physics.nstep
        return True

    def step_physics(self, warnings: list[str]) -> None:
        """MuJoCo's steps of the period ``advance`` prepared, then the health checks; a
        ``SimulationError`` ends the run (``advance`` then says so). ``warnings``: MuJoCo's, as
        ``MujocoWarnings`` collects them."""
        f = self._flight_state
        try:
            self.physics.step((f.k + 1) * self.control_period_s, warnings)
        except SimulationError as exc:
            self._end(exc)
            return
        if f.bar is not None and f.k % 1000 == 999:
            f.bar.update(1000)
        f.k += 1

    def finish(self) -> RunResult:
        """The records, the summary and the mode log of a run that has ended."""
        f = self._flight_state
        self._close_bar()
        f.log.wall_time_s = time.perf_counter() - f.wall0
        f.log.impulse_eci_nms = self._impulse_eci_nms
        return self._finish(f.rec, f.i_rec, f.particles, f.log)

    def _end(self, exc: SimulationError) -> bool:
        """End the run on ``exc``, its records kept; False (for ``advance``)."""
        f = self._flight_state
        f.log.error = str(exc)
        f.log.ended_by = "user_code" if isinstance(exc, UserCodeError) else "unstable"
        f.ended = True
        return False

    def _close_bar(self) -> None:
        f = self._flight_state
        if f.bar is not None:
            f.bar.close()
            f.bar = None

    def _finish(self, rec, n_written, particles, log) -> RunResult:
        """Trim the records, add the rigid ledger and the derived records, and summarise."""
        self.physics.finish(rec)
        records = {name: values[:n_written] for name, values in rec.items()}
        records.update(particles.arrays())
        # The rigid part of the run (all of it, or up to a release) has its ledger computed now.
        n_rigid = n_written if self._rigid_rows is None else self._rigid_rows
        if n_rigid:
            rigid = self.rigid_ledger.records({name: values[:n_rigid] for name, values in records.items()})
            for name, values in rigid.items():
                records[name][:n_rigid] = values
        rate = self.scenario.spin.spin_rate_rpm
        records.update(rec_schema.derived_records(records, self.environment, self.wheel.max_speed_rpm,
                                                  60.0 / rate if rate > 0 else 60.0))
        log.final_mode = self.mode
        log.transitions, log.refused = self.flight.transitions, self.flight.refused
        log.ledger_check = self.physics.ledger_check
        log.momentum_drift_max = self.books.max_drift
        log.energy_gain_max = self.books.energy_gain_rel if log.loose else None
        if self._release_log is not None:  # its time as recorded, on the control grid
            log.release = {"t_s": float(records["t_s"][self._rigid_rows]), **self._release_log}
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
                self._release(i_rec)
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
        if apply:
            self.physics.after_control(s.motor + s.friction, tau_ext_world)
        return tau_ext_world

    def _check_health(self, k: int, last: bool) -> None:
        """The step's rotation against its limit; the books every 10 s of flight and at the end."""
        s = self._step
        if not last:
            self._rotation.check(s.t, s.rate, self.control_period_s / self.physics.nstep)
        if k % self._books_every == 0 or last:
            self._check_books(s)

    def _check_books(self, s: _Step) -> None:
        """The momentum (and a loose bed's energy) against what the external torques explain."""
        h, parts, dissipated, energy = self.physics.books(s.rot_bi, s.omega_body, s.wheel_speed)
        if dissipated is not None:
            self.books.check_energy(s.t, dissipated, energy)
        self.books.check_momentum(s.t, h, self._impulse_eci_nms, parts)

    def _begin_step(self, k: int, i_rec: int) -> _Step:
        """Fire due events, read the environment's row and the bus's pose and rates."""
        s = self._step
        s.k, s.t = k, k * self.control_period_s
        self.time_s = s.t
        self._fire_events(s.t, i_rec)  # first: a release changes the physics flown
        s.row = self.environment.index(k)
        s.rot_bi, s.com_body, s.omega_body, s.wheel_speed, s.q_bi = self.physics.begin_step()
        s.rot_ib = s.rot_bi.T
        rows, i = self.environment.rows, s.row
        s.b_eci = rows["b_eci_t"][i]
        s.b_body = mat_vec3(s.rot_ib, s.b_eci)
        s.sun_body = mat_vec3(s.rot_ib, rows["sun_eci"][i])
        s.eclipse = bool(rows["eclipse"][i])
        s.r_eci = rows["r_eci_m"][i]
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
        rows, i = self.environment.rows, s.row
        gg = self.physics.gravity_gradient_nm(s.r_eci, s.rot_ib, self.scenario.disturbances.gravity_gradient)
        drag, srp, res = self.disturbances.couples_body_nm(
            mat_vec3(s.rot_ib, rows["v_rel_eci_m_s"][i]), float(rows["density_kg_m3"][i]), s.sun_body,
            s.eclipse, s.b_body, s.com_body)
        s.torques = (gg, drag, srp, res)
        # Drag, SRP and the residual dipole act on the bus as couples: the orbit is
        # analytic, so their (1e-5 N) net forces are left out.
        s.tau_couple = drag + srp + res
        s.tau_ext_body = s.tau_couple + gg
        self.physics.apply_external(s.rot_bi, s.tau_couple, s.tau_ext_body)

    def _apply(self, s: _Step) -> None:
        """Hold the commands over the control period: coils, motor, bearing friction, step size."""
        s.rate = self._rotation.rate(s.omega_body, s.wheel_speed)
        self.physics.plan_steps(s.rate)
        self._held_dipole = (s.dipole, s.b_eci)
        s.friction = actuators.wheel_friction_torque_nm(s.wheel_speed, self.wheel)
        self.physics.hold(s.dipole, s.b_eci, s.motor, s.friction)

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
        self.physics.keep(rec, i)  # a loose ledger in blocks (a rigid one's after the run)

    def _external_torque_world(self, s: _Step) -> np.ndarray:
        """The external torque on the system over the period, world axes [N m], for the impulse."""
        tau_ext_world = mat_vec3(s.rot_bi, s.tau_ext_body)
        if s.dipole is not ZERO3:
            # The coils' torque turns with the body within the hold: its mean is (R A m) x B,
            # A the mean rotation over the period at the current rate.
            m_world = mat_vec3(s.rot_bi, mean_rotation_applied(s.omega_body, self.control_period_s, s.dipole))
            tau_ext_world = tau_ext_world + cross3(m_world, s.b_eci)
        return tau_ext_world


def _progress_bar(n_steps: int):
    from tqdm import tqdm

    return tqdm(total=n_steps, unit="step", delay=2.0, leave=False, mininterval=0.5)
