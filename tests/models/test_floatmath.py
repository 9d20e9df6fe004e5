"""models/floatmath.py: small linear algebra on Python floats (the same bits on every CPU; that the blocks
built on it are bit-identical under other OpenBLAS kernels is tests/fmus/test_cross_kernel.py)."""
import math

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

from auvcosim.models import floatmath as fm
from auvcosim.models.guidance import continuous_matrices, discrete_matrices, propagation_rows


def _rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_rows_times_is_the_matrix_product_of_the_non_zero_entries():
    A = np.array([[1.0, 0.0, 2.0], [0.0, 0.0, 0.0], [-3.0, 0.5, 0.0]])
    rows = fm.sparse_rows(A)
    assert rows == (((0, 1.0), (2, 2.0)), (), ((0, -3.0), (1, 0.5)))
    x = [0.25, -4.0, 8.0]
    assert fm.rows_times(rows, x) == [0.25 + 16.0, 0.0, -0.75 - 2.0]


def test_matmul_sums_in_ascending_order():
    A, B = [[1.0, 2.0], [3.0, 4.0]], [[5.0, 6.0], [7.0, 8.0]]
    assert fm.matmul(A, B) == [[19.0, 22.0], [43.0, 50.0]]
    a, b, c = 1e16, 1.0, -1e16              # (a*1 + b*1) + c*1 = 0, not 1: the order is the written one
    assert fm.matmul([[a, b, c]], [[1.0], [1.0], [1.0]]) == [[0.0]]


@pytest.mark.parametrize("n", [2, 3, 6])
def test_inv_is_the_inverse(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n)) + n * np.eye(n)
    Ai = np.array(fm.inv(A))
    np.testing.assert_allclose(Ai @ A, np.eye(n), atol=1e-14)
    assert _rel(Ai, np.linalg.inv(A)) < 1e-14


def test_inv_pivots_and_refuses_a_singular_matrix():
    assert fm.inv([[0.0, 1.0], [1.0, 0.0]]) == [[0.0, 1.0], [1.0, 0.0]]   # a zero on the diagonal: pivoting
    with pytest.raises(ValueError, match="singular"):
        fm.inv([[1.0, 2.0], [2.0, 4.0]])


def test_expm_of_zero_and_of_a_diagonal():
    assert fm.expm([[0.0, 0.0], [0.0, 0.0]]) == [[1.0, 0.0], [0.0, 1.0]]
    E = fm.expm([[-0.05, 0.0], [0.0, 2.0]])
    assert E[0][1] == E[1][0] == 0.0
    for got, want in ((E[0][0], math.exp(-0.05)), (E[1][1], math.exp(2.0))):   # a few ulps (Taylor, squarings)
        assert abs(got - want) <= 4 * math.ulp(want)


@pytest.mark.parametrize("zeta,w_n,T,T_f", [(1.0, 0.1, 10.0, 10.0), (0.9, 0.3, 3.0, 3.0), (0.5, 1.0, 1.0, 2.0),
                                            (1.0, 0.05, 30.0, 5.0)])
def test_expm_agrees_with_scipy_on_the_guidance_filters(zeta, w_n, T, T_f):
    """Within a few ulps of the result's scale (the filters of the guidance block, h = 0.5 s)."""
    A, B = continuous_matrices(zeta, w_n, T, T_f)
    for rows, cols in ((slice(0, 2), slice(0, 1)), (slice(4, 7), slice(2, 3))):
        a, b = A[rows, rows], B[rows, cols]
        n, m = b.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = a * 0.5, b * 0.5
        assert _rel(fm.expm(aug), scipy_expm(aug)) <= 4.5e-16


def test_expm_scales_and_squares_a_large_matrix():
    A = np.array([[-3.0, 1.0, 0.0], [0.0, -2.0, 4.0], [0.5, 0.0, -6.0]])
    assert _rel(fm.expm(A), scipy_expm(A)) < 1e-14
    E, Einv = np.array(fm.expm(A)), np.array(fm.expm(-A))
    np.testing.assert_allclose(E @ Einv, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match="non-finite"):
        fm.expm([[float("nan")]])


def test_guidance_propagation_rows_are_phi_and_gamma():
    Phi, Gam = discrete_matrices(0.5, 1.0, 0.1, 10.0, 10.0)
    rows = propagation_rows(0.5, 1.0, 0.1, 10.0, 10.0)
    z = np.array([1.0, 0.9, 0.2, 0.1, 0.3, 0.25, 0.01, 1.5, 0.33, 0.4])
    np.testing.assert_allclose(fm.rows_times(rows, z), Phi @ z[:7] + Gam @ z[7:], rtol=0, atol=1e-15)
