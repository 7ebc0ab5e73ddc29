"""Optional star-tracker heads: the attitude of the body relative to ECI, when the sky allows.

Up to three heads (sections ``[star_tracker]``, ``[star_tracker_2]`` and ``[star_tracker_3]``), each
with its own boresight, accuracy, rate limit, exclusions, update period and
random stream: each is an independent measurement, and the flight software
fuses them as such.

A head's solution is due every ``update_period_s`` (the first at the first
read). A due solution is given unless the stars turn across the boresight
faster than ``max_rate_rad_s``, the Sun is within ``sun_exclusion_rad`` of the
boresight (in sunlight), or the Earth's disc, widened by
``earth_limb_exclusion_rad``, comes within that of it. The rate is the rate
across the boresight, |omega - (omega . z_T) z_T|, not |omega|: the stars smear
across the detector, and a turn about the boresight only rolls the star field
about the image's centre, so a head on the spin axis of a 1 rpm spin keeps its
solution. The Moon is not modelled. The error is a small rotation drawn in the tracker
frame T (z_T the boresight): sigma_cross N(0, 1) about x_T and y_T, and
sigma_roll N(0, 1) about the boresight, applied on the body side:
R_BI,measured = R_BI exp([e_B]x), e_B = R_BT e_T. The head's mounting is
known exactly (no alignment error is drawn): the flight software turns the
head's q_TI into q_BI with the same R_BT.

Defaults: Blue Canyon Technologies NST (Nano Star Tracker) class, from its
data sheet: 6 arcsec cross-boresight and 40 arcsec about the boresight
(1 sigma). The rate limit, 1 deg/s across the boresight, is the slew rate at
which a nanosatellite tracker of the Sinclair ST-16 class is designed to keep its
solution (Enright, Sinclair and Dzamba, "The things you can't ignore:
evolving a sub-arcsecond star tracker", AIAA/USU Conference on Small
Satellites, 2012). The exclusion half-angles (Sun 45 deg, Earth limb
20 deg beyond the disc) and the 1 Hz update are assumptions of the class
(CubeSat trackers give 1-10 Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from aosat_mj.errors import require
from aosat_mj.keys import check_fields
from aosat_mj.limits import STAR_TRACKER_SECTIONS
from aosat_mj.sensors.mounting import check_perfect, unit3
from controllers.astrodynamics import quat_from_matrix

ARCSEC_RAD = math.pi / (180.0 * 3600.0)  # [rad] one second of arc


class StarSolution(NamedTuple):
    """One head's solution: which head, the attitude it measured, and its boresight.

    ``q_bi_wxyz`` is B relative to ECI (scalar first, w >= 0);
    ``boresight_body`` is the head's boresight, a unit vector in B (its mounting,
    known by design), across which its error is smallest.
    """

    head: int
    q_bi_wxyz: np.ndarray
    boresight_body: tuple[float, float, float]


@dataclass(frozen=True)
class StarTrackerParams:
    """A star-tracker head: accuracy, boresight, rate limit, exclusions, update period (off by default)."""

    enabled: bool = False
    cross_boresight_sigma_rad: float = 6.0 * ARCSEC_RAD  # [rad] 1 sigma about each axis across the boresight
    roll_sigma_rad: float = 40.0 * ARCSEC_RAD  # [rad] 1 sigma about the boresight
    # Unit, B: the -z end face, which looks at the zenith when z points to nadir.
    boresight_body: tuple[float, float, float] = (0.0, 0.0, -1.0)
    max_rate_rad_s: float = math.radians(1.0)  # [rad/s] no solution above this rate across the boresight
    sun_exclusion_rad: float = math.radians(45.0)  # [rad] half-angle about the Sun
    earth_limb_exclusion_rad: float = math.radians(20.0)  # [rad] beyond the Earth's angular radius
    update_period_s: float = 1.0  # [s] one solution per period
    perfect: bool = False

    SECTION: ClassVar[str] = STAR_TRACKER_SECTIONS[0]

    def __post_init__(self):
        section = self.SECTION
        require(isinstance(self.enabled, bool), f"{section}.enabled", self.enabled, "true or false")
        check_fields(section, self)
        object.__setattr__(self, "boresight_body", unit3(self.boresight_body, f"{section}.boresight_body"))
        check_perfect(section, self.perfect)


@dataclass(frozen=True)
class SecondStarTrackerParams(StarTrackerParams):
    """The second head (``[star_tracker_2]``): by default on the +x face, the spin axis.

    In the 1 rpm spin about x the first head's sky turns across its boresight at
    6 deg/s; this one's turns about it. Off by default.
    """

    boresight_body: tuple[float, float, float] = (1.0, 0.0, 0.0)

    SECTION: ClassVar[str] = STAR_TRACKER_SECTIONS[1]


@dataclass(frozen=True)
class ThirdStarTrackerParams(StarTrackerParams):
    """The third head (``[star_tracker_3]``): by default on the -x face, the spin axis's other end.

    With the Sun near one end of the spin axis the other keeps the stars. Off by default.
    """

    boresight_body: tuple[float, float, float] = (-1.0, 0.0, 0.0)

    SECTION: ClassVar[str] = STAR_TRACKER_SECTIONS[2]


def tracker_axes(boresight) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """x_T, y_T, z_T in body axes: z_T the boresight, x_T across it toward the body axis least aligned."""
    zx, zy, zz = boresight
    ex, ey, ez = min(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
                     key=lambda e: abs(e[0] * zx + e[1] * zy + e[2] * zz))
    # x_T = normalise(e - (e . z) z), y_T = z x x_T
    d = ex * zx + ey * zy + ez * zz
    xx, xy, xz = ex - d * zx, ey - d * zy, ez - d * zz
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / n, xy / n, xz / n
    return (xx, xy, xz), (zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx), (zx, zy, zz)


class StarTracker:
    """A seeded star-tracker head.

    Parameters
    ----------
    params : StarTrackerParams
    rng : numpy.random.Generator
        3 normals per ``read``, whether a solution comes or not; none when perfect.
    head : int
        Its index among the heads (``StarSolution.head``).
    """

    def __init__(self, params: StarTrackerParams, rng: np.random.Generator, head: int = 0):
        self.params = params
        self.head = head
        self._rng = rng
        self._axes = tracker_axes(params.boresight_body)
        self._t_next = -math.inf  # [s] when the next solution is due
        self._cos_sun = math.cos(params.sun_exclusion_rad)

    def read(self, t_s: float, rot_bi, omega_body_rad_s, sun_body, eclipse: bool, nadir_body,
             earth_angular_radius_rad: float):
        """One read: the head's solution, or None (not due, too fast across the boresight, blinded).

        Parameters
        ----------
        t_s : float
            Time [s] (the onboard clock).
        rot_bi : ndarray of shape (3, 3)
            True rotation body to ECI, v_eci = rot_bi v_body.
        omega_body_rad_s : array_like of shape (3,)
            True body rate relative to ECI, body axes [rad/s].
        sun_body, nadir_body : array_like of shape (3,)
            True unit directions to the Sun and to the Earth's centre, body axes.
        eclipse : bool
            True in the Earth's shadow (the Sun does not blind the tracker).
        earth_angular_radius_rad : float
            Angular radius of the Earth's disc seen from the spacecraft [rad].

        Returns
        -------
        StarSolution or None
            q_BI (w, x, y, z), w >= 0, with the head's error; None without a solution.
        """
        p = self.params
        z = None if p.perfect else self._rng.standard_normal(3).tolist()
        period = p.update_period_s
        tol = 1e-6 * period  # the control clock's rounding (t = k dt summed)
        if t_s < self._t_next - tol:
            return None
        # Due: the next solution one period on (whole periods past a gap in the reads).
        start = t_s if self._t_next == -math.inf else self._t_next
        self._t_next = start + (math.floor((t_s - start + tol) / period) + 1) * period
        wx, wy, wz = _floats3(omega_body_rad_s)
        bx, by, bz = p.boresight_body
        along = wx * bx + wy * by + wz * bz
        if wx * wx + wy * wy + wz * wz - along * along > p.max_rate_rad_s * p.max_rate_rad_s:
            return None
        if not eclipse:
            sx, sy, sz = _floats3(sun_body)
            if bx * sx + by * sy + bz * sz > self._cos_sun:
                return None
        nx, ny, nz = _floats3(nadir_body)
        earth_half = earth_angular_radius_rad + p.earth_limb_exclusion_rad
        if earth_half >= math.pi or bx * nx + by * ny + bz * nz > math.cos(earth_half):
            return None
        q = quat_from_matrix(rot_bi)
        if z is not None:
            q = _perturb(q, self._axes, (p.cross_boresight_sigma_rad * z[0],
                                         p.cross_boresight_sigma_rad * z[1], p.roll_sigma_rad * z[2]))
        return StarSolution(self.head, np.array(q), p.boresight_body)

    def reset_schedule(self) -> None:
        """Make the next read's solution due (as after a restart of the tracker)."""
        self._t_next = -math.inf


def _floats3(v) -> tuple[float, float, float]:
    return v.tolist() if type(v) is np.ndarray else (float(v[0]), float(v[1]), float(v[2]))


def _perturb(q, axes, e_tracker) -> tuple[float, float, float, float]:
    """q (x) dq(e_B), e_B = R_BT e_T: the error rotation applied on the body side; w >= 0."""
    (xx, xy, xz), (yx, yy, yz), (zx, zy, zz) = axes
    e1, e2, e3 = e_tracker
    ex, ey, ez = (e1 * xx + e2 * yx + e3 * zx, e1 * xy + e2 * yy + e3 * zy, e1 * xz + e2 * yz + e3 * zz)
    angle = math.sqrt(ex * ex + ey * ey + ez * ez)
    if angle == 0.0:
        return q
    s = math.sin(0.5 * angle) / angle
    dw, dx, dy, dz = math.cos(0.5 * angle), s * ex, s * ey, s * ez
    w, x, y, z = q
    out = (w * dw - x * dx - y * dy - z * dz, w * dx + x * dw + y * dz - z * dy,
           w * dy - x * dz + y * dw + z * dx, w * dz + x * dy - y * dx + z * dw)
    return out if out[0] >= 0.0 else tuple(-c for c in out)
