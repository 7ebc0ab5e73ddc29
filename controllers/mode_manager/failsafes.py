"""The spin's and the de-spin's fail-safes: the wheel's margin, the coning of the spin axis and
the divergence of the rate error (thresholds and reasons: ``params.py``).

Each check acts on omega_BO as the flight software senses it, in body axes, on Python floats:
it runs every control step.
"""

from __future__ import annotations

import math
from collections import deque

from controllers.base import RAD_S_PER_RPM
from controllers.mode_manager.params import T_TOL_S, ModeManagerParams

# The divergence window is watched through this many bins (each the mean
# error over window / _DIVERGENCE_BINS, 5 s at the default 60 s): the first
# bin's mean is compared with the last's, a window later. Bin means cost
# two additions a step and smooth out noise and oscillations shorter than a bin.
_DIVERGENCE_BINS = 12


class DivergenceWatch:
    """The rate error's growth over ``divergence_window_s``, watched through bin means.

    Samples are averaged in bins of window / 12 from the end of the settle grace; at
    each bin's close its mean is compared with the mean of the bin a window earlier.
    It trips when the error grew by ``divergence_factor`` and exceeds ``floor_rad_s``.
    """

    def __init__(self, params: ModeManagerParams, floor_rad_s: float):
        self.params = params
        self._floor = floor_rad_s
        self._bin_s = params.divergence_window_s / _DIVERGENCE_BINS  # [s]
        self.reset(None)

    def reset(self, t_entry: float | None) -> None:
        """Start over for a mode entered at ``t_entry`` [s] (None: not yet known)."""
        self._next_sample = math.inf if t_entry is None else t_entry + self.params.spin_settle_grace_s
        self._bin_end: float | None = None
        self._sum = 0.0
        self._n = 0
        self._bins: deque = deque(maxlen=_DIVERGENCE_BINS + 1)  # (t_end, mean error)

    def sample(self, t: float, error: float) -> str | None:
        """Feed one rate-error sample [rad/s] at ``t`` [s]; a reason string when it has diverged."""
        if t < self._next_sample - T_TOL_S:
            return None
        if self._bin_end is None:
            self._bin_end = t + self._bin_s
        elif t >= self._bin_end - T_TOL_S:
            bins = self._bins
            bins.append((t, self._sum / self._n))
            self._sum = 0.0
            self._n = 0
            self._bin_end = t + self._bin_s
            t_start, start = bins[0]
            end = bins[-1][1]
            p = self.params
            if (t - t_start >= p.divergence_window_s - T_TOL_S and end > self._floor
                    and end > p.divergence_factor * start):
                return (f"fail-safe: rate error grew from {start:.3g} to {end:.3g} rad/s "
                        f"over {t - t_start:.0f} s")
        self._sum += error
        self._n += 1
        return None


class SpinFailSafes:
    """What ends a spin (to despin) and a de-spin (to safe) before its time.

    Parameters
    ----------
    params
        The thresholds (``ModeManagerParams``).
    spin_rate_rpm
        The spin law's target omega_d about body +x [rpm].
    wheel_max_speed_rpm
        The wheel's top speed as the flight software knows it [rpm].
    """

    def __init__(self, params: ModeManagerParams, spin_rate_rpm: float, wheel_max_speed_rpm: float):
        p = self.params = params
        self.wheel_max_speed_rpm = float(wheel_max_speed_rpm)
        self._spin_target = spin_rate_rpm * RAD_S_PER_RPM  # [rad/s]
        self._wheel_limit = p.wheel_speed_limit_fraction * wheel_max_speed_rpm * RAD_S_PER_RPM
        self._wheel_rise = p.despin_wheel_rise_rpm * RAD_S_PER_RPM  # [rad/s]
        self._coning_min_rate = p.coning_min_rate_fraction * self._spin_target  # [rad/s]
        self._max_coning = math.radians(p.max_coning_deg)  # [rad]
        self.divergence = DivergenceWatch(p, p.divergence_floor_fraction * self._spin_target)
        self.reset(None)

    def reset(self, t_entry: float | None) -> None:
        """Start over for a mode entered at ``t_entry`` [s] (None: not yet known)."""
        self._coning_since: float | None = None
        self._wheel_min = math.inf  # [rad/s] lowest |wheel speed| since entering despin
        self.divergence.reset(t_entry)

    def spin(self, t: float, t_entry: float, x: float, y: float, z: float, wheel: float) -> str | None:
        """The reason to leave a spin entered at ``t_entry`` [s] for despin at ``t``, or None, for
        omega_BO = (x, y, z) [rad/s, B] and the wheel's speed [rad/s]."""
        p = self.params
        if abs(wheel) > self._wheel_limit:
            return (f"fail-safe: wheel speed {abs(wheel) / RAD_S_PER_RPM:.0f} rpm "
                    f"above {100 * p.wheel_speed_limit_fraction:g} % of "
                    f"{self.wheel_max_speed_rpm:g} rpm")
        transverse = math.sqrt(y * y + z * z)
        # Coning is a property of a held spin: during the settle grace (req. 6's minute)
        # the magnetorquers are still damping what the previous mode handed over.
        settled = t - t_entry >= p.spin_settle_grace_s - T_TOL_S
        if settled and x * x + transverse * transverse > self._coning_min_rate * self._coning_min_rate:
            angle = math.atan2(transverse, x)
            if angle > self._max_coning:
                if self._coning_since is None:
                    self._coning_since = t
                if t - self._coning_since >= p.coning_hold_s - T_TOL_S:
                    return (f"fail-safe: coning {math.degrees(angle):.1f} deg above "
                            f"{p.max_coning_deg:g} deg for {t - self._coning_since:.1f} s")
            else:
                self._coning_since = None
        else:
            self._coning_since = None
        ex = x - self._spin_target
        return self.divergence.sample(t, math.sqrt(ex * ex + transverse * transverse))

    def despin(self, t: float, x: float, y: float, z: float, wheel: float) -> str | None:
        """The reason to leave a de-spin for safe at ``t``, or None (arguments as ``spin``'s)."""
        p = self.params
        speed = abs(wheel)
        if speed < self._wheel_min:
            self._wheel_min = speed
        if speed > self._wheel_limit and speed > self._wheel_min + self._wheel_rise:
            return (f"fail-safe: wheel speed {speed / RAD_S_PER_RPM:.0f} rpm above "
                    f"{100 * p.wheel_speed_limit_fraction:g} % of "
                    f"{self.wheel_max_speed_rpm:g} rpm and rising during despin "
                    f"(from {self._wheel_min / RAD_S_PER_RPM:.0f} rpm)")
        return self.divergence.sample(t, math.sqrt(x * x + y * y + z * z))
