"""The mass, momentum and energy ledger: what each part of the spacecraft carries.

Three parts: the bus (everything welded to it), the wheel's rotor and the
regolith. Momenta are about the system centre of mass in ECI axes [N m s];
kinetic energies are each part's motion relative to that centre [J].

A rigid spacecraft (regolith stowed or lumped) has constant mass properties
in body axes, so its ledger is a vectorised function of the records,
computed after the run (``RigidLedger``). A loose bed moves, so its ledger is
read from MuJoCo's state at each recorded step (``LooseLedger``), and checked
there against MuJoCo's own subtree quantities.
"""

from __future__ import annotations

import mujoco
import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.model import AosatModel, build_model, parallel_axis_kgm2
from aosat_mj.rotations import cross_rows, quat_to_matrix_wxyz

GROUPS = ("bus", "wheel", "regolith")


def group_matrix(aosat: AosatModel, bodies: np.ndarray) -> np.ndarray:
    """(3, len(bodies)) 0/1 rows selecting the bus, wheel and regolith bodies."""
    groups = np.zeros((3, len(bodies)))
    wheel = {aosat.rotor_body_id}
    regolith = set(aosat.regolith_body_ids.tolist())
    for j, b in enumerate(bodies):
        groups[1 if b in wheel else 2 if b in regolith else 0, j] = 1.0
    return groups


class RigidLedger:
    """Body-axes mass properties of the rigid spacecraft (bus, wheel, stowed regolith).

    Everything but the axisymmetric rotor's spin is welded to the bus, so the
    system centre of mass, the inertia of each part about it and the rotor's
    axial inertia are constants in body axes. They are read from the unfused
    model, where the stowed block is a body of its own.
    """

    def __init__(self, aosat: AosatModel):
        parts = build_model(aosat.regolith, aosat.model_path) if aosat.n_particles == 0 else aosat
        m = parts.model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)  # reference pose: body axes = world axes
        bodies = np.arange(1, m.nbody)
        mass = m.body_mass[bodies]
        x = d.xipos[bodies]
        x_cm = mass @ x / mass.sum()
        rot = d.ximat[bodies].reshape(-1, 3, 3)
        own = np.einsum("kij,kj,klj->kil", rot, m.body_inertia[bodies], rot)
        rho = x - x_cm
        self.com_body_m = x_cm - d.xpos[parts.bus_body_id]
        reg = np.isin(bodies, parts.regolith_body_ids)
        self.regolith_com_body_m = (mass[reg] @ x[reg] / mass[reg].sum() - d.xpos[parts.bus_body_id]
                                    if reg.any() else np.full(3, np.nan))
        # Each part's inertia about the system centre of mass: its bodies' own, shifted.
        self.group_inertia_body_kgm2 = np.array([own[sel].sum(axis=0) + parallel_axis_kgm2(mass[sel], rho[sel])
                                                 for sel in group_matrix(parts, bodies) > 0])
        self.inertia_body_kgm2 = self.group_inertia_body_kgm2.sum(axis=0)  # (3, 3) about the CoM
        self.rotor_axial_kgm2 = aosat.wheel_inertia_kgm2

    def part_momenta_eci_nms(self, rot_bi: np.ndarray, omega_body_rad_s: np.ndarray,
                             wheel_speed_rad_s: np.ndarray) -> np.ndarray:
        """Each part's angular momentum about the system centre of mass [N m s, ECI], (3, n, 3).

        h_g = R J_g omega for each part, plus R (I_a Omega x) for the wheel, with body
        rate omega (n, 3) [rad/s, B], rotor rate Omega (n,) relative to the bus about +x
        and R = R_BI (n, 3, 3).
        """
        h_body = np.einsum("gij,nj->gni", self.group_inertia_body_kgm2, omega_body_rad_s)
        h_body[1, :, 0] += self.rotor_axial_kgm2 * wheel_speed_rad_s
        return np.einsum("nij,gnj->gni", rot_bi, h_body)

    def momentum_eci_nms(self, rot_bi: np.ndarray, omega_body_rad_s: np.ndarray,
                         wheel_speed_rad_s: float) -> tuple[np.ndarray, float]:
        """Total angular momentum about the system centre of mass [N m s, ECI] at one instant,
        and the sum of its parts' magnitudes [N m s]."""
        h_eci = self.part_momenta_eci_nms(rot_bi[None], omega_body_rad_s[None], np.array([wheel_speed_rad_s]))[:, 0]
        return h_eci.sum(axis=0), float(np.linalg.norm(h_eci, axis=1).sum())

    def records(self, records: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Centre of mass, inertia, momenta and kinetic energy of a rigid run, vectorised.

        Momenta as ``part_momenta_eci_nms``; with body rate omega (B) and rotor rate
        Omega relative to the bus about +x, T = 1/2 omega.J omega + I_a Omega omega_x
        + 1/2 I_a Omega^2.
        """
        n = len(records["t_s"])
        omega = records["omega_bi_body_rad_s"]
        spin = records["wheel_speed_rpm"] * RAD_S_PER_RPM
        rot_bi = quat_to_matrix_wxyz(records["q_bi_wxyz"])
        h_eci = self.part_momenta_eci_nms(rot_bi, omega, spin)
        ia = self.rotor_axial_kgm2
        energy_groups = 0.5 * np.einsum("ni,gij,nj->gn", omega, self.group_inertia_body_kgm2, omega)
        energy_groups[1] += ia * spin * omega[:, 0] + 0.5 * ia * spin**2
        energy = energy_groups.sum(axis=0)
        return {
            "com_body_m": np.broadcast_to(self.com_body_m, (n, 3)).copy(),
            "regolith_com_body_m": np.broadcast_to(self.regolith_com_body_m, (n, 3)).copy(),
            "inertia_body_kgm2": np.broadcast_to(self.inertia_body_kgm2, (n, 3, 3)).copy(),
            "h_bus_eci_nms": h_eci[0], "h_wheel_eci_nms": h_eci[1], "h_regolith_eci_nms": h_eci[2],
            "h_total_eci_nms": h_eci.sum(axis=0), "kinetic_energy_j": energy,
            "kinetic_energy_bus_j": energy_groups[0], "kinetic_energy_wheel_j": energy_groups[1],
            "kinetic_energy_regolith_j": energy_groups[2],
            "energy_dissipated_bed_j": np.zeros(n),
        }


class MassState:
    """Per-body mass properties of the flown model, read from MuJoCo's state.

    ``bodies`` are every body but the world. Spheres (the particles) have an
    isotropic inertia that needs no turning; only the others are rotated.
    """

    def __init__(self, model: mujoco.MjModel, aosat: AosatModel):
        self.model = model
        self.bodies = np.arange(1, model.nbody)
        self.mass_kg = model.body_mass[self.bodies]
        self.mass_total_kg = float(self.mass_kg.sum())
        self.groups = group_matrix(aosat, self.bodies)
        roots = model.body_rootid[self.bodies]
        tree_rows = np.flatnonzero(roots != self.bodies)  # rows of bodies below a root
        self._tree_rows = np.union1d(tree_rows, np.flatnonzero(np.isin(self.bodies, roots[tree_rows])))
        self._tree_roots = roots[self._tree_rows]
        moments = model.body_inertia[self.bodies]
        anisotropic = np.ptp(moments, axis=1) > 1e-12 * moments.max(axis=1)
        self._anisotropic = np.flatnonzero(anisotropic)
        self._isotropic_moment = np.where(anisotropic, 0.0, moments[:, 0])
        self._inertia_world = moments[:, :, None] * np.eye(3)  # rows of turned bodies set each step

    def state(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """System centre of mass (world) [m], per-body inertia about their own centres (world)
        [kg m^2] (K, 3, 3) and per-body centres (world) [m] (K, 3).

        Needs ``mj_kinematics`` at the current state. The inertia array is reused
        from call to call: callers must not modify it.
        """
        x = data.xipos[1:]  # every body but the world, as a view
        x_cm = self.mass_kg @ x / self.mass_total_kg
        turn = self._anisotropic
        rot = data.ximat[self.bodies[turn]].reshape(-1, 3, 3)
        inertia = self._inertia_world
        inertia[turn] = np.einsum("kij,kj,klj->kil", rot, self.model.body_inertia[self.bodies[turn]], rot)
        return x_cm, inertia, x

    def momentum_energy(self, data: mujoco.MjData, x_cm, inertia, x) -> tuple[np.ndarray, np.ndarray]:
        """Angular momentum (3 parts, 3) [N m s, ECI] and kinetic energy (3 parts,) [J], both
        about the system centre of mass. Needs ``mj_comPos`` and ``mj_comVel``."""
        cvel = data.cvel[1:]  # [rot; lin] at the subtree centre of mass of each body's root
        omega = cvel[:, :3]
        v = cvel[:, 3:].copy()
        # A particle is its own root, so its centre is that subtree's: only the bodies of
        # the bus's tree need the shift from their root's subtree centre of mass.
        shift = self._tree_rows
        v[shift] += cross_rows(omega[shift], x[shift] - data.subtree_com[self._tree_roots])
        v_cm = self.mass_kg @ v / self.mass_total_kg
        rho, dv = x - x_cm, v - v_cm
        spin = self._isotropic_moment[:, None] * omega
        turn = self._anisotropic
        spin[turn] = np.einsum("kij,kj->ki", inertia[turn], omega[turn])
        h = spin + self.mass_kg[:, None] * cross_rows(rho, dv)
        energy = 0.5 * (np.sum(omega * spin, axis=1) + self.mass_kg * np.sum(dv * dv, axis=1))
        return self.groups @ h, self.groups @ energy

    def inertia_body_kgm2(self, rot_ib: np.ndarray, inertia, x, x_cm) -> np.ndarray:
        """System inertia about its centre of mass, body axes [kg m^2] (3, 3)."""
        return rot_ib @ (inertia.sum(axis=0) + parallel_axis_kgm2(self.mass_kg, x - x_cm)) @ rot_ib.T


class LooseLedger:
    """The ledger of a loose bed, one recorded step at a time, and the bed's energy balance.

    The energy the bed has dissipated since it went loose is the work of the
    wheel motor, its bearing friction and the external torques, less the rise
    in kinetic energy. The work of each control period is priced at the start
    of the next, from what was held over it (``hold``).
    """

    def __init__(self, model: mujoco.MjModel, aosat: AosatModel, control_period_s: float):
        self.mass = MassState(model, aosat)
        self.model, self.aosat = model, aosat
        self.control_period_s = control_period_s
        self._particle_mass = model.body_mass[aosat.particle_body_ids]
        self._particle_mass_total = float(self._particle_mass.sum()) or 1.0
        self._rotor_qadr = model.jnt_qposadr[model.joint("rw_hinge").id]
        self._euler_family = model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
        self.work_in_j = 0.0  # [J] work of motor, bearing friction and external torques
        self.energy_ref_j: float | None = None  # [J] kinetic energy at the first loose step
        self._pending = None  # what the last control period held, to price its work
        # Largest differences of the ledger from MuJoCo's own (subtree_com, subtree_angmom).
        self.check = {"com_m": 0.0, "h_nms": 0.0}

    def price_work(self, data: mujoco.MjData, omega_world: np.ndarray, wheel_speed_rad_s: float) -> float:
        """Add the last control period's work; the rotor angle now [rad].

        The rotor torques were constant over it: their work is torque x angle turned,
        or, for the Euler-family integrators, which step the angle with the new speed,
        torque x sum of dt (Omega_i + Omega_i+1) / 2, the work that matches their own
        kinetic energy. The external torques' is trapezoidal in the bus rate.
        """
        rotor_angle = float(data.qpos[self._rotor_qadr])
        if self._pending is not None:
            torque_rotor, angle0, speed0, tau_world, omega_world0 = self._pending
            turned = rotor_angle - angle0
            if self._euler_family:
                turned -= 0.5 * self.model.opt.timestep * (wheel_speed_rad_s - speed0)
            self.work_in_j += (torque_rotor * turned + 0.5 * self.control_period_s
                               * float(tau_world @ (omega_world0 + omega_world)))
        return rotor_angle

    def books(self, data: mujoco.MjData, state) -> tuple[np.ndarray, float, float | None, float]:
        """Total angular momentum [N m s, ECI], the sum of the parts' |h| [N m s], the energy the
        bed has dissipated [J] (None before the first loose step) and the kinetic energy [J]."""
        h_groups, energy_groups = self.mass.momentum_energy(data, *state)
        energy = float(energy_groups.sum())
        dissipated = None if self.energy_ref_j is None else self.work_in_j - (energy - self.energy_ref_j)
        return h_groups.sum(axis=0), float(np.linalg.norm(h_groups, axis=1).sum()), dissipated, energy

    def hold(self, data, state, rotor_torque_nm, rotor_angle, wheel_speed_rad_s, tau_ext_world,
             omega_world) -> None:
        """Remember what this control period holds, to price its work at the next step."""
        if self.energy_ref_j is None:  # the first loose step, not recorded (decimation)
            self.energy_ref_j = float(self.mass.momentum_energy(data, *state)[1].sum())
        self._pending = (rotor_torque_nm, rotor_angle, wheel_speed_rad_s, tau_ext_world, omega_world)

    def record(self, rec: dict, i: int, data: mujoco.MjData, state, rot_ib, com_body_m) -> None:
        """Write the ledger's columns of record row ``i``; check it against MuJoCo's subtree."""
        x_cm, inertia_k, x_k = state
        h_groups, energy_groups = self.mass.momentum_energy(data, x_cm, inertia_k, x_k)
        h_total = h_groups.sum(axis=0)
        energy = float(energy_groups.sum())
        if self.energy_ref_j is None:
            self.energy_ref_j = energy
        mujoco.mj_subtreeVel(self.model, data)  # MuJoCo's own: the world body's subtree is everything
        check = self.check
        check["com_m"] = max(check["com_m"], float(np.linalg.norm(x_cm - data.subtree_com[0])))
        check["h_nms"] = max(check["h_nms"], float(np.linalg.norm(h_total - data.subtree_angmom[0])))
        a = self.aosat
        rec["com_body_m"][i] = com_body_m
        x_reg = self._particle_mass @ data.xipos[a.particle_body_ids] / self._particle_mass_total
        rec["regolith_com_body_m"][i] = rot_ib @ (x_reg - data.xpos[a.bus_body_id])
        rec["inertia_body_kgm2"][i] = self.mass.inertia_body_kgm2(rot_ib, inertia_k, x_k, x_cm)
        rec["h_bus_eci_nms"][i] = h_groups[0]
        rec["h_wheel_eci_nms"][i] = h_groups[1]
        rec["h_regolith_eci_nms"][i] = h_groups[2]
        rec["h_total_eci_nms"][i] = h_total
        rec["kinetic_energy_j"][i] = energy
        rec["kinetic_energy_bus_j"][i] = energy_groups[0]
        rec["kinetic_energy_wheel_j"][i] = energy_groups[1]
        rec["kinetic_energy_regolith_j"][i] = energy_groups[2]
        rec["energy_dissipated_bed_j"][i] = self.work_in_j - (energy - self.energy_ref_j)
