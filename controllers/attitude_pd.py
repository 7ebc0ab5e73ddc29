"""Attitude PD laws, de-tumble and nominal: paper Eq. 14.

tau_d = -Kp q_e - Kd omega_e, a desired magnetorquer torque in body axes
[N m], from the attitude and rate relative to the orbit frame (Nallapu,
Shah, Asphaug and Thangavelautham, "Attitude Control of the Asteroid Origins
Satellite 1 (AOSAT 1)", Eq. 14; docs/physics.md sections 7 and 8).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.base import AD_NONE, ActuatorCommand, Navigation
from controllers.checks import Bound, check_bounds, non_negative, positive, store_floats, xyz, xyz4


@dataclass(frozen=True)
class _AttitudePDGains:
    kp: float  # [N m] per unit of quaternion vector part
    kd: float  # [N m s] per rad/s of omega_BO

    _section: ClassVar[str] = ""
    # kp = 0 is pure rate damping, for de-tumble; the nominal mode must drive q_e -> 0.
    BOUNDS: ClassVar[dict[str, Bound]] = {"kp": non_negative("N m"), "kd": positive("N m s")}

    def __post_init__(self):
        check_bounds(self, self._section)
        store_floats(self, ("kp", "kd"))


@dataclass(frozen=True)
class DetumblePDGains(_AttitudePDGains):
    """Gains of the de-tumble PD law, paper Eq. 14 (section ``detumble``).

    kp = 0 is allowed (pure rate damping: the paper notes that de-tumble
    cares about omega, not attitude); kd must be > 0.
    """

    kp: float = 9e-5  # [N m] paper, de-tumble mode: K_p = 9E-5
    kd: float = 9e-3  # [N m s] paper, de-tumble mode: K_d = 9E-3

    _section: ClassVar[str] = "detumble"


@dataclass(frozen=True)
class NominalPDGains(_AttitudePDGains):
    """Gains of the nominal-mode PD law, paper Eq. 14 (section ``nominal``).

    The nominal mode must drive q_e -> 0, so kp must be > 0 as well as kd.
    """

    kp: float = 9e-5  # [N m] paper, nominal mode: K_p = 9E-5
    kd: float = 9e-3  # [N m s] paper, nominal mode: K_d = 9E-3

    _section: ClassVar[str] = "nominal"
    BOUNDS: ClassVar[dict[str, Bound]] = {"kp": positive("N m"), "kd": positive("N m s")}


class _AttitudePD:
    """tau_d = -Kp q_e - Kd omega_e, a desired magnetorquer torque (paper Eq. 14).

    q_e is the vector part of q_BO (``nav.q_bo_wxyz``), taken with a
    non-negative scalar part so that the error is the shorter rotation
    (q and -q are the same attitude); the target is q_d = identity, the orbit
    frame. omega_e = omega_BO (``nav.omega_bo_body_rad_s``): the
    paper's omega is relative to the orbit frame and omega_d = 0. The wheel
    is not used (tau_rw = 0). With no attitude estimate yet
    (``nav.status == AD_NONE``) the attitude term is left out: the law damps
    the rate until the attitude determination has initialised.

    Saturation (docs/physics.md section 8): with the paper's gains the law asks
    for Kd |omega| = 0.033 N m per axis at a 35 rpm tumble, against the
    ~1e-5 N m a 0.2 A m^2 coil gives in a 30 uT field. It works only through
    what is done downstream: the projection m = B x tau_d / |B|^2 keeps the
    part of tau_d across B, and the whole-vector scaling keeps the direction
    of m. At tumble rates Kd omega dominates Kp q_e, so the flown dipole is
    the full-scale dipole along omega x B: a saturated B-dot law. The torque
    returned here is the raw one, unsaturated.
    """

    __slots__ = ("gains", "_kp", "_kd")

    def __init__(self, gains: _AttitudePDGains):
        self.gains = gains
        self._kp = gains.kp
        self._kd = gains.kd

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        qw, qx, qy, qz = xyz4(nav.q_bo_wxyz)
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        ox, oy, oz = xyz(nav.omega_oi_body_rad_s)
        kp = -self._kp if qw >= 0.0 else self._kp  # scalar-positive q_BO
        if nav.status == AD_NONE:
            kp = 0.0
        kd = -self._kd
        tau = np.array((kp * qx + kd * (wx - ox),
                        kp * qy + kd * (wy - oy),
                        kp * qz + kd * (wz - oz)))
        return ActuatorCommand(torque_body_nm=tau, wheel_torque_bus_nm=0.0)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"


class DetumblePD(_AttitudePD):
    """De-tumble by the paper's PD law, Eq. 14, with its de-tumble gains.

    Returns a desired magnetorquer torque [N m, body axes]; see ``_AttitudePD``
    for the form and for why it only works through downstream saturation.
    Stateless.
    """

    __slots__ = ()

    def __init__(self, gains: DetumblePDGains = DetumblePDGains()):
        super().__init__(gains)


class NominalPD(_AttitudePD):
    """Track the orbit frame (q_e -> 0, omega_BO -> 0) by the same PD law, Eq. 14.

    The paper flies the de-tumble law with the same gains; only the intent
    (and the requirement that kp > 0) differs. Stateless.
    """

    __slots__ = ()

    def __init__(self, gains: NominalPDGains = NominalPDGains()):
        super().__init__(gains)
