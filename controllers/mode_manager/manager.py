"""The ACS mode state machine: commands, automatic transitions and the fault path (the
package docstring has the tables and the rules)."""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from controllers.base import AD_DIVERGED, Navigation
from controllers.mode_manager.failsafes import SpinFailSafes
from controllers.mode_manager.params import T_TOL_S, ModeManagerParams, check_number
from controllers.mode_manager.transitions import (ALLOWED_COMMANDS, ATTITUDE_MODES, check_mode, check_sequence,
                                                  is_time)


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
    """The ACS mode state machine (the package docstring: tables and rules).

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
        check_number("spin_rate_rpm", spin_rate_rpm, lambda v: v > 0, "a spin target > 0 rpm (finite)",
                     section="spin")
        check_number("wheel_max_speed_rpm", wheel_max_speed_rpm, lambda v: v > 0,
                     "a speed > 0 rpm (finite)", section="flight")
        self.params = params
        self.spin_rate_rpm = float(spin_rate_rpm)
        self.wheel_max_speed_rpm = float(wheel_max_speed_rpm)
        self._mode = check_mode(initial_mode, "mode_manager.initial_mode")
        self.transitions: list[dict] = []
        self.refused: list[dict] = []
        self.fail_safes = SpinFailSafes(params, spin_rate_rpm, wheel_max_speed_rpm)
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
        check_mode(mode, "mode_manager.command mode")
        if not is_time(t_s):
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
            self.fail_safes.divergence.reset(t)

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
                             self.params.detumble_hold_s, nav.attitude_sigma3_rad)
        elif mode == "spin":
            self._update_spin(t, w, o, wheel)
        elif mode == "despin":
            self._update_despin(t, w, o, wheel, nav.attitude_sigma3_rad)
        return self._mode

    @staticmethod
    def check_sequence(initial_mode: str, commands: Iterable[tuple[float, str]]) -> None:
        """Validate a commanded timeline before a run (``transitions.check_sequence``)."""
        check_sequence(initial_mode, commands)

    # ---------------------------------------------------------------- internals

    def _reset_mode_state(self, t_entry: float | None) -> None:
        self._t_entry = t_entry  # [s] None until the first update after construction
        self._hold_since: float | None = None  # [s] start of the current below-threshold run
        self._hold_max = 0.0  # [rad/s] largest rate during that run
        self.fail_safes.reset(t_entry)

    def _enter(self, mode: str, t: float, reason: str) -> None:
        self.transitions.append({"t_s": t, "from": self._mode, "to": mode, "reason": reason})
        self._mode = mode
        self._reset_mode_state(t)

    def _check_rest(self, t, w, o, threshold, hold_s, sigma3) -> None:
        """detumble or despin -> nominal once |omega_BO| < threshold for hold_s, and the attitude
        known to ``handover_sigma3_rad`` (3-sigma ``sigma3`` [rad], B) where that is asked for."""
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
        if t - self._hold_since >= hold_s - T_TOL_S:
            known = self._knowledge(t, t - self._hold_since - hold_s, sigma3)
            if known is None:
                return
            self._enter("nominal", t, f"rate {self._hold_max:.3g} rad/s below {threshold:g} rad/s "
                                      f"for {t - self._hold_since:.0f} s" + known)

    def _knowledge(self, t: float, waited_s: float, sigma3) -> str | None:
        """What the hand-over's reason adds about the attitude knowledge ('' where it is not asked
        for), or None while the hand-over is to wait for it."""
        limit = self.params.handover_sigma3_rad
        if limit is None:
            return ""
        worst = math.inf if sigma3 is None else max(float(v) for v in sigma3)
        if worst <= limit:
            return f", attitude 3-sigma {worst:.2g} rad"
        if waited_s >= self.params.handover_wait_s - T_TOL_S:
            return f", attitude 3-sigma {worst:.2g} rad after waiting {waited_s:.0f} s for {limit:g} rad"
        return None

    def _update_spin(self, t, w, o, wheel) -> None:
        p = self.params
        reason = self.fail_safes.spin(t, self._t_entry, w[0] - o[0], w[1] - o[1], w[2] - o[2], wheel)
        if reason:
            self._enter("despin", t, reason)
            return
        if p.spin_max_duration_s is not None and t - self._t_entry >= p.spin_max_duration_s - T_TOL_S:
            self._enter("despin", t, f"timer: spin for {t - self._t_entry:.0f} s "
                                     f"(spin_max_duration_s = {p.spin_max_duration_s:g} s)")

    def _update_despin(self, t, w, o, wheel, sigma3) -> None:
        reason = self.fail_safes.despin(t, w[0] - o[0], w[1] - o[1], w[2] - o[2], wheel)
        if reason:
            self._enter("safe", t, reason)
            return
        self._check_rest(t, w, o, self.params.despin_exit_rate_rad_s, self.params.despin_hold_s, sigma3)
