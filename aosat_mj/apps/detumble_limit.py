"""How fast the coils could possibly de-tumble the spacecraft: the yardstick for every law.

A dipole m in a field B makes the torque m x B, and in inertial space
d|H|/dt = H_hat . (m x B) = m . (B x H_hat). Over the coils' box
|m_i| <= m_max (body axes) the most negative value at an instant is
-m_max ||B x H_hat||_1, and ||v||_1 <= sqrt(3) |v| for any 3-vector while
|B x H_hat| <= |B|. So whatever the law, the attitude and the knowledge,

    d|H|/dt >= -sqrt(3) m_max |B(t)|,

and |B(t)| along the orbit does not depend on the attitude. The earliest
time at which |H| can have fallen from |H_0| to H_f is the first T with

    integral_0^T sqrt(3) m_max |B(t)| dt = |H_0| - H_f,        (the bound)

and the rate cannot be below the de-tumble threshold earlier: with
|omega_BO| < omega_thr, |H| = |J omega_BI| <= J_max (omega_thr + |omega_OI|),
which is H_f (the wheel idle: the de-tumble laws leave it at rest; its
momentum is 2.4e-5 kg m^2 times its speed, a few 1e-4 of |H_0|). The bound
is attained only if B x H_hat points at a corner of the box and stays
perpendicular to H at every instant, which the dynamics do not allow, so it
is optimistic; a law that achieves it does not exist, a law slower than
it by a factor r is within r of what no law can beat.

The disturbance torques (gravity gradient, drag, radiation pressure, the
residual dipole; below 1e-7 N m at 400 km, 1 % of the coils' 1e-5 N m)
are left out: the bound is that of the coils.

Units: SI; H [N m s], B [T], m [A m^2]; frames as named.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.table1 import RATE_LIMIT_RAD_S
from controllers.smallmat import norm3, sym_eig3

if TYPE_CHECKING:
    from aosat_mj.config import Scenario

#: [s] sampling of |B| along the orbit for the integral: |B| changes over
#: minutes (twice an orbit), so the trapezoid's error is far below 1e-6.
FIELD_SAMPLE_S = 10.0


def momentum_bound_time_s(t_s: np.ndarray, b_norm_t: np.ndarray, h0_nms: float, h_final_nms: float,
                          max_dipole_am2: float) -> float | None:
    """First time T with integral_0^T sqrt(3) m_max |B| dt = h0 - h_final [s], or None.

    Parameters
    ----------
    t_s : ndarray of shape (n,)
        Sample times [s], increasing, from 0.
    b_norm_t : ndarray of shape (n,)
        Field magnitude |B| at those times [T].
    h0_nms, h_final_nms : float
        Initial and final |H| [N m s]; T = 0 when h0 <= h_final.
    max_dipole_am2 : float
        Per-axis coil limit m_max [A m^2].

    Returns
    -------
    float or None
        T [s] (linear between samples: exact for a piecewise-linear |B|), None
        when the samples end first.
    """
    need = h0_nms - h_final_nms
    if need <= 0.0:
        return 0.0
    rate = math.sqrt(3.0) * max_dipole_am2 * np.asarray(b_norm_t, dtype=float)  # [N m] largest torque
    t = np.asarray(t_s, dtype=float)
    impulse = np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))))
    k = int(np.searchsorted(impulse, need))
    if k >= len(t):
        return None
    if k == 0:
        return float(t[0])
    # Inside [t_{k-1}, t_k] the torque is linear: solve the quadratic for the remainder.
    dt, left, r0, r1 = t[k] - t[k - 1], need - impulse[k - 1], rate[k - 1], rate[k]
    slope = (r1 - r0) / dt
    tau = left / r0 if abs(slope) * dt < 1e-12 * r0 else (-r0 + math.sqrt(r0 * r0 + 2.0 * slope * left)) / slope
    return float(t[k - 1] + tau)


def detumble_limit(scenario: Scenario, max_orbits: float = 12.0, *, wheel_parks: bool = False) -> dict:
    """The bound for ``scenario``'s initial tumble, field, orbit, inertia and coils.

    ``wheel_parks``: the same argument for a law that also parks momentum in the
    wheel: the coils need only bring |H| down to H_f plus the wheel's capacity,
    its axial inertia times ``reaction_wheel.max_speed_rpm``, as the bus's rate
    may end below the threshold with the rest in the rotor (along body x).

    Returns a dict: ``bound_time_s`` and ``bound_time_orbits`` (None when not
    within ``max_orbits``), ``h0_nms`` (|H| at t = 0, the true inertia and
    rate, the wheel's share included), ``h_final_nms`` (J_max (omega_thr + n),
    plus the wheel's capacity when it parks),
    ``max_dipole_am2`` (the true coils' per-axis limit, the smallest axis) and
    ``mean_field_t`` (mean |B| over the samples used).
    """
    from aosat_mj.simulator import Simulator
    from aosat_mj.physics.state import initial_motion

    sim = Simulator(scenario)
    env = sim.environment
    t = np.arange(0.0, max_orbits * env.orbit.period_s + FIELD_SAMPLE_S, FIELD_SAMPLE_S)
    rows = env.at_times(t)
    b_norm = np.linalg.norm(rows["b_eci_t"], axis=1)
    rot_bi, omega_body = initial_motion(scenario.initial, rows["rot_oi"][0], rows["omega_oi_eci_rad_s"][0])
    wheel = scenario.initial.wheel_speed_rpm * RAD_S_PER_RPM
    h0 = norm3(sim.rigid_ledger.momentum_eci_nms(rot_bi, omega_body, wheel)[0])
    j = sim.rigid_ledger.inertia_body_kgm2
    n = norm3(rows["omega_oi_eci_rad_s"][0])
    h_final = float(sym_eig3(j)[0][2]) * (RATE_LIMIT_RAD_S + n)
    if wheel_parks:
        h_final += sim.rigid_ledger.rotor_axial_kgm2 * scenario.reaction_wheel.max_speed_rpm * RAD_S_PER_RPM
    m_max = float(np.min(scenario.magnetorquer.max_dipole_am2))
    bound = momentum_bound_time_s(t, b_norm, h0, h_final, m_max)
    end = bound if bound is not None else t[-1]
    return {
        "bound_time_s": bound,
        "bound_time_orbits": None if bound is None else bound / env.orbit.period_s,
        "h0_nms": h0, "h_final_nms": h_final, "max_dipole_am2": m_max,
        "mean_field_t": float(np.mean(b_norm[t <= end])),
    }
