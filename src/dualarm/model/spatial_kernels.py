"""Compiled pieces of the spatial closed chain (docs/conventions.md, "The spatial
closed chain"), over arrays the arms' Pinocchio calls filled
(`SpatialArm.control_terms`), padded to the largest arm as
`dualarm.control.spatial_kernels` pads them:

* `skew3`, `cross3`, `upper_sym` and `spd_factor`: the small pieces these and the
  compiled control steps (`dualarm.control.spatial_kernels`) share;
* `log3_and_jlog3`: SO(3)'s logarithm and its Jacobian (Pinocchio's ``log3`` and
  ``Jlog3``, the same formulas and branches);
* `payload_terms`: the payload's Newton-Euler terms about its reference point
  (`SpatialSystem.payload_terms`);
* `chain_rate`: ``dy/dt`` of `SpatialSystem.pack`'s vector under given torques,
  the constrained formulation (`SpatialSystem.constrained_dynamics`, the KKT
  system with Baumgarte terms) solved through its Schur complement, which is
  eq. (9) in 6-D: ``(M_e + sum_k G_k^T Q_k G_k) Vdot = sum_k G_k^T Q_k u_k - b_e``,
  ``F_k = Q_k (u_k - G_k Vdot)`` (eq. 7) and ``qdd_k = M_k^-1 (tau_k - h_k - J_k^T F_k)``
  (eq. 1), with ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5) and
  ``u_k = J_k M_k^-1 (tau_k - h_k) + Jdot_k qd_k - Gdot_k V + k_v e'_k + k_p e_k``
  (``e_k``, ``e'_k``: grasp k's pose and twist errors, `SpatialSystem.closure_residual`).

The numpy forms are the reference; the tests hold these to them.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel
from .linalg import (
    cho_solve_into,
    cholesky,
    cholesky_into,
    matmul,
    matmul_into,
    matvec,
    matvec_into,
)

__all__ = ["skew3", "cross3", "upper_sym", "spd_factor", "log3_and_jlog3", "payload_terms",
           "arm_factors", "chain_rate", "chain_rate_factored", "warm_up"]

#: Below this angle (rad) `log3_and_jlog3` uses the series of its formulas.
SMALL_ANGLE = 1e-4


@kernel
def skew3(x):
    """``[x]x`` (3, 3): ``skew3(x) @ b = x x b``."""
    S = np.zeros((3, 3))
    S[0, 1] = -x[2]
    S[0, 2] = x[1]
    S[1, 0] = x[2]
    S[1, 2] = -x[0]
    S[2, 0] = -x[1]
    S[2, 1] = x[0]
    return S


@kernel
def cross3(a, b):
    """``a x b`` (3,)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@kernel
def log3_and_jlog3(R):
    """``r = log(R)`` (3,), the rotation vector (angle in [0, pi]), and ``Jlog3(R)``
    (3, 3), its Jacobian under ``R exp([d]x)`` (Pinocchio's ``log3`` and ``Jlog3``):
    ``I + [r]x / 2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [r]x^2`` at angle ``t``.

    Near pi (within 1e-2) the axis comes from the diagonal with the signs of the
    skew part, as Pinocchio's; below `SMALL_ANGLE` the series. The Jacobian's
    coefficients are written with ``(t/2) cot(t/2)`` rather than ``1 - cos t``,
    so they keep their digits at small angles (Pinocchio's lose up to ~1e-9 near
    ``t = 1e-4``)."""
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(max(c, -1.0), 1.0)
    t = np.arccos(c)
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    r = np.empty(3)
    if t < np.pi - 1e-2:
        k = t / np.sin(t) if t > SMALL_ANGLE else 1.0 + t * t / 6.0
        for i in range(3):
            r[i] = 0.5 * k * vee[i]
    else:
        beta = t * t / (1.0 - c)
        for i in range(3):
            x = (R[i, i] - c) * beta
            r[i] = (1.0 if vee[i] > 0 else -1.0) * (np.sqrt(x) if x > 0 else 0.0)
    S = skew3(r)
    if t > SMALL_ANGLE:
        # (t/2) cot(t/2) = t sin t / (2 (1 - cos t)), without the cancellation in 1 - cos t
        diag = 0.5 * t / np.tan(0.5 * t)
        alpha = (1.0 - diag) / (t * t)
    else:
        alpha = 1.0 / 12.0 + t * t / 720.0
        diag = 1.0 - t * t / 12.0
    Jl = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Jl[i, j] = alpha * r[i] * r[j] + 0.5 * S[i, j]
        Jl[i, i] += diag
    return r, Jl


@kernel
def payload_terms(mass, com, inertia, gravity, R, V):
    """``M_e`` (6, 6) and ``b_e`` (6,) with ``M_e Vdot + b_e`` the net wrench on the
    payload (Newton-Euler about its reference point, world axes;
    `SpatialSystem.payload_terms`); ``com`` (3,) and ``inertia`` (3, 3, about the
    c.m.) in body axes."""
    w = V[3:].copy()
    c = matvec(R, com)
    Sc = skew3(c)
    IO = matmul(matmul(R, inertia), R.T) - mass * matmul(Sc, Sc)
    Me = np.zeros((6, 6))
    for i in range(3):
        Me[i, i] = mass
    Me[:3, 3:] = -mass * Sc
    Me[3:, :3] = mass * Sc
    Me[3:, 3:] = IO
    be = np.empty(6)
    be[:3] = mass * cross3(w, cross3(w, c)) - mass * gravity
    be[3:] = cross3(w, matvec(IO, w)) - cross3(c, mass * gravity)
    return Me, be


@kernel
def upper_sym(A):
    """The symmetric matrix of ``A``'s upper triangle (CRBA fills only that one)."""
    n = A.shape[0]
    S = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            S[i, j] = S[j, i] = A[i, j]
    return S


@kernel
def spd_factor(A):
    """The lower Cholesky factor of a symmetric positive-definite ``A`` (`cholesky`),
    all NaN where ``A`` is not one: the simulator's guard then stops the run."""
    L, ok = cholesky(A)
    if not ok:
        L[:] = np.nan
    return L


@kernel
def _nan_if(ok, L):
    if not ok:
        for i in range(L.shape[0]):
            for j in range(L.shape[1]):
                L[i, j] = np.nan


@kernel
def arm_factors(Ms, Js, ns):
    """``(Ls, Minvs, JMis, Qs)``: per arm, padded (K, ...), the lower Cholesky factor
    ``L`` (n, n) of ``M`` (its upper triangle read, as CRBA fills it; all NaN where
    ``M`` is not positive definite, as `spd_factor`), ``M^-1`` (n, n), ``J M^-1``
    (6, n) and ``Q = (J M^-1 J^T)^-1`` (6, 6) (eq. 5 in 6-D): what the law
    (`dualarm.control.spatial_kernels.distribute`) and the plant (`chain_rate`)
    both need, computed once per evaluation."""
    K = ns.shape[0]
    nmax = Ms.shape[1]
    Ls = np.zeros((K, nmax, nmax))
    Minvs = np.zeros((K, nmax, nmax))
    JMis = np.zeros((K, 6, nmax))
    Qs = np.zeros((K, 6, 6))
    A6 = np.empty((6, 6))
    L6 = np.zeros((6, 6))
    X = np.empty((nmax, nmax))
    for k in range(K):  # loops written out: no call, no view per column
        n = ns[k]
        ok = True
        for j in range(n):  # Cholesky of M (its upper triangle: M[i, j] for i <= j)
            d = Ms[k, j, j]
            for m in range(j):
                d -= Ls[k, j, m] * Ls[k, j, m]
            if not d > 0.0:
                ok = False
                break
            d = np.sqrt(d)
            Ls[k, j, j] = d
            for i in range(j + 1, n):
                t = Ms[k, j, i]
                for m in range(j):
                    t -= Ls[k, i, m] * Ls[k, j, m]
                Ls[k, i, j] = t / d
        if not ok:
            for i in range(n):
                for j in range(n):
                    Ls[k, i, j] = np.nan
        # L^-1 (lower), then M^-1 = L^-T L^-1
        for j in range(n):
            for i in range(n):
                X[i, j] = 0.0
            X[j, j] = 1.0 / Ls[k, j, j]
            for i in range(j + 1, n):
                t = 0.0
                for m in range(j, i):
                    t -= Ls[k, i, m] * X[m, j]
                X[i, j] = t / Ls[k, i, i]
        for i in range(n):
            for j in range(i, n):
                t = 0.0
                for m in range(j, n):
                    t += X[m, i] * X[m, j]
                Minvs[k, i, j] = t
                Minvs[k, j, i] = t
        for r in range(6):  # J M^-1
            for j in range(n):
                t = 0.0
                for m in range(n):
                    t += Js[k, r, m] * Minvs[k, m, j]
                JMis[k, r, j] = t
        for r in range(6):  # J M^-1 J^T
            for c in range(r, 6):
                t = 0.0
                for m in range(n):
                    t += JMis[k, r, m] * Js[k, c, m]
                A6[r, c] = t
                A6[c, r] = t
        _nan_if(cholesky_into(A6, L6), L6)
        for j in range(6):  # Q = (L6 L6^T)^-1, column by column
            for i in range(6):
                t = 1.0 if i == j else 0.0
                for m in range(i):
                    t -= L6[i, m] * X[m, 0]
                X[i, 0] = t / L6[i, i]
            for i in range(5, -1, -1):
                t = X[i, 0]
                for m in range(i + 1, 6):
                    t -= L6[m, i] * Qs[k, m, j]
                Qs[k, i, j] = t / L6[i, i]
    return Ls, Minvs, JMis, Qs


@kernel
def chain_rate(y, Ms, hs, Js, jdqs, tool_p, tool_R, ns, tau, grasp_r, grasp_R, mass, com,
               inertia, gravity, kv, kp):
    """``(dy/dt, F)``: the rate of `SpatialSystem.pack`'s vector ``y`` (2 N + 18,) under
    every arm's torques ``tau`` (N,) (`SpatialSystem.rate`), and the grasp wrenches
    ``F`` (K, 6) (arm k's on the payload; world axes), by the module docstring's
    Schur complement of the KKT system with Baumgarte gains ``kv``, ``kp``.

    Per arm, padded to the largest (K, ...): ``Ms`` (upper triangles read), ``hs``
    (``C qd + g``), ``Js``, ``jdqs`` (``Jdot qd``), the tool's origin ``tool_p``
    (K, 3) and axes ``tool_R`` (K, 3, 3) at ``y``'s joints; ``ns`` (K,) joints per
    arm; the plant payload's ``grasp_r`` (K, 3), ``grasp_R`` (K, 3, 3), ``mass``,
    ``com``, ``inertia`` and ``gravity``."""
    Ls, _, JMis, Qs = arm_factors(Ms, Js, ns)
    return chain_rate_factored(y, Ls, JMis, Qs, hs, Js, jdqs, tool_p, tool_R, ns, tau,
                               grasp_r, grasp_R, mass, com, inertia, gravity, kv, kp)


@kernel
def chain_rate_factored(y, Ls, JMis, Qs, hs, Js, jdqs, tool_p, tool_R, ns, tau, grasp_r,
                        grasp_R, mass, com, inertia, gravity, kv, kp):
    """`chain_rate` with the arms' factors given (`arm_factors`'s ``Ls``, ``JMis``,
    ``Qs``)."""
    K = ns.shape[0]
    nmax = Ls.shape[1]
    N = 0
    for k in range(K):
        N += ns[k]
    p = y[2 * N:2 * N + 3]
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = y[2 * N + 3 + 3 * r + c]
    V = y[2 * N + 12:2 * N + 18]
    w0, w1, w2 = V[3], V[4], V[5]
    A, rhs = payload_terms(mass, com, inertia, gravity, R, V)
    for i in range(6):
        rhs[i] = -rhs[i]
    us = np.empty((K, 6))
    rhos = np.empty((K, 3))
    GQ = np.empty((6, 6))
    Rt = np.empty((3, 3))
    E = np.empty((3, 3))
    b = np.empty(nmax)
    o = 0
    for k in range(K):
        n = ns[k]
        J = Js[k, :, :n]
        JMi = JMis[k, :, :n]
        Q = Qs[k]
        rho = rhos[k]
        matvec_into(R, grasp_r[k], rho)
        u = us[k]
        for i in range(n):
            b[i] = tau[o + i] - hs[k, i]
        matvec_into(JMi, b[:n], u)  # J M^-1 (tau - h) ...
        # ... + Jdot qd - Gdot V: Gdot V = (w x (w x rho), 0)
        c0 = w1 * rho[2] - w2 * rho[1]
        c1 = w2 * rho[0] - w0 * rho[2]
        c2 = w0 * rho[1] - w1 * rho[0]
        u[0] += jdqs[k, 0] - (w1 * c2 - w2 * c1)
        u[1] += jdqs[k, 1] - (w2 * c0 - w0 * c2)
        u[2] += jdqs[k, 2] - (w0 * c1 - w1 * c0)
        for i in range(3, 6):
            u[i] += jdqs[k, i]
        # Baumgarte: the grasp's pose error and twist error J qd - G V (closure_residual),
        # G V = (v + w x rho, w)
        matmul_into(R, grasp_R[k], Rt)
        matmul_into(tool_R[k], Rt.T, E)
        e_rot, _ = log3_and_jlog3(E)
        for i in range(6):
            t = 0.0
            for j in range(n):
                t += J[i, j] * y[N + o + j]
            t -= V[i]
            if i < 3:
                u[i] += kp * (tool_p[k, i] - p[i] - rho[i]) + kv * (t - (c0, c1, c2)[i])
            else:
                u[i] += kp * e_rot[i - 3] + kv * t
        # G^T Q: G = [[I, -[rho]x], [0, I]], so G^T = [[I, 0], [[rho]x, I]]
        for i in range(3):
            for j in range(6):
                GQ[i, j] = Q[i, j]
        for i in range(3):
            for j in range(6):
                GQ[3 + i, j] = Q[3 + i, j] + (rho[(i + 1) % 3] * Q[(i + 2) % 3, j]
                                              - rho[(i + 2) % 3] * Q[(i + 1) % 3, j])
        for i in range(6):  # A += G^T Q G, rhs += G^T Q u
            t = 0.0
            for j in range(6):
                t += GQ[i, j] * u[j]
            rhs[i] += t
            for j in range(3):
                A[i, j] += GQ[i, j]
            for j in range(3):  # (G^T Q G)[:, 3 + j] = GQ[:, 3 + j] - GQ[:, :3] [rho]x[:, j]
                t = GQ[i, 3 + j]
                t -= GQ[i, (j + 1) % 3] * rho[(j + 2) % 3] - GQ[i, (j + 2) % 3] * rho[(j + 1) % 3]
                A[i, 3 + j] += t
        o += n
    L6 = np.zeros((6, 6))
    for i in range(6):
        for j in range(i):
            A[i, j] = A[j, i]  # the upper triangle, as spd_factor(upper_sym(A))
    _nan_if(cholesky_into(A, L6), L6)
    Vdot = np.empty(6)
    cho_solve_into(L6, rhs, Vdot)
    out = np.empty(y.size)
    for i in range(N):
        out[i] = y[N + i]
    F = np.empty((K, 6))
    d = np.empty(6)
    o = 0
    for k in range(K):
        n = ns[k]
        rho = rhos[k]
        # u - G Vdot: G Vdot = (Vdot_v - rho x Vdot_w ... ) = (Vdot_v + Vdot_w x rho, Vdot_w)
        d[0] = us[k, 0] - (Vdot[0] + Vdot[4] * rho[2] - Vdot[5] * rho[1])
        d[1] = us[k, 1] - (Vdot[1] + Vdot[5] * rho[0] - Vdot[3] * rho[2])
        d[2] = us[k, 2] - (Vdot[2] + Vdot[3] * rho[1] - Vdot[4] * rho[0])
        for i in range(3, 6):
            d[i] = us[k, i] - Vdot[i]
        matvec_into(Qs[k], d, F[k])  # eq. (7)
        for i in range(n):
            t = tau[o + i] - hs[k, i]
            for j in range(6):
                t -= Js[k, j, i] * F[k, j]
            b[i] = t
        cho_solve_into(Ls[k, :n, :n], b[:n], b[:n])  # eq. (1)
        for i in range(n):
            out[N + o + i] = b[i]
        o += n
    for i in range(3):
        out[2 * N + i] = V[i]
    for r in range(3):  # [w]x R, row by row
        for c in range(3):
            out[2 * N + 3 + 3 * r + c] = (V[3 + (r + 1) % 3] * R[(r + 2) % 3, c]
                                           - V[3 + (r + 2) % 3] * R[(r + 1) % 3, c])
    for i in range(6):
        out[2 * N + 12 + i] = Vdot[i]
    return out, F


def warm_up() -> None:
    """Compile (or load) the kernels for the argument types the simulator passes, on
    made-up arrays of two 7-joint arms (the package's build calls this,
    `dualarm.study.kernel_cache`)."""
    K, n = 2, 7
    rng = np.random.default_rng(0)
    y = np.zeros(4 * n + 18)
    y[4 * n + 3:4 * n + 12] = np.eye(3).ravel()
    Ms = np.stack([np.eye(n)] * K)
    Js = rng.standard_normal((K, 6, n))
    chain_rate(y, Ms, np.zeros((K, n)), Js, np.zeros((K, 6)), np.zeros((K, 3)),
               np.stack([np.eye(3)] * K), np.full(K, n, dtype=np.int64), np.zeros(K * n),
               np.zeros((K, 3)), np.stack([np.eye(3)] * K), 1.0, np.zeros(3), np.eye(3),
               np.array([0.0, 0.0, -9.81]), 20.0, 100.0)
    log3_and_jlog3(np.eye(3))
