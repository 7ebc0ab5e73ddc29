"""A gyrostat with a spherical damper in MuJoCo against the linear theory and the energy-sink estimate.

The platform spins at 1 rpm about its symmetry axis z with a small transverse rate; a
sphere at its centre is coupled to it by a ball joint's viscous damping, a closed-form
energy sink (``aosat_mj.science.nutation``). About the minor axis the nutation must grow,
about the major axis decay, at the rate of the linearised equations' nutation root.

Tolerances: 1 % against the linear theory (the neglected terms are of order theta^2,
below 0.3 % at the 3 deg flown, and RK4's error at Omega dt = 0.005 is far below that);
2 % against the energy-sink estimate, which also leaves out the sphere's share of the
kinetic energy (J / I_t ~ 1e-2 of it).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.science.nutation import (energy_sink_rate, exponential_rate, nutation_angle_rad,
                                       spherical_damper_roots)

SPIN_RAD_S = RAD_S_PER_RPM
J_DAMPER, C_DAMPER = 1e-3, 2e-4


def _fly(i_t: float, i_s: float, t_end_s: float, dt_s: float = 0.05):
    """Times, platform transverse rate |w|, dissipated power, |H| and the nutation angle."""
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.timestep = dt_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    platform = spec.worldbody.add_body(name="platform", mass=3.0, inertia=[i_t, i_t, i_s])
    platform.add_freejoint()
    sphere = platform.add_body(name="sphere", mass=0.1, inertia=[J_DAMPER] * 3)
    sphere.add_joint(type=mujoco.mjtJoint.mjJNT_BALL, damping=C_DAMPER)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qvel[3:6] = [0.01 * SPIN_RAD_S, 0.0, SPIN_RAD_S]  # the sphere turns with the platform
    out = []
    for _ in range(int(t_end_s / dt_s) // 10):
        mujoco.mj_step(model, data, 10)
        omega, rel = data.qvel[3:6], data.qvel[6:9]
        rot = data.xmat[1].reshape(3, 3)
        h = rot @ (np.array([i_t, i_t, i_s]) * omega) + J_DAMPER * (rot @ omega + data.xmat[2].reshape(3, 3) @ rel)
        out.append((data.time, np.hypot(omega[0], omega[1]), C_DAMPER * rel @ rel, np.linalg.norm(h),
                    float(nutation_angle_rad(h, rot[:, 2]))))
    return np.array(out).T


@pytest.mark.parametrize("axis, i_t, i_s", [("minor", 0.035, 0.0064), ("major", 0.02, 0.035)])
def test_the_damper_grows_minor_axis_nutation_and_damps_major_axis_nutation_at_the_theorys_rate(axis, i_t, i_s):
    theory = spherical_damper_roots(i_t, i_s, J_DAMPER, C_DAMPER, SPIN_RAD_S)[0].real
    t, w, power, h, theta = _fly(i_t, i_s, t_end_s=min(3.0 / abs(theory), 3000.0))
    late = t > 0.25 * t[-1]  # after the sphere's own mode (|Re s| ~ c / J) has died away
    assert (theory > 0) == (axis == "minor") and (theta[-1] > theta[0]) == (axis == "minor")
    assert exponential_rate(t[late], w[late]) == pytest.approx(theory, rel=0.01)
    assert exponential_rate(t[late], theta[late]) == pytest.approx(theory, rel=0.01)
    sink = energy_sink_rate(power[late], h[late], theta[late], i_s + J_DAMPER, i_t + J_DAMPER)
    assert np.median(sink) == pytest.approx(theory, rel=0.02)


def test_the_theorys_nutation_root_turns_at_the_body_nutation_frequency():
    # Without damping the nutation mode is undamped, at (I_s - I_t) Omega / I_t in body axes.
    i_t, i_s = 0.035, 0.0064
    s = spherical_damper_roots(i_t, i_s, J_DAMPER, 0.0, SPIN_RAD_S)[0]
    assert abs(s.real) < 1e-15 and s.imag == pytest.approx((i_s - i_t) * SPIN_RAD_S / i_t, rel=1e-12)
