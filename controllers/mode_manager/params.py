"""The mode manager's thresholds and timers, each with its reason."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.checks import NON_NEGATIVE, POSITIVE, Bound, check_bounds

# [s] slack on time comparisons: the simulator's t = k * dt carries rounding
# of order 1e-16 t (1e-10 s after 10 days); the control period is 0.01-0.1 s.
T_TOL_S = 1e-6

def check_number(name: str, value, ok, allowed: str, optional: bool = False,
            section: str = "mode_manager") -> None:
    """Check one parameter: a real, finite number for which ok(value) holds."""
    if optional and value is None:
        return
    good = (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_))
            and math.isfinite(value) and ok(value))
    if not good:
        raise ValueError(f"{section}.{name} = {value!r} is not allowed: expected {allowed}")


@dataclass(frozen=True)
class ModeManagerParams:
    """Thresholds and timers of the mode manager (defaults with their reasons).

    Every rate is |omega_BO| or a component of it, body axes (module docstring).
    """

    # --- de-tumble exit (Table 1 req. 3: below 0.01 rad/s within 6 orbits)
    detumble_exit_rate_rad_s: float = 0.01  # [rad/s] Table 1 req. 3
    # [s] the rate must stay below the threshold this long. 600 s is about one
    # tumble period at the threshold (2 pi / 0.01 rad/s = 628 s), so a rate
    # vector whose magnitude dips below 0.01 rad/s for part of a nutation
    # cycle of a tumble just above it is seen rising again; it costs 2 % of
    # the 6-orbit budget (33,000 s). Leaving early is cheap (nominal flies the
    # same PD law), so longer holds buy little.
    detumble_hold_s: float = 600.0

    # --- de-spin exit
    despin_exit_rate_rad_s: float = 0.01  # [rad/s] at rest as after de-tumble (Table 1 req. 3)
    # [s] the de-spin law's time constant is Jxx / K1 = 0.035 / 7e-3 = 5 s
    # (paper: settled in under 10 s), so 30 s is six time constants: a rate
    # that only passes through zero (an overshoot) is not taken for a stop,
    # and the whole de-spin still fits Table 1 req. 6's minute.
    despin_hold_s: float = 30.0

    # --- knowledge at the hand-over to nominal (off by default: the paper hands over on the rates)
    # [rad] de-tumble or de-spin -> nominal also waits until every axis's attitude 3-sigma is
    # below this; None: it does not. A de-tumble's slow drift can leave every star-tracker head
    # blind for minutes, and pointing that starts then starts on an estimate drifted as long.
    handover_sigma3_rad: float | None = None
    # [s] the longest the hand-over waits for that knowledge past the rate hold, then goes on.
    # 1800 s: about a third of an orbit, in which a head's Sun or Earth exclusion has moved on.
    handover_wait_s: float = 1800.0

    # --- spin (the target omega_d about body +x is the spin law's: ModeManager's argument)
    # [s] spin -> despin after this long in spin, reason "timer"; None: no
    # timer (the paper's experiments last 1-3 h: 3600-10800 s).
    spin_max_duration_s: float | None = None
    # [s] after entering spin or despin, the divergence check waits this long
    # before its first sample: Table 1 req. 6 allows a minute to reach steady state.
    spin_settle_grace_s: float = 60.0

    # --- wheel margin (the top speed is what the flight software knows: ModeManager's argument)
    # [-] spin -> despin above this fraction of the maximum speed: with
    # 5 % left (300 rpm = 7e-4 N m s) the wheel can no longer hold the spin
    # against a disturbance nor control it. A 1 rpm spin from rest needs
    # 1470 rpm; 95 % is reached only near 3.9 rpm.
    wheel_speed_limit_fraction: float = 0.95
    # [rpm] in despin, safe when the wheel is above its limit and has risen
    # this far above its lowest |speed| since despin began. De-spinning a spin
    # made from rest slows the wheel, so a wheel above the limit is a fault
    # only while it keeps rising (system momentum that the wheel cannot take);
    # 1 % of the maximum speed keeps tachometer jitter from tripping it and
    # takes 40 ms at the wheel's full 4 mN m.
    despin_wheel_rise_rpm: float = 60.0

    # --- coning of the spin axis (angle of omega_BO from body +x)
    # [deg] at 1 rpm, 10 deg is a transverse rate of 0.018 rad/s, a transverse
    # momentum of 6.5e-4 N m s: the magnetorquers (at most about 1e-5 N m)
    # need over a minute to remove it, longer than the spin is allowed to
    # settle (Table 1 req. 6). Far above the gyro noise at 1 rpm (0.06 deg).
    max_coning_deg: float = 10.0
    # [-] the angle is checked only while |omega_BO| exceeds this fraction of
    # the spin target. While the spin is still building the angle means little:
    # nominal mode hands over residual transverse rates of up to ~5e-3 rad/s
    # (measured with the paper's PD gains), which at 20 % of a 1 rpm target
    # already make 13 deg; at 80 % they make 3.4 deg, and a real coning of the
    # held spin is caught as soon as the spin is there. Transverse rates that
    # grow instead of settling are the divergence check's job meanwhile.
    coning_min_rate_fraction: float = 0.8
    # [s] the angle must stay above the limit this long: rejects a single
    # corrupted gyro sample; 1/60 of a 1 rpm spin period, so real coning,
    # which lasts a nutation period, trips within a second.
    coning_hold_s: float = 1.0

    # --- divergence of the rate error |omega_BO - (omega_d, 0, 0)|
    # [s] the error's mean over the window's last bin is compared with its
    # mean over the first bin (12 bins, 5 s each at 60 s). 60 s: the spin law
    # settles in 10 s (paper), so a healthy error has long decayed to noise
    # after the grace period; an instability growing with an e-folding time
    # of 87 s (factor 2 in 60 s) or faster trips within about 65 s.
    divergence_window_s: float = 60.0
    # [-] trip when the error grows by more than this factor over the window ...
    divergence_factor: float = 2.0
    # [-] ... and exceeds this fraction of the spin target (5 % of 1 rpm =
    # 5.2e-3 rad/s: 50 times the per-axis gyro noise at 10 Hz, 1e-4 rad/s,
    # and still a centrifuge within 10 % of its target acceleration), so that
    # noise around zero, whose ratio means nothing, does not trip it.
    divergence_floor_fraction: float = 0.05

    BOUNDS: ClassVar[dict[str, Bound]] = {
        "detumble_exit_rate_rad_s": POSITIVE, "detumble_hold_s": NON_NEGATIVE,
        "despin_exit_rate_rad_s": POSITIVE, "despin_hold_s": NON_NEGATIVE,
        "handover_sigma3_rad": Bound(0.0, None, low_open=True, why="none: the rates alone"),
        "handover_wait_s": NON_NEGATIVE,
        "spin_max_duration_s": Bound(0.0, None, low_open=True, why="none: no timer"),
        "spin_settle_grace_s": NON_NEGATIVE,
        "wheel_speed_limit_fraction": Bound(0.0, 1.0, low_open=True, why="of the wheel's top speed"),
        "despin_wheel_rise_rpm": NON_NEGATIVE,
        "max_coning_deg": Bound(0.0, 180.0, low_open=True, high_open=True),
        "coning_min_rate_fraction": POSITIVE, "coning_hold_s": NON_NEGATIVE, "divergence_window_s": POSITIVE,
        "divergence_factor": Bound(1.0, None, low_open=True), "divergence_floor_fraction": POSITIVE,
    }

    def __post_init__(self):
        check_bounds(self, "mode_manager")
