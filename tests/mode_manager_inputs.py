"""Inputs of the mode manager's tests: managers, scripted readings and a 10 Hz stepper."""

import math

import numpy as np

from controllers.base import AD_FINE, Navigation
from controllers.mode_manager import ModeManager

DT_S = 0.1  # [s] the simulator's default control period (10 Hz)
RPM = 2 * math.pi / 60  # [rad/s] per rpm
SPIN_RAD_S = 1.0 * RPM  # default spin target, 0.1047 rad/s
B_BODY_T = (2e-5, -3e-5, 1e-5)  # [T] a typical 400 km field
SUN_BODY = (0.36, 0.48, 0.8)  # unit
T_TOL_S = 1e-9


def new_manager(params=None, initial_mode="detumble", *, spin_rate_rpm=1.0,
                wheel_max_speed_rpm=6000.0):
    """A ModeManager with the spin law's default target and the RWP015-class wheel's top speed."""
    return ModeManager(params, initial_mode, spin_rate_rpm=spin_rate_rpm,
                       wheel_max_speed_rpm=wheel_max_speed_rpm)


def reading(t, omega=(0.0, 0.0, 0.0), *, wheel=0.0, b=B_BODY_T, sun=SUN_BODY, sun_valid=True,
            omega_oi=(0.0, 0.0, 0.0), status=AD_FINE, sigma3=(0.0, 0.0, 0.0)):
    """Navigation at t with the given rate (omega_BI) [rad/s] and wheel speed [rad/s]."""
    def arr(v):
        return None if v is None else np.array(v, dtype=float)

    unit = np.array([1.0, 0.0, 0.0, 0.0])
    return Navigation(t_s=t, omega_body_rad_s=arr(omega), b_body_t=arr(b), sun_body=arr(sun),
                      sun_valid=sun_valid, wheel_speed_rad_s=wheel, q_bo_wxyz=unit,
                      omega_oi_body_rad_s=arr(omega_oi), q_bi_wxyz=unit, bias_rad_s=np.zeros(3),
                      attitude_sigma3_rad=arr(sigma3), bias_sigma3_rad_s=np.zeros(3), status=status)


def run(manager, t_start, t_end, profile, dt=DT_S):
    """Step the manager every dt (10 Hz) over [t_start, t_end]; profile(t) gives reading()'s kwargs.

    Returns the time of the first change of mode, or None.
    """
    mode = manager.mode
    for k in range(round(t_start / dt), round(t_end / dt) + 1):
        t = k * dt
        if manager.update(reading(t, **profile(t))) != mode:
            return t
    return None


def spinning(params=None):
    """A manager that entered spin at t = 0 (commanded from nominal)."""
    manager = new_manager(params, initial_mode="nominal")
    assert manager.command("spin", 0.0)
    return manager


def at_target(t):
    return {"omega": (SPIN_RAD_S, 0.0, 0.0), "wheel": -1470 * RPM}


def only_transition(manager):
    assert len(manager.transitions) >= 1
    return manager.transitions[-1]
