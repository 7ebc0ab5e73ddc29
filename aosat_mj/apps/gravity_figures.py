"""The gravity page's figures (``aosat-mj gravity``): the chamber's mid-plane per phase, and time series.

Drawn with matplotlib (the ``[plot]`` extra), handed in as ``plt`` by the caller.
"""

from __future__ import annotations

import numpy as np

from aosat_mj.constants import STANDARD_GRAVITY_M_S2 as G0_M_S2
from aosat_mj.science.chamber_map import TOLERANCE, GravityMap



def _plane(gmap: GravityMap):
    """Grid rows on the y-z plane nearest the reference's x, and their (y, z) cell edges [mm]."""
    x = gmap.points_body_m[:, 0]
    keep = np.isclose(x, x[np.argmin(np.abs(x - gmap.reference_body_m[0]))])
    y, z = (np.unique(gmap.points_body_m[keep, k]) for k in (1, 2))

    def edges(c):
        step = c[1] - c[0] if len(c) > 1 else 0.01
        return np.concatenate([c - step / 2, [c[-1] + step / 2]]) * 1e3

    return keep, len(y), len(z), edges(y), edges(z)


def slices_figure(maps: dict[str, GravityMap], plt):
    """|g| [milli-g], |g - g_ref| / |g_ref| and the floor angle [deg] on the mid-plane, one row a phase.

    Each is its median over the phase's mapped records. The white line bounds the
    asteroid-like region (deviation 0.1); the cross is the reference point.
    """
    fig, axes = plt.subplots(len(maps), 3, figsize=(11, 3.6 * len(maps)), squeeze=False)
    for row, (name, gmap) in zip(axes, maps.items()):
        keep, ny, nz, ey, ez = _plane(gmap)
        panels = ((np.median(gmap.magnitude_m_s2[:, keep], axis=0) / G0_M_S2 * 1e3, "|g| [milli-g]", "viridis"),
                  (np.median(gmap.deviation[:, keep], axis=0), "|g - g_target| / |g_target|", "magma_r"),
                  (np.median(gmap.floor_angle_deg[:, keep], axis=0), "angle from the floor normal [deg]",
                   "cividis"))
        deviation = panels[1][0].reshape(ny, nz)
        for ax, (values, label, cmap) in zip(row, panels):
            grid = values.reshape(ny, nz)
            vmax = 1.0 if "target" in label else None
            mesh = ax.pcolormesh(ey, ez, grid.T, cmap=cmap, vmin=0.0, vmax=vmax, shading="flat")
            centres_y, centres_z = 0.5 * (ey[1:] + ey[:-1]), 0.5 * (ez[1:] + ez[:-1])
            ax.contour(centres_y, centres_z, deviation.T, levels=[TOLERANCE], colors="white", linewidths=1.2)
            ax.plot(gmap.reference_body_m[1] * 1e3, gmap.reference_body_m[2] * 1e3, "w+", ms=10)
            ax.set_aspect("equal")
            ax.set_xlabel("body y [mm]")
            ax.set_ylabel("body z [mm]")
            ax.set_title(f"{name}: {label}", fontsize=9)
            fig.colorbar(mesh, ax=ax, shrink=0.8)
    fig.tight_layout()
    return fig


def time_figure(maps: dict[str, GravityMap], plt):
    """The field at the bed's centre [milli-g] and the asteroid-like share of the chamber, over the run."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for name, gmap in maps.items():
        top.plot(gmap.t_s, np.linalg.norm(gmap.reference_m_s2, axis=1) / G0_M_S2 * 1e3, ".-", ms=3, label=name)
        bottom.plot(gmap.t_s, gmap.usable_fraction(TOLERANCE), ".-", ms=3, label=name)
    top.set_ylabel("|g| at the bed's centre [milli-g]")
    bottom.set_ylabel(f"share of the chamber within {TOLERANCE:.0%}")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
