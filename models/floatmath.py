"""Small dense linear algebra on Python floats: the same IEEE operations in the same order on every CPU.

numpy hands a matrix product, ``solve``, ``inv`` and scipy's ``expm`` to OpenBLAS/LAPACK, whose kernel
is chosen by the CPU (AVX2 with FMA, AVX without, AVX-512 ...): the last bits of the result depend on
the machine (docs/paper-notes.md, "Bit for bit and within a tolerance"). The functions here use only
Python float ``+ - * /`` (no libm, no BLAS, no fused multiply-add), so their results are the same on
every IEEE-754 machine. They are meant for the small matrices of a block's set-up (a 6x6 mass
matrix's inverse, the exact discretisation of a 3-state filter) and for per-step products with few
non-zero entries; they are not fast for large matrices.

Matrices are sequences of rows (lists or tuples of floats, or 2-D ndarrays read element by element).
"""
from __future__ import annotations

import math
from typing import Sequence

__all__ = ["sparse_rows", "rows_times", "matmul", "inv", "expm"]

Matrix = Sequence[Sequence[float]]


def sparse_rows(A) -> tuple:
    """The non-zero entries of a matrix row by row, ``((j, a_ij), ...)`` per row i, as Python floats."""
    import numpy as np

    A = np.asarray(A, dtype=float)
    return tuple(tuple((j, float(A[i, j])) for j in range(A.shape[1]) if A[i, j] != 0.0) for i in range(A.shape[0]))


def rows_times(rows, x) -> list:
    """sum_j a_ij x_j per row (``rows`` from :func:`sparse_rows`), in ascending j, on Python floats."""
    out = []
    for row in rows:
        acc = 0.0
        for j, a in row:
            acc += a * x[j]
        out.append(acc)
    return out


def _floats(A: Matrix) -> list[list[float]]:
    return [[float(a) for a in row] for row in A]


def matmul(A: Matrix, B: Matrix) -> list[list[float]]:
    """A B (n x m times m x p), each entry summed in ascending k."""
    A, B = _floats(A), _floats(B)
    cols = list(zip(*B))
    out = []
    for row in A:
        r = []
        for col in cols:
            acc = 0.0
            for a, b in zip(row, col):
                acc += a * b
            r.append(acc)
        out.append(r)
    return out


def inv(A: Matrix) -> list[list[float]]:
    """A^-1 of a square matrix by Gauss-Jordan elimination with partial pivoting (the first row of the
    largest magnitude in the column is the pivot). raises : ValueError for a singular matrix."""
    n = len(A)
    M = [row + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(_floats(A))]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(M[r][c]))
        if M[p][c] == 0.0:
            raise ValueError(f"matrix is singular (column {c} has no pivot)")
        M[c], M[p] = M[p], M[c]
        piv = M[c][c]
        M[c] = [v / piv for v in M[c]]
        for r in range(n):
            if r != c and M[r][c] != 0.0:
                f = M[r][c]
                M[r] = [v - f * w for v, w in zip(M[r], M[c])]
    return [row[n:] for row in M]


_TAYLOR_DEGREE = 18   # ||A 2^-s||_1 <= 1/2: truncation 0.5^19 / 19! ~ 2e-23, far below one ulp


def expm(A: Matrix) -> list[list[float]]:
    """The matrix exponential by scaling and squaring of a Taylor polynomial (Horner form).

    ``A`` is scaled by 2^-s (exact) so that its 1-norm is at most 1/2, the degree-18 Taylor polynomial
    is evaluated, and the result squared s times. Agrees with ``scipy.linalg.expm`` to a few ulps of
    the result's scale for the well-conditioned filter matrices it is used on."""
    A = _floats(A)
    n = len(A)
    norm = max((sum(abs(A[i][j]) for i in range(n)) for j in range(n)), default=0.0)
    if not math.isfinite(norm):
        raise ValueError("expm: the matrix has a non-finite entry")
    s = 0
    if norm > 0.5:
        s = math.frexp(norm / 0.5)[1]        # 2^(s-1) <= norm / 0.5 < 2^s
    scale = math.ldexp(1.0, -s)
    X = [[a * scale for a in row] for row in A]
    eye = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    E = eye
    for k in range(_TAYLOR_DEGREE, 0, -1):   # E = I + X E / k
        XE = matmul(X, E)
        E = [[eye[i][j] + XE[i][j] / k for j in range(n)] for i in range(n)]
    for _ in range(s):
        E = matmul(E, E)
    return E
