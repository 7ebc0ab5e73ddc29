"""The AOSAT-1 MuJoCo model: variants built through ``mujoco.MjSpec``, and mass properties.

The MJCF in ``models/aosat1.xml`` holds the rigid bus with its regolith stowed.
What varies per run is added here by editing the spec before compiling:

- ``StowedRegolith``: the 9 x 9 x 2 cm block at z = +14 cm, optionally of another mass;
- ``LumpedRegolith``: the regolith as a point mass anywhere in the chamber (the
  paper's inertia-uncertainty method);
- ``LooseRegolith``: N free spheres in the chamber whose masses add up to the
  regolith mass.

All positions here are in the bus body frame B (the paper's geometric frame G,
origin at the bus centre, see ``models/README.md``), with the bus at the world
origin and unrotated, which is how every variant is compiled.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

import mujoco
import numpy as np

from aosat_mj.errors import ConfigError
from aosat_mj import limits
from aosat_mj.resources import default_model_path
from aosat_mj.physics.bed import (
    LATTICE_CLEARANCE, Chamber, LooseRegolith, check_regolith_mass, lattice_cells, pack_particles_body_m,
    particle_masses_kg, particle_radii_m,
)
from aosat_mj.physics.bed_spec import add_particles, set_wall_friction
from controllers.checks import changed_first
from controllers.smallmat import mat_mat3, mat_vec3, sym_eig3, weighted_sum
from controllers import elementwise


# --------------------------------------------------------------------------
# Regolith variants
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class StowedRegolith:
    """The regolith held as one rigid block at the chamber's +z end (Table 2: z = +14 cm)."""

    mass_kg: float = 0.25  # [kg] Table 2


@dataclass(frozen=True)
class LumpedRegolith:
    """The regolith as a point mass rigidly at ``position_body_m`` (the paper's Eqs. 4-7 method)."""

    position_body_m: tuple[float, float, float]  # [m] in B
    mass_kg: float = 0.25  # [kg] Table 2


def starting_payload(regolith, seed: int):
    """The regolith variant a ``[regolith]`` section starts with: stowed, lumped or a loose bed
    (its layout drawn from ``seed``)."""
    if regolith.state == "loose":
        return regolith.bed(seed)
    if regolith.state == "lumped":
        return LumpedRegolith(tuple(regolith.position_body_m), regolith.mass_kg)
    return StowedRegolith(regolith.mass_kg)


Regolith = Union[StowedRegolith, LumpedRegolith, LooseRegolith]

# --------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class AosatModel:
    """A compiled AOSAT-1 variant and the ids the simulator needs, looked up once."""

    model: mujoco.MjModel
    regolith: Regolith
    chamber: Chamber
    bus_body_id: int
    rotor_body_id: int
    rotor_dof_id: int
    wheel_actuator_id: int
    wheel_max_speed_rpm: float  # [rpm]
    particle_body_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (N,)
    particle_radii_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,)
    regolith_body_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    model_path: Path | None = None  # the MJCF it was built from (None: the shipped one)
    bus_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # outer box of the bus, body axes
    wheel_radius_m: float = 0.0  # rotor rim radius

    @property
    def wheel_inertia_kgm2(self) -> float:
        """Rotor axial inertia about its hinge [kg m^2]."""
        return float(self.model.body_inertia[self.rotor_body_id][0])

    @property
    def wheel_max_torque_nm(self) -> float:
        """Motor torque limit [N m]."""
        return float(self.model.actuator_ctrlrange[self.wheel_actuator_id][1])

    @property
    def n_particles(self) -> int:
        return len(self.particle_body_ids)


def load_spec(model_path: str | Path | None = None) -> mujoco.MjSpec:
    """Parse the MJCF into an editable ``mujoco.MjSpec``.

    Raises ConfigError (not a MuJoCo traceback) for a missing or malformed file.
    """
    path = Path(model_path) if model_path is not None else default_model_path()
    if not path.is_file():
        raise ConfigError(f"model = {str(path)!r} is not allowed: expected an existing MJCF file")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        for name in ("bus", "payload_chamber", "regolith_stowed", "rw_rotor"):
            if spec.body(name) is None:
                raise ValueError(f"it has no body named {name!r}")
    except ValueError as exc:  # MuJoCo raises ValueError for parse errors
        message = " ".join(str(exc).split())
        raise ConfigError(f"model = {str(path)!r} is not a valid AOSAT-1 MJCF file: {message}") from None
    return spec


def chamber_from_spec(spec: mujoco.MjSpec) -> Chamber:
    """The chamber's inner box, from the model's ``chamber_inner_{min,max}_m`` numerics."""
    return Chamber(np.array(spec.numeric("chamber_inner_min_m").data, float),
                   np.array(spec.numeric("chamber_inner_max_m").data, float))


@functools.lru_cache(maxsize=8)
def _chamber_of(model_path: str | None) -> Chamber:
    return chamber_from_spec(load_spec(model_path))


def _bed_refused(bed: LooseRegolith, names) -> str:
    """The start of a refusal by a rule over several of the bed's keys: "regolith.A = a is not
    allowed with regolith.B = b and ...", led by the key changed from its default (None left out)."""
    lead, *others = changed_first(bed, names)
    given = [f"regolith.{name} = {getattr(bed, name)!r}" for name in others if getattr(bed, name) is not None]
    return f"regolith.{lead} = {getattr(bed, lead)!r} is not allowed with " + " and ".join(given)


def _check_lightest_grain(bed: LooseRegolith, radii_m: np.ndarray) -> None:
    """MuJoCo refuses a moving body whose mass or moment of inertia is below mjMINVAL: the
    lightest grain (a sphere, 2/5 m r^2) keeps ten times that, or the bed's keys are refused."""
    masses = particle_masses_kg(radii_m, bed.mass_kg)
    i = int(np.argmin(masses * radii_m * radii_m))
    inertia = 0.4 * float(masses[i]) * float(radii_m[i]) ** 2
    if inertia < limits.MIN_GRAIN_INERTIA_KGM2 or float(masses[i]) < limits.MIN_GRAIN_INERTIA_KGM2:
        raise ConfigError(
            _bed_refused(bed, ("radius_spread", "mass_kg", "count", "radius_m", "grain_density_kg_m3"))
            + f": the lightest grain would be {float(masses[i]):.3g} kg, {float(radii_m[i]) * 1e3:.3g} mm in radius, "
            f"a moment of inertia of {inertia:.3g} kg m^2; expected at least "
            f"{limits.MIN_GRAIN_INERTIA_KGM2:g} (MuJoCo takes no body below 1e-15)")


def check_bed_fits(bed: LooseRegolith, model_path: str | Path | None = None) -> None:
    """Raise ConfigError (naming regolith.*) unless the bed packs into the chamber.

    Checked at configuration time with the bed's own seed. The lattice's capacity
    depends on the largest radius only, which other seeds change by a few per
    cent at most; ``build_model`` checks the bed it actually builds. A radius
    derived from the grain density names ``regolith.mass_kg``, the value that
    set it, and the mass that would fit.
    """
    chamber = _chamber_of(None if model_path is None else str(model_path))
    radii = particle_radii_m(bed)
    r_max = float(np.max(radii))
    extent = chamber.max_body_m - chamber.min_body_m
    r_fit = float(np.min(extent)) / 2 / (1 + LATTICE_CLEARANCE)  # largest radius that fits
    cells = lattice_cells(extent, r_max)
    # The smallest largest radius whose lattice stays within MAX_LATTICE_CELLS (cells ~ V / cell^3).
    r_small = (float(np.prod(extent)) / limits.MAX_LATTICE_CELLS) ** (1 / 3) / 2 / (1 + LATTICE_CLEARANCE)
    too_big = r_max >= r_fit or lattice_cells(extent, r_max) < bed.count
    too_small = cells > limits.MAX_LATTICE_CELLS
    if (too_big or too_small) and bed.radius_m is None:
        # r is proportional to the cube root of the mass: the mass that would give the limit radius.
        if too_big:  # the largest radius whose lattice holds the count, by bisection
            lo, hi = 0.0, r_max
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if mid < r_fit and lattice_cells(extent, mid) >= bed.count else (lo, mid)
            r_limit = lo
        else:
            r_limit = r_small * 1.01
        # r_max is proportional to m^(1/3): scale from the same bed at 1 kg (r_max may underflow to 0).
        r_max_1kg = float(np.max(particle_radii_m(dataclasses.replace(bed, mass_kg=1.0))))
        limit = (r_limit / r_max_1kg) ** 3
        raise ConfigError(
            _bed_refused(bed, ("mass_kg", "count", "grain_density_kg_m3"))
            + f": its particles would be up to {r_max * 1e3:.3g} mm in radius; expected, at this count and "
            f"density, a regolith.mass_kg {'<' if too_big else '>'} {limit:.3g} kg (particles "
            f"{'under' if too_big else 'over'} {r_limit * 1e3:.3g} mm)")
    if too_small:
        spread = 1 + bed.radius_spread
        raise ConfigError(
            f"regolith.radius_m = {bed.radius_m!r} is not allowed: expected a mean radius > "
            f"{r_small / spread * 1e3:.3g} mm (with regolith.radius_spread = {bed.radius_spread:g}): smaller "
            f"particles make a packing lattice of {cells:.3g} cells, over {limits.MAX_LATTICE_CELLS:g}")
    _check_lightest_grain(bed, radii)
    pack_particles_body_m(radii, chamber, bed.fill, bed.seed)


def build_model(regolith: Regolith = StowedRegolith(), model_path: str | Path | None = None,
                fuse: bool = False) -> AosatModel:
    """Compile the AOSAT-1 variant holding ``regolith``.

    Parameters
    ----------
    regolith
        Stowed block, lumped point mass or loose particles.
    model_path
        MJCF file; the shipped ``models/aosat1.xml`` by default.
    fuse
        Fuse every body welded to the bus into it, but the magnetorquer poles:
        the same mass properties in 5 bodies instead of 11, which makes an RK4
        step about 40 % cheaper. The simulator flies this; ``info`` and the ledger
        use the unfused model, whose bodies are the components.
    """
    spec = load_spec(model_path)
    chamber = chamber_from_spec(spec)
    check_regolith_mass(regolith.mass_kg)
    radii = np.zeros(0)

    if isinstance(regolith, StowedRegolith):
        spec.geom("regolith_block").mass = regolith.mass_kg
    elif isinstance(regolith, LumpedRegolith):
        p = np.asarray(regolith.position_body_m, float)
        if p.shape != (3,) or not chamber.contains(p):
            raise ConfigError(f"regolith.position_body_m = {p.tolist()} is not allowed: expected a "
                              f"point inside the chamber {chamber.min_body_m.tolist()} .. "
                              f"{chamber.max_body_m.tolist()} m")
        block = spec.body("regolith_stowed")
        block.pos = p
        geom = spec.geom("regolith_block")
        # A 1 mm sphere: a point mass to 1e-7 of the bus inertia, still drawable.
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [1e-3, 0, 0]
        geom.mass = regolith.mass_kg
    elif isinstance(regolith, LooseRegolith):
        spec.delete(spec.body("regolith_stowed"))
        radii = particle_radii_m(regolith)
        centres = pack_particles_body_m(radii, chamber, regolith.fill, regolith.seed)
        add_particles(spec, regolith, radii, centres)
        set_wall_friction(spec, regolith)
    else:
        raise TypeError(f"unknown regolith variant {regolith!r}")

    if fuse:
        from aosat_mj.physics.coils import POLE_BODIES

        spec.compiler.fusestatic = True
        for name in POLE_BODIES:
            spec.body(name).fuse = 0
    model = spec.compile()
    bus = model.body("bus").id
    rotor = model.body("rw_rotor").id
    particle_ids = np.array([model.body(f"particle_{i:04d}").id for i in range(len(radii))], int)
    if len(radii) or fuse:  # a fused stowed block is part of the bus body
        regolith_ids = particle_ids
    else:
        regolith_ids = np.array([model.body("regolith_stowed").id])
    return AosatModel(
        model=model,
        regolith=regolith,
        chamber=chamber,
        bus_body_id=bus,
        rotor_body_id=rotor,
        rotor_dof_id=int(model.jnt_dofadr[model.joint("rw_hinge").id]),
        wheel_actuator_id=model.actuator("rw_motor").id,
        wheel_max_speed_rpm=float(spec.numeric("rw_max_speed_rpm").data[0]),
        particle_body_ids=particle_ids,
        particle_radii_m=radii,
        regolith_body_ids=regolith_ids,
        model_path=None if model_path is None else Path(model_path),
        bus_size_m=_bus_size_m(model, bus, {rotor, *regolith_ids.tolist()}),
        wheel_radius_m=float(model.geom("rw_rim").size[0]),  # a cylinder: size[0] is its radius
    )


def _bus_size_m(model: mujoco.MjModel, bus_body_id: int, exclude: set[int]) -> tuple[float, float, float]:
    """Outer size of the bus (x, y, z) [m]: the box around every geom of the bus's tree
    but the rotor's and the regolith's, in the reference pose (body axes = world axes)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    root = model.body_rootid[bus_body_id]
    geoms = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == root
             and model.geom_bodyid[g] not in exclude]
    centre = data.geom_xpos[geoms] - data.xpos[bus_body_id]
    rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
    half = np.einsum("kij,kj->ki", np.abs(rot), model.geom_aabb[geoms, 3:])
    size = (centre + half).max(axis=0) - (centre - half).min(axis=0)
    # The MJCF gives sizes to 0.1 mm: rounding to 1 um removes the sums' last bits.
    return tuple(float(x) for x in np.round(size, 6))


# --------------------------------------------------------------------------
# Mass properties
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class MassProperties:
    """Whole-system mass properties in bus body axes B.

    ``principal_axes_body`` holds the principal axes as columns, ordered like
    ``principal_moments_kgm2`` (ascending), each signed to point along the
    positive body axis it is nearest to.
    """

    mass_kg: float  # [kg]
    com_body_m: np.ndarray  # (3,) [m] in B, from the bus origin
    inertia_body_kgm2: np.ndarray  # (3, 3) [kg m^2] about the centre of mass, B axes
    principal_moments_kgm2: np.ndarray  # (3,) [kg m^2] ascending
    principal_axes_body: np.ndarray  # (3, 3) columns in B

    def principal_axis_tilt_rad(self) -> np.ndarray:
        """Angle of each body axis x, y, z from its nearest principal axis [rad], shape (3,)."""
        axes = self.principal_axes_body  # axes[i, j] = e_i . p_j
        nearest = np.argmax(np.abs(axes), axis=1)
        p = axes[:, nearest].T  # row i: the principal axis nearest body axis i
        cos = np.abs(np.diag(p))
        # atan2(|e_i x p|, |e_i . p|): accurate for small tilts, unlike arccos.
        sin = np.sqrt(np.sum((p * (1 - np.eye(3))) ** 2, axis=1))
        return elementwise.arctan2(sin, cos)

    def to_json(self) -> dict:
        return {
            "mass_kg": self.mass_kg,
            "com_body_m": self.com_body_m.tolist(),
            "inertia_body_kgm2": self.inertia_body_kgm2.tolist(),
            "principal_moments_kgm2": self.principal_moments_kgm2.tolist(),
        }


def parallel_axis_kgm2(mass_kg: np.ndarray, rho_m: np.ndarray) -> np.ndarray:
    """Inertia of point masses about the origin of ``rho_m`` [kg m^2], (3, 3).

    sum_k m_k (|rho_k|^2 I - rho_k rho_k^T): the parallel-axis term that adds
    to the bodies' own inertias. ``mass_kg`` (K,), ``rho_m`` (K, 3).
    """
    return (weighted_sum(mass_kg, np.sum(rho_m * rho_m, axis=1)) * np.eye(3)
            - np.einsum("k,ki,kj->ij", mass_kg, rho_m, rho_m))


def system_inertia_world(model: mujoco.MjModel, data: mujoco.MjData,
                         body_ids: np.ndarray | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass (3,) [m] and inertia about it (3, 3) [kg m^2], world axes.

    Sums MuJoCo's own per-body quantities (``body_mass``, ``xipos``, ``ximat``,
    ``body_inertia``) with the parallel-axis theorem; ``data`` must have had
    ``mj_kinematics`` (or ``mj_forward``) run. ``body_ids`` defaults to every
    body but the world.
    """
    ids = np.arange(1, model.nbody) if body_ids is None else np.asarray(body_ids)
    m = model.body_mass[ids]
    x = data.xipos[ids]
    mass = float(m.sum())
    com = weighted_sum(m, x) / mass
    rot = data.ximat[ids].reshape(-1, 3, 3)
    inertia_own = np.einsum("kij,kj,klj->il", rot, model.body_inertia[ids], rot)
    return mass, com, inertia_own + parallel_axis_kgm2(m, x - com)


def mass_properties(aosat: AosatModel, data: mujoco.MjData | None = None) -> MassProperties:
    """System mass properties in bus axes B, as MuJoCo computes them.

    With ``data`` None the model's reference pose is used (bus at the origin,
    unrotated; particles where they were placed). Otherwise ``data``'s current
    kinematics are used and rotated into B, so this also serves the regolith
    ledger during a run.
    """
    model = aosat.model
    if data is None:
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
    mass, com_w, inertia_w = system_inertia_world(model, data)
    rot_body_to_world = data.xmat[aosat.bus_body_id].reshape(3, 3)
    com_body = mat_vec3(rot_body_to_world.T, com_w - data.xpos[aosat.bus_body_id])
    inertia_body = mat_mat3(mat_mat3(rot_body_to_world.T, inertia_w), rot_body_to_world)
    inertia_body = 0.5 * (inertia_body + inertia_body.T)
    moments, axes = sym_eig3(inertia_body)
    # Sign each axis toward the positive body axis it is nearest to.
    nearest = np.argmax(np.abs(axes), axis=0)
    axes = axes * np.sign(axes[nearest, np.arange(3)])
    return MassProperties(mass, com_body, inertia_body, moments, axes)


@dataclass(frozen=True)
class EnvelopePoint:
    """Mass properties with the regolith lumped at one point of the chamber."""

    regolith_at_body_m: np.ndarray  # (3,) [m] in B
    properties: MassProperties

    def to_json(self) -> dict:
        return {
            "regolith_at_body_m": self.regolith_at_body_m.tolist(),
            "com_body_m": self.properties.com_body_m.tolist(),
            "inertia_body_kgm2": self.properties.inertia_body_kgm2.tolist(),
            "principal_moments_kgm2": self.properties.principal_moments_kgm2.tolist(),
            "principal_axis_tilt_deg": np.rad2deg(self.properties.principal_axis_tilt_rad()).tolist(),
        }


def envelope_points_body_m(chamber: Chamber) -> np.ndarray:
    """The chamber's 8 corners, 12 edge midpoints and 6 face centres [m, B], shape (26, 3).

    These are the paper's "x, y, z along the edges of the payload chamber":
    every point of {min, mid, max}^3 but the centre.
    """
    levels = np.stack([chamber.min_body_m, chamber.centre_body_m, chamber.max_body_m])  # (3, 3)
    idx = np.array([(i, j, k) for i in range(3) for j in range(3) for k in range(3)
                    if (i, j, k) != (1, 1, 1)])
    return levels[idx, np.arange(3)]


def inertia_envelope(mass_kg: float = 0.25, model_path: str | Path | None = None) -> list[EnvelopePoint]:
    """Mass properties with the regolith lumped at each envelope point (paper, Inertia Uncertainty)."""
    chamber = chamber_from_spec(load_spec(model_path))
    points = envelope_points_body_m(chamber)
    return [EnvelopePoint(p, mass_properties(build_model(LumpedRegolith(tuple(p), mass_kg), model_path)))
            for p in points]


def rerun_geometry(aosat: AosatModel) -> dict:
    """The static body-axes geometry a Rerun recording draws, read from the compiled model [m]."""
    return {
        "bus_size_m": list(aosat.bus_size_m),
        "chamber_min_body_m": aosat.chamber.min_body_m.tolist(),
        "chamber_max_body_m": aosat.chamber.max_body_m.tolist(),
        "wheel_pos_body_m": aosat.model.body_pos[aosat.rotor_body_id].tolist(),
        "wheel_radius_m": aosat.wheel_radius_m,
        "wheel_axis_body": aosat.model.jnt_axis[aosat.model.joint("rw_hinge").id].tolist(),
    }
