"""The loose bed: its grains, their contacts and their packing in the payload chamber.

N free spheres, "super-particles", whose masses add up to the regolith mass
(docs/physics.md section 9), placed without overlap in the chamber's inner box.
All positions are in the bus body frame B [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aosat_mj.errors import ConfigError
from aosat_mj.keys import check_fields, check_section
from controllers import elementwise

# Particles are placed on a cubic lattice whose cell exceeds the largest
# diameter by this fraction, so that no two start in contact.
LATTICE_CLEARANCE = 0.02

# Contact bits (models/aosat1.xml): chamber walls have conaffinity 2,
# particles contype = conaffinity = 2, everything else 0.
PARTICLE_CONTACT_BITS = 2


def is_chamber_wall(contype: int, conaffinity: int) -> bool:
    """Whether a geom with these contact bits is a chamber wall: grains collide with it, it
    collides with nothing of its own."""
    return bool(conaffinity & PARTICLE_CONTACT_BITS) and not contype & PARTICLE_CONTACT_BITS


def check_regolith_mass(mass_kg: float) -> None:
    """Raise ConfigError naming ``regolith.mass_kg`` unless it is a mass the chamber can hold [kg]."""
    check_section("regolith", {"mass_kg": mass_kg})


@dataclass(frozen=True)
class Chamber:
    """The payload chamber's inner volume, an axis-aligned box in B [m]."""

    min_body_m: np.ndarray  # (3,)
    max_body_m: np.ndarray  # (3,)

    @property
    def centre_body_m(self) -> np.ndarray:
        return 0.5 * (self.min_body_m + self.max_body_m)

    def contains(self, points_body_m: np.ndarray, radii_m: np.ndarray | float = 0.0) -> np.ndarray:
        """Whether spheres of the given radii at (N, 3) points lie wholly inside."""
        r = np.asarray(radii_m)[..., None]
        p = np.asarray(points_body_m)
        return np.all((p - r >= self.min_body_m) & (p + r <= self.max_body_m), axis=-1)


@dataclass(frozen=True)
class LooseRegolith:
    """N loose spherical "super-particles" standing for the crushed meteorite (docs/physics.md section 9).

    Radii are ``r_i = r_mean * u_i`` with ``u_i`` uniform in
    ``[1 - radius_spread, 1 + radius_spread]`` (seeded). Each particle's mass is
    ``mass_kg * r_i^3 / sum(r^3)``, so the bed's mass is exactly ``mass_kg``.
    If ``radius_m`` is None the mean radius follows from ``grain_density_kg_m3``;
    if it is given, the density is whatever makes the mass come out.

    Contact softness is MuJoCo's ``solref = (timeconst, dampratio)``. Giving
    ``restitution`` instead sets the damping ratio of that mass-spring-damper
    contact: ``zeta = -ln e / sqrt(pi^2 + ln^2 e)``.

    Rolling and torsional resistance (``rolling_friction``, ``torsional_friction``,
    coefficients mu_r and mu_t of the grain's radius, as in Ai, Chen, Rotter and
    Ooi, "Assessment of rolling resistance models in discrete element
    simulations", Powder Technology 206, 2011): a contact resists rolling with a
    torque of up to mu_r r_i N and spinning about its normal with up to mu_t r_i N,
    which stands for the grains' angularity. Either above zero makes the grain
    contacts six-dimensional (``condim`` 6); both zero is the sphere that rolls
    freely (``condim`` 3). MuJoCo's elliptic cone bounds the five friction
    components together, |(F_t / mu, M_r / (mu_r r), M_n / (mu_t r))| <= N, so
    a lone grain on a slope theta holds while tan theta <= (mu^-2 + mu_r^-2)^-1/2
    (docs/regolith.md).

    ``wall_friction`` is the chamber walls' sliding coefficient. MuJoCo gives a
    contact the larger of its two surfaces' coefficients, so a grain on a wall
    slides at max(friction, wall_friction): 0 lets the grain's own coefficients
    govern the walls too. Torsion and rolling on a wall are the grain's.
    """

    count: int = 200
    radius_m: float | None = None  # [m] mean radius; None: from the grain density
    radius_spread: float = 0.2  # [-] relative half-width of the radius distribution
    grain_density_kg_m3: float = 3300.0  # [kg/m^3] ordinary chondrite grains, 3000-3500
    friction: float = 0.5  # [-] sliding friction coefficient, dry basalt-like grains
    # [s] contact time constant, >= 2 physics steps (MuJoCo would clamp it silently):
    # twice the 0.01 s loose-bed step (``contacts.timestep_s``)
    solref_timeconst_s: float = 0.02
    solref_dampratio: float = 1.0  # [-] critical damping: inelastic, a settling bed
    restitution: float | None = None  # [-] in (0, 1); overrides solref_dampratio
    # [-] mu_r: rolling torque up to mu_r r N. Calibrated: with it the bed's angle of repose in
    # the spinning chamber is 39-40 deg over four seeds (docs/grains.md), angular grains' 40
    # (Kleinhans et al. 2011).
    rolling_friction: float = 0.2
    torsional_friction: float = 0.2  # [-] mu_t: torque about the contact normal up to mu_t r N
    wall_friction: float = 0.0  # [-] the walls' sliding coefficient (a contact takes the larger)
    fill: str = "top"  # "top": layers from the chamber's +z end (where the block was); "random"
    seed: int = 0
    mass_kg: float = 0.25  # [kg] Table 2

    def __post_init__(self) -> None:
        check_fields("regolith", self)  # the seed is not a key: the scenario's

    @property
    def condim(self) -> int:
        """MuJoCo's contact dimension for the grains: 6 with rolling or torsional resistance, else 3."""
        return 6 if self.rolling_friction > 0 or self.torsional_friction > 0 else 3

    def grain_friction(self, radius_m: float) -> list[float]:
        """MuJoCo's friction of a grain of ``radius_m`` [m]: sliding [-], torsional and rolling [m]."""
        if self.condim == 3:  # MuJoCo's defaults, which condim 3 does not use
            return [self.friction, 0.005, 0.0001]
        return [self.friction, self.torsional_friction * radius_m, self.rolling_friction * radius_m]

    @property
    def dampratio(self) -> float:
        """Damping ratio of the contact, from ``restitution`` when given."""
        if self.restitution is None:
            return self.solref_dampratio
        log_e = math.log(self.restitution)
        return -log_e / math.sqrt(math.pi**2 + log_e**2)


def lattice_cells(extent_m: np.ndarray, r_max_m: float) -> float:
    """Cells of the packing lattice for a largest radius ``r_max_m`` (a float: it may exceed int64)."""
    cell = 2 * r_max_m * (1 + LATTICE_CLEARANCE)
    counts = [float(e) / cell if cell > 0 else math.inf for e in extent_m]
    # Python floats: a product beyond 1e308 is inf, quietly (numpy would warn).
    return math.prod(math.floor(n) if n < 1e300 else n for n in counts)


def particle_radii_m(bed: LooseRegolith) -> np.ndarray:
    """Radii of the bed's particles [m], shape (count,), seeded by ``bed.seed``."""
    rng = np.random.default_rng([bed.seed, 0])
    u = rng.uniform(1 - bed.radius_spread, 1 + bed.radius_spread, bed.count)
    if bed.radius_m is not None:
        return bed.radius_m * u
    # sum(4/3 pi rho (r u_i)^3) = mass
    r_mean = (bed.mass_kg / (4 / 3 * math.pi * bed.grain_density_kg_m3 * np.sum(elementwise.cube(u)))) ** (1 / 3)
    return r_mean * u


def particle_masses_kg(radii_m: np.ndarray, mass_kg: float) -> np.ndarray:
    """Masses proportional to r^3 that add up to ``mass_kg`` [kg]."""
    volume = elementwise.cube(radii_m)
    return mass_kg * volume / volume.sum()


def pack_particles_body_m(radii_m: np.ndarray, chamber: Chamber, fill: str = "top",
                          seed: int = 0) -> np.ndarray:
    """Non-overlapping centres for spheres of ``radii_m`` inside ``chamber`` [m, B], shape (N, 3).

    Centres sit on a cubic lattice of cell ``2 r_max (1 + 2 %)``, each jittered
    within its cell's slack. ``fill="top"`` takes whole layers from the +z end
    down (the stowed block's place) and a random subset of the last layer;
    ``"random"`` takes random cells anywhere. Raises ConfigError if the lattice
    holds fewer than N cells.
    """
    n = len(radii_m)
    r_max = float(np.max(radii_m))
    cell = 2 * r_max * (1 + LATTICE_CLEARANCE)
    extent = chamber.max_body_m - chamber.min_body_m
    if cell > float(np.min(extent)):
        raise ConfigError(
            f"regolith.radius_m: a particle radius of up to {r_max * 1e3:.3g} mm is not allowed: the "
            f"chamber's inner size is {np.round(extent * 1e3, 1).tolist()} mm, so a particle must be "
            f"under {float(np.min(extent)) / 2 / (1 + LATTICE_CLEARANCE) * 1e3:.3g} mm in radius")
    counts = np.floor(extent / cell).astype(int)
    capacity = int(np.prod(counts))
    if n > capacity:
        raise ConfigError(
            f"regolith.count = {n} is not allowed with radius up to {r_max * 1e3:.3g} mm: "
            f"the chamber holds at most {capacity} such particles; use fewer or smaller ones")

    rng = np.random.default_rng([seed, 1])
    # Lattice centred in the chamber; index k = (ix, iy, iz).
    origin = chamber.centre_body_m - 0.5 * cell * (counts - 1)
    ix, iy, iz = np.meshgrid(*(np.arange(c) for c in counts), indexing="ij")
    cells = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1)
    if fill == "top":
        per_layer = counts[0] * counts[1]
        layers_full, rest = divmod(n, per_layer)
        top = cells[:, 2] >= counts[2] - layers_full
        last = np.flatnonzero(cells[:, 2] == counts[2] - layers_full - 1)
        chosen = np.concatenate([np.flatnonzero(top), rng.choice(last, rest, replace=False)])
    else:
        chosen = rng.choice(len(cells), n, replace=False)
    centres = origin + cell * cells[np.sort(chosen)]

    # Jitter each centre within its cell, keeping half the clearance, so that
    # neighbours stay apart and every sphere stays inside the chamber.
    margin = 0.25 * (cell - 2 * r_max)
    slack = 0.5 * cell - radii_m - margin
    return centres + rng.uniform(-1, 1, (n, 3)) * slack[:, None]
