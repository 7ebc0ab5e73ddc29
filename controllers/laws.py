"""AOSAT-1 control laws, one per mode: sensor readings in, actuator commands out.

Each law is a small callable object, ``law(nav) -> ActuatorCommand``,
built from a frozen dataclass of gains and limits that is validated once
(a bad value is a one-line ``ValueError`` naming ``section.field``). A law
also accepts, and ignores, the simulator's ``mode`` argument, so any single
law is a ``controllers.base.Controller`` too; ``ModeController`` flies the
law of the current mode. The laws live in rooms of their own:
``controllers.attitude_pd``, ``controllers.bdot``, ``controllers.momentum``
and ``controllers.spin``;
this module says which flies in which mode and re-exports them.

Which law flies in which mode (the paper: Nallapu, Shah, Asphaug and
Thangavelautham, "Attitude Control of the Asteroid Origins Satellite 1
(AOSAT 1)"; its errata in docs/physics.md section 8):

=========  ==========================================================
mode       law
=========  ==========================================================
detumble   ``DetumblePD`` (paper Eq. 14, "pd"), or a B-dot law:
           ``BdotFiniteDifference`` ("bdot_fd"), ``BdotGyro``
           ("bdot_gyro"), ``BdotBangBang`` ("bdot_bang_bang"), or a
           momentum law: ``MomentumDamping`` ("momentum"),
           ``MomentumBangBang`` ("momentum_bang_bang")
nominal    ``NominalPD`` (Eq. 14, the emphasis on q_e -> 0, "pd"), or
           ``WheelPitchPointing`` ("wheel_pitch": body z to nadir, body x
           on the orbit normal, pitch on the wheel)
spin       ``SpinControl`` (Eqs. 17-18, K2 in Eq. 18; ``profile`` "step",
           the paper's, or "ramp", rate limited for the loose regolith)
despin     ``DespinControl`` (Eqs. 17-18 with a zero target; the same profiles)
safe, off  ``SafeMode`` (actuators off, ``controllers.base.OffController``)
=========  ==========================================================

Conventions (controllers/base.py): a law acts on a ``Navigation``, the
sensors' readings with the attitude determination's estimate; vectors are
float 3-vectors in body axes B, quaternions scalar-first. Rates:
``omega_BI`` is the body rate relative to inertial space (the gyro less its
estimated bias); ``omega_BO = omega_BI - omega_OI`` the rate relative to the
onboard orbit frame O, which the paper's laws act on.

What the laws do *not* do (the flight software's coil driver,
``controllers.coil_command.CoilDriver``, does it): a desired magnetorquer
torque ``tau_d`` is realised as m = B x tau_d / |B|^2 with the field the
software measured, cleaned of the coils' own, then scaled as a whole vector
so that no coil exceeds its per-axis limit; a dipole command is scaled the
same way (the momentum laws return theirs already inside the box, each axis
clipped to its own limit, which the scaling then leaves alone). The wheel torque is clipped to the wheel's limit and cut at its top
speed by the wheel's own electronics (the simulator). The laws return raw,
unsaturated commands.

What the laws know of the spacecraft (the B-dot gain's orbit and inertia, the
feed-forward's J_xx, the coil limit of the bang-bang law) they are given:
aosat_mj.flight_software derives it from the scenario's ``[flight]`` section.

Cost: a call is plain float arithmetic on Python floats plus one (3,) array
and one ``ActuatorCommand``, a few microseconds (np.cross on 3-vectors costs
~20 us here and is avoided). This package imports numpy and math only, never
mujoco, rerun or aosat_mj: it could fly.
"""

from __future__ import annotations

import inspect
from types import MappingProxyType
from typing import Mapping, Protocol

from controllers.attitude_pd import DetumblePD, DetumblePDGains, NominalPD, NominalPDGains
from controllers.base import ActuatorCommand, OffController, Navigation
from controllers.bdot import (
    MIN_FIELD_T, BangBangBdotGains, BdotBangBang, BdotFiniteDifference, BdotGains, BdotGyro,
    bdot_gain_avanzini,
)
from controllers.checks import reject
from controllers.momentum import MomentumBangBang, MomentumDamping, MomentumGains, momentum_gain_per_s
from controllers.pointing import PointingGains, WheelPitchPointing
from controllers.spin import SPIN_PROFILES, DespinControl, DespinGains, SpinControl, SpinGains

__all__ = [
    "BangBangBdotGains",
    "BdotBangBang",
    "BdotFiniteDifference",
    "BdotGains",
    "BdotGyro",
    "DETUMBLE_LAWS",
    "gains_section",
    "DespinControl",
    "DespinGains",
    "DetumblePD",
    "DetumblePDGains",
    "LAWS_BY_MODE",
    "Law",
    "MIN_FIELD_T",
    "ModeController",
    "MomentumBangBang",
    "MomentumDamping",
    "MomentumGains",
    "NominalPD",
    "NominalPDGains",
    "NOMINAL_LAWS",
    "WheelPitchPointing",
    "PointingGains",
    "SPIN_PROFILES",
    "SafeMode",
    "SpinControl",
    "SpinGains",
    "bdot_gain_avanzini",
    "make_law",
    "momentum_gain_per_s",
]


class Law(Protocol):
    """``law(nav) -> ActuatorCommand``; ``mode`` is accepted and ignored."""

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand: ...


# --------------------------------------------------------------------------
# Safe mode
# --------------------------------------------------------------------------


class SafeMode(OffController):
    """Actuators off: zero dipole, zero wheel torque (``controllers.base.OffController``).

    Only makes ``mode`` optional, so that ``SafeMode()(nav)`` works like
    every law here; the command is OffController's own. Stateless.
    """

    __slots__ = ()

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        return OffController.__call__(self, nav, mode or "safe")


# --------------------------------------------------------------------------
# Which law flies in which mode
# --------------------------------------------------------------------------

#: De-tumble laws by name (``make_law("detumble", detumble=NAME)``).
DETUMBLE_LAWS: Mapping[str, type] = MappingProxyType({
    "pd": DetumblePD,  # paper Eq. 14
    "bdot_fd": BdotFiniteDifference,  # magnetometer only
    "bdot_gyro": BdotGyro,  # gyro and magnetometer
    "bdot_bang_bang": BdotBangBang,  # gyro and magnetometer, full-scale coils
    "momentum": MomentumDamping,  # gyro, magnetometer and inertia, per-axis saturation
    "momentum_bang_bang": MomentumBangBang,  # the same, every coil at full scale
})

#: Nominal (pointing) laws by name (``make_law("nominal", nominal=NAME)``).
NOMINAL_LAWS: Mapping[str, type] = MappingProxyType({
    "pd": NominalPD,  # paper Eq. 14: the orbit frame, magnetorquers only
    "wheel_pitch": WheelPitchPointing,  # z to nadir, x on the orbit normal: pitch on the wheel
})

#: The law class of each mode (the simulator's modes, aosat_mj.config.MODES);
#: "detumble" maps to the default de-tumble law, the paper's PD.
LAWS_BY_MODE: Mapping[str, type] = MappingProxyType({
    "detumble": DetumblePD,
    "nominal": NominalPD,
    "spin": SpinControl,
    "despin": DespinControl,
    "safe": SafeMode,
    "off": SafeMode,
})


def gains_section(law_class: type) -> str:
    """The scenario section that holds ``law_class``'s gains: its default gains' ``_section``."""
    return inspect.signature(law_class).parameters["gains"].default._section


def _choices(names) -> str:
    return " or ".join(repr(n) for n in names)


def make_law(mode: str, *, detumble: str = "pd", nominal: str = "pd", gains=None) -> Law:
    """The law that flies in ``mode``, with ``gains`` (the law's defaults if None).

    ``detumble`` picks the de-tumble law by name (``DETUMBLE_LAWS``) and
    matters only in that mode; ``nominal`` the pointing law
    (``NOMINAL_LAWS``). The safe and off modes take no gains.
    """
    if mode == "detumble":
        if detumble not in DETUMBLE_LAWS:
            reject("controller", "detumble", detumble, _choices(DETUMBLE_LAWS))
        cls = DETUMBLE_LAWS[detumble]
    elif mode == "nominal":
        if nominal not in NOMINAL_LAWS:
            reject("controller", "nominal", nominal, _choices(NOMINAL_LAWS))
        cls = NOMINAL_LAWS[nominal]
    elif mode in LAWS_BY_MODE:
        cls = LAWS_BY_MODE[mode]
    else:
        reject("controller", "mode", mode, _choices(LAWS_BY_MODE))
    if cls is SafeMode:
        if gains is not None:
            reject("controller", "gains", gains, f"None (mode {mode!r} takes no gains)")
        return SafeMode()
    return cls() if gains is None else cls(gains)


class ModeController:
    """Flies the law of the current mode: ``controller(nav, mode) -> ActuatorCommand``.

    Satisfies ``controllers.base.Controller``. On entering a mode it calls
    the law's ``reset()`` if it has one, so a finite-difference B-dot never
    differences a reading from before the mode was left.

    Parameters
    ----------
    laws
        Law per mode; the modes left out get ``make_law(mode, detumble=...)``
        with default gains.
    detumble
        Default de-tumble law by name (see ``DETUMBLE_LAWS``).
    """

    __slots__ = ("laws", "_mode", "_law")

    def __init__(self, laws: Mapping[str, Law] | None = None, *, detumble: str = "pd"):
        given = dict(laws or {})
        for mode in given:
            if mode not in LAWS_BY_MODE:
                reject("controller", "mode", mode, _choices(LAWS_BY_MODE))
        self.laws: Mapping[str, Law] = MappingProxyType(
            {mode: given[mode] if mode in given else make_law(mode, detumble=detumble)
             for mode in LAWS_BY_MODE})
        self._mode: str | None = None
        self._law: Law | None = None

    def __call__(self, nav: Navigation, mode: str) -> ActuatorCommand:
        if mode != self._mode:
            law = self.laws.get(mode)
            if law is None:
                reject("controller", "mode", mode, _choices(LAWS_BY_MODE))
            reset = getattr(law, "reset", None)
            if reset is not None:
                reset()
            self._mode, self._law = mode, law
        return self._law(nav)
