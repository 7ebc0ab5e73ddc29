"""Nutation of a spinning body with an internal energy sink: theory, and the angle a run shows.

**The energy-sink estimate** (Hughes, "Spacecraft Attitude Dynamics", Wiley 1986, ch. 5;
the method of Thomson and Reiter, 1960). A nearly rigid body with momentum H spins about
a principal axis of moment I_s; the transverse moment is I_t. At nutation angle theta
(the spin axis from H) its kinetic energy is

    T = (H^2 / 2) (cos^2 theta / I_s + sin^2 theta / I_t).

An internal sink takes T down at a rate P while H holds, so

    theta_dot = -P / ((H^2 / 2) sin 2 theta (1 / I_t - 1 / I_s)):

about the minor axis (I_s < I_t) theta grows, about the major axis it decays, and
``energy_sink_rate`` gives theta_dot / theta from a measured P.

**A closed-form sink: the spherical damper** (a sphere of moment J in a spherical cavity
at the centre of mass, coupled by a viscous torque c (omega_d - omega); Kane's damper).
Linearised about a steady spin Omega of an axisymmetric platform, the transverse rates
w = omega_1 + i omega_2 of the platform and u of the sphere, in platform axes, obey

    I_t w' - i (I_s - I_t) Omega w = c (u - w)
    J (u' + i Omega (u - w))       = -c (u - w)

(Euler's equations for the platform, and the sphere's inertial momentum J omega_d
changed only by the viscous torque). With w, u ~ exp(s t):

    I_t J s^2 + (I_t (c + i Omega J) + J (c - i lam)) s + lam (Omega J - i c) = 0,

lam = (I_s - I_t) Omega. ``spherical_damper_roots`` solves it; the nutation mode is the
root near s = i lam / I_t, and its real part is the growth (> 0) or decay rate.
"""

from __future__ import annotations

import numpy as np

from aosat_mj.records import angle_deg
from aosat_mj.rotations import quat_to_matrix_wxyz


def spherical_damper_roots(inertia_transverse_kgm2: float, inertia_spin_kgm2: float, damper_inertia_kgm2: float,
                           damping_nms: float, spin_rate_rad_s: float) -> np.ndarray:
    """The two roots s [1/s] (complex) of the linearised transverse motion (module docstring).

    Moments [kg m^2] of the platform without the sphere, the sphere's J, the viscous
    coefficient c [N m s] and the spin Omega [rad/s]. Ordered: the nutation mode first.
    """
    i_t, i_s, j, c, spin = (float(v) for v in (inertia_transverse_kgm2, inertia_spin_kgm2, damper_inertia_kgm2,
                                               damping_nms, spin_rate_rad_s))
    lam = (i_s - i_t) * spin
    roots = np.roots([i_t * j, i_t * (c + 1j * spin * j) + j * (c - 1j * lam), lam * (spin * j - 1j * c)])
    return roots[np.argsort(np.abs(roots - 1j * lam / i_t))]


def energy_sink_rate(dissipation_w, momentum_nms, nutation_rad, inertia_spin_kgm2: float,
                     inertia_transverse_kgm2: float):
    """theta_dot / theta [1/s] from the dissipated power P [W] >= 0 (module docstring).

    ``momentum_nms`` |H|, ``nutation_rad`` theta; arrays broadcast. Positive: the
    nutation grows (a minor-axis spin); negative: it decays.
    """
    theta = np.asarray(nutation_rad, dtype=float)
    h = np.asarray(momentum_nms, dtype=float)
    ratio = 1.0 / inertia_transverse_kgm2 - 1.0 / inertia_spin_kgm2
    return -np.asarray(dissipation_w, dtype=float) / (0.5 * h * h * np.sin(2.0 * theta) * ratio) / theta


def nutation_angle_rad(h_eci_nms, axis_eci) -> np.ndarray:
    """The angle between the momentum H (n, 3) and a body axis in ECI (n, 3) [rad]; (3,) each gives one."""
    h = np.asarray(h_eci_nms, dtype=float)
    rows = np.atleast_2d(h)
    angle = np.deg2rad(angle_deg(rows, np.broadcast_to(np.asarray(axis_eci, dtype=float), rows.shape)))
    return angle if h.ndim > 1 else angle[0]


def exponential_rate(t_s, values) -> float:
    """The least-squares slope of ln(values) against t [1/s]: a growth (> 0) or decay rate."""
    return float(np.polyfit(np.asarray(t_s, dtype=float), np.log(np.asarray(values, dtype=float)), 1)[0])


def spin_axis_summary(records, axis: int, start_s: float = 0.0) -> dict:
    """How a spin about body axis ``axis`` (0, 1, 2: x, y, z) fared, from a run's records.

    - ``nutation_deg``: the axis from the momentum H at ``start_s`` and at the end;
    - ``rate_per_s``: its growth (> 0) or decay rate, fitted over the records from
      ``start_s`` until it first passes 45 deg (where the small-angle theory ends);
    - ``dissipation_w``: the bed's mean dissipated power over that window, and
      ``energy_dissipated_j`` its total over the run;
    - ``energy_sink_rate_per_s``: what the energy-sink estimate makes of that power
      (``energy_sink_rate``, with the window's mean moments; an upper bound where some
      of the power is the bed settling rather than sloshing with the nutation);
    - ``final_axis``: the body axis nearest H at the end and its angle from H [deg].
    """
    t = np.asarray(records["t_s"], dtype=float)
    rot = quat_to_matrix_wxyz(np.asarray(records["q_bi_wxyz"], dtype=float))
    h = np.asarray(records["h_total_eci_nms"], dtype=float)
    theta = nutation_angle_rad(h, rot[:, :, axis])
    begin = int(np.searchsorted(t, start_s))
    past = np.flatnonzero(theta[begin:] > np.pi / 4)
    end = begin + (int(past[0]) if len(past) else len(t) - begin)
    window = slice(begin, max(end, begin + 2))
    dissipated = np.asarray(records["energy_dissipated_bed_j"], dtype=float)
    span_s = t[window][-1] - t[window][0]
    power = (dissipated[window][-1] - dissipated[window][0]) / span_s if span_s > 0 else float("nan")
    inertia = np.mean(np.asarray(records["inertia_body_kgm2"], dtype=float)[window], axis=0)
    others = [k for k in range(3) if k != axis]
    i_t = float(np.mean([inertia[k, k] for k in others]))
    theta_rms = float(np.sqrt(np.mean(theta[window] ** 2)))
    angles = [nutation_angle_rad(h[-1], rot[-1, :, k]) for k in range(3)]
    near = int(np.argmin([min(a, np.pi - a) for a in angles]))
    return {
        "nutation_deg": [float(np.degrees(theta[begin])), float(np.degrees(theta[-1]))],
        "rate_per_s": exponential_rate(t[window], theta[window]),
        "fit_window_s": [float(t[window][0]), float(t[window][-1])],
        "dissipation_w": float(power),
        "energy_dissipated_j": float(dissipated[-1]),
        "energy_sink_rate_per_s": float(energy_sink_rate(power, np.mean(np.linalg.norm(h[window], axis=1)),
                                                         theta_rms, float(inertia[axis, axis]), i_t)),
        "moments_kgm2": [float(inertia[k, k]) for k in range(3)],
        "final_axis": "xyz"[near],
        "final_axis_from_h_deg": float(np.degrees(min(angles[near], np.pi - angles[near]))),
    }
