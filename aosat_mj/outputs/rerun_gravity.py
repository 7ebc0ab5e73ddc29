"""The Rerun recording's gravity layer: the apparent gravity in the chamber (``aosat_mj.science.gravity``).

- ``world/body/gravity/field``: arrows on a grid in the chamber (``GRID_SPACING_M``),
  the field at each 3D frame, scaled so that the run's strongest is ``ARROW_MAX_M`` long;
- ``world/body/gravity/grains``: the grains where they were sampled, coloured by the
  gravity each feels (its Coriolis term included), dark blue 0 to yellow at the run's
  strongest (``rerun_style.speed_colors_rgb``'s scale), labelled by the scale's top.

Written only when the records carry what the field needs (a run's records do) and the
geometry the chamber; grains only with their recorded velocities.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import rerun as rr

from aosat_mj.constants import STANDARD_GRAVITY_M_S2 as G0_M_S2
from aosat_mj.outputs.rerun_scene import ColumnWriter, time_column
from aosat_mj.outputs.rerun_style import speed_colors_rgb
from aosat_mj.physics.bed import Chamber
from aosat_mj.science.chamber_map import chamber_grid
from aosat_mj.science.gravity import from_records

GRID_SPACING_M = 0.03  # 3 x 3 x 7 arrows in the 9 x 9 x 20 cm chamber
ARROW_MAX_M = 0.025
_NEEDED = ("t_s", "omega_bi_body_rad_s", "com_body_m", "q_bi_wxyz", "r_eci_m")


def log_gravity(w: ColumnWriter, a: Mapping[str, np.ndarray], geometry: Mapping) -> None:
    """The gravity layer (module docstring), at the decimated records ``w.idx_3d``."""
    if not all(k in a for k in _NEEDED) or "chamber_min_body_m" not in geometry or len(a["t_s"]) < 2:
        return
    if "particles_record_index" not in a:  # a rigid run: nothing in the chamber feels it
        return
    chamber = Chamber(np.asarray(geometry["chamber_min_body_m"], float),
                      np.asarray(geometry["chamber_max_body_m"], float))
    points = chamber_grid(chamber, GRID_SPACING_M)
    _, field = from_records(a, points, w.idx_3d)
    total = field.total
    top = float(np.max(np.linalg.norm(total, axis=-1)))
    scale = ARROW_MAX_M / top if top > 0.0 else 0.0
    m, g = total.shape[:2]
    w.rec.log("world/body/gravity/field", rr.Arrows3D.from_fields(colors=[(90, 200, 250)], radii=[0.0008]),
              static=True, strict=True)
    columns = rr.Arrows3D.columns(origins=np.tile(points, (m, 1)).astype(np.float32),
                                  vectors=(total * scale).reshape(m * g, 3).astype(np.float32))
    w.rec.send_columns("world/body/gravity/field", indexes=[w.time_3d], columns=columns.partition(np.full(m, g)),
                       strict=True)
    w.paths.add("world/body/gravity/field")
    if "particles_vel_rel_body_m_s" in a:
        _log_grains(w, a)


def _log_grains(w: ColumnWriter, a: Mapping[str, np.ndarray]) -> None:
    t_s, field = from_records(a)
    felt = np.linalg.norm(field.total, axis=-1)
    top = float(np.nanmax(felt)) if np.any(np.isfinite(felt)) else 0.0
    m, p = felt.shape
    colors = speed_colors_rgb(felt, top if top > 0.0 else 1.0).reshape(m * p, 3)
    rows = np.asarray(a["particles_record_index"], dtype=np.int64)
    w.rec.log("world/body/gravity/grains", rr.Points3D.from_fields(
        radii=[0.0016], labels=[f"gravity felt, 0 to {top / G0_M_S2 * 1e3:.3g} milli-g"]), static=True, strict=True)
    columns = rr.Points3D.columns(positions=np.asarray(a["particles_body_m"], np.float32).reshape(m * p, 3),
                                  colors=colors)
    w.rec.send_columns("world/body/gravity/grains", indexes=[time_column(w.t_ns[rows])],
                       columns=columns.partition(np.full(m, p)), strict=True)
    w.paths.add("world/body/gravity/grains")
