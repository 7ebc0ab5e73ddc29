"""The BLAS-free small-matrix kernel and the dispatch-free transcendentals against NumPy's own.

Tolerances: each product is a handful of roundings, so it agrees with NumPy's
(BLAS) result to a few ulps of the operands' scale (1e-15 relative); Jacobi's
eigenvalues are backward stable, so they agree with LAPACK's to a few ulps of
the largest (1e-14 relative), and the decomposition rebuilds the matrix as
closely. The math-module functions are the C library's, within 1 ulp of NumPy's.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import elementwise, smallmat

RNG = np.random.default_rng(7)
finite = st.floats(-1e6, 1e6, allow_nan=False)
vec3 = st.lists(finite, min_size=3, max_size=3).map(np.array)
mat3 = st.lists(finite, min_size=9, max_size=9).map(lambda x: np.array(x).reshape(3, 3))


def _close(got, want, rtol):
    scale = max(float(np.max(np.abs(want), initial=0.0)), 1e-300)
    np.testing.assert_allclose(got, want, rtol=0, atol=rtol * scale)


@settings(max_examples=200, deadline=None)
@given(mat3, mat3, vec3)
def test_products_match_numpy(m, n, v):
    scale = float(np.max(np.abs(m), initial=0)) * float(np.max(np.abs(v), initial=0))
    np.testing.assert_allclose(smallmat.mat_vec3(m, v), m @ v, rtol=0, atol=4e-16 * 3 * scale + 1e-300)
    np.testing.assert_allclose(smallmat.mat_vec3(m.T, v), m.T @ v, rtol=0, atol=4e-16 * 3 * scale + 1e-300)
    scale_mm = float(np.max(np.abs(m), initial=0)) * float(np.max(np.abs(n), initial=0))
    np.testing.assert_allclose(smallmat.mat_mat3(m, n), m @ n, rtol=0, atol=4e-16 * 3 * scale_mm + 1e-300)
    assert smallmat.dot3(v, v) == pytest.approx(float(v @ v), rel=1e-15, abs=1e-300)
    assert smallmat.norm3(v) == pytest.approx(float(np.linalg.norm(v)), rel=1e-15, abs=1e-300)


def test_stacked_products_match_numpy():
    a, b, v = RNG.normal(size=(5, 3, 6)), RNG.normal(size=(5, 6, 6)), RNG.normal(size=(5, 6))
    _close(smallmat.matmul(a, b), a @ b, 1e-15)
    _close(smallmat.mat_vec_rows(a, v), np.einsum("nij,nj->ni", a, v), 1e-15)
    _close(smallmat.mat_t_vec_rows(b, v), np.einsum("nji,nj->ni", b, v), 1e-15)
    w, x = RNG.normal(size=100), RNG.normal(size=(100, 3))
    _close(smallmat.weighted_sum(w, x), w @ x, 1e-14)


def test_inverse_determinant_and_solve():
    m = RNG.normal(size=(3, 3))
    np.testing.assert_allclose(smallmat.inv3(m) @ m, np.eye(3), rtol=0, atol=1e-14)
    assert smallmat.det3(m) == pytest.approx(np.linalg.det(m), rel=1e-14)
    b = RNG.normal(size=3)
    np.testing.assert_allclose(m @ smallmat.solve3(m, b), b, rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="singular"):
        smallmat.inv3(np.ones((3, 3)))


def _random_symmetric(n):
    a = RNG.normal(size=(n, 3, 3))
    return a + a.transpose(0, 2, 1)


@pytest.mark.parametrize("case", ["random", "spacecraft", "tied", "diagonal", "tiny coupling"])
def test_sym_eig3_decomposes(case):
    s = {"random": _random_symmetric(500),
         # AOSAT-1's inertia: x and y within 0.2 %, z the minor axis [kg m^2].
         "spacecraft": np.array([[[0.0351, 2e-5, -1e-5], [2e-5, 0.0350, 3e-6], [-1e-5, 3e-6, 0.0064]]]),
         "tied": np.array([np.diag([1.0, 1.0, 2.0]), np.eye(3)]),
         "diagonal": np.array([np.diag([3.0, 1.0, 2.0])]),
         "tiny coupling": np.array([[[1.0, 1e-300, 0.0], [1e-300, 2.0, 5e-324], [0.0, 5e-324, 3.0]]])}[case]
    values, vectors = smallmat.sym_eig3(s)
    want = np.linalg.eigh(s)[0]
    scale = np.max(np.abs(want), axis=-1, keepdims=True)
    assert np.all(np.abs(values - want) <= 1e-14 * scale)
    assert np.all(np.diff(values, axis=-1) >= 0.0)
    rebuilt = np.einsum("nij,nj,nkj->nik", vectors, values, vectors)
    assert np.all(np.abs(rebuilt - s) <= 1e-14 * scale[..., None])
    np.testing.assert_allclose(np.einsum("nji,njk->nik", vectors, vectors), np.broadcast_to(np.eye(3), s.shape),
                               rtol=0, atol=1e-14)


def test_sym_eig3_treats_each_matrix_alone():
    """A matrix's result does not depend on what else is in the stack: runs of any length agree."""
    s = _random_symmetric(64)
    values, vectors = smallmat.sym_eig3(s)
    for k in (0, 17, 63):
        one_values, one_vectors = smallmat.sym_eig3(s[k])
        assert one_values.tobytes() == values[k].tobytes()
        assert one_vectors.tobytes() == vectors[k].tobytes()


def test_elementwise_matches_numpy():
    y, x = RNG.normal(size=(2, 1000))
    u = RNG.uniform(-1, 1, 1000)
    for got, want in ((elementwise.arctan2(y, x), np.arctan2(y, x)), (elementwise.arcsin(u), np.arcsin(u)),
                      (elementwise.arccos(u), np.arccos(u)), (elementwise.exp(x), np.exp(x))):
        np.testing.assert_allclose(got, want, rtol=3e-16, atol=0)
    np.testing.assert_array_equal(elementwise.cube(x), x * x * x)
    assert elementwise.exp(np.array([1000.0]))[0] == math.inf
    assert elementwise.arctan2(np.zeros((2, 3)), 1.0).shape == (2, 3)


def test_sum_of_outer_is_the_einsum_bit_for_bit():
    a, b = RNG.normal(size=(2, 7, 50, 3))
    got = smallmat.sum_of_outer(a, b)
    assert got.tobytes() == np.einsum("bki,bkj->bij", a, b).tobytes()
    _close(got, a.transpose(0, 2, 1) @ b, 1e-14)
