"""Spin and de-spin laws: paper Eqs. 17-18 (K2 in Eq. 18, docs/physics.md section 8).

The reaction wheel on body x drives the spin about x toward its target (1 rpm
by default, Table 1 requirement 5; zero for the de-spin), the magnetorquers
damp the transverse rates. Two profiles: the paper's "step" and a
rate-limited "ramp" with a J_xx feed-forward, gentler on a loose regolith
bed (docs/physics.md section 9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.base import RAD_S_PER_RPM, ActuatorCommand, Navigation
from controllers.checks import (
    NON_NEGATIVE, POSITIVE, Bound, check_bounds, is_real, non_negative, positive, reject, store_floats, xyz,
)

#: Spin-up and spin-down profiles of ``SpinControl`` and ``DespinControl``
#: (``spin.profile``, ``despin.profile``).
SPIN_PROFILES = ("step", "ramp")
# A "ramp" whose spin rate omega_s is below this has nothing to shape: the
# reference is the target at once (1e-6 rad/s: 1e-5 of 1 rpm, 1/100 of the
# gyro's 1e-4 rad/s noise; a ramp from it would take 1/(ratio omega_s) = 23 days).
_RAMP_MIN_RATE_RAD_S = 1e-6  # [rad/s]
# [rpm] the slowest spin target: a turn in 17 hours, 1e-4 rad/s, at the gyro's noise; a slower
# one is no centrifuge, and its period (the wobble's window) outgrows any run.
_MIN_SPIN_RATE_RPM = 1e-3


@dataclass(frozen=True)
class _RateGains:
    """Shared validation of ``SpinGains`` and ``DespinGains``.

    Each subclass declares ``profile``, ``tangential_to_centrifugal`` and
    ``inertia_xx_kgm2`` after its own fields (so that their positional
    order stays what it was); ``SpinControl`` explains them.
    """

    k1: float  # [N m s] wheel
    k2: float  # [N m s] magnetorquers

    _section: ClassVar[str] = ""
    # k2 = 0 leaves the transverse rates undamped, a legitimate choice; inertia_xx_kgm2 = 0: no feed-forward.
    BOUNDS: ClassVar[dict[str, Bound]] = {
        "k1": positive("N m s"), "k2": non_negative("N m s"),
        "tangential_to_centrifugal": positive(why="of tangential to centrifugal acceleration"),
        "inertia_xx_kgm2": non_negative(why="0 for no feed-forward"),
    }

    def __post_init__(self):
        check_bounds(self, self._section)
        if not (isinstance(self.profile, str) and self.profile in SPIN_PROFILES):
            reject(self._section, "profile", self.profile,
                    "'step' (the paper's step command) or 'ramp' (rate limited for the loose bed)")
        store_floats(self, ("k1", "k2", "tangential_to_centrifugal", "inertia_xx_kgm2"))


# Why tangential_to_centrifugal = 0.5 by default (SpinControl explains the ramp): at the
# 1 rpm target it gives alpha = 0.5 (0.1047 rad/s)^2 = 5.48e-3 rad/s^2, a ramp of
# 1 / (0.5 * 0.1047 rad/s) = 19.1 s, so the spin still settles well inside Table 1
# requirement 6's 60 s (with the feed-forward the spin arrives with the ramp; what the
# nominal J_xx misses the P law removes with its J_xx/K1 = 5 s time constant); at 4 rpm
# the ramp takes 4.8 s and its feed-forward J_xx alpha = 3.1e-3 N m still fits the
# wheel's 4 mN m.


@dataclass(frozen=True)
class DespinGains(_RateGains):
    """Gains of the de-spin law, paper Eqs. 17-18 with omega_d = 0 (section ``despin``).

    ``profile``, ``tangential_to_centrifugal``, ``inertia_xx_kgm2``: the
    spin-down profile, as in ``SpinGains``, with omega_s the spin being
    stopped (``DespinControl``).
    """

    k1: float = 7e-3  # [N m s] paper, spin mode: K_1 = 7E-3 (Eq. 17, wheel)
    # [N m s] paper, spin mode: K_2 = 7E-4 (text; Eq. 18 misprints K_1, docs/physics.md section 8)
    k2: float = 7e-4
    profile: str = "step"  # "step" (paper) or "ramp" (SpinControl)
    tangential_to_centrifugal: float = 0.5  # [-] "ramp": alpha = ratio omega_s^2 (see above)
    # [kg m^2] "ramp" feed-forward J_xx alpha; 0: none; None: not given, the nominal J_xx
    # the flight software knows (aosat_mj.flight_software takes it from [flight]).
    inertia_xx_kgm2: float | None = None

    _section: ClassVar[str] = "despin"
    axis_hold_per_s: ClassVar[float] = 0.0  # the de-spin holds no axis: it stops the spin


@dataclass(frozen=True)
class SpinGains(_RateGains):
    """Gains, target and profile of the spin law, paper Eqs. 17-18 (section ``spin``).

    The target is a spin about body +x relative to the orbit frame,
    ``spin_rate_rpm`` in [0, ``max_spin_rate_rpm``]. The bound is the wheel:
    spinning the bus from rest leaves the total momentum near zero, so the
    wheel holds minus the bus's, and its 0.015 N m s (6000 rpm, docs/physics.md
    section 6) over J_xx = 0.0351 kg m^2 (regolith stowed, `aosat-mj info`)
    is 4.09 rpm; 4.0 rpm (the paper's "up to 4 rpm") keeps a 2 % margin. The
    margin does not cover every loose-regolith placement (J_xx up to
    0.0361 kg m^2, 3.97 rpm) nor a wheel that starts with momentum.

    ``profile`` is "step" (the paper's: the P law on the target at once) or
    "ramp" (a rate-limited reference for the loose regolith bed, with a
    feed-forward; ``SpinControl``). For "ramp", ``tangential_to_centrifugal``
    > 0 bounds the reference's angular acceleration to that ratio times the
    target's omega_d^2 (0.5: see the comment above the class), and
    ``inertia_xx_kgm2`` >= 0 is the nominal J_xx of the feed-forward
    (0 switches it off). Both are ignored by "step".

    ``axis_hold_per_s`` k_h > 0 adds a hold of the spin axis on the orbit normal to the
    coils' torque (``SpinControl``); 0, the default, is the paper's law.
    """

    k1: float = 7e-3  # [N m s] paper, spin mode: K_1 = 7E-3 (Eq. 17, wheel)
    # [N m s] paper, spin mode: K_2 = 7E-4 (text; Eq. 18 misprints K_1, docs/physics.md section 8)
    k2: float = 7e-4
    spin_rate_rpm: float = 1.0  # [rpm] paper: 1 rpm about body x (requirement 5)
    max_spin_rate_rpm: float = 4.0  # [rpm] wheel capacity 4.09 rpm less a margin (above)
    profile: str = "step"  # "step" (paper) or "ramp" (SpinControl)
    tangential_to_centrifugal: float = 0.5  # [-] "ramp": alpha = ratio omega_d^2 (see above)
    # [kg m^2] "ramp" feed-forward J_xx alpha; 0: none; None: not given, the nominal J_xx
    # the flight software knows (aosat_mj.flight_software takes it from [flight]).
    inertia_xx_kgm2: float | None = None
    # [1/s] rate at which the coils turn the spin axis back onto the orbit normal (0: not held).
    axis_hold_per_s: float = 0.0
    # [kg m^2] the principal moments about body x, y, z the hold's momentum H = J omega assumes;
    # None: not given, the flight software's (aosat_mj.flight_software takes them from [flight]).
    axis_hold_inertia_kgm2: tuple[float, float, float] | None = None

    _section: ClassVar[str] = "spin"
    # The target's own rule joins it to the top rate (below).
    BOUNDS: ClassVar[dict[str, Bound]] = {**_RateGains.BOUNDS, "max_spin_rate_rpm": POSITIVE,
                                          "spin_rate_rpm": NON_NEGATIVE, "axis_hold_per_s": NON_NEGATIVE}

    def __post_init__(self):
        super().__post_init__()
        j = self.axis_hold_inertia_kgm2
        if j is not None:
            if not (isinstance(j, (tuple, list)) and len(j) == 3 and all(is_real(v) and v > 0.0 for v in j)):
                reject(self._section, "axis_hold_inertia_kgm2", j, "three principal moments > 0 kg m^2 (finite)")
            object.__setattr__(self, "axis_hold_inertia_kgm2", tuple(float(v) for v in j))
        s = self.spin_rate_rpm
        if not (is_real(s) and (s == 0.0 or _MIN_SPIN_RATE_RPM <= s <= self.max_spin_rate_rpm)):
            reject(self._section, "spin_rate_rpm", s,
                    f"0 or a target in [{_MIN_SPIN_RATE_RPM:g}, {self.max_spin_rate_rpm!r}] rpm "
                    "(spin.max_spin_rate_rpm: "
                    "the wheel's 0.015 N m s over J_xx 0.035 kg m^2 holds 4.09 rpm)")
        store_floats(self, ("spin_rate_rpm", "max_spin_rate_rpm", "axis_hold_per_s"))


class SpinControl:
    """Spin the bus about body +x: paper Eqs. 17-18 with K2 in Eq. 18.

    omega_e = omega_BO - omega_d, omega_d = (spin rate, 0, 0) in body axes;
    tau_rw = -K1 omega_ex is the wheel's torque on the bus about +x
    (``wheel_torque_bus_nm``) and tau_m = -K2 (0, omega_ey, omega_ez) a
    desired magnetorquer torque (projected and saturated downstream; the
    wheel torque is clipped to 4 mN m downstream too).

    omega is omega_BO, the rate relative to the orbit frame, as in the
    paper (Eq. 15 with its omega). A spin relative to inertial space would
    differ from it by the orbit rate, n = 1.1e-3 rad/s about the orbit
    normal (about 1 % of 1 rpm = 0.105 rad/s): at the target the spin
    relative to ECI is 1 rpm plus the component of omega_OI along body x,
    and the transverse damping holds omega_BI's y-z part at omega_OI's.
    Below the target omega_ex < 0, so tau_rw > 0: the wheel spins the bus up
    about +x.

    Profiles (``gains.profile``). "step", the paper's and the default: the
    law above, stateless. Its bus angular acceleration from rest is
    min(K1 omega_d, 4 mN m) / J_xx; at a loose regolith grain a distance r
    from the spin axis the tangential acceleration alpha r then compares
    with the centrifugal omega_d^2 r of the held spin as K1 / (J_xx omega_d)
    (r drops out): 1.9 at 1 rpm with the paper's gains (0.021 rad/s^2), 10
    at 1 rpm where the wheel saturates (0.11 rad/s^2, K1 > 0.038 N m s).
    The spin-up shoves the grains sideways harder than the milligravity that
    is the experiment (docs/physics.md section 9).

    "ramp": the law flies a reference omega_ref [rad/s, about body x,
    relative to O] that moves toward the target at alpha = ratio omega_s^2
    [rad/s^2], ratio = ``tangential_to_centrifugal``, omega_s the spin rate
    (here the target omega_d; ``DespinControl``: the spin being stopped), so
    that alpha r <= ratio omega_s^2 r at every radius. With
    omega_ref_dot the ramp's slope [rad/s^2],

        tau_rw = -K1 (omega_BO,x - omega_ref) + J_xx omega_ref_dot,

    J_xx = ``inertia_xx_kgm2`` the nominal inertia [kg m^2] (0: no
    feed-forward). Without the feed-forward the P law lags the ramp by
    alpha J_xx / K1 (26 % of the target at 1 rpm, as much as the target at
    4 rpm). The transverse magnetorquer part is the step's.

    The ramp has state. The first call after construction or ``reset()``
    (``ModeController`` resets on entering the mode) sets omega_ref to the
    measured omega_BO,x; each later call moves it toward the target by at
    most alpha dt, dt = t - t_previous, never past it (a time that does not
    advance, dt <= 0, moves nothing and is not remembered). omega_ref_dot is
    the slope over the control period that the command is held for, taken
    as long as the last one: +-alpha while ramping, the part of alpha dt
    that is left on the call before the target is reached, 0 from then on.
    (The slope of the move already made would act one period late: the P
    law then makes up the lag, adding K1 alpha T / J_xx, 2 % of alpha at
    T = 0.1 s, and overshoots the target by about alpha T, 0.5 %.)

    Closed form: from rest, with the feed-forward and a perfect plant
    (J_xx exact, commands held for equal periods), the rate is
    omega_ref(t) = min(alpha t, omega_d), exactly at the sample times, and
    reaches omega_d at t = omega_d / alpha = 1 / (ratio omega_d): 19.1 s at
    1 rpm, 4.8 s at 4 rpm with ratio 0.5, when the feed-forward J_xx alpha is
    3.1e-3 N m, inside the wheel's 4 mN m. The bound is relative to the
    target's centrifugal acceleration: early in a spin-up the bed's own,
    omega^2 r, is smaller still. The ramp is gentler than the step only
    while ratio < K1 / (J_xx omega_d), i.e. below 3.8 rpm with ratio 0.5 and
    the paper's gains. The ramp lasts 1 / (ratio omega_d), longer than
    Table 1 requirement 6's minute for targets below 0.32 rpm at ratio 0.5.
    A spin rate omega_s below 1e-6 rad/s has nothing to shape: omega_ref is
    the target at once. Cost: a few more float operations than "step", no
    more arrays.

    Axis hold (``axis_hold_per_s`` k_h > 0; the de-spin has none). The law above
    controls the spin's rate, not where its axis points, and a body-fixed dipole
    along x (the residual's) precesses the spin's momentum H about the field: at
    5 mA m^2 in 30 uT, 1.5e-7 N m turns 3.7e-3 N m s (1 rpm) by 4 deg in 30
    minutes. With H = J omega_BI (``axis_hold_inertia_kgm2``), h = H / |H|, t the orbit
    normal's end nearer h (the direction of omega_OI, body axes, from the estimate)
    and t_perp = t - (t.h) h its part across h, the coils are also asked for

        tau_h = k_h |H| t_perp,

    which turns H toward t: dh/dt = k_h (t - (t.h) h), so the angle theta between H
    and the normal obeys d theta/dt = -k_h sin theta, tan(theta/2) = tan(theta_0/2)
    exp(-k_h t). Acting on H, not on the body axis, it leaves the nutation of x about
    H to the damping. A steady torque tau_d across H then leaves theta = tau_d /
    (k_h |H|). Held across the field only (the coil driver's projection), it acts as
    the field turns. It needs the transverse damping (k2 > 0). With a loose regolith
    bed it has been seen to destabilise the spin (docs/mission.md): the bed tilts the
    major axis 8-10 deg off body x (J_xx and J_yy differ by 0.3 %), and holding the spin
    away from it grew the coning from 0.5 to 4 deg; it is meant for the stowed
    spacecraft until that is solved.
    """

    __slots__ = ("gains", "_k1", "_k2", "_wd", "_ramp", "_ratio", "_j", "_alpha", "_ref",
                 "_ref_rate", "_t_prev", "_dt", "_hold")

    def __init__(self, gains: SpinGains = SpinGains()):
        self.gains = gains
        self._k1 = gains.k1
        self._k2 = gains.k2
        self._wd = self._target_rad_s(gains)
        self._ramp = gains.profile == "ramp"
        self._ratio = gains.tangential_to_centrifugal
        self._j = gains.inertia_xx_kgm2
        if self._ramp and self._j is None:
            reject(gains._section, "inertia_xx_kgm2", None,
                   "the nominal J_xx >= 0 kg m^2 of the ramp's feed-forward (0: none)")
        hold = gains.axis_hold_per_s
        self._hold = None  # (k_h [1/s], J (3,) [kg m^2]) where the axis is held
        if hold > 0.0:
            j = gains.axis_hold_inertia_kgm2
            if j is None:
                reject(gains._section, "axis_hold_inertia_kgm2", None,
                       "three principal moments > 0 kg m^2 (the axis hold's H = J omega)")
            if self._k2 == 0.0:
                reject(gains._section, "k2", self._k2, "> 0 N m s with the axis hold (spin.axis_hold_per_s > 0): "
                       "undamped, the spin's nutation is left to grow")
            self._hold = (hold, j)
        self.reset()

    @staticmethod
    def _target_rad_s(gains) -> float:
        return gains.spin_rate_rpm * RAD_S_PER_RPM  # [rad/s] about body x, relative to O

    def _ramp_spin_rad_s(self, omega_bo_x: float) -> float:
        """omega_s of alpha = ratio omega_s^2 [rad/s]: the spin-up's target."""
        return abs(self._wd)

    def reset(self) -> None:
        """Forget the ramp: the next call starts it from the measured rate (no-op for "step")."""
        self._alpha: float | None = None  # [rad/s^2] of the ramp, set at the first call
        self._ref: float | None = None  # [rad/s] omega_ref
        self._ref_rate = 0.0  # [rad/s^2] omega_ref's slope over the period after the last call
        self._t_prev: float | None = None  # [s] time of the last call that advanced
        self._dt: float | None = None  # [s] the last positive interval between calls

    @property
    def omega_ref_rad_s(self) -> float | None:
        """Reference spin about body x relative to O [rad/s] at the last call.

        The target for "step"; for "ramp" None until the first call after a reset.
        """
        return self._ref if self._ramp else self._wd

    @property
    def omega_ref_rate_rad_s2(self) -> float:
        """omega_ref's slope over the period after the last call [rad/s^2] (feed-forward / J_xx)."""
        return self._ref_rate

    @property
    def ramp_acceleration_rad_s2(self) -> float | None:
        """The ramp's alpha = ratio omega_s^2 [rad/s^2]; None for "step" or before a first call."""
        return self._alpha

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        if self._ramp:
            return self._ramp_call(nav)
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        ox, oy, oz = xyz(nav.omega_oi_body_rad_s)
        return ActuatorCommand(torque_body_nm=self._coils(wx, wy, wz, ox, oy, oz),
                               wheel_torque_bus_nm=-self._k1 * (wx - ox - self._wd))

    def _coils(self, wx, wy, wz, ox, oy, oz) -> np.ndarray:
        """The coils' torque [N m, B]: the transverse damping, and the axis hold where it is on."""
        k2 = -self._k2
        tx, ty, tz = 0.0, k2 * (wy - oy), k2 * (wz - oz)
        if self._hold is not None:
            k, (jx, jy, jz) = self._hold
            hx, hy, hz = jx * wx, jy * wy, jz * wz
            h = math.sqrt(hx * hx + hy * hy + hz * hz)
            n = math.sqrt(ox * ox + oy * oy + oz * oz)
            if h > 0.0 and n > 0.0:
                c = (ox * hx + oy * hy + oz * hz) / (n * h)  # cos of the angle from H to omega_OI
                s = 1.0 / n if c >= 0.0 else -1.0 / n  # t: the normal's end nearer H
                c = abs(c)
                # k |H| (t - (t.h) h), with t.h = |c|
                tx += k * (h * s * ox - c * hx)
                ty += k * (h * s * oy - c * hy)
                tz += k * (h * s * oz - c * hz)
        return np.array((tx, ty, tz))

    def _ramp_call(self, nav: Navigation) -> ActuatorCommand:
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        ox, oy, oz = xyz(nav.omega_oi_body_rad_s)
        t = float(nav.t_s)
        w = wx - ox  # [rad/s] omega_BO about body x
        wd = self._wd
        alpha = self._alpha
        if alpha is None:  # the first call after a reset
            ws = self._ramp_spin_rad_s(w)
            if ws < _RAMP_MIN_RATE_RAD_S:
                self._ref, self._alpha = wd, 0.0
            else:
                self._ref, self._alpha = w, self._ratio * ws * ws
            alpha = self._alpha
            self._t_prev = t
        else:
            dt = t - self._t_prev
            if dt > 0.0:
                self._t_prev, self._dt = t, dt
                ref = self._ref
                left = wd - ref
                step = alpha * dt
                self._ref = ref + step if left > step else ref - step if left < -step else wd
        # The slope over the period this command is held for, taken as long as the last one.
        left = wd - self._ref
        if left == 0.0:
            rate = 0.0
        elif self._dt is not None and abs(left) < alpha * self._dt:
            rate = left / self._dt  # the ramp's last, partial step
        else:
            rate = alpha if left > 0.0 else -alpha
        self._ref_rate = rate
        return ActuatorCommand(torque_body_nm=self._coils(wx, wy, wz, ox, oy, oz),
                               wheel_torque_bus_nm=-self._k1 * (w - self._ref) + self._j * rate)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"


class DespinControl(SpinControl):
    """Stop the spin: ``SpinControl`` with omega_d = 0 (paper's de-spin mode).

    Above zero rate omega_ex > 0, so tau_rw < 0: the wheel brakes the bus.
    Does not re-align; the nominal mode follows. Stateless for "step".
    For "ramp" omega_s is |omega_BO,x| at the first call after a reset, the
    spin being stopped, so alpha = ratio omega_s^2 and, with the
    feed-forward and a perfect plant, the spin stops at 1 / (ratio omega_s)
    (19.1 s from 1 rpm at ratio 0.5); below 1e-6 rad/s the reference is 0 at
    once. A slow spin ramps down slowly: its centrifugal acceleration is
    small too.
    """

    __slots__ = ()

    def __init__(self, gains: DespinGains = DespinGains()):
        super().__init__(gains)

    @staticmethod
    def _target_rad_s(gains) -> float:
        return 0.0

    def _ramp_spin_rad_s(self, omega_bo_x: float) -> float:
        """omega_s of alpha = ratio omega_s^2 [rad/s]: the spin at entry, being stopped."""
        return abs(omega_bo_x)
