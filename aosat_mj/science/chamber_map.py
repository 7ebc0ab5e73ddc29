"""The apparent gravity over the payload chamber: a grid of points fixed in the bus, over a run.

What a science team asks of the centrifuge: how strong the gravity is across the
chamber, how far it is from uniform, how far it leans from the floor's normal, and
where it is asteroid-like to within a tolerance. Each is computed here from a run's
records (``aosat_mj.science.gravity.from_records``), at every record and grid point.

The reference is the field at one point, the bed's centre by default; the target is
the gravity the experiment is designed to, the reference's own at each record unless
given (a page takes the steady spin's, so that a spin-up shows the region growing). A
point is asteroid-like to within ``tolerance`` where |g - g_target| <= tolerance
|g_target|, a bound on the magnitude and the direction at once (10 % allows 5.7 deg of
lean). The floor is the chamber wall the reference field
presses into, the one whose outward normal lies closest to it over the run.

Body axes B, SI units; the chamber is the model's inner box (``physics.bed.Chamber``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aosat_mj.physics.bed import Chamber
from aosat_mj.records import angle_deg
from aosat_mj.science.gravity import from_records

# The six walls' outward normals, body axes, and their names.
_WALL_NORMALS = np.array([[-1.0, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]])
WALL_NAMES = ("-x", "+x", "-y", "+y", "-z", "+z")
TOLERANCE = 0.1  # asteroid-like: within 10 % of the target field, unless a caller says otherwise


def grid_counts(chamber: Chamber, spacing_m: float) -> np.ndarray:
    """Cells along x, y and z of ``chamber_grid`` (3,), each at least one."""
    return np.maximum(1, np.round((chamber.max_body_m - chamber.min_body_m) / spacing_m).astype(int))


def chamber_grid(chamber: Chamber, spacing_m: float) -> np.ndarray:
    """Cell centres of a grid of about ``spacing_m`` over the chamber's inner box [m], (G, 3), body axes."""
    extent = chamber.max_body_m - chamber.min_body_m
    axes = [lo + (np.arange(n) + 0.5) * (e / n)
            for lo, e, n in zip(chamber.min_body_m, extent, grid_counts(chamber, spacing_m))]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@dataclass(frozen=True)
class GravityMap:
    """The apparent gravity at G chamber points over T records.

    ``t_s`` (T,); ``points_body_m`` (G, 3) [m]; ``field_m_s2`` (T, G, 3) [m/s^2];
    ``reference_m_s2`` (T, 3), the field at ``reference_body_m`` (3,); ``target_m_s2``
    (T, 3), the field the deviation is measured from; ``floor`` the wall the reference
    field presses into (``WALL_NAMES``) and ``floor_normal_body`` its outward normal.
    """

    t_s: np.ndarray
    points_body_m: np.ndarray
    field_m_s2: np.ndarray
    reference_body_m: np.ndarray
    reference_m_s2: np.ndarray
    target_m_s2: np.ndarray
    floor: str
    floor_normal_body: np.ndarray

    @property
    def magnitude_m_s2(self) -> np.ndarray:
        """|g| (T, G) [m/s^2]."""
        return np.linalg.norm(self.field_m_s2, axis=-1)

    @property
    def deviation(self) -> np.ndarray:
        """|g - g_target| / |g_target| (T, G): how far each point is from the target; NaN where it is 0."""
        ref = self.target_m_s2[:, None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.linalg.norm(self.field_m_s2 - ref, axis=-1) / np.linalg.norm(ref, axis=-1)

    @property
    def floor_angle_deg(self) -> np.ndarray:
        """Angle of g from the floor's outward normal (T, G) [deg]: 0 is straight down into it."""
        field = self.field_m_s2.reshape(-1, 3)
        normal = np.broadcast_to(self.floor_normal_body, field.shape)
        return angle_deg(field, normal).reshape(self.field_m_s2.shape[:-1])

    def asteroid_like(self, tolerance: float = TOLERANCE) -> np.ndarray:
        """Where |g - g_target| <= tolerance |g_target| (T, G), bool."""
        return self.deviation <= tolerance

    def usable_fraction(self, tolerance: float = TOLERANCE) -> np.ndarray:
        """The share of the chamber's volume that is asteroid-like at each record (T,)."""
        return np.mean(self.asteroid_like(tolerance), axis=1)


def gravity_map(records, chamber: Chamber, *, spacing_m: float = 0.01, reference_body_m=None,
                rows=None, target_m_s2=None) -> GravityMap:
    """The apparent gravity over ``chamber`` from a run's records (module docstring).

    ``reference_body_m`` (3,) [m]: where the reference field is taken; default the
    bed's centre of mass averaged over ``rows`` (``regolith_com_body_m``). ``rows``:
    the record indices to map at (None: every record). ``target_m_s2`` (3,) [m/s^2]: the
    design field (None: the reference's own at each record).
    """
    points = chamber_grid(chamber, spacing_m)
    if reference_body_m is None:
        bed = np.asarray(records["regolith_com_body_m"], dtype=float)
        reference_body_m = np.mean(bed if rows is None else bed[rows], axis=0)
    reference_body_m = np.asarray(reference_body_m, dtype=float)
    t, field = from_records(records, np.concatenate([points, reference_body_m[None, :]]), rows)
    total = field.total
    reference = total[:, -1, :]
    mean_ref = np.mean(reference, axis=0)
    wall = int(np.argmax(_WALL_NORMALS @ mean_ref))
    target = reference if target_m_s2 is None else np.broadcast_to(np.asarray(target_m_s2, float), reference.shape)
    return GravityMap(t, points, total[:, :-1, :], reference_body_m, reference, target, WALL_NAMES[wall],
                      _WALL_NORMALS[wall])
