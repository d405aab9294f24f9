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
from .linalg import cho_solve, cho_solve_jt, cholesky, matmul, matmul_tn, matvec

__all__ = ["skew3", "cross3", "upper_sym", "spd_factor", "log3_and_jlog3", "payload_terms",
           "chain_rate", "warm_up"]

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
    K = ns.shape[0]
    nmax = Ms.shape[1]
    N = 0
    for k in range(K):
        N += ns[k]
    p = y[2 * N:2 * N + 3]
    R = y[2 * N + 3:2 * N + 12].reshape(3, 3)
    V = y[2 * N + 12:2 * N + 18]
    w = V[3:].copy()
    A, rhs = payload_terms(mass, com, inertia, gravity, R, V)
    rhs = -rhs
    Ls = np.zeros((K, nmax, nmax))
    Qs = np.zeros((K, 6, 6))
    us = np.zeros((K, 6))
    Gs = np.zeros((K, 6, 6))
    o = 0
    for k in range(K):
        n = ns[k]
        L = spd_factor(upper_sym(Ms[k, :n, :n]))
        J = Js[k, :, :n]
        MiJT = cho_solve_jt(L, J)  # M^-1 J^T (n, 6)
        Q = cho_solve_jt(spd_factor(upper_sym(matmul(J, MiJT))), np.eye(6))  # eq. (5) in 6-D
        rho = matvec(R, grasp_r[k])
        G = np.eye(6)
        G[:3, 3:] = -skew3(rho)
        u = matvec(MiJT.T, tau[o:o + n] - hs[k, :n]) + jdqs[k]
        u[:3] -= cross3(w, cross3(w, rho))  # - Gdot V
        # Baumgarte: the grasp's pose error and twist error (closure_residual)
        Rt = matmul(R, grasp_R[k])
        e_rot, _ = log3_and_jlog3(matmul(tool_R[k], Rt.T))
        e_v = matvec(J, y[N + o:N + o + n]) - matvec(G, V)
        for i in range(3):
            u[i] += kp * (tool_p[k, i] - p[i] - rho[i]) + kv * e_v[i]
            u[3 + i] += kp * e_rot[i] + kv * e_v[3 + i]
        GQ = matmul_tn(G, Q)
        A += matmul(GQ, G)
        rhs += matvec(GQ, u)
        Ls[k, :n, :n] = L
        Qs[k], us[k], Gs[k] = Q, u, G
        o += n
    Vdot = cho_solve(spd_factor(upper_sym(A)), rhs)
    out = np.empty(y.size)
    out[:N] = y[N:2 * N]
    F = np.empty((K, 6))
    o = 0
    for k in range(K):
        n = ns[k]
        F[k] = matvec(Qs[k], us[k] - matvec(Gs[k], Vdot))  # eq. (7)
        b = tau[o:o + n] - hs[k, :n] - matvec(Js[k, :, :n].T, F[k])
        out[N + o:N + o + n] = cho_solve(Ls[k, :n, :n], b)  # eq. (1)
        o += n
    out[2 * N:2 * N + 3] = V[:3]
    for r in range(3):  # [w]x R, row by row
        for c in range(3):
            out[2 * N + 3 + 3 * r + c] = (w[(r + 1) % 3] * R[(r + 2) % 3, c]
                                           - w[(r + 2) % 3] * R[(r + 1) % 3, c])
    out[2 * N + 12:] = Vdot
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
