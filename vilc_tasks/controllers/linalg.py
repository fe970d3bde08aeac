"""Small dense linear algebra compiled with numba, for one arm's per-step control update.

At 7 x 7 and 6 x 7 a call into numpy or BLAS costs more in Python overhead than the arithmetic
itself; these plain loops, compiled once (``cache=True``), run where a controller update or a
physics step calls them. Numpy arrays only, no batching (the batched maths lives in
:mod:`vilc_tasks.controllers.vic`).
"""
from __future__ import annotations

import numba
import numpy as np

#: compiles an unbatched numpy kernel of one arm's control update (small matrices, called
#: every control update or physics step: Python's per-call overhead of numpy dominates there)
kernel = numba.njit(cache=True)


@kernel
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for a small matrix, or a transposed view (plain loops: faster than a BLAS call at these sizes)."""
    n, m = A.shape
    out = np.zeros(n)
    for i in range(n):
        for k in range(m):
            out[i] += A[i, k] * x[k]
    return out


@kernel
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B for small matrices."""
    n, m = A.shape
    p = B.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            a = A[i, k]
            for j in range(p):
                out[i, j] += a * B[k, j]
    return out


@kernel
def cholesky(A: np.ndarray) -> tuple[np.ndarray, bool]:
    """Lower Cholesky factor L of a symmetric matrix (A = L L^T), and whether A is positive definite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return L, False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L, True


@kernel
def cholesky_solve(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """X with L L^T X = B, for the lower Cholesky factor L (n, n) and B (n, m)."""
    n, m = B.shape
    X = B.astype(np.float64).copy()
    for c in range(m):
        for i in range(n):  # L y = b
            s = X[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):  # L^T x = y
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


@kernel
def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross is slow for single small vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


__all__ = ["cholesky", "cholesky_solve", "cross3", "kernel", "mm", "mv"]
