"""External disturbance forces and torques: gravity gradient, drag, solar pressure, residual dipole.

All of them are small and external; the simulator applies them to MuJoCo
bodies. Each acts about the *current* system centre of mass, which moves
when the regolith moves (docs/physics.md section 5), so the centre of mass is an
argument, never a constant.

Frames: ``world`` has ECI axes with its origin at the system centre of mass
at t0 (docs/physics.md section 2); ``eci`` is ECI; ``body`` is the bus frame B.
MuJoCo's ``xfrc_applied`` takes a force and a torque in world axes at each
body's centre of mass: a loose bed's grains each take their tidal force there
(``tidal_forces_n``).

Sources: the paper's Eqs. 8-12 (Nallapu, Shah, Asphaug and Thangavelautham,
"Attitude Control of the Asteroid Origins Satellite 1 (AOSAT 1)") with the
corrections of docs/physics.md sections 5 and 8; Wertz (ed.), *Spacecraft
Attitude Determination and Control* (1978), section 17.2, for the
flat-plate solar pressure and drag models.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from aosat_mj.errors import ConfigError
from aosat_mj.constants import MU_EARTH_M3_S2, SOLAR_IRRADIANCE_W_M2, SPEED_OF_LIGHT_M_S
from aosat_mj.rotations import cross3
from controllers.base import ZERO3
from controllers.smallmat import dot3, mat_vec3, mat_vec_rows

# [N/m^2] solar radiation pressure at 1 AU on an absorbing surface, 4.54e-6.
# It varies by +-3.3 % over the year with (1 AU / d)^2; pass
# pressure_n_m2 = SOLAR_PRESSURE_N_M2 * (AU / d)^2 where that matters.
SOLAR_PRESSURE_N_M2 = SOLAR_IRRADIANCE_W_M2 / SPEED_OF_LIGHT_M_S

DRAG_COEFFICIENT = 2.2  # [-] flat-plate free-molecular value, docs/physics.md section 5

# Optical coefficients of the bus faces (assumption): the 3U faces are taken
# as covered by triple-junction GaAs cells under a cover glass, whose solar
# absorptance is about 0.9 (manufacturers' data for such cells give 0.88-0.92),
# so about 0.1 of the light is reflected. The glass reflects mostly
# specularly; the split 0.08 specular / 0.02 diffuse is an assumption. The
# SRP torque of the bus is ~1e-9 N m (area 0.034 m^2 x 4.5e-6 N/m^2 x an arm of
# ~1 cm), far below drag and gravity gradient, so these hardly matter.
SRP_SPECULAR_DEFAULT = 0.08  # [-] c_s, fraction of incident light reflected specularly
SRP_DIFFUSE_DEFAULT = 0.02  # [-] c_d, fraction reflected diffusely (Lambertian)


def _floats3(v):
    """A 3-vector as a sequence of three Python floats (fast for ndarrays)."""
    return v.tolist() if type(v) is np.ndarray else v


def _per_face(value, n_faces: int):
    """A coefficient for every face, from one value or one per face; None if malformed."""
    if isinstance(value, float):  # the common case, without NumPy's overhead
        return (value,) * n_faces
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        return (float(arr),) * n_faces
    if arr.shape == (n_faces,):
        return tuple(arr.tolist())
    return None


# ---------------------------------------------------------------- gravity gradient


def tidal_forces_n(r_cm_eci_m: np.ndarray, mass_rho_m: np.ndarray) -> np.ndarray:
    """Tidal force on masses m_k at offsets rho_k from the system centre of mass [N], (N, 3).

    F_k = -(mu / |R|^3) (m_k rho_k - 3 (R_hat . m_k rho_k) R_hat), the first-order
    expansion of the Earth's pull on mass k less its pull on the whole system's centre
    of mass (the free-falling frame in which MuJoCo integrates), given ``mass_rho_m`` =
    m_k rho_k (N, 3) [kg m] in the axes of ``r_cm_eci_m`` (3,) [m], the orbit position
    of the centre of mass. Errors are of order |rho| / |R| ~ 3e-8 relative.
    """
    radius2 = dot3(r_cm_eci_m, r_cm_eci_m)
    k = MU_EARTH_M3_S2 / (radius2 * math.sqrt(radius2))  # [1/s^2] n^2 on a circular orbit
    along = mat_vec_rows(mass_rho_m, r_cm_eci_m / radius2)  # (N,) (R . m rho) / |R|^2
    return -k * (mass_rho_m - 3.0 * along[:, None] * r_cm_eci_m)


def gravity_gradient_torque_rigid_nm(r_eci_m, inertia_eci_kgm2) -> np.ndarray:
    """Gravity-gradient torque on a rigid body, 3 mu / |r|^5 (r x J r).

    The paper's Eq. 12 (Wertz 1978, section 17.2, in vector form): the
    torque about the centre of mass to first order in size / |r|. Used as the
    reference that the per-body model must sum to.

    Parameters
    ----------
    r_eci_m : array_like of shape (3,)
        Position of the centre of mass, ECI [m].
    inertia_eci_kgm2 : array_like of shape (3, 3)
        Inertia about the centre of mass, ECI axes [kg m^2].

    Returns
    -------
    ndarray of shape (3,)
        Torque, ECI axes [N m].
    """
    r = np.asarray(r_eci_m, dtype=float)
    j_r = mat_vec3(np.asarray(inertia_eci_kgm2, dtype=float), r)
    radius2 = dot3(r, r)
    return 3.0 * MU_EARTH_M3_S2 / (radius2 * radius2 * math.sqrt(radius2)) * cross3(r, j_r)


# ---------------------------------------------------------------- surface facets


@dataclass(frozen=True, eq=False)
class Facets:
    """Flat faces of the spacecraft's outer surface, for drag and solar pressure.

    The arrays are copied and made read-only. What the drag and pressure
    models need on every call is computed once here: c_i x n_i, and the
    faces as tuples of Python floats, since with F = 6 a plain loop over
    floats is several times faster than NumPy's per-call overhead.
    eq=False: comparing arrays field by field has no single truth value.

    Attributes
    ----------
    normals_body : ndarray of shape (F, 3)
        Outward unit normals, body axes.
    areas_m2 : ndarray of shape (F,)
        Face areas [m^2], > 0.
    centroids_body_m : ndarray of shape (F, 3)
        Face centroids from the bus origin (geometric centre), body axes [m].
    centroid_cross_normal_body_m : ndarray of shape (F, 3)
        c_i x n_i [m], derived: the moment arm of a force along n_i.
    """

    normals_body: np.ndarray
    areas_m2: np.ndarray
    centroids_body_m: np.ndarray

    def __post_init__(self):
        normals = np.array(self.normals_body, dtype=float)
        areas = np.array(self.areas_m2, dtype=float)
        centroids = np.array(self.centroids_body_m, dtype=float)
        n_faces = areas.shape[0] if areas.ndim == 1 else -1
        if normals.shape != (n_faces, 3) or centroids.shape != (n_faces, 3) or n_faces < 1:
            raise ConfigError(
                f"facets = normals {normals.shape}, areas {areas.shape}, centroids "
                f"{centroids.shape} is not allowed: expected shapes (F, 3), (F,), (F, 3), F >= 1")
        if not np.all(np.isfinite(areas) & (areas > 0.0)):
            raise ConfigError(f"facets.areas_m2 = {areas.tolist()!r} is not allowed: "
                              "expected areas > 0 m^2")
        # 1e-9: the normals are built from exact axes or normalised vectors.
        if not np.all(np.abs(np.linalg.norm(normals, axis=1) - 1.0) < 1e-9):
            raise ConfigError(f"facets.normals_body = {normals.tolist()!r} is not allowed: "
                              "expected unit vectors")
        if not np.all(np.isfinite(centroids)):
            raise ConfigError(f"facets.centroids_body_m = {centroids.tolist()!r} is not "
                              "allowed: expected finite positions in m")
        moment = np.cross(centroids, normals)
        for name, value in (("normals_body", normals), ("areas_m2", areas),
                            ("centroids_body_m", centroids),
                            ("centroid_cross_normal_body_m", moment)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        # One row per face: nx, ny, nz, A, cx, cy, cz, (c x n)x, (c x n)y, (c x n)z.
        rows = np.column_stack([normals, areas, centroids, moment]).tolist()
        object.__setattr__(self, "_rows", tuple(tuple(row) for row in rows))

    @property
    def count(self) -> int:
        """Number of faces F."""
        return self.areas_m2.shape[0]


def box_facets(size_m) -> Facets:
    """The six faces of a box centred at the body origin, edges along the body axes.

    Parameters
    ----------
    size_m : sequence of 3 floats
        Edge lengths along body x, y, z [m]; the 3U bus is 10 x 10 x 34 cm with
        z the long axis (``AosatModel.bus_size_m`` reads it from the MJCF).

    Returns
    -------
    Facets
        Faces in the order +x, -x, +y, -y, +z, -z; each face's centroid is at
        half the edge length along its normal, and A_i c_i = (V / 2) n_i.
    """
    lx, ly, lz = (float(v) for v in size_m)
    if not all(v > 0.0 and math.isfinite(v) for v in (lx, ly, lz)):
        raise ConfigError(f"size_m = {tuple(size_m)!r} is not allowed: expected three "
                          "edge lengths > 0 m")
    eye = np.eye(3)
    normals = np.array([eye[0], -eye[0], eye[1], -eye[1], eye[2], -eye[2]])
    face_areas = (ly * lz, lx * lz, lx * ly)
    half = (0.5 * lx, 0.5 * ly, 0.5 * lz)
    areas = np.repeat(face_areas, 2)
    centroids = normals * np.repeat(half, 2)[:, None]
    return Facets(normals, areas, centroids)


# ---------------------------------------------------------------- drag


def drag_force_torque_body(v_rel_body_m_s, density_kg_m3, facets: Facets, com_body_m,
                           cd: float = DRAG_COEFFICIENT):
    """Aerodynamic drag force and torque on the faced hull (paper Eqs. 8-9).

    Each face i that meets the flow (cos_i = n_i . v_hat > 0) takes
    F_i = -1/2 Cd rho |v|^2 A_i cos_i v_hat at its centroid c_i; the torque is
    about the system centre of mass, sum (c_i - com) x F_i. Summed in closed
    form, F = -q (sum w_i) v_hat and tau = (sum w_i c_i) x (-q v_hat) - com x F,
    with q = 1/2 Cd rho |v|^2 and w_i = A_i max(cos_i, 0) the projected areas.

    Assumptions: free-molecular flow with Cd absorbing lift and shear (the
    usual flat-plate model); no self-shadowing, exact for a convex hull such
    as the box, where no face that meets the flow is hidden by another; the
    velocity of the faces due to the body's rotation (|omega| x 0.17 m,
    below 1 m/s even at 35 rpm) is neglected against 7.7 km/s.

    Parameters
    ----------
    v_rel_body_m_s : array_like of shape (3,)
        Velocity of the spacecraft relative to the co-rotating air,
        v - omega_E x r, in body axes [m/s].
    density_kg_m3 : float
        Air density [kg/m^3], >= 0.
    facets : Facets
        The hull.
    com_body_m : array_like of shape (3,)
        System centre of mass from the bus origin, body axes [m].
    cd : float
        Drag coefficient [-] (default 2.2, docs/physics.md section 5).

    Returns
    -------
    force_body_n : ndarray of shape (3,)
        Drag force, body axes [N] (~1e-5 N at 400 km).
    torque_body_nm : ndarray of shape (3,)
        Drag torque about the system centre of mass, body axes [N m].
    """
    if not (cd >= 0.0 and math.isfinite(cd)):
        raise ConfigError(f"disturbances.drag_cd = {cd!r} is not allowed: expected a "
                          "drag coefficient >= 0 (2.2 typical)")
    if not density_kg_m3 >= 0.0:
        raise ValueError(f"drag: density_kg_m3 = {density_kg_m3!r} must be >= 0 kg/m^3")
    vx, vy, vz = _floats3(v_rel_body_m_s)
    speed2 = vx * vx + vy * vy + vz * vz
    if speed2 == 0.0 or density_kg_m3 == 0.0:
        return np.zeros(3), np.zeros(3)
    speed = math.sqrt(speed2)
    ux, uy, uz = vx / speed, vy / speed, vz / speed
    area = px = py = pz = 0.0  # sum w_i [m^2] and sum w_i c_i [m^3]
    for nx, ny, nz, a_i, cx, cy, cz, _, _, _ in facets._rows:
        cos_i = nx * ux + ny * uy + nz * uz
        if cos_i > 0.0:
            w_i = a_i * cos_i  # [m^2] projected area of face i
            area += w_i
            px += w_i * cx
            py += w_i * cy
            pz += w_i * cz
    q = 0.5 * cd * density_kg_m3 * speed2  # [Pa] dynamic pressure times Cd
    # Force -q A v_hat; torque sum (c_i - com) x F_i = (p - A com) x (-q v_hat).
    gx, gy, gz = -q * ux, -q * uy, -q * uz
    ox, oy, oz = _floats3(com_body_m)
    lx, ly, lz = px - area * ox, py - area * oy, pz - area * oz
    force = np.array((area * gx, area * gy, area * gz))
    torque = np.array((ly * gz - lz * gy, lz * gx - lx * gz, lx * gy - ly * gx))
    return force, torque


# ---------------------------------------------------------------- solar radiation pressure


@functools.lru_cache(maxsize=64)
def _srp_coefficients(specular, diffuse, n_faces: int) -> tuple[tuple, tuple]:
    """Per-face (c_s, c_d), checked: fractions >= 0 with c_s + c_d <= 1."""
    c_s = _per_face(specular, n_faces)
    c_d = _per_face(diffuse, n_faces)
    if c_s is None or c_d is None or not all(
            a >= 0.0 and b >= 0.0 and a + b <= 1.0 for a, b in zip(c_s, c_d)):
        raise ConfigError(
            f"srp specular, diffuse = {specular!r}, {diffuse!r} is not allowed: expected "
            "fractions >= 0 with specular + diffuse <= 1, one for all faces or one per face")
    return c_s, c_d


def srp_force_torque_body(sun_dir_body, facets: Facets, com_body_m,
                          specular=SRP_SPECULAR_DEFAULT, diffuse=SRP_DIFFUSE_DEFAULT,
                          pressure_n_m2: float = SOLAR_PRESSURE_N_M2,
                          in_eclipse: bool = False):
    """Solar radiation pressure force and torque on the faced hull (paper Eqs. 10-11).

    For each face lit by the Sun (cos_i = n_i . s_hat > 0),

        F_i = -P A_i cos_i [(1 - c_s) s_hat + 2 (c_s cos_i + c_d / 3) n_i]

    at its centroid: absorbed and diffusely reflected light push away from the
    Sun, specular and diffuse reflection push along -n_i. This is docs/physics.md
    section 5's form, with the parenthesis the paper's Eq. 10 drops (Wertz
    1978, section 17.2). The torque is about the system centre of mass. Same
    assumptions as ``drag_force_torque_body``: no self-shadowing (exact for
    a convex hull), and no Earth albedo or infrared pressure.

    Parameters
    ----------
    sun_dir_body : array_like of shape (3,)
        Direction from the spacecraft to the Sun, body axes; normalised here.
    facets : Facets
        The hull.
    com_body_m : array_like of shape (3,)
        System centre of mass from the bus origin, body axes [m].
    specular, diffuse : float or array_like of shape (F,)
        Fractions c_s and c_d of incident light reflected specularly and
        diffusely, per face or for all; each in [0, 1] with c_s + c_d <= 1.
        Defaults 0.08 and 0.02: an assumption for cover-glassed solar cells,
        see SRP_SPECULAR_DEFAULT.
    pressure_n_m2 : float
        Radiation pressure P = W / c [N/m^2], default 4.54e-6 (1361 W/m^2 at 1 AU).
    in_eclipse : bool
        True in the Earth's shadow: force and torque are zero.

    Returns
    -------
    force_body_n : ndarray of shape (3,)
        Force, body axes [N] (~1e-7 N for the 3U bus).
    torque_body_nm : ndarray of shape (3,)
        Torque about the system centre of mass, body axes [N m].
    """
    try:  # checked once per set of coefficients: this runs every control step
        c_s, c_d = _srp_coefficients(specular, diffuse, facets.count)
    except TypeError:  # unhashable (a list or an array): checked every call
        c_s, c_d = _srp_coefficients.__wrapped__(specular, diffuse, facets.count)
    if not (pressure_n_m2 >= 0.0 and math.isfinite(pressure_n_m2)):
        raise ConfigError(f"srp pressure_n_m2 = {pressure_n_m2!r} is not allowed: "
                          "expected a pressure >= 0 N/m^2")
    if in_eclipse:
        return np.zeros(3), np.zeros(3)
    sx, sy, sz = _floats3(sun_dir_body)
    norm = math.sqrt(sx * sx + sy * sy + sz * sz)
    if not norm > 0.0:
        raise ValueError(f"srp: sun_dir_body = {sun_dir_body!r} has no direction")
    sx, sy, sz = sx / norm, sy / norm, sz / norm
    # Accumulate sum u_i, sum u_i c_i, sum g_i n_i and sum g_i (c_i x n_i), with
    # u_i = (1 - c_s) A_i cos_i and g_i = 2 A_i cos_i (c_s cos_i + c_d / 3).
    u_sum = ucx = ucy = ucz = gnx = gny = gnz = gmx = gmy = gmz = 0.0
    for (nx, ny, nz, a_i, cx, cy, cz, mx, my, mz), cs_i, cd_i in zip(facets._rows, c_s, c_d):
        cos_i = nx * sx + ny * sy + nz * sz
        if cos_i > 0.0:
            w_i = a_i * cos_i  # [m^2]
            u_i = (1.0 - cs_i) * w_i
            g_i = 2.0 * w_i * (cs_i * cos_i + cd_i / 3.0)
            u_sum += u_i
            ucx += u_i * cx
            ucy += u_i * cy
            ucz += u_i * cz
            gnx += g_i * nx
            gny += g_i * ny
            gnz += g_i * nz
            gmx += g_i * mx
            gmy += g_i * my
            gmz += g_i * mz
    p = pressure_n_m2
    fx = -p * (u_sum * sx + gnx)
    fy = -p * (u_sum * sy + gny)
    fz = -p * (u_sum * sz + gnz)
    # sum (c_i - com) x F_i = -P [(sum u_i c_i) x s_hat + sum g_i c_i x n_i] - com x F
    ox, oy, oz = _floats3(com_body_m)
    torque = np.array((
        -p * (ucy * sz - ucz * sy + gmx) - (oy * fz - oz * fy),
        -p * (ucz * sx - ucx * sz + gmy) - (oz * fx - ox * fz),
        -p * (ucx * sy - ucy * sx + gmz) - (ox * fy - oy * fx),
    ))
    return np.array((fx, fy, fz)), torque


# ---------------------------------------------------------------- residual dipole


def residual_dipole_torque_body_nm(m_res_body_am2, b_body_t) -> np.ndarray:
    """Torque of the spacecraft's residual magnetic dipole, m_res x B.

    Optional disturbance (docs/physics.md section 5). A CubeSat's residual dipole
    (current loops in the harness and panels, magnetised parts) is commonly
    assumed to be of order 1e-3 to 1e-2 A m^2; at 30 uT that is 3e-8 to
    3e-7 N m, comparable to drag.

    Parameters
    ----------
    m_res_body_am2 : array_like of shape (3,)
        Residual dipole, constant in body axes [A m^2].
    b_body_t : array_like of shape (3,)
        Geomagnetic field, body axes [T].

    Returns
    -------
    ndarray of shape (3,)
        Torque, body axes [N m].
    """
    return cross3(m_res_body_am2, b_body_t)


class DisturbanceModels:
    """The couples that drag, solar pressure and a residual dipole put on the bus, as configured.

    ``params`` is the scenario's ``[disturbances]`` section (``gravity_gradient``,
    ``drag``, ``srp`` switches and coefficients); ``facets`` the bus's outer
    surface. The gravity gradient is not here: it depends on how the mass is
    distributed, which the simulator knows.
    """

    def __init__(self, params, facets: Facets):
        self.params = params
        self.facets = facets
        self._residual = any(params.residual_dipole_am2)

    def couples_body_nm(self, v_rel_body_m_s, density_kg_m3: float, sun_body, in_eclipse: bool,
                        b_body_t, com_body_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Drag, solar-pressure and residual-dipole torques about the centre of mass [N m, B].

        Inputs in body axes: air-relative velocity [m/s], the Sun's unit direction, the
        field [T] and the centre of mass from the bus origin [m]; density [kg/m^3].
        Each is a zero vector when switched off (and solar pressure in eclipse).
        """
        p = self.params
        drag = srp = res = ZERO3
        if p.drag:
            _, drag = drag_force_torque_body(v_rel_body_m_s, density_kg_m3, self.facets, com_body_m,
                                             cd=p.drag_cd)
        if p.srp and not in_eclipse:
            _, srp = srp_force_torque_body(sun_body, self.facets, com_body_m, specular=p.srp_specular,
                                           diffuse=p.srp_diffuse, in_eclipse=in_eclipse)
        if self._residual:
            res = residual_dipole_torque_body_nm(p.residual_dipole_am2, b_body_t)
        return drag, srp, res


