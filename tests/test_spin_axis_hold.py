"""The spin law's axis hold: the closed form of a fast spinner's precession, and the hold in flight."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from aosat_mj.loading import load_scenario
from aosat_mj.simulator import Simulator
from controllers.spin import SpinControl, SpinGains

J = np.diag([0.0351, 0.0200, 0.0200])  # [kg m^2] a symmetric spinner about x, the closed form's body
SPIN = 2.0 * math.pi / 60.0  # [rad/s] 1 rpm
K_HOLD = 0.01  # [1/s]
NORMAL = np.array([0.0, 0.0, 1.0])  # the orbit normal, inertial
N_ORBIT = 1.13e-3  # [rad/s] the orbit rate about it


def _tilt_deg(q_xyzw, omega_body) -> float:
    """The angle of the angular momentum H = J omega from the orbit normal [deg]."""
    h = Rotation.from_quat(q_xyzw).apply(J @ omega_body)
    return math.degrees(math.acos(np.clip(h @ NORMAL / np.linalg.norm(h), -1.0, 1.0)))


def test_the_hold_turns_the_axis_onto_the_normal_as_tan_half_angle_decays():
    # Torque-free but for the law's coil torques, applied as asked (no field projection): the
    # momentum's angle from the normal obeys d theta/dt = -k_h sin theta, so tan(theta/2) falls as
    # exp(-k_h t). The damping (k2) acts on H too, at k2 / J_xx of the transverse rates: the
    # angle follows the closed form to 2.5 %, held to 3 % over three time constants.
    law = SpinControl(SpinGains(axis_hold_inertia_kgm2=tuple(np.diag(J)), axis_hold_per_s=K_HOLD))
    theta0 = math.radians(10.0)
    q0 = Rotation.from_rotvec([0.0, -(math.pi / 2 - theta0), 0.0])  # body x 10 deg from the normal

    def rhs(t, y):
        rot = Rotation.from_quat(y[:4])
        w = y[4:]
        nav = SimpleNamespace(omega_body_rad_s=w, omega_oi_body_rad_s=rot.inv().apply(N_ORBIT * NORMAL))
        tau = law(nav).torque_body_nm
        w_dot = np.linalg.solve(J, tau - np.cross(w, J @ w))
        qx, qy, qz, qw = y[:4]
        q_dot = 0.5 * np.array([qw * w[0] + qy * w[2] - qz * w[1], qw * w[1] + qz * w[0] - qx * w[2],
                                qw * w[2] + qx * w[1] - qy * w[0], -qx * w[0] - qy * w[1] - qz * w[2]])
        return np.concatenate([q_dot, w_dot])

    t = np.array([0.0, 100.0, 200.0, 300.0])
    sol = solve_ivp(rhs, (0.0, t[-1]), np.concatenate([q0.as_quat(), [SPIN, 0.0, 0.0]]), t_eval=t,
                    method="DOP853", rtol=1e-10, atol=1e-12)
    measured = [_tilt_deg(sol.y[:4, i] / np.linalg.norm(sol.y[:4, i]), sol.y[4:, i]) for i in range(len(t))]
    closed = [math.degrees(2.0 * math.atan(math.tan(theta0 / 2.0) * math.exp(-K_HOLD * ti))) for ti in t]
    np.testing.assert_allclose(measured, closed, rtol=0.03)
    assert measured[-1] < 0.6  # 10 deg to half a degree in 300 s


def test_no_hold_without_the_momentum_it_acts_on_nor_the_damping_it_needs():
    with pytest.raises(ValueError, match=r"spin.axis_hold_inertia_kgm2 = None is not allowed"):
        SpinControl(SpinGains(axis_hold_per_s=0.01))
    with pytest.raises(ValueError, match=r"spin.axis_hold_inertia_kgm2 = \(0.035, 0.0\) is not allowed"):
        SpinGains(axis_hold_inertia_kgm2=(0.035, 0.0))
    with pytest.raises(ValueError, match=r"spin.k2 = 0.0 is not allowed"):
        SpinControl(SpinGains(k2=0.0, axis_hold_inertia_kgm2=(0.035, 0.035, 0.006), axis_hold_per_s=0.01))
    with pytest.raises(ValueError, match=r"spin.axis_hold_per_s = -0.01 is not allowed"):
        SpinGains(axis_hold_per_s=-0.01)


def _spin_tilt_deg(hold_per_s: float) -> float:
    """The recommended design spun at 1 rpm for 30 minutes from nominal pointing, a residual
    dipole of 5 mA m^2 along x: the spin axis's angle from the orbit normal at the end [deg]."""
    overrides = ['scenario.design="recommended"', "disturbances.residual_dipole_am2=[0.005, 0.0, 0.0]",
                 "initial.euler321_bo_deg=[90.0, 0.0, 0.0]",  # x on the orbit normal, as nominal holds it
                 f"spin.axis_hold_per_s={hold_per_s}"]
    scenario = load_scenario("spin", overrides, duration_s=1800.0)
    result = Simulator(scenario).run()
    r = result.records
    q = r["q_bi_wxyz"][-1]
    x_eci = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply([1.0, 0.0, 0.0])
    pos, vel = r["r_eci_m"][-1], np.gradient(r["r_eci_m"], r["t_s"], axis=0)[-1]
    normal = np.cross(pos, vel)
    normal /= np.linalg.norm(normal)
    return math.degrees(math.acos(abs(float(x_eci @ normal))))


def test_the_hold_keeps_the_spin_axis_on_the_orbit_normal_in_flight():
    # The whole loop (estimate, coil driver, field projection, every disturbance): from nominal
    # pointing, x on the normal, the spin-up and 30 minutes of spin leave the axis 19.9 deg off the
    # normal without the hold (the residual dipole's precession alone is about 4 deg: 1.5e-7 N m
    # on 3.7e-3 N m s), and 0.10 deg with it at 1/300 s (tau_d / (k_h H) is 0.7 deg for the
    # dipole alone). The bounds are a factor 4 and 10 from what was measured.
    assert _spin_tilt_deg(0.0) > 5.0
    assert _spin_tilt_deg(1.0 / 300.0) < 1.0
