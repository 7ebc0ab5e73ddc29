"""The ACS mode manager: which control mode flies, when, and why.

A state machine over the paper's modes (concept of operations, Fig. 3, and
docs/physics.md section 7), plus ``off`` for the unpowered flight after
deployment. The simulator calls :meth:`ModeManager.update` once per control
step with the latest :class:`~controllers.base.Navigation`; the
scenario's timeline (or the ground) calls :meth:`ModeManager.command`.
Every change of mode is logged in ``transitions`` with its time and a
human-readable reason; every refused command in ``refused``.

Commanded transitions (``ALLOWED_COMMANDS``; a command to the mode already
in force is a no-op, neither logged nor refused)::

    from \\ to   off  detumble  nominal  spin  despin  safe
    off           .      yes       yes     -      -     yes
    detumble     yes      .        yes     -      -     yes
    nominal      yes     yes        .     yes     -     yes
    spin          -       -         -      .     yes    yes
    despin        -       -        yes     -      .     yes
    safe         yes     yes       yes     -      -      .

Why: spin only from nominal (the paper spins up from rest, aligned, with the
regolith released only after commissioning); a spin ends only through
despin (the wheel holds the spin's momentum: nominal's magnetorquer law
cannot take it out, and ``off`` would leave the wheel spinning the bus) or
through safe; despin only from spin; safe from anywhere; out of safe only
to a non-spinning mode (nominal, detumble, or off), as the paper's safe
mode waits for the ground. ``off`` (actuators off, the ACS not flying a
law) is reachable from the non-spinning modes, for power-down or for
free-motion experiments.

Automatic transitions (``AUTOMATIC_TRANSITIONS``), applied by ``update``:

- detumble -> nominal: |omega_BO| < ``detumble_exit_rate_rad_s`` for
  ``detumble_hold_s`` (Table 1 req. 3);
- despin -> nominal: |omega_BO| < ``despin_exit_rate_rad_s`` for
  ``despin_hold_s``;
- spin -> despin: fail-safes (wheel speed margin, coning, divergence of the
  rate error) and the optional timer ``spin_max_duration_s``;
- despin -> safe: fail-safes while de-spinning (wheel speed above its limit
  and rising, divergence of the rate error);
- nominal, spin, despin -> safe: the attitude determination reports its
  estimate diverged (``Navigation.status == AD_DIVERGED``): these modes' laws
  act on the estimated attitude or on the orbit rate it rotates into the body;
- any mode -> safe: a sensor reading missing or not finite (this includes
  ``off``: both have the actuators off, so it changes no torque, but the
  fault is logged and the ground must command the way out).

Nominal, safe and off have no automatic exit other than that fault path.

The fail-safes and the regolith ledger: the simulator's ledger
records the true coning of the spin, the wheel speed margin and the bed's
shifting inertia every control step. The flight software cannot see the
ledger; its fail-safes act on the same quantities as the spacecraft senses
them: coning from the gyro's rate, the margin from the wheel's tachometer.
A loose bed that tilts the principal axes or spins up the wheel shows in
both, so a fail-safe that fires in the simulation fires on hardware too.

Rates: every check uses omega_BO = omega_BI (the gyro less its estimated
bias) - omega_OI (the onboard ephemeris, turned into body axes by the
estimated attitude), in body axes, the rate the paper's laws act on and drive to their target:
the de-tumble and nominal laws to zero, the spin law to (omega_d, 0, 0).
(With omega_BI instead, a perfect 1 rpm spin would show a coning of
atan(n / omega_d) = 0.62 deg at 400 km, n = 1.13e-3 rad/s, from the orbit
rate alone.) ``update`` does its arithmetic on Python floats, not NumPy
3-vectors: it runs every step (10 Hz for days) and small NumPy calls cost
microseconds each.

Inertia figures quoted below are the stowed-regolith model's
(``aosat-mj info``): Jxx = 0.0351, Jyy = 0.0350, Jzz = 0.0064 kg m^2; the
wheel (RWP015 class) has J = 2.39e-5 kg m^2 and 0.015 N m s at 6000 rpm.
Note Jxx exceeds Jyy by only 0.2 %: a loose bed that shifts 0.25 kg can make
body x the intermediate axis, about which a spin is unstable, which is
what the coning and divergence fail-safes are for.

The spin target and the wheel's top speed are not parameters of the manager
but arguments: the first is the spin law's target, the second what the flight
software knows of the wheel, each set in one place of the scenario
(``spin.spin_rate_rpm``, ``flight.wheel_max_speed_rpm``) and handed over by
aosat_mj.flight_software.

Sources: the paper (Nallapu, Shah, Asphaug and Thangavelautham, "Attitude
Control of the Asteroid Origins Satellite 1 (AOSAT 1)": ConOps, Table 1, mode
descriptions), docs/physics.md sections 6, 7 and 9.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import ClassVar, Iterable

import numpy as np

from controllers.base import AD_DIVERGED, RAD_S_PER_RPM, Navigation
from controllers.checks import NON_NEGATIVE, POSITIVE, Bound, check_bounds

MODES = ("off", "detumble", "nominal", "spin", "despin", "safe")

# The modes whose laws act on the estimated attitude or the orbit frame it places:
# a diverged estimate sends them to safe. De-tumble flies on the rates alone.
ATTITUDE_MODES = frozenset(("nominal", "spin", "despin"))

# Commanded transitions: ALLOWED_COMMANDS[from] = the modes a command may switch to.
ALLOWED_COMMANDS: dict[str, tuple[str, ...]] = {
    "off": ("detumble", "nominal", "safe"),
    "detumble": ("off", "nominal", "safe"),
    "nominal": ("off", "detumble", "spin", "safe"),
    "spin": ("despin", "safe"),
    "despin": ("nominal", "safe"),
    "safe": ("off", "detumble", "nominal"),
}

# What update() may do on its own: AUTOMATIC_TRANSITIONS[from] = possible destinations.
AUTOMATIC_TRANSITIONS: dict[str, tuple[str, ...]] = {
    "off": ("safe",),
    "detumble": ("nominal", "safe"),
    "nominal": ("safe",),
    "spin": ("despin", "safe"),
    "despin": ("nominal", "safe"),
    "safe": (),
}

# [s] slack on time comparisons: the simulator's t = k * dt carries rounding
# of order 1e-16 t (1e-10 s after 10 days); the control period is 0.01-0.1 s.
_T_TOL_S = 1e-6
# The divergence window is watched through this many bins (each the mean
# error over window / _DIVERGENCE_BINS, 5 s at the default 60 s): the first
# bin's mean is compared with the last's, a window later. Bin means cost
# two additions a step and smooth out noise and oscillations shorter than a bin.
_DIVERGENCE_BINS = 12


def _modes_list() -> str:
    return ", ".join(map(repr, MODES))


def _check_mode(mode, name: str) -> str:
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"{name} = {mode!r} is not allowed: expected one of {_modes_list()}")
    return mode


def _is_time(t) -> bool:
    return (isinstance(t, (int, float, np.integer, np.floating))
            and not isinstance(t, (bool, np.bool_)) and math.isfinite(t))


def _number(name: str, value, ok, allowed: str, optional: bool = False,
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


def _unpack3(v):
    """(x, y, z) as Python floats, or None when v is missing or not a 3-vector."""
    try:
        x, y, z = v.tolist() if type(v) is np.ndarray else v
        return float(x), float(y), float(z)
    except (TypeError, ValueError, AttributeError):
        return None


def _vector_fault(v, what: str):
    """(x, y, z) floats, or a fault description (str)."""
    xyz = _unpack3(v)
    if xyz is None:
        return f"{what} reading missing or not a 3-vector"
    x, y, z = xyz
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return f"{what} reading not finite"
    return xyz


class ModeManager:
    """The ACS mode state machine (module docstring: tables and rules).

    Parameters
    ----------
    params
        Thresholds and timers; ``ModeManagerParams()`` when None.
    initial_mode
        Mode in force before the first step (any of ``MODES``): the paper's
        ConOps begins in de-tumble at power-up.
    spin_rate_rpm
        The spin law's target omega_d about body +x [rpm], > 0: the coning and
        divergence checks are relative to it.
    wheel_max_speed_rpm
        The wheel's top speed as the flight software knows it [rpm], > 0: the
        wheel fail-safes trip at ``wheel_speed_limit_fraction`` of it.

    Attributes
    ----------
    transitions : list of dict
        Every change of mode: ``{"t_s", "from", "to", "reason"}``, in order.
    refused : list of dict
        Every refused command, same keys: ``"to"`` is the mode asked for (not
        entered) and ``"reason"`` starts with ``"refused: "``.
    """

    def __init__(self, params: ModeManagerParams | None = None, initial_mode: str = "detumble", *,
                 spin_rate_rpm: float, wheel_max_speed_rpm: float):
        if params is None:
            params = ModeManagerParams()
        if not isinstance(params, ModeManagerParams):
            raise ValueError(f"mode_manager.params = {params!r} is not allowed: "
                             "expected a ModeManagerParams")
        _number("spin_rate_rpm", spin_rate_rpm, lambda v: v > 0, "a spin target > 0 rpm (finite)",
                section="spin")
        _number("wheel_max_speed_rpm", wheel_max_speed_rpm, lambda v: v > 0,
                "a speed > 0 rpm (finite)", section="flight")
        self.params = params
        self.spin_rate_rpm = float(spin_rate_rpm)
        self.wheel_max_speed_rpm = float(wheel_max_speed_rpm)
        self._mode = _check_mode(initial_mode, "mode_manager.initial_mode")
        self.transitions: list[dict] = []
        self.refused: list[dict] = []
        p = params
        # Derived constants, once: update() uses plain floats.
        self._spin_target = spin_rate_rpm * RAD_S_PER_RPM  # [rad/s]
        self._wheel_limit = p.wheel_speed_limit_fraction * wheel_max_speed_rpm * RAD_S_PER_RPM
        self._wheel_rise = p.despin_wheel_rise_rpm * RAD_S_PER_RPM  # [rad/s]
        self._coning_min_rate = p.coning_min_rate_fraction * self._spin_target  # [rad/s]
        self._max_coning = math.radians(p.max_coning_deg)  # [rad]
        self._div_floor = p.divergence_floor_fraction * self._spin_target  # [rad/s]
        self._div_bin_s = p.divergence_window_s / _DIVERGENCE_BINS  # [s]
        self._last_t: float | None = None
        self._reset_mode_state(None)

    # ---------------------------------------------------------------- public

    @property
    def mode(self) -> str:
        """The mode in force."""
        return self._mode

    def command(self, mode: str, t_s: float, reason: str = "commanded") -> bool:
        """A commanded transition (scenario timeline, ground).

        Returns True when ``mode`` is in force afterwards (switched, or already
        in force: then nothing is logged), False when the transition is not in
        ``ALLOWED_COMMANDS``: the command is then logged in ``refused`` and the
        mode is unchanged (a bad ground command must not crash the spacecraft).

        Raises
        ------
        ValueError
            ``mode`` is not one of ``MODES``, or ``t_s`` is not a finite time
            (programming errors, not ground errors).
        """
        _check_mode(mode, "mode_manager.command mode")
        if not _is_time(t_s):
            raise ValueError(f"mode_manager.command t_s = {t_s!r} is not allowed: "
                             "expected a finite time [s]")
        t = float(t_s)
        current = self._mode
        if mode == current:
            return True
        allowed = ALLOWED_COMMANDS[current]
        if mode not in allowed:
            self.refused.append({
                "t_s": t, "from": current, "to": mode,
                "reason": f"refused: {reason} {mode} not allowed from {current} "
                          f"(allowed: {', '.join(allowed)})",
            })
            return False
        self._enter(mode, t, reason)
        return True

    def update(self, nav: Navigation) -> str:
        """Apply fail-safes and automatic transitions; return the mode for this step.

        Called once per control step, after any command for that step. Cost:
        a few microseconds (float arithmetic only).
        """
        t = float(nav.t_s)
        if not math.isfinite(t):
            # No time to stamp the fault with but the last good one.
            if self._mode != "safe":
                self._enter("safe", self._last_t if self._last_t is not None else math.nan,
                            "sensor fault: clock t_s not finite")
            return self._mode
        self._last_t = t
        if self._t_entry is None:
            self._t_entry = t
            self._div_next_sample = t + self.params.spin_settle_grace_s

        # Sensor faults, in every mode. sun_body is NaN by design in eclipse.
        w = _vector_fault(nav.omega_body_rad_s, "gyro")
        b = _vector_fault(nav.b_body_t, "magnetometer")
        o = _vector_fault(nav.omega_oi_body_rad_s, "orbit rate (ephemeris)")
        try:
            wheel = float(nav.wheel_speed_rad_s)
            wheel_fault = None if math.isfinite(wheel) else "wheel speed reading not finite"
        except (TypeError, ValueError):
            wheel_fault = "wheel speed reading missing"
        sun_fault = None
        if nav.sun_valid:
            s = _vector_fault(nav.sun_body, "sun sensor")
            if type(s) is str:
                sun_fault = s + " while flagged valid"
        if type(w) is str or type(b) is str or type(o) is str or wheel_fault or sun_fault:
            if self._mode != "safe":
                faults = [f for f in (w, b, o, wheel_fault, sun_fault) if type(f) is str]
                self._enter("safe", t, "sensor fault: " + "; ".join(faults))
            return self._mode

        mode = self._mode
        if nav.status == AD_DIVERGED and mode in ATTITUDE_MODES:
            self._enter("safe", t, "attitude determination diverged")
            return self._mode
        if mode == "detumble":
            self._check_rest(t, w, o, self.params.detumble_exit_rate_rad_s,
                             self.params.detumble_hold_s)
        elif mode == "spin":
            self._update_spin(t, w, o, wheel)
        elif mode == "despin":
            self._update_despin(t, w, o, wheel)
        return self._mode

    @staticmethod
    def check_sequence(initial_mode: str, commands: Iterable[tuple[float, str]]) -> None:
        """Validate a commanded timeline before a run (the scenario validator's check).

        Raises ValueError (one line) for a sequence that can never be valid:
        an unknown mode (initial or commanded), a time that is not finite,
        two different modes commanded at the same time, or a command that
        would be refused whatever the automatic transitions (including the
        fault path to safe) do before it, e.g. ``despin`` while nominal.
        Commands are taken in time order (stable for equal times). A command
        that is valid only if an automatic transition happens first (``spin``
        while de-tumbling, once the de-tumble has ended) passes.
        """
        _check_mode(initial_mode, "mode_manager.initial_mode")
        timeline = []
        for item in commands:
            try:
                t, mode = item
            except (TypeError, ValueError):
                raise ValueError(f"mode_manager.commands item = {item!r} is not allowed: "
                                 "expected a (t_s, mode) pair") from None
            if not _is_time(t):
                raise ValueError(f"mode_manager.commands t_s = {t!r} is not allowed: "
                                 "expected a finite time [s]")
            _check_mode(mode, f"mode_manager.commands at t = {t:g} s")
            timeline.append((float(t), mode))
        timeline.sort(key=lambda item: item[0])
        for (t0, m0), (t1, m1) in zip(timeline, timeline[1:]):
            if t1 - t0 <= 1e-9 and m0 != m1:
                raise ValueError(f"mode_manager.commands at t = {t1:g} s = {m0!r} and {m1!r} "
                                 "is not allowed: expected one mode per time")

        possible = {initial_mode}
        for t, mode in timeline:
            possible = _automatic_closure(possible)
            if mode not in possible and not any(mode in ALLOWED_COMMANDS[m] for m in possible):
                sources = ", ".join(m for m in MODES if mode in ALLOWED_COMMANDS[m])
                then = ", ".join(sorted(possible, key=MODES.index))
                raise ValueError(
                    f"mode_manager.commands at t = {t:g} s = {mode!r} is not allowed: expected "
                    f"it only from {sources}, but the mode then can only be {then}")
            # Where the command is refused the mode stays; keep those branches.
            possible = {mode} | {m for m in possible if mode not in ALLOWED_COMMANDS[m]}

    # ---------------------------------------------------------------- internals

    def _reset_mode_state(self, t_entry: float | None) -> None:
        self._t_entry = t_entry  # [s] None until the first update after construction
        self._hold_since: float | None = None  # [s] start of the current below-threshold run
        self._hold_max = 0.0  # [rad/s] largest rate during that run
        self._coning_since: float | None = None
        self._wheel_min = math.inf  # [rad/s] lowest |wheel speed| since entering despin
        self._div_next_sample = math.inf if t_entry is None else t_entry + self.params.spin_settle_grace_s
        self._div_bin_end: float | None = None
        self._div_sum = 0.0
        self._div_n = 0
        self._div_bins: deque = deque(maxlen=_DIVERGENCE_BINS + 1)  # (t_end, mean error)

    def _enter(self, mode: str, t: float, reason: str) -> None:
        self.transitions.append({"t_s": t, "from": self._mode, "to": mode, "reason": reason})
        self._mode = mode
        self._reset_mode_state(t)

    def _check_rest(self, t, w, o, threshold, hold_s) -> None:
        """detumble or despin -> nominal once |omega_BO| < threshold for hold_s."""
        x, y, z = w[0] - o[0], w[1] - o[1], w[2] - o[2]
        rate = math.sqrt(x * x + y * y + z * z)
        if rate >= threshold:
            self._hold_since = None
            return
        if self._hold_since is None:
            self._hold_since = t
            self._hold_max = rate
        elif rate > self._hold_max:
            self._hold_max = rate
        if t - self._hold_since >= hold_s - _T_TOL_S:
            self._enter("nominal", t, f"rate {self._hold_max:.3g} rad/s below {threshold:g} rad/s "
                                      f"for {t - self._hold_since:.0f} s")

    def _update_spin(self, t, w, o, wheel) -> None:
        p = self.params
        x, y, z = w[0] - o[0], w[1] - o[1], w[2] - o[2]
        if abs(wheel) > self._wheel_limit:
            self._enter("despin", t, f"fail-safe: wheel speed {abs(wheel) / RAD_S_PER_RPM:.0f} rpm "
                                     f"above {100 * p.wheel_speed_limit_fraction:g} % of "
                                     f"{self.wheel_max_speed_rpm:g} rpm")
            return
        transverse = math.sqrt(y * y + z * z)
        # Coning is a property of a held spin: during the settle grace (req. 6's minute)
        # the magnetorquers are still damping what the previous mode handed over.
        settled = t - self._t_entry >= p.spin_settle_grace_s - _T_TOL_S
        if settled and x * x + transverse * transverse > self._coning_min_rate * self._coning_min_rate:
            angle = math.atan2(transverse, x)
            if angle > self._max_coning:
                if self._coning_since is None:
                    self._coning_since = t
                if t - self._coning_since >= p.coning_hold_s - _T_TOL_S:
                    self._enter("despin", t, f"fail-safe: coning {math.degrees(angle):.1f} deg above "
                                             f"{p.max_coning_deg:g} deg for "
                                             f"{t - self._coning_since:.1f} s")
                    return
            else:
                self._coning_since = None
        else:
            self._coning_since = None
        ex = x - self._spin_target
        reason = self._divergence(t, math.sqrt(ex * ex + transverse * transverse))
        if reason:
            self._enter("despin", t, reason)
            return
        if p.spin_max_duration_s is not None and t - self._t_entry >= p.spin_max_duration_s - _T_TOL_S:
            self._enter("despin", t, f"timer: spin for {t - self._t_entry:.0f} s "
                                     f"(spin_max_duration_s = {p.spin_max_duration_s:g} s)")

    def _update_despin(self, t, w, o, wheel) -> None:
        p = self.params
        speed = abs(wheel)
        if speed < self._wheel_min:
            self._wheel_min = speed
        if speed > self._wheel_limit and speed > self._wheel_min + self._wheel_rise:
            self._enter("safe", t, f"fail-safe: wheel speed {speed / RAD_S_PER_RPM:.0f} rpm above "
                                   f"{100 * p.wheel_speed_limit_fraction:g} % of "
                                   f"{self.wheel_max_speed_rpm:g} rpm and rising during despin "
                                   f"(from {self._wheel_min / RAD_S_PER_RPM:.0f} rpm)")
            return
        x, y, z = w[0] - o[0], w[1] - o[1], w[2] - o[2]
        reason = self._divergence(t, math.sqrt(x * x + y * y + z * z))
        if reason:
            self._enter("safe", t, reason)
            return
        self._check_rest(t, w, o, p.despin_exit_rate_rad_s, p.despin_hold_s)

    def _divergence(self, t: float, error: float) -> str | None:
        """Feed one rate-error sample [rad/s]; a reason string when it has diverged.

        Samples are averaged in bins of window / 12 from the end of the grace
        period; at each bin's close its mean is compared with the mean of the
        bin a window earlier.
        """
        if t < self._div_next_sample - _T_TOL_S:
            return None
        if self._div_bin_end is None:
            self._div_bin_end = t + self._div_bin_s
        elif t >= self._div_bin_end - _T_TOL_S:
            bins = self._div_bins
            bins.append((t, self._div_sum / self._div_n))
            self._div_sum = 0.0
            self._div_n = 0
            self._div_bin_end = t + self._div_bin_s
            t_start, start = bins[0]
            end = bins[-1][1]
            p = self.params
            if (t - t_start >= p.divergence_window_s - _T_TOL_S and end > self._div_floor
                    and end > p.divergence_factor * start):
                return (f"fail-safe: rate error grew from {start:.3g} to {end:.3g} rad/s "
                        f"over {t - t_start:.0f} s")
        self._div_sum += error
        self._div_n += 1
        return None


def _automatic_closure(modes: set[str]) -> set[str]:
    """Every mode reachable from ``modes`` through automatic transitions."""
    out = set(modes)
    todo = list(modes)
    while todo:
        for nxt in AUTOMATIC_TRANSITIONS[todo.pop()]:
            if nxt not in out:
                out.add(nxt)
                todo.append(nxt)
    return out
