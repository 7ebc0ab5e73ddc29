"""The mass, momentum and energy ledger: what each part of the spacecraft carries.

Three parts: the bus (everything welded to it), the wheel's rotor and the
regolith. Momenta are about the system centre of mass in ECI axes [N m s];
kinetic energies are each part's motion relative to that centre [J].

A rigid spacecraft (regolith stowed or lumped) has constant mass properties
in body axes, so its ledger is a vectorised function of the records,
computed after the run (``RigidLedger``). A loose bed moves: its ledger is
computed from the recorded states (``aosat_mj.physics.loose_ledger``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.physics.model import AosatModel, build_model, parallel_axis_kgm2
from aosat_mj.rotations import quat_to_matrix_wxyz
from controllers.smallmat import weighted_sum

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
        x_cm = weighted_sum(mass, x) / mass.sum()
        rot = d.ximat[bodies].reshape(-1, 3, 3)
        own = np.einsum("kij,kj,klj->kil", rot, m.body_inertia[bodies], rot)
        rho = x - x_cm
        self.com_body_m = x_cm - d.xpos[parts.bus_body_id]
        reg = np.isin(bodies, parts.regolith_body_ids)
        self.regolith_com_body_m = (weighted_sum(mass[reg], x[reg]) / mass[reg].sum() - d.xpos[parts.bus_body_id]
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
