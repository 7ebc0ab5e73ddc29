"""Named spacecraft designs: the sensor suites a scenario can say it flies (``scenario.design``).

A design is a set of scenario values, laid under the scenario's own: a key the
scenario (or a ``--set``) gives wins, every other key takes the design's value,
and one not in the design keeps its default. ``design = "paper"`` changes
nothing: it is the AOSAT-1 ACS paper's suite, flown by default. The rest are the
suites of the sensor trade (docs/sensor_trade.md, ``aosat-mj batch sensor-trade``),
each the paper's suite plus the hardware named; ``"recommended"`` is the lightest
of them that meets requirements 1 and 2 (rates to 1e-3 rad/s, attitude to 1e-3 rad)
in the whole mission (docs/mission.md): two heads on the spin axis meet them in
steady pointing and in the spin, but the acquisition of the nominal attitude after
a de-tumble can leave one in the Sun and the other by the Earth's limb; a third
head on the zenith face closes most of that gap. Its flight software also holds the
spin axis on the orbit normal and waits, at the hand-over to nominal, until the
attitude is known to 1e-3 rad (``_RECOMMENDED_FLIGHT``).

Hardware, with the figures its data sheet gives (mass and power rounded; a
team should check them against the revision it buys):

- Fine Sun sensors, NewSpace Systems NFSS-411, one on each of the six faces: 0.1 deg
  (taken per axis), a 70 deg half-cone each; about 35 g and 0.13 W a unit.
- MEMS IMU, Analog Devices ADIS16460 (the paper's class): angle random walk
  0.12 deg/sqrt(h), in-run bias stability 8 deg/h, +-1 % sensitivity and +-1 deg
  axis-to-frame misalignment; about 15 g and 0.15 W.
- Tactical MEMS IMU, Safran Sensonor STIM210: angle random walk 0.15 deg/sqrt(h),
  bias instability 0.5 deg/h, scale-factor accuracy +-500 ppm, misalignment
  +-1 mrad; 52 g and 1.5 W.
- Star-tracker head, Blue Canyon Technologies NST class: 6 arcsec across the
  boresight and 40 arcsec about it (1 sigma), 1 Hz, Sun exclusion 45 deg; about
  0.35 kg and 1 W a head. A head on the spin axis x (the orbit normal in nominal
  pointing and in the spin, where the Earth's limb lies 19.8 deg from the
  boresight at 400 km) needs an Earth-limb exclusion below that: 15 deg here, a
  baffle requirement of this design rather than a data-sheet figure
  (docs/sensor_trade.md, "Why the spin axis").

The gyro grade sets both the gyro the simulation flies (``[gyro]``) and what the
flight software knows of it (``[estimator]``), as a team that buys a gyro would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

# A head's Earth-limb exclusion on the spin axis, below the limb's 19.8 deg from the
# orbit normal at 400 km with a 4.8 deg margin for the spin axis's coning.
_SPIN_AXIS_LIMB_EXCLUSION_RAD = math.radians(15.0)
# A head on -z, the zenith in nominal pointing: the class's own 20 deg (aosat_mj.sensors.star_tracker).
_ZENITH_LIMB_EXCLUSION_RAD = math.radians(20.0)

# Safran Sensonor STIM210 data sheet; its bias instability taken as the project takes the
# ADIS16460's (aosat_mj.sensors.gyro): the bias wanders by that much in one hour.
_STIM_ARW_RAD_S_RTHZ = math.radians(0.15 / 60.0)
_STIM_BIAS_RAD_S = math.radians(0.5 / 3600.0)
_STIM_RRW_RAD_S2_RTHZ = _STIM_BIAS_RAD_S / 60.0
_STIM_SCALE_SIGMA = 500e-6 / 3.0  # the data sheet's limits read as 3 sigma
_STIM_MISALIGNMENT_SIGMA_RAD = 1e-3 / 3.0

_STIM210 = {
    "gyro": {"noise_density_rad_s_rthz": _STIM_ARW_RAD_S_RTHZ, "rate_random_walk_rad_s2_rthz": _STIM_RRW_RAD_S2_RTHZ,
             "initial_bias_sigma_rad_s": _STIM_BIAS_RAD_S, "scale_factor_error_sigma": _STIM_SCALE_SIGMA,
             "misalignment_sigma_rad": _STIM_MISALIGNMENT_SIGMA_RAD},
    "estimator": {"gyro_noise_density_rad_s_rthz": _STIM_ARW_RAD_S_RTHZ,
                  "gyro_rate_random_walk_rad_s2_rthz": _STIM_RRW_RAD_S2_RTHZ,
                  "initial_bias_sigma_rad_s": _STIM_BIAS_RAD_S,
                  "gyro_scale_sigma": math.hypot(_STIM_SCALE_SIGMA, _STIM_MISALIGNMENT_SIGMA_RAD),
                  "rate_scale_sigma": math.hypot(_STIM_SCALE_SIGMA, _STIM_MISALIGNMENT_SIGMA_RAD)},
}
# The gyro's sensitivity (scale factors and misalignments) carried in the filter, from the
# ADIS16460's limits read as 3 sigma: in a steady spin K omega is a constant rate error as
# large as 6e-4 rad/s, which the bias state's slow random walk cannot follow.
_ADIS_SENSITIVITY = {"estimator": {"gyro_scale_factor_sigma": 0.01 / 3.0,
                                   "gyro_misalignment_sigma_rad": math.radians(1.0 / 3.0)}}


def _head(section: str, boresight, limb_rad: float = _SPIN_AXIS_LIMB_EXCLUSION_RAD) -> dict:
    return {section: {"enabled": True, "boresight_body": tuple(boresight), "earth_limb_exclusion_rad": limb_rad}}


def _merge(*layers: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for layer in layers:
        for section, table in layer.items():
            out.setdefault(section, {}).update(table)
    return out


@dataclass(frozen=True)
class Design:
    """A named suite: what it adds to the paper's, its settings and its hardware's mass and power.

    ``settings``: ``{section: {key: value}}``, scenario values. ``mass_kg`` and
    ``power_w``: what the suite adds to the paper's (data sheets, rounded).
    """

    name: str
    summary: str
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    mass_kg: float = 0.0
    power_w: float = 0.0


_HEAD_KG, _HEAD_W = 0.35, 1.0
_FSS_KG, _FSS_W = 6 * 0.035, 6 * 0.13
_FINE_SUN_FACES = {"sun_sensor": {"kind": "fine_faces"}, "estimator": {"sun_sensor_sigma_rad": math.radians(0.1)}}
_STIM_KG, _STIM_W = 0.052 - 0.015, 1.5 - 0.15  # replacing the ADIS16460

_TRADE = (
    Design("paper", "the paper's suite: MEMS gyro, magnetometer, coarse Sun sensors"),
    Design("fine-sun-faces", "fine Sun sensors on the six faces in place of the coarse ones",
           _FINE_SUN_FACES, _FSS_KG, _FSS_W),
    Design("tactical-gyro", "the STIM210 tactical MEMS gyro in place of the ADIS16460",
           _STIM210, _STIM_KG, _STIM_W),
    Design("one-head", "one star-tracker head on +x, the spin axis", _merge(_head("star_tracker_2", (1, 0, 0))),
           _HEAD_KG, _HEAD_W),
    Design("one-head-zenith", "one star-tracker head on -z, the zenith in nominal pointing",
           _merge(_head("star_tracker", (0, 0, -1), _ZENITH_LIMB_EXCLUSION_RAD)), _HEAD_KG, _HEAD_W),
    Design("two-heads", "two star-tracker heads, on +x and -x",
           _merge(_head("star_tracker", (-1, 0, 0)), _head("star_tracker_2", (1, 0, 0))), 2 * _HEAD_KG, 2 * _HEAD_W),
    Design("two-heads-sensitivity", "two heads on +x and -x, the gyro's sensitivity in the filter",
           _merge(_head("star_tracker", (-1, 0, 0)), _head("star_tracker_2", (1, 0, 0)), _ADIS_SENSITIVITY),
           2 * _HEAD_KG, 2 * _HEAD_W),
    Design("one-head-sensitivity", "one head on +x, the gyro's sensitivity in the filter",
           _merge(_head("star_tracker_2", (1, 0, 0)), _ADIS_SENSITIVITY), _HEAD_KG, _HEAD_W),
    Design("two-heads-tactical-gyro", "two heads on +x and -x and the STIM210 gyro",
           _merge(_head("star_tracker", (-1, 0, 0)), _head("star_tracker_2", (1, 0, 0)), _STIM210),
           2 * _HEAD_KG + _STIM_KG, 2 * _HEAD_W + _STIM_W),
    Design("three-heads-sensitivity", "three heads on +x, -x and -z, the gyro's sensitivity in the filter",
           _merge(_head("star_tracker", (0, 0, -1), _ZENITH_LIMB_EXCLUSION_RAD), _head("star_tracker_2", (1, 0, 0)),
                  _head("star_tracker_3", (-1, 0, 0)), _ADIS_SENSITIVITY),
           3 * _HEAD_KG, 3 * _HEAD_W),
)
RECOMMENDED = "three-heads-sensitivity"
# What the recommended design's flight software adds to the trade's suite (docs/mission.md): the
# spin law holds the spin's momentum on the orbit normal, gently (a residual dipole along x
# precesses it onto a head's Earth limb within a spin campaign; a hold ten times firmer fights
# the loose bed's tilted major axis and grows the coning), and the hand-over to nominal waits
# until the attitude is known to requirement 2's 1e-3 rad.
_RECOMMENDED_FLIGHT = {"spin": {"axis_hold_per_s": 1.0 / 3000.0}, "mode_manager": {"handover_sigma3_rad": 1e-3}}

#: Every design by name: the trade's, and "recommended" (RECOMMENDED's suite and its flight software).
DESIGNS: dict[str, Design] = {d.name: d for d in _TRADE}
DESIGNS["recommended"] = Design("recommended", f"{RECOMMENDED}: " + DESIGNS[RECOMMENDED].summary
                                + "; the spin axis held on the orbit normal, the hand-over waiting for knowledge",
                                _merge(DESIGNS[RECOMMENDED].settings, _RECOMMENDED_FLIGHT),
                                DESIGNS[RECOMMENDED].mass_kg, DESIGNS[RECOMMENDED].power_w)
DESIGN_NAMES = tuple(DESIGNS)


def lay_under(data: Mapping[str, Any], name: str) -> dict[str, Any]:
    """A scenario's parsed tables with design ``name``'s values laid under them (theirs win).

    ``data`` is not changed. ``name`` must be one of ``DESIGN_NAMES`` (checked by the caller).
    """
    out = dict(data)
    for section, table in DESIGNS[name].settings.items():
        given = out.get(section, {})
        out[section] = {**table, **given} if isinstance(given, Mapping) else given
    return out
