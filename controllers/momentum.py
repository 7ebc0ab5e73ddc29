"""Momentum de-tumble laws: drive the angular momentum |H| down through the coils' box.

The torque of a dipole m in a field B is m x B, and in inertial space
d|H|^2/dt = 2 H . (m x B) = 2 m . (B x H). Two laws act on that identity,
with H = J omega_BI in body axes from the gyro and the inertia the flight
software assumes (principal axes along the body axes):

- ``MomentumBangBang``, m_i = -m_max sign((B x H)_i): every coil at full
  scale with the sign that makes d|H|^2/dt most negative *at this instant*
  over the whole box |m_i| <= m_max. Fed the true rate and inertia it is the
  greedy reference of ``controllers.detumble_limit``.
- ``MomentumDamping``, m = (k / |B|^2) (H x B), each coil then clipped to its
  own limit: torque -k H_perp before saturation (H_perp the part of H across
  B), a first-order decay at rate k that needs no attitude; far from rest
  every coil saturates and it is the bang-bang law with the direction kept
  per axis. Clipping each axis keeps each component's sign, so
  m . (B x H) <= 0 still holds: the law never adds momentum.

Both return a dipole already inside the box (the coil driver's whole-vector
scaling then leaves it alone): a law that uses the corners of the box gets
up to sqrt(3) m_max of dipole, which the whole-vector scaling of a
proportional law throws away.

Neither needs the attitude, the orbit or the field model: the gyro, the
magnetometer and the inertia. The wheel is idle in de-tumble and its
momentum (about 1e-4 of the tumble's at rest relative to the bus) is left out.
Sources: the momentum-dumping form of the cross-product law, Markley and
Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*
(2014), section 7.5; Avanzini and Giulietti, "Magnetic detumbling of a rigid
spacecraft", J. Guidance, Control, and Dynamics 35(4), 2012 (the gain).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.base import OFF_COMMAND, ActuatorCommand, Navigation
from controllers.bdot import MIN_FIELD_T, avanzini_rate
from controllers.checks import (
    NON_NEGATIVE, POSITIVE, Bound, check_bounds, given, reject, store_floats, xyz,
)


def momentum_gain_per_s(mean_motion_rad_s: float, inclination_rad: float) -> float:
    """k = 2 n (1 + sin xi_m) [1/s]: Avanzini and Giulietti's quasi-minimum-time rate.

    Their B-dot gain k* = 2 n (1 + sin xi_m) J_min (``bdot_gain_avanzini``)
    divided by the moment it damps: the momentum law's torque -k H_perp is
    their -k* omega_perp with H = J omega, so the decay rate is the same.

    Parameters
    ----------
    mean_motion_rad_s : float
        Orbital mean motion n [rad/s], > 0.
    inclination_rad : float
        Inclination xi_m of the orbit to the geomagnetic equator [rad], in [0, pi].
    """
    return avanzini_rate("momentum_gain_per_s", mean_motion_rad_s, inclination_rad)


@dataclass(frozen=True)
class MomentumGains:
    """Gain, inertia and coil limit of the momentum laws (section ``momentum``).

    None: not given, derived by the composition root from ``[flight]``
    (aosat_mj.flight_software): ``k_per_s`` by ``momentum_gain_per_s``,
    ``inertia_kgm2`` from (j_xx, j_yy, j_min), ``max_dipole_am2`` the coil
    limit. A law refuses None where it needs the value.
    """

    # [1/s] decay rate of H_perp in the proportional region (``MomentumDamping`` only).
    k_per_s: float | None = None
    # [kg m^2] principal moments about body x, y, z that H = J omega assumes.
    inertia_kgm2: tuple[float, float, float] | None = None
    max_dipole_am2: float | None = None  # [A m^2] per coil
    min_field_t: float = MIN_FIELD_T  # [T] below it the reading is not the field: command zero

    _section: ClassVar[str] = "momentum"

    BOUNDS: ClassVar[dict[str, Bound]] = {"k_per_s": POSITIVE, "inertia_kgm2": POSITIVE,
                                          "max_dipole_am2": POSITIVE, "min_field_t": NON_NEGATIVE}

    def __post_init__(self):
        j = self.inertia_kgm2
        if j is not None and (not isinstance(j, (tuple, list)) or len(j) != 3):
            reject(self._section, "inertia_kgm2", j, "three principal moments > 0 kg m^2 (finite)")
        check_bounds(self, self._section)
        if j is not None:
            object.__setattr__(self, "inertia_kgm2", tuple(float(v) for v in j))
        store_floats(self, ("k_per_s", "max_dipole_am2", "min_field_t"))


class _MomentumLaw:
    __slots__ = ("gains", "_j", "_m", "_b2_min")

    def __init__(self, gains: MomentumGains):
        self.gains = gains
        self._j = given(gains, "inertia_kgm2", "three principal moments > 0 kg m^2")
        self._m = given(gains, "max_dipole_am2", "a dipole > 0 A m^2 (the coil limit)")
        self._b2_min = gains.min_field_t * gains.min_field_t

    def _field_and_cross(self, nav: Navigation):
        """(|B|^2, H x B) in body axes, or None when the field reading is too weak."""
        bx, by, bz = xyz(nav.b_body_t)
        b2 = bx * bx + by * by + bz * bz
        if b2 < self._b2_min or b2 == 0.0:
            return None
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        jx, jy, jz = self._j
        hx, hy, hz = jx * wx, jy * wy, jz * wz
        return b2, (hy * bz - hz * by, hz * bx - hx * bz, hx * by - hy * bx)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"


class MomentumBangBang(_MomentumLaw):
    """m_i = m_max sign((H x B)_i) [A m^2, body axes]: greatest instantaneous d|H|/dt < 0.

    Over the box |m_i| <= m_max, m . (B x H) is smallest at this corner, so
    no dipole the coils can carry removes momentum faster at this instant:
    d|H|/dt = -m_max ||B x H_hat||_1. A zero component of H x B gives zero on
    that axis. It chatters at rest, so it is a de-tumble law only. Stateless;
    wheel torque 0.
    """

    __slots__ = ()

    def __init__(self, gains: MomentumGains = MomentumGains()):
        super().__init__(gains)

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        got = self._field_and_cross(nav)
        if got is None:
            return OFF_COMMAND
        cx, cy, cz = got[1]
        m = self._m
        d = np.array((m * ((cx > 0.0) - (cx < 0.0)),
                      m * ((cy > 0.0) - (cy < 0.0)),
                      m * ((cz > 0.0) - (cz < 0.0))))
        return ActuatorCommand(dipole_body_am2=d, wheel_torque_bus_nm=0.0)


class MomentumDamping(_MomentumLaw):
    """m = clip((k / |B|^2) (H x B), +-m_max) per axis [A m^2, body axes].

    Before saturation the torque is -k (H - (H . b) b), b = B / |B|: H_perp
    decays at the rate k whatever the field's strength, and the part along B
    waits for the field to turn (twice an orbit). Saturated (far from rest)
    each coil is at its limit with the sign of (H x B)_i, the bang-bang law;
    near rest it is smooth, so it settles below the de-tumble threshold
    instead of hovering about it. Stateless; wheel torque 0.
    """

    __slots__ = ("_k",)

    def __init__(self, gains: MomentumGains = MomentumGains()):
        super().__init__(gains)
        self._k = given(gains, "k_per_s", "a rate > 0 1/s (e.g. momentum_gain_per_s)")

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        got = self._field_and_cross(nav)
        if got is None:
            return OFF_COMMAND
        b2, (cx, cy, cz) = got
        g = self._k / b2
        m = self._m
        d = np.array((min(max(g * cx, -m), m), min(max(g * cy, -m), m), min(max(g * cz, -m), m)))
        return ActuatorCommand(dipole_body_am2=d, wheel_torque_bus_nm=0.0)
