"""The truth geomagnetic field, in Earth-fixed axes: IGRF-14 to degree 13, or its tilted dipole.

Models (``FieldParams.model``, scenario section ``[geomagnetic]``):

- "igrf14" (default): the IGRF-14 main field to ``degree`` (1 to 13), at a
  decimal year in 2025.0 to 2030.0 as the 2025.0 model plus its predictive
  secular variation, g(t) = g(2025.0) + (t - 2025.0) dg/dt (IAGA Working
  Group V-MOD, "International Geomagnetic Reference Field: the fourteenth
  generation", 2024/25; the synthesis in ``controllers.spherical_harmonics``).
  The coefficients are the IAGA table ``igrf14coeffs.txt`` as shipped by the
  ``pyIGRF14`` package; the table is read here, the package's own scalar
  synthesis is used only as a cross-check in the tests.
- "dipole": the tilted dipole of the degree-1 coefficients
  (aosat_mj.constants, docs/physics.md section 4), the field of earlier
  versions of this simulator, kept bit for bit.

ECEF here is the spherical Earth-fixed frame of ``aosat_mj.truth.environment``
(z the rotation axis, x through Greenwich); ``environment.magnetic_field_eci_t``
turns a model into ECI.
"""

from __future__ import annotations

import functools
import importlib.resources
from dataclasses import dataclass

import numpy as np

from aosat_mj.constants import (
    IGRF14_EPOCH_YEAR, IGRF14_G10_NT, IGRF14_G11_NT, IGRF14_H11_NT, IGRF14_SV_G10_NT_YR,
    IGRF14_SV_G11_NT_YR, IGRF14_SV_H11_NT_YR, IGRF14_VALID_UNTIL_YEAR, IGRF_REFERENCE_RADIUS_M,
)
from aosat_mj.keys import check_fields
from aosat_mj.limits import IGRF14_MAX_DEGREE
from controllers import elementwise
from controllers.spherical_harmonics import field_ecef_t


# ---------------------------------------------------------------- tilted dipole

# IGRF-14 degree-1 Gauss coefficients (aosat_mj.constants), as arrays.
IGRF14_G10_G11_H11_NT = np.array([IGRF14_G10_NT, IGRF14_G11_NT, IGRF14_H11_NT])  # [nT]
IGRF14_SV_G10_G11_H11_NT_YR = np.array([IGRF14_SV_G10_NT_YR, IGRF14_SV_G11_NT_YR,
                                        IGRF14_SV_H11_NT_YR])  # [nT/yr]


def _dipole_vector_t(decimal_year):
    """(g11, h11, g10) [T] at a decimal year: B0 times the unit dipole axis."""
    year = float(decimal_year)
    if not IGRF14_EPOCH_YEAR <= year <= IGRF14_VALID_UNTIL_YEAR:
        raise ValueError(
            f"decimal_year = {year!r}: IGRF-14 coefficients and secular variation "
            f"cover {IGRF14_EPOCH_YEAR} to {IGRF14_VALID_UNTIL_YEAR}"
        )
    g10, g11, h11 = (IGRF14_G10_G11_H11_NT
                     + IGRF14_SV_G10_G11_H11_NT_YR * (year - IGRF14_EPOCH_YEAR))
    return 1e-9 * np.array([g11, h11, g10])


def dipole_b0_t(decimal_year):
    """Dipole strength B0 = sqrt(g10^2 + g11^2 + h11^2) [T].

    The field magnitude on the reference sphere at the magnetic equator.
    Valid from 2025.0 to 2030.0 (IGRF-14 secular variation).
    """
    return float(np.linalg.norm(_dipole_vector_t(decimal_year)))


def dipole_moment_unit_ecef(decimal_year):
    """Unit vector m = (g11, h11, g10) / B0 in ECEF, shape (3,).

    Since g10 < 0 it points roughly to -z: the Earth's dipole moment points
    south, and -m is the geomagnetic north pole (about 80.8 N, 72.8 W in 2025).
    """
    g = _dipole_vector_t(decimal_year)
    return g / np.linalg.norm(g)


def magnetic_field_ecef_t(r_ecef_m, decimal_year):
    """Tilted-dipole geomagnetic field [T] in ECEF.

    B(r) = B0 (a/|r|)^3 [3 (m.r_hat) r_hat - m], minus the gradient of the
    degree-1 IGRF potential a (a/r)^2 (g10 cos(theta) + (g11 cos(phi) +
    h11 sin(phi)) sin(theta)) (docs/physics.md section 4). It points north at the
    magnetic equator (magnitude B0 (a/r)^3) and into the Earth near the
    geographic north pole (2 B0 (a/r)^3 at the geomagnetic pole).

    Parameters
    ----------
    r_ecef_m : ndarray of shape (3,) or (N, 3)
        Position in ECEF [m].
    decimal_year : float
        Time for the secular variation, 2025.0 to 2030.0.

    Returns
    -------
    ndarray, shape of ``r_ecef_m``
        Field in ECEF [T].
    """
    b0_m = _dipole_vector_t(decimal_year)
    r = np.asarray(r_ecef_m, dtype=float)
    radius = np.linalg.norm(r, axis=-1, keepdims=True)
    r_hat = r / radius
    along = np.sum(r_hat * b0_m, axis=-1, keepdims=True)  # B0 (m.r_hat)
    return elementwise.cube(IGRF_REFERENCE_RADIUS_M / radius) * (3.0 * along * r_hat - b0_m)


# ---------------------------------------------------------------- IGRF-14


@functools.lru_cache(maxsize=1)
def _igrf14_table() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(g, h, dg/dt, dh/dt) of IGRF-14 at 2025.0, each (14, 14) [nT], [nT/yr], indexed [n, m].

    Read from the IAGA table shipped by pyIGRF14: rows "g n m ..." and
    "h n m ...", one column per epoch 1900.0 to 2025.0, the last the
    secular variation 2025-30 (zero above degree 8).
    """
    text = (importlib.resources.files("pyIGRF14") / "src" / "igrf14coeffs.txt").read_text()
    lines = text.splitlines()
    header = next(line.split() for line in lines if line.startswith("g/h"))
    # The layout this parser expects: ... 2025.0 2025-30 (the main field, then its SV).
    if header[-2:] != ["2025.0", "2025-30"]:
        raise RuntimeError(f"pyIGRF14's igrf14coeffs.txt ends its header with {header[-2:]}: "
                           "expected the IGRF-14 columns '2025.0 2025-30'")
    size = IGRF14_MAX_DEGREE + 1
    g, h, g_sv, h_sv = (np.zeros((size, size)) for _ in range(4))
    for line in lines:
        if line[:2] in ("g ", "h "):
            kind, n, m, *values = line.split()
            main, sv = (g, g_sv) if kind == "g" else (h, h_sv)
            main[int(n), int(m)] = float(values[-2])
            sv[int(n), int(m)] = float(values[-1])
    for table in (g, h, g_sv, h_sv):
        table.setflags(write=False)
    return g, h, g_sv, h_sv


def _check_year(decimal_year) -> float:
    year = float(decimal_year)
    if not IGRF14_EPOCH_YEAR <= year <= IGRF14_VALID_UNTIL_YEAR:
        raise ValueError(f"decimal_year = {year!r} is not allowed: expected a year in "
                         f"[{IGRF14_EPOCH_YEAR}, {IGRF14_VALID_UNTIL_YEAR}], the span of the "
                         "IGRF-14 main field and its secular variation")
    return year


def igrf14_coefficients(decimal_year, degree: int = IGRF14_MAX_DEGREE) -> tuple[np.ndarray, np.ndarray]:
    """IGRF-14 Schmidt semi-normalised Gauss coefficients (g, h) [nT] at a decimal year.

    g(t) = g(2025.0) + (t - 2025.0) dg/dt, likewise h, for 2025.0 <= t <= 2030.0
    (else ValueError). Each of shape (degree + 1, degree + 1), indexed [n, m],
    zero where m > n and in row 0; ``degree`` 1 to 13 truncates the model.
    """
    year = _check_year(decimal_year)
    if not (isinstance(degree, (int, np.integer)) and not isinstance(degree, bool)
            and 1 <= degree <= IGRF14_MAX_DEGREE):
        raise ValueError(f"degree = {degree!r} is not allowed: expected an integer in [1, 13]")
    g0, h0, g_sv, h_sv = _igrf14_table()
    dt = year - IGRF14_EPOCH_YEAR
    size = degree + 1
    return g0[:size, :size] + dt * g_sv[:size, :size], h0[:size, :size] + dt * h_sv[:size, :size]


# ---------------------------------------------------------------- the scenario's model


@dataclass(frozen=True)
class FieldParams:
    """The truth geomagnetic field (section ``[geomagnetic]``)."""

    model: str = "igrf14"  # "igrf14" (spherical harmonics to `degree`) or "dipole" (tilted dipole)
    degree: int = IGRF14_MAX_DEGREE  # [-] IGRF-14 degree, 1 to 13 (used by "igrf14")

    def __post_init__(self):
        check_fields("geomagnetic", self)


class GeomagneticField:
    """The scenario's truth field, built once: ``ecef_t(r_ecef_m, decimal_year)`` [T].

    Keeps the coefficients of the last year asked for, so a run at one epoch
    computes them once.
    """

    def __init__(self, params: FieldParams = FieldParams()):
        self.params = params
        self._year: float | None = None
        self._g_h: tuple[np.ndarray, np.ndarray] | None = None

    def coefficients(self, decimal_year) -> tuple[np.ndarray, np.ndarray]:
        """(g, h) [nT] of the "igrf14" model at ``decimal_year`` (``igrf14_coefficients``)."""
        year = float(decimal_year)
        if year != self._year:
            self._g_h = igrf14_coefficients(year, self.params.degree)
            self._year = year
        return self._g_h

    def ecef_t(self, r_ecef_m, decimal_year) -> np.ndarray:
        """Field [T] in ECEF at positions ``r_ecef_m`` (3,) or (N, 3) [m], shape of ``r_ecef_m``.

        ``decimal_year`` in 2025.0 to 2030.0 sets the secular variation.
        """
        if self.params.model == "dipole":
            return magnetic_field_ecef_t(r_ecef_m, decimal_year)
        return field_ecef_t(r_ecef_m, *self.coefficients(decimal_year))
