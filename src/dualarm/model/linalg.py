"""Small dense linear algebra for the compiled kernels (n <= ~10): no LAPACK call
overhead, IEEE arithmetic (callers test the returned determinants and flags)."""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel

__all__ = ["cholesky", "cho_solve", "cho_solve_jt", "matvec", "matmul_tn", "nan_fill1",
           "nan_fill2", "matmul", "inv3"]


@kernel
def cholesky(A):
    """Lower Cholesky factor of SPD ``A`` (n, n); returns (L, ok)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return L, True


@kernel
def cho_solve(L, b):
    """Solve ``L L^T x = b`` for a vector b (n,)."""
    n = L.shape[0]
    x = b.copy()
    for i in range(n):
        s = x[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@kernel
def cho_solve_jt(L, J):
    """``M^-1 J^T`` (n, 3) from the Cholesky factor of M and J (3, n)."""
    n = L.shape[0]
    X = np.empty((n, 3))
    b = np.empty(n)
    for col in range(3):
        for i in range(n):
            b[i] = J[col, i]
        x = cho_solve(L, b)
        for i in range(n):
            X[i, col] = x[i]
    return X


@kernel
def matvec(A, x):
    """``A @ x`` for small dense arrays (no BLAS call, any layout)."""
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@kernel
def matmul_tn(A, B):
    """``A.T @ B`` for small dense arrays."""
    m, r = A.shape
    c = B.shape[1]
    out = np.zeros((r, c))
    for k in range(m):
        for i in range(r):
            a = A[k, i]
            for j in range(c):
                out[i, j] += a * B[k, j]
    return out


@kernel
def nan_fill1(a):
    for i in range(a.shape[0]):
        a[i] = np.nan


@kernel
def nan_fill2(a):
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = np.nan


@kernel
def matmul(A, B):
    """``A @ B`` for small dense arrays (no BLAS call, any layout)."""
    r, m = A.shape
    c = B.shape[1]
    out = np.zeros((r, c))
    for i in range(r):
        for k in range(m):
            a = A[i, k]
            for j in range(c):
                out[i, j] += a * B[k, j]
    return out


@kernel
def inv3(A):
    """Inverse of a 3x3 matrix by cofactors; returns (Ainv, det)."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    co00 = e * i - f * h
    co01 = f * g - d * i
    co02 = d * h - e * g
    det = a * co00 + b * co01 + c * co02
    R = np.empty((3, 3))
    if det == 0.0:
        nan_fill2(R)
        return R, det
    r = 1.0 / det
    R[0, 0] = co00 * r
    R[0, 1] = (c * h - b * i) * r
    R[0, 2] = (b * f - c * e) * r
    R[1, 0] = co01 * r
    R[1, 1] = (a * i - c * g) * r
    R[1, 2] = (c * d - a * f) * r
    R[2, 0] = co02 * r
    R[2, 1] = (b * g - a * h) * r
    R[2, 2] = (a * e - b * d) * r
    return R, det
