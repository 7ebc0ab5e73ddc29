"""The mass, momentum and energy of a spacecraft with a loose bed, from MuJoCo's state.

The spacecraft is the bus's tree and N free spheres, the grains. The tree is
two rigid parts: the bus, with everything welded to it, and the wheel's
rotor, axisymmetric about its hinge on body +x (``LooseLayout``). The parts'
masses, centres and inertias are constants in body axes, read once at the
reference pose. The grains are read from ``qpos`` and ``qvel``: a free joint
holds its body's origin (a sphere's centre of mass) and its velocity in
world axes, then its orientation and its angular velocity in its own axes.

With rho_k = p_k - x_cm the grains' offsets from the system centre of mass,
their second moment S = sum m_k rho_k rho_k^T gives the bed's inertia about
x_cm, tr(S) I - S plus the spheres' own (isotropic), and, with the parts',
the whole spacecraft's.

Two uses, two shapes. Each control step the flight needs the centre of mass
and the gravity gradient of where the grains are now (``LooseMass``, one
state, bound to the flown ``MjData``). The records need each part's momentum
and energy, which feed nothing back: they are computed from the recorded
states in blocks, vectorised over the rows (``LooseLedger``), and checked
against MuJoCo's own subtree quantities whenever the momentum books are.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from aosat_mj.truth import disturbances
from aosat_mj.physics.ledger import group_matrix
from aosat_mj.physics.model import AosatModel, parallel_axis_kgm2
from aosat_mj.rotations import cross3, cross_rows, quat_to_matrix_wxyz
from controllers.smallmat import dot3, mat_mat3, mat_vec3, matmul, norm3, sum_of_outer, weighted_sum

_EYE3 = np.eye(3)
# Rows of recorded state held before their ledger is computed: blocks of about
# this many grain-rows keep the temporaries near a megabyte.
_BLOCK_GRAIN_ROWS = 50_000


@dataclass(frozen=True, eq=False)
class LooseLayout:
    """Where a loose-bed model keeps its state, and its rigid parts' constant mass properties.

    Parts are the bus (row 0) and the wheel's rotor (row 1): mass [kg] (2,), centre
    from the bus origin (2, 3) [m, B], inertia about their own centres (2, 3, 3)
    [kg m^2, B]. The grains: mass (N,) [kg] and moment (N,) [kg m^2]; their free
    joints are consecutive, from ``grain_qadr`` in qpos and ``grain_dadr`` in qvel.
    """

    n_grains: int
    grain_rows: slice  # of the body arrays (xpos, xmat, xfrc_applied)
    grain_qadr: int
    grain_dadr: int
    grain_mass_kg: np.ndarray
    grain_moment_kgm2: np.ndarray
    bus_body_id: int
    bus_qadr: int
    bus_dadr: int
    rotor_dof: int
    rotor_axial_kgm2: float
    part_mass_kg: np.ndarray
    part_com_body_m: np.ndarray
    part_inertia_body_kgm2: np.ndarray

    @property
    def mass_total_kg(self) -> float:
        return float(self.part_mass_kg.sum()) + float(self.grain_mass_kg.sum())

    @classmethod
    def of(cls, model: mujoco.MjModel, aosat: AosatModel) -> "LooseLayout":
        grains = np.asarray(aosat.particle_body_ids)
        joints = model.body_jntadr[grains]
        qadr, dadr = model.jnt_qposadr[joints], model.jnt_dofadr[joints]
        if not (len(grains) > 0 and np.all(np.diff(grains) == 1) and np.all(np.diff(qadr) == 7)
                and np.all(np.diff(dadr) == 6) and np.all(model.jnt_type[joints] == mujoco.mjtJoint.mjJNT_FREE)
                and not np.any(model.body_ipos[grains])):
            raise ValueError("LooseLayout: the grains must be consecutive free bodies centred on their "
                             "origins, as aosat_mj.physics.bed_spec.add_particles builds them")
        moments = model.body_inertia[grains]
        if np.ptp(moments, axis=1).max() > 1e-12 * moments.max():
            raise ValueError("LooseLayout: the grains must be spheres (isotropic inertia)")
        bus = aosat.bus_body_id
        bus_joint = model.body_jntadr[bus]
        ref = mujoco.MjData(model)
        mujoco.mj_kinematics(model, ref)  # reference pose: bus at the origin, body axes = world axes
        tree = np.setdiff1d(np.arange(1, model.nbody), grains)
        mass, x = model.body_mass[tree], ref.xipos[tree] - ref.xpos[bus]
        rot = ref.ximat[tree].reshape(-1, 3, 3)
        own = np.einsum("kij,kj,klj->kil", rot, model.body_inertia[tree], rot)
        rows = group_matrix(aosat, tree)[:2] > 0  # the bus and the wheel
        com = np.array([weighted_sum(mass[sel], x[sel]) / mass[sel].sum() for sel in rows])
        return cls(
            n_grains=len(grains), grain_rows=slice(int(grains[0]), int(grains[-1]) + 1),
            grain_qadr=int(qadr[0]), grain_dadr=int(dadr[0]),
            grain_mass_kg=model.body_mass[grains].copy(), grain_moment_kgm2=moments[:, 0].copy(),
            bus_body_id=bus, bus_qadr=int(model.jnt_qposadr[bus_joint]), bus_dadr=int(model.jnt_dofadr[bus_joint]),
            rotor_dof=aosat.rotor_dof_id, rotor_axial_kgm2=aosat.wheel_inertia_kgm2,
            part_mass_kg=np.array([mass[sel].sum() for sel in rows]), part_com_body_m=com,
            part_inertia_body_kgm2=np.array([own[sel].sum(axis=0) + parallel_axis_kgm2(mass[sel], x[sel] - c)
                                             for sel, c in zip(rows, com)]))


class LooseMass:
    """The mass state of the flown ``data`` at one control step.

    ``update`` (after ``mj_kinematics``) sets ``x_cm_world_m`` (3,) [m, world],
    ``com_body_m`` (3,) (the system centre of mass from the bus origin) [m, B],
    ``inertia_body_kgm2`` (3, 3) (the whole about x_cm) [kg m^2, B], and what
    ``gravity_gradient`` needs.
    """

    def __init__(self, layout: LooseLayout, data: mujoco.MjData):
        lay = self.layout = layout
        n = lay.n_grains
        self.grain_pos_world_m = data.qpos[lay.grain_qadr:lay.grain_qadr + 7 * n].reshape(n, 7)[:, :3]  # a view
        self._rot_bi = data.xmat[lay.bus_body_id].reshape(3, 3)  # views, current after mj_kinematics
        self._x_bus = data.xpos[lay.bus_body_id]
        self._x_bus_com = data.xipos[lay.bus_body_id]
        self._grain_mass_col = lay.grain_mass_kg[:, None]
        self._mass_total_kg = lay.mass_total_kg
        self._part_inertia_sum = lay.part_inertia_body_kgm2.sum(axis=0)
        self._grain_moment_sum = float(lay.grain_moment_kgm2.sum())

    def update(self) -> None:
        """Read where the mass is now (needs ``mj_kinematics`` at the current state)."""
        lay, rot, x_bus, p = self.layout, self._rot_bi, self._x_bus, self.grain_pos_world_m
        x_parts = x_bus + matmul(lay.part_com_body_m, rot.T)
        self.x_cm_world_m = x_cm = ((weighted_sum(lay.part_mass_kg, x_parts) + weighted_sum(lay.grain_mass_kg, p))
                                    / self._mass_total_kg)
        rho = p - x_cm
        self._mass_rho = mass_rho = rho * self._grain_mass_col
        second = np.einsum("ki,kj->ij", mass_rho, rho)
        self.com_body_m = com_body = mat_vec3(rot.T, x_cm - x_bus)
        self._parts_rho_body = rho_parts = lay.part_com_body_m - com_body
        self._inertia_tree = j_tree = self._part_inertia_sum + parallel_axis_kgm2(lay.part_mass_kg, rho_parts)
        j_bed = mat_mat3(mat_mat3(rot.T, (np.trace(second) + self._grain_moment_sum) * _EYE3 - second), rot)
        self.inertia_body_kgm2 = j_tree + j_bed

    def inertia_world_kgm2(self) -> np.ndarray:
        """The spacecraft's inertia about its centre of mass, world axes (3, 3) [kg m^2]."""
        return mat_mat3(mat_mat3(self._rot_bi, self.inertia_body_kgm2), self._rot_bi.T)

    def gravity_gradient(self, r_cm_eci_m: np.ndarray, xfrc_applied: np.ndarray) -> np.ndarray:
        """Set the gravity-gradient wrenches in ``xfrc_applied``; the torque on the whole about its
        centre of mass [N m, B].

        Each grain feels its tidal force where it is (``disturbances.tidal_forces_n``).
        The tree, rigid, feels its bodies' wrenches summed as one, on the bus: its
        tidal force, and its gradient torque about x_cm (``gravity_gradient_torque_rigid_nm``
        of its inertia about x_cm) less the force's moment from the bus's centre of mass.
        The rotor's share passes its hinge whole, for an axisymmetric rotor has no
        gradient torque about its axis. The sum over all is the rigid formula for the
        whole inertia (``aosat_mj.reference.gravity_gradient_per_body``). The bus row is
        overwritten.
        """
        lay, rot = self.layout, self._rot_bi
        r_body = mat_vec3(rot.T, r_cm_eci_m)
        xfrc_applied[lay.grain_rows, :3] = disturbances.tidal_forces_n(r_cm_eci_m, self._mass_rho)
        m_rho_parts = matmul(lay.part_mass_kg[:, None] * self._parts_rho_body, rot.T)
        force = disturbances.tidal_forces_n(r_cm_eci_m, m_rho_parts).sum(axis=0)
        torque = mat_vec3(rot, disturbances.gravity_gradient_torque_rigid_nm(r_body, self._inertia_tree))
        xfrc_applied[lay.bus_body_id, :3] = force
        xfrc_applied[lay.bus_body_id, 3:] = torque - cross3(self._x_bus_com - self.x_cm_world_m, force)
        return disturbances.gravity_gradient_torque_rigid_nm(r_body, self.inertia_body_kgm2)


def _rotate_by_quat(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v turned by the unit quaternions q (scalar first), (..., 4) and (..., 3):
    v + 2 w (u x v) + 2 u x (u x v) with q = (w, u)."""
    u = q[..., 1:]
    t = 2.0 * cross_rows(u, v)
    return v + q[..., :1] * t + cross_rows(u, t)


def _axial(a: np.ndarray) -> np.ndarray:
    """sum m rho x v from A = sum m rho v^T, (B, 3, 3) to (B, 3)."""
    return np.stack([a[:, 1, 2] - a[:, 2, 1], a[:, 2, 0] - a[:, 0, 2], a[:, 0, 1] - a[:, 1, 0]], axis=-1)


def ledger_rows(lay: LooseLayout, qpos: np.ndarray, qvel: np.ndarray) -> dict[str, np.ndarray]:
    """The ledger of states ``qpos`` (B, nq) and ``qvel`` (B, nv): each column of ``records`` named
    here, over the B rows, and ``x_cm_world_m`` (B, 3) [m].

    Momenta about the system centre of mass [N m s, ECI]; energies of each part's
    motion relative to it [J].
    """
    b, n = len(qpos), lay.n_grains
    bq, bd = lay.bus_qadr, lay.bus_dadr
    q_bus = qpos[:, bq + 3:bq + 7]
    rot = quat_to_matrix_wxyz(q_bus / np.linalg.norm(q_bus, axis=1, keepdims=True))  # (B, 3, 3) R_BI
    x_bus, v_bus, omega = qpos[:, bq:bq + 3], qvel[:, bd:bd + 3], qvel[:, bd + 3:bd + 6]
    grains_q = qpos[:, lay.grain_qadr:lay.grain_qadr + 7 * n].reshape(b, n, 7)
    grains_v = qvel[:, lay.grain_dadr:lay.grain_dadr + 6 * n].reshape(b, n, 6)
    p, v = grains_q[..., :3], grains_v[..., :3]
    m_parts, m_grains, mass = lay.part_mass_kg, lay.grain_mass_kg, lay.mass_total_kg

    arm_parts = np.einsum("bij,gj->bgi", rot, lay.part_com_body_m)  # (B, 2, 3) world
    omega_world = np.einsum("bij,bj->bi", rot, omega)
    x_parts = x_bus[:, None] + arm_parts
    v_parts = v_bus[:, None] + cross_rows(omega_world[:, None], arm_parts)
    x_cm = (np.einsum("g,bgi->bi", m_parts, x_parts) + np.einsum("g,bgi->bi", m_grains, p)) / mass
    v_cm = (np.einsum("g,bgi->bi", m_parts, v_parts) + np.einsum("g,bgi->bi", m_grains, v)) / mass

    h_parts, energy_parts, j_tree = _parts(lay, rot, omega, qvel[:, lay.rotor_dof],
                                           x_parts - x_cm[:, None], v_parts - v_cm[:, None])
    h_bed, energy_bed, j_bed = _bed(lay, rot, p - x_cm[:, None], v - v_cm[:, None],
                                    grains_q[..., 3:], grains_v[..., 3:])
    x_bed = np.einsum("g,bgi->bi", m_grains, p) / m_grains.sum()
    return {
        "x_cm_world_m": x_cm,
        "com_body_m": np.einsum("bji,bj->bi", rot, x_cm - x_bus),
        "regolith_com_body_m": np.einsum("bji,bj->bi", rot, x_bed - x_bus),
        "inertia_body_kgm2": j_tree + j_bed,
        "h_bus_eci_nms": h_parts[:, 0], "h_wheel_eci_nms": h_parts[:, 1],
        "h_regolith_eci_nms": h_bed, "h_total_eci_nms": h_parts.sum(axis=1) + h_bed,
        "kinetic_energy_j": energy_parts.sum(axis=1) + energy_bed, "kinetic_energy_bus_j": energy_parts[:, 0],
        "kinetic_energy_wheel_j": energy_parts[:, 1], "kinetic_energy_regolith_j": energy_bed,
    }


def _parts(lay: LooseLayout, rot, omega, spin, rho_world, dv_world):
    """The bus's and the wheel's momenta (B, 2, 3) [N m s, world] and energies (B, 2) [J], and
    the tree's inertia about x_cm (B, 3, 3) [kg m^2, B], from their centres' offsets and
    velocities from the system's (B, 2, 3) [world], the body rate omega (B, 3) [rad/s, B] and
    the rotor's rate Omega relative to the bus (B,), which adds I_a Omega x to the wheel's
    momentum and I_a Omega omega_x + I_a Omega^2 / 2 to its energy."""
    m_parts, ia = lay.part_mass_kg, lay.rotor_axial_kgm2
    rho = np.einsum("bji,bgj->bgi", rot, rho_world)  # body axes
    dv = np.einsum("bji,bgj->bgi", rot, dv_world)
    j_omega = np.einsum("gij,bj->bgi", lay.part_inertia_body_kgm2, omega)
    h = j_omega + m_parts[:, None] * cross_rows(rho, dv)
    energy = 0.5 * (np.einsum("bgi,bi->bg", j_omega, omega) + m_parts * np.sum(dv * dv, axis=-1))
    h[:, 1, 0] += ia * spin
    energy[:, 1] += ia * spin * omega[:, 0] + 0.5 * ia * spin * spin
    j_tree = (lay.part_inertia_body_kgm2.sum(axis=0)
              + np.einsum("g,bg->b", m_parts, np.sum(rho * rho, axis=-1))[:, None, None] * _EYE3
              - np.einsum("g,bgi,bgj->bij", m_parts, rho, rho))
    return np.einsum("bij,bgj->bgi", rot, h), energy, j_tree


def _bed(lay: LooseLayout, rot, rho, dv, quat, omega_local):
    """The grains' momentum (B, 3) [N m s, world] and energy (B,) [J] about the system centre of
    mass, and their inertia about it (B, 3, 3) [kg m^2, B], from their offsets and velocities
    from it (B, N, 3) [world], their orientations (B, N, 4) and their own-axes rates (B, N, 3)."""
    m, moment = lay.grain_mass_kg, lay.grain_moment_kgm2
    mass_rho = rho * m[:, None]  # (B, N, 3)
    second = sum_of_outer(mass_rho, rho)  # (B, 3, 3) sum m rho rho^T
    h = np.einsum("g,bgi->bi", moment, _rotate_by_quat(quat, omega_local)) + _axial(
        sum_of_outer(mass_rho, dv))
    energy = 0.5 * (np.einsum("bgi,g->b", omega_local * omega_local, moment) + np.einsum("bgi,g->b", dv * dv, m))
    j_world = (np.trace(second, axis1=1, axis2=2) + moment.sum())[:, None, None] * _EYE3 - second
    return h, energy, matmul(matmul(rot.transpose(0, 2, 1), j_world), rot)


class LooseLedger:
    """The ledger of a loose bed: its records, in blocks, and the bed's energy balance.

    The energy the bed has dissipated since it went loose is the work of the
    wheel motor, its bearing friction and the external torques, less the rise
    in kinetic energy. The work of each control period is priced at the start
    of the next, from what was held over it (``hold``).

    ``keep`` copies a recorded step's state; ``flush`` (when a block is full,
    and at the end of the run) writes the ledger's columns of the kept rows.
    """

    def __init__(self, model: mujoco.MjModel, aosat: AosatModel, data: mujoco.MjData, control_period_s: float):
        self.layout = LooseLayout.of(model, aosat)
        self.mass = LooseMass(self.layout, data)
        self.model, self.data = model, data
        self.control_period_s = control_period_s
        self._rotor_qadr = model.jnt_qposadr[model.joint("rw_hinge").id]
        self._euler_family = model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
        self.work_in_j = 0.0  # [J] work of motor, bearing friction and external torques
        self.energy_ref_j: float | None = None  # [J] kinetic energy at the first loose step
        self._pending = None  # what the last control period held, to price its work
        rows = max(1, min(1024, _BLOCK_GRAIN_ROWS // self.layout.n_grains))
        self._qpos = np.empty((rows, model.nq))
        self._qvel = np.empty((rows, model.nv))
        self._work = np.empty(rows)
        self._rows: list[int] = []  # the record rows kept, in order
        # Largest differences of the ledger from MuJoCo's own (subtree_com, subtree_angmom).
        self.check = {"com_m": 0.0, "h_nms": 0.0}

    def price_work(self, omega_world: np.ndarray, wheel_speed_rad_s: float) -> float:
        """Add the last control period's work; the rotor angle now [rad].

        The rotor torques were constant over it: their work is torque x angle turned,
        or, for the Euler-family integrators, which step the angle with the new speed,
        torque x sum of dt (Omega_i + Omega_i+1) / 2, the work that matches their own
        kinetic energy. The external torques' is trapezoidal in the bus rate.
        """
        rotor_angle = float(self.data.qpos[self._rotor_qadr])
        if self._pending is not None:
            torque_rotor, angle0, speed0, tau_world, omega_world0 = self._pending
            turned = rotor_angle - angle0
            if self._euler_family:
                turned -= 0.5 * self.model.opt.timestep * (wheel_speed_rad_s - speed0)
            self.work_in_j += (torque_rotor * turned + 0.5 * self.control_period_s
                               * dot3(tau_world, omega_world0 + omega_world))
        return rotor_angle

    def _now(self) -> dict[str, np.ndarray]:
        return ledger_rows(self.layout, self.data.qpos[None], self.data.qvel[None])

    def books(self) -> tuple[np.ndarray, float, float | None, float]:
        """Total angular momentum [N m s, ECI], the sum of the parts' |h| [N m s], the energy the
        bed has dissipated [J] (None before the first loose step) and the kinetic energy [J],
        now; the ledger is checked against MuJoCo's subtree quantities at the same state."""
        now = self._now()
        h_total = now["h_total_eci_nms"][0]
        m, d = self.model, self.data
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_subtreeVel(m, d)  # the world body's subtree is everything
        check = self.check
        check["com_m"] = max(check["com_m"], norm3(now["x_cm_world_m"][0] - d.subtree_com[0]))
        check["h_nms"] = max(check["h_nms"], norm3(h_total - d.subtree_angmom[0]))
        parts = (norm3(now["h_bus_eci_nms"][0]) + norm3(now["h_wheel_eci_nms"][0])
                 + norm3(now["h_regolith_eci_nms"][0]))
        energy = float(now["kinetic_energy_j"][0])
        dissipated = None if self.energy_ref_j is None else self.work_in_j - (energy - self.energy_ref_j)
        return h_total, parts, dissipated, energy

    def hold(self, rotor_torque_nm, rotor_angle, wheel_speed_rad_s, tau_ext_world, omega_world) -> None:
        """Remember what this control period holds, to price its work at the next step."""
        if self.energy_ref_j is None:  # the first loose step
            self.energy_ref_j = float(self._now()["kinetic_energy_j"][0])
        self._pending = (rotor_torque_nm, rotor_angle, wheel_speed_rad_s, tau_ext_world, omega_world)

    def keep(self, rec: dict, i: int) -> None:
        """Keep record row ``i``'s state (now) for its ledger; write a block when one is full."""
        j = len(self._rows)
        self._qpos[j] = self.data.qpos
        self._qvel[j] = self.data.qvel
        self._work[j] = self.work_in_j
        self._rows.append(i)
        if j + 1 == len(self._work):
            self.flush(rec)

    def flush(self, rec: dict) -> None:
        """Write the ledger's columns of the rows kept so far."""
        n = len(self._rows)
        if not n:
            return
        if self.energy_ref_j is None:  # a run that ended at its first loose step
            self.energy_ref_j = float(ledger_rows(self.layout, self._qpos[:1], self._qvel[:1])["kinetic_energy_j"][0])
        block = ledger_rows(self.layout, self._qpos[:n], self._qvel[:n])
        rows = self._rows[0] + np.arange(n) if self._rows[-1] - self._rows[0] == n - 1 else np.array(self._rows)
        for name, values in block.items():
            if name in rec:
                rec[name][rows] = values
        rec["energy_dissipated_bed_j"][rows] = self._work[:n] - (block["kinetic_energy_j"] - self.energy_ref_j)
        self._rows.clear()
