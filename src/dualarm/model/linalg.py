"""Small dense linear algebra for the compiled kernels (n <= ~10): no LAPACK call
overhead, IEEE arithmetic (callers test the returned determinants and flags).

Each allocating function has an ``*_into`` twin that writes into arrays the caller
owns (the hot path's workspaces); the allocating one is a wrapper, so both give the
same bits.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import hot_kernel, inline_kernel, kernel

__all__ = ["cholesky", "cholesky_into", "cho_solve", "cho_solve_into", "cho_solve_jt",
           "cho_solve_jt_into", "matvec", "matvec_into", "matmul_tn", "matmul_tn_into",
           "nan_fill1", "nan_fill2", "copy1", "matmul", "matmul_into", "inv3", "inv3_into",
           "inv3_scalars", "mm3", "tn3", "store3", "add3"]


@kernel
def cholesky(A):
    """Lower Cholesky factor of SPD ``A`` (n, n); returns (L, ok)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    ok = cholesky_into(A, L)
    return L, ok


@hot_kernel
def cholesky_into(A, L):
    """`cholesky` into ``L`` (n, n); only its lower triangle is written. Returns ok."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@kernel
def cho_solve(L, b):
    """Solve ``L L^T x = b`` for a vector b (n,)."""
    x = np.empty(b.shape[0])
    cho_solve_into(L, b, x)
    return x


@hot_kernel
def cho_solve_into(L, b, x):
    """`cho_solve` into ``x`` (n,) (``x`` may be ``b``)."""
    n = L.shape[0]
    for i in range(n):
        x[i] = b[i]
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


@kernel
def cho_solve_jt(L, J):
    """``M^-1 J^T`` (n, m) from the Cholesky factor of M and J (m, n) (a planar tip
    Jacobian: m = 3)."""
    n = L.shape[0]
    X = np.empty((n, J.shape[0]))
    cho_solve_jt_into(L, J, X, np.empty(n))
    return X


@hot_kernel
def cho_solve_jt_into(L, J, X, b):
    """`cho_solve_jt` into ``X`` (n, m), with ``b`` (n,) as scratch."""
    n = L.shape[0]
    for col in range(J.shape[0]):
        for i in range(n):
            b[i] = J[col, i]
        cho_solve_into(L, b, b)
        for i in range(n):
            X[i, col] = b[i]


@kernel
def matvec(A, x):
    """``A @ x`` for small dense arrays (no BLAS call, any layout)."""
    out = np.empty(A.shape[0])
    matvec_into(A, x, out)
    return out


@hot_kernel
def matvec_into(A, x, out):
    """`matvec` into ``out`` (not ``x``)."""
    r, c = A.shape
    if r == 3 and c == 3:  # the common size, unrolled (the same sums in the same order)
        x0, x1, x2 = x[0], x[1], x[2]
        for i in range(3):
            out[i] = A[i, 0] * x0 + A[i, 1] * x1 + A[i, 2] * x2
        return
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s


@kernel
def matmul_tn(A, B):
    """``A.T @ B`` for small dense arrays."""
    out = np.empty((A.shape[1], B.shape[1]))
    matmul_tn_into(A, B, out)
    return out


@hot_kernel
def matmul_tn_into(A, B, out):
    """`matmul_tn` into ``out`` (r, c) (neither ``A`` nor ``B``): `matmul_into` of the
    transposed view (the same sums in the same order)."""
    matmul_into(A.T, B, out)


@hot_kernel
def nan_fill1(a):
    for i in range(a.shape[0]):
        a[i] = np.nan


@hot_kernel
def nan_fill2(a):
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = np.nan


@hot_kernel
def copy1(src, dst):
    """``dst[:] = src`` (n,) without numba's runtime (which that slice assignment needs)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@kernel
def matmul(A, B):
    """``A @ B`` for small dense arrays (no BLAS call, any layout)."""
    out = np.empty((A.shape[0], B.shape[1]))
    matmul_into(A, B, out)
    return out


@hot_kernel
def matmul_into(A, B, out):
    """`matmul` into ``out`` (r, c) (neither ``A`` nor ``B``)."""
    r, m = A.shape
    c = B.shape[1]
    if m == 3:  # the common inner size, unrolled (the same sums in the same order)
        for i in range(r):
            a0, a1, a2 = A[i, 0], A[i, 1], A[i, 2]
            for j in range(c):
                out[i, j] = a0 * B[0, j] + a1 * B[1, j] + a2 * B[2, j]
        return
    for i in range(r):
        for j in range(c):
            s = 0.0
            for k in range(m):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@kernel
def inv3(A):
    """Inverse of a 3x3 matrix by cofactors; returns (Ainv, det)."""
    R = np.empty((3, 3))
    det = inv3_into(A, R)
    return R, det


@hot_kernel
def inv3_into(A, R):
    """`inv3` into ``R`` (3, 3) (not ``A``); returns det (``R`` NaN when it is 0)."""
    det, r = inv3_scalars(A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2], A[2, 0],
                          A[2, 1], A[2, 2])
    store3(r, R)
    return det


@inline_kernel
def inv3_scalars(a, b, c, d, e, f, g, h, i):
    """The inverse of the 3x3 matrix of rows ``(a, b, c)``, ``(d, e, f)``, ``(g, h, i)``
    by cofactors, as ``(det, nine scalars)`` (`mm3`'s order); all NaN when det is 0."""
    co00 = e * i - f * h
    co01 = f * g - d * i
    co02 = d * h - e * g
    det = a * co00 + b * co01 + c * co02
    r = 1.0 / det if det != 0.0 else np.nan
    return det, (co00 * r, (c * h - b * i) * r, (b * f - c * e) * r,
                 co01 * r, (a * i - c * g) * r, (c * d - a * f) * r,
                 co02 * r, (b * g - a * h) * r, (a * e - b * d) * r)


# --------------------------------------------------------------------------
# 3x3 products as nine scalars (row-major tuples), which the caller keeps in registers
# --------------------------------------------------------------------------


@inline_kernel
def mm3(a, B):
    """``a B`` for ``a`` a 3x3 matrix as nine scalars and ``B`` a (3, >= 3) array (its
    first three columns), as nine scalars: the sums of `matmul_into` in its order (the
    same bits)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    b00, b01, b02 = B[0, 0], B[0, 1], B[0, 2]
    b10, b11, b12 = B[1, 0], B[1, 1], B[1, 2]
    b20, b21, b22 = B[2, 0], B[2, 1], B[2, 2]
    return (a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
            a00 * b02 + a01 * b12 + a02 * b22, a10 * b00 + a11 * b10 + a12 * b20,
            a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22,
            a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
            a20 * b02 + a21 * b12 + a22 * b22)


@inline_kernel
def tn3(A, B):
    """``A^T B`` for a (3, 3) ``A`` and a (3, >= 3) ``B`` (its first three columns), as
    nine scalars: the sums of `matmul_tn_into` in its order (the same bits)."""
    return mm3((A[0, 0], A[1, 0], A[2, 0], A[0, 1], A[1, 1], A[2, 1], A[0, 2], A[1, 2],
                A[2, 2]), B)


@inline_kernel
def store3(a, out):
    """The nine scalars ``a`` (`mm3`) into ``out[:3, :3]``."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    out[0, 0] = a00
    out[0, 1] = a01
    out[0, 2] = a02
    out[1, 0] = a10
    out[1, 1] = a11
    out[1, 2] = a12
    out[2, 0] = a20
    out[2, 1] = a21
    out[2, 2] = a22


@inline_kernel
def add3(a, out):
    """``out[:3, :3] += a`` for the nine scalars ``a`` (`mm3`)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    out[0, 0] += a00
    out[0, 1] += a01
    out[0, 2] += a02
    out[1, 0] += a10
    out[1, 1] += a11
    out[1, 2] += a12
    out[2, 0] += a20
    out[2, 1] += a21
    out[2, 2] += a22
