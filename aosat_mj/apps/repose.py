"""The repose test: the bed's angle of repose in the spinning chamber.

The bed settles on the chamber's far wall under the centrifugal gravity of the
spin (``aosat_mj.apps.grain_lab.SpinningChamber``, 1 rpm). The chamber then tilts
slowly about an axis parallel to x through the middle of the far wall, so that
its gravity turns against its walls as in a tilting box. The free surface turns
with the chamber until the bed fails; from then on it avalanches and rests in
turn near its angle of repose, as in a slowly rotating drum (the set-up of
Kleinhans, Markies, de Vet, in 't Veld and Postema, "Static and dynamic angles
of repose in loose granular materials under reduced gravity", Journal of
Geophysical Research 116, E11004, 2011).

The slope is measured against the local level of the centrifugal field, whose
equipotentials are cylinders about the spin axis: in the spinning frame, with
rho the distance from the axis and phi the angle about it, the free surface is
the innermost grain surface rho_i - r_i in bins of phi, and its slope is
atan(|d rho_s / d phi| / rho_s), fitted over the bins where the bed is at least
``MIN_DEPTH_GRAINS`` grains deep and at least a grain from a side wall. A level
surface has slope 0 however the field curves across the chamber's 9 cm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aosat_mj.physics.bed import LooseRegolith
from aosat_mj.config import ContactsSection
from aosat_mj.apps.grain_lab import SpinningChamber

MIN_DEPTH_GRAINS = 2.0  # [grain diameters] a bin shallower than this is floor, not slope
FAILURE_LAG_DEG = 5.0  # [deg] the surface this far behind the chamber's turn: the bed has failed
# [deg] beyond this tilt the 0.25 kg bed has slid into the corner of the far and side walls,
# and its slope is the corner's geometry more than the grains' (measured: docs/grains.md)
PILE_TILT_DEG = 65.0


@dataclass(frozen=True)
class Surface:
    """The bed's free surface in one snapshot (spinning frame, polar about the spin axis)."""

    phi_rad: np.ndarray  # (B,) bin centres [rad], angle about x from +z towards +y
    rho_m: np.ndarray  # (B,) the surface's distance from the axis [m] (nan: empty bin)
    used: np.ndarray  # (B,) bool: bins the slope was fitted over
    # Against the local level, + when the surface nears the axis with phi (as a positive
    # tilt makes it); nan when fewer than 3 bins qualify.
    slope_deg: float


def free_surface(positions_spin_m: np.ndarray, radii_m: np.ndarray, floor_rho_m: np.ndarray,
                 phi_edges_rad: np.ndarray) -> Surface:
    """The free surface of grains at ``positions_spin_m`` (N, 3) [m] with ``radii_m`` (N,).

    ``floor_rho_m`` (B,) is the distance from the axis of the wall under each bin
    (the bed's depth is measured from it); ``phi_edges_rad`` (B + 1,) the bins.
    """
    y, z = positions_spin_m[:, 1], positions_spin_m[:, 2]
    rho, phi = np.hypot(y, z), np.arctan2(y, z)
    inner = rho - radii_m  # the grain's surface nearest the axis
    d_mean = 2.0 * float(np.mean(radii_m))
    n_bins = len(phi_edges_rad) - 1
    which = np.digitize(phi, phi_edges_rad) - 1
    surface = np.full(n_bins, np.nan)
    for b in range(n_bins):
        here = which == b
        if here.any():
            surface[b] = inner[here].min()
    centres = 0.5 * (phi_edges_rad[1:] + phi_edges_rad[:-1])
    depth = floor_rho_m - surface
    occupied = np.flatnonzero(np.isfinite(surface))
    used = np.isfinite(surface) & (depth >= MIN_DEPTH_GRAINS * d_mean)
    if occupied.size:  # a grain's width from the outermost occupied bins: the side walls
        wall_bins = max(1, math.ceil(d_mean / (float(np.nanmean(surface)) * (phi_edges_rad[1] - phi_edges_rad[0]))))
        used[: occupied[0] + wall_bins] = False
        used[occupied[-1] - wall_bins + 1:] = False
    if used.sum() < 3:
        return Surface(centres, surface, used, math.nan)
    slope = np.polyfit(centres[used], surface[used], 1)[0]  # d rho_s / d phi [m/rad]
    return Surface(centres, surface, used, math.degrees(math.atan(slope / float(np.mean(surface[used])))))


def surface_bins(chamber: SpinningChamber) -> np.ndarray:
    """Bin edges [rad] about the spin axis a grain wide at the bed, over every angle the chamber spans."""
    radii = chamber.radii_m
    step = 2.0 * float(np.mean(radii)) / float(np.median(np.hypot(*chamber.grain_positions_spin_m()[:, 1:].T)))
    return np.arange(-0.5 * math.pi, 0.5 * math.pi + step, step)


def chamber_surface(chamber: SpinningChamber, edges_rad: np.ndarray) -> Surface:
    """The free surface of the chamber's bed now, over the bins ``edges_rad`` (``surface_bins``)."""
    centres = 0.5 * (edges_rad[1:] + edges_rad[:-1])
    return free_surface(chamber.grain_positions_spin_m(), chamber.radii_m, chamber.wall_distance_m(centres),
                        edges_rad)


@dataclass
class ReposeRun:
    """A tilt of the chamber and the bed's free-surface slope along it."""

    bed: LooseRegolith
    tilt_rate_deg_s: float
    tilt_deg: list[float] = field(default_factory=list)
    slope_deg: list[float] = field(default_factory=list)
    surfaces: list[Surface] = field(default_factory=list)

    @property
    def failure_tilt_deg(self) -> float:
        """The tilt at which the surface first lags the chamber's turn by ``FAILURE_LAG_DEG``:
        the bed has failed [deg]. The lag counts from the settled surface's own slope."""
        tilt, slope = np.asarray(self.tilt_deg), np.asarray(self.slope_deg)
        lag = tilt - (slope - slope[0])
        late = np.flatnonzero(lag >= FAILURE_LAG_DEG)
        return float(tilt[late[0]]) if late.size else math.nan

    @property
    def repose_angle_deg(self) -> float:
        """The median slope from the failure to ``PILE_TILT_DEG`` of tilt: the time-averaged
        angle of a bed avalanching as it is turned, which a rotating drum measures [deg]."""
        tilt, slope = np.asarray(self.tilt_deg), np.asarray(self.slope_deg)
        window = (tilt >= self.failure_tilt_deg) & (tilt <= PILE_TILT_DEG) & np.isfinite(slope)
        return float(np.median(slope[window])) if window.any() else math.nan


def tilt_test(bed: LooseRegolith, spin_rpm: float = 1.0, settle_s: float = 20.0, tilt_rate_deg_s: float = 0.5,
              max_tilt_deg: float = 60.0, sample_s: float = 1.0,
              contacts: ContactsSection = ContactsSection()) -> ReposeRun:
    """Settle the bed, then tilt the chamber to ``max_tilt_deg``, sampling the free surface."""
    chamber = SpinningChamber(bed, spin_rpm, 0.0, contacts=contacts)
    chamber.step(settle_s)
    chamber.set_tilt_rate(tilt_rate_deg_s)
    run = ReposeRun(bed, tilt_rate_deg_s)
    edges = surface_bins(chamber)
    while True:
        tilt = math.degrees(chamber.tilt_rad)
        surface = chamber_surface(chamber, edges)
        run.tilt_deg.append(tilt)
        run.slope_deg.append(surface.slope_deg)
        run.surfaces.append(surface)
        if tilt >= max_tilt_deg:
            return run
        chamber.step(sample_s)
