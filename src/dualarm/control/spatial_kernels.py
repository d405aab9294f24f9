"""Compiled steps of the spatial controllers `SpatialComputedTorque` and
`SpatialReducedAdaptive` (least-squares distribution), over the arms' terms
(`compiled_arrays`: compiled from the arms' tables, `dualarm.model.spatial_rnea`;
or Pinocchio's, `arm_arrays`), padded to the largest arm. The full-order law's
are in `dualarm.control.spatial_full_kernels`.

The numpy forms (`dualarm.control.spatial`, `dualarm.control.spatial_adaptive`,
`dualarm.model.spatial_chain`, `dualarm.model.spatial_regressor`) are the
reference: these kernels compute the same equations (with Cholesky factorisations
and null-space bases by Gram-Schmidt or written out where numpy uses LU and the SVD:
the same numbers to rounding), and the tests hold them to each other. Per arm ``k``:

* ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5 in 6-D), ``G_k``, the drift
  ``Jdot_k qd_k - Gdot_k V - J_k M_k^-1 h_k`` and the torque map
  ``A Vdot + w0 = E tau`` (eq. 9 in 6-D, `SpatialSystem.torque_map`);
* eq. (15) with 6-D wrenches and, for a redundant arm, its self-motion rows
  (`dualarm.control.spatial.redundant_least_squares`);
* Slotine-Li's errors in SE(3) (erratum 5, `slotine_li_se3`) and the payload's
  10-parameter regressor (eq. 10 in 6-D, `payload_regressor`), with the wrench
  ``f = Y p^`` (eq. 12) and ``dp^/dt = -Gamma^-1 Y^T s`` (eq. 13).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model.jit import kernel
from ..model.linalg import (
    cho_solve_into,
    cho_solve_jt,
    cholesky_into,
    matmul,
    matmul_into,
    matvec,
    matvec_into,
)
from ..model.spatial_kernels import arm_factors, payload_terms, skew3, spd_factor
from ..model.spatial_rnea import (
    stack_tables,
    stacked_terms,
)

__all__ = ["MODE_CT", "MODE_ARMS", "MODE_GRAVITY", "LAW_CT", "LAW_REDUCED", "LAW_FULL",
           "SpatialLaw",
           "internal_rule", "grasp_transpose", "grasp_metric", "internal_rows", "internal_part",
           "squeeze_wrench",
           "StepConstants", "step_constants",
           "joint_arrays", "arm_arrays", "compiled_arrays", "factored", "contiguous", "distribute",
           "distribute_factored", "payload_regressor",
           "reduced_adaptive_step", "computed_torque_step", "warm_up"]

#: What the payload rows of eq. (15) ask (`distribute`): computed torque's
#: ``E tau = A a + w0``; the reduced law with the arms' terms from the model,
#: ``E tau = f + sum_k G_k^T Q_k (G_k a - drift_k)``; the reduced law with the arms'
#: gravity compensated, ``tau = g + tau'`` with ``E tau' = f``.
MODE_CT = 0
MODE_ARMS = 1
MODE_GRAVITY = 2

#: The laws a compiled spatial closed loop runs (`SpatialLaw.law`):
#: `SpatialComputedTorque`'s, `SpatialReducedAdaptive`'s (least squares) and
#: `SpatialFullAdaptive`'s (least-norm grasp wrenches).
LAW_CT = 0
LAW_REDUCED = 1
LAW_FULL = 2


@kernel
def _inertia_columns_into(x, L):
    """``L(x)`` (3, 6) with ``I x = L(x) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``, into ``L``."""
    for i in range(3):
        for j in range(6):
            L[i, j] = 0.0
    L[0, 0] = x[0]
    L[0, 1] = x[1]
    L[0, 3] = x[2]
    L[1, 1] = x[0]
    L[1, 2] = x[1]
    L[1, 4] = x[2]
    L[2, 3] = x[0]
    L[2, 4] = x[1]
    L[2, 5] = x[2]


@kernel
def _cross_columns_into(w, L, out):
    """``[w]x L`` (3, c) into ``out``: each column's cross product with ``w``."""
    for j in range(L.shape[1]):
        out[0, j] = w[1] * L[2, j] - w[2] * L[1, j]
        out[1, j] = w[2] * L[0, j] - w[0] * L[2, j]
        out[2, j] = w[0] * L[1, j] - w[1] * L[0, j]


@kernel
def payload_regressor(R, V, V_r, a, gravity):
    """``Y (6, 10)`` with ``Y p = M_e a + C_e(R, V) V_r + g_e`` (eq. 10 in 6-D; the
    numpy form is `dualarm.model.spatial_regressor.payload_regressor`)."""
    out = np.empty((6, 10))
    payload_regressor_into(R, V, V_r, a, gravity, out, np.empty((6, 10)),
                           np.empty((9, 3)), np.empty((3, 3, 6)))
    return out


@kernel
def payload_regressor_into(R, V, V_r, a, gravity, out, Y, u, L):
    """`payload_regressor` into ``out`` (6, 10), with scratch ``Y`` (6, 10), ``u``
    (9, 3) and ``L`` (3, 3, 6). With ``[a]x [b]x = b a^T - (a . b) I``, in body axes:
    ``Y[:3, 0] = a_v - g``, ``Y[:3, 1:4] = [a_w]x + ([w_r]x [w]x + [w]x [w_r]x) / 2``,
    ``Y[3:, 1:4] = -[a_v]x - ([v_r]x [w]x + [w x v_r]x) / 2 + [w_r]x [v]x / 2 + [g]x``,
    ``Y[3:, 4:] = L(a_w) + ([w]x L(w_r) - L(w x w_r) + [w_r]x L(w)) / 2``; then both
    halves rotated to world axes."""
    for i in range(3):  # v, w, v_r, w_r, a_v, a_w, g in body axes: R^T x
        u[0, i] = R[0, i] * V[0] + R[1, i] * V[1] + R[2, i] * V[2]
        u[1, i] = R[0, i] * V[3] + R[1, i] * V[4] + R[2, i] * V[5]
        u[2, i] = R[0, i] * V_r[0] + R[1, i] * V_r[1] + R[2, i] * V_r[2]
        u[3, i] = R[0, i] * V_r[3] + R[1, i] * V_r[4] + R[2, i] * V_r[5]
        u[4, i] = R[0, i] * a[0] + R[1, i] * a[1] + R[2, i] * a[2]
        u[5, i] = R[0, i] * a[3] + R[1, i] * a[4] + R[2, i] * a[5]
        u[6, i] = R[0, i] * gravity[0] + R[1, i] * gravity[1] + R[2, i] * gravity[2]
    v, w, vr, wr, av, aw, g = u[0], u[1], u[2], u[3], u[4], u[5], u[6]
    wxvr, wxwr = u[7], u[8]
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        wxvr[i] = w[j] * vr[k] - w[k] * vr[j]
        wxwr[i] = w[j] * wr[k] - w[k] * wr[j]
    w_wr = w[0] * wr[0] + w[1] * wr[1] + w[2] * wr[2]
    vr_w = vr[0] * w[0] + vr[1] * w[1] + vr[2] * w[2]
    wr_v = wr[0] * v[0] + wr[1] * v[1] + wr[2] * v[2]
    for i in range(6):
        for j in range(10):
            Y[i, j] = 0.0
    for i in range(3):
        Y[i, 0] = av[i] - g[i]
        for j in range(3):
            d = 1.0 if i == j else 0.0
            # [wr][w] + [w][wr] = w wr^T + wr w^T - 2 (w . wr) I
            Y[i, 1 + j] = 0.5 * (w[i] * wr[j] + wr[i] * w[j] - 2.0 * w_wr * d)
            # -0.5 [vr][w] + 0.5 [wr][v] = -0.5 (w vr^T - (vr . w) I) + 0.5 (v wr^T - (wr . v) I)
            Y[3 + i, 1 + j] = 0.5 * (-(w[i] * vr[j] - vr_w * d) + (v[i] * wr[j] - wr_v * d))
    for x, sign, rows in ((aw, 1.0, 0), (av, -1.0, 3), (wxvr, -0.5, 3), (g, 1.0, 3)):
        Y[rows + 0, 2] -= sign * x[2]  # + sign [x]x
        Y[rows + 0, 3] += sign * x[1]
        Y[rows + 1, 1] += sign * x[2]
        Y[rows + 1, 3] -= sign * x[0]
        Y[rows + 2, 1] -= sign * x[1]
        Y[rows + 2, 2] += sign * x[0]
    _inertia_columns_into(aw, L[0])
    for i in range(3):
        for j in range(6):
            Y[3 + i, 4 + j] = L[0, i, j]
    _inertia_columns_into(wr, L[0])
    _cross_columns_into(w, L[0], L[1])  # [w]x L(w_r)
    _inertia_columns_into(w, L[0])
    _cross_columns_into(wr, L[0], L[2])  # [w_r]x L(w)
    _inertia_columns_into(wxwr, L[0])
    for i in range(3):
        for j in range(6):
            Y[3 + i, 4 + j] += 0.5 * (L[1, i, j] - L[0, i, j] + L[2, i, j])
    for h in range(2):  # to world axes
        for i in range(3):
            for j in range(10):
                out[3 * h + i, j] = (R[i, 0] * Y[3 * h, j] + R[i, 1] * Y[3 * h + 1, j]
                                     + R[i, 2] * Y[3 * h + 2, j])


@kernel
def _spd_inv(A):
    """``A^-1`` of a symmetric positive-definite ``A`` (Cholesky)."""
    return cho_solve_jt(spd_factor(A), np.eye(A.shape[0]))


@kernel
def _null_basis(J):
    """An orthonormal basis (rows, (n - 6, n)) of ``J``'s null space, ``J`` (6, n)
    of full row rank: the columns of the projector ``N = I - J^T (J J^T)^-1 J`` by
    Gram-Schmidt with pivoting (the largest remaining column first; ``N`` has rank
    ``n - 6``). Any basis gives the same self-motion rows' solution set (only its
    span enters), so this stands for numpy's SVD rows of the reference form at a
    fraction of the cost."""
    n = J.shape[1]
    Z = np.zeros((n - 6, n))
    _null_basis_into(J, Z, np.empty((n, n)), np.empty((6, 6)), np.zeros((6, 6)),
                     np.empty((6, n)), np.empty(n))
    return Z


@kernel
def _null_basis_into(J, Z, Nm, A6, L6, X, v):
    """`_null_basis` into ``Z`` (n - 6, n), with scratch ``Nm`` (n, n), ``A6``, ``L6``
    (6, 6), ``X`` (6, n) and ``v`` (n,)."""
    n = J.shape[1]
    for r in range(6):  # J J^T
        for c in range(r, 6):
            t = 0.0
            for m in range(n):
                t += J[r, m] * J[c, m]
            A6[r, c] = t
            A6[c, r] = t
    ok = cholesky_into(A6, L6)
    for j in range(n):  # X = (J J^T)^-1 J, column by column (loops written out)
        for i in range(6):
            t = J[i, j] if ok else np.nan
            for m in range(i):
                t -= L6[i, m] * v[m]
            v[i] = t / L6[i, i]
        for i in range(5, -1, -1):
            t = v[i]
            for m in range(i + 1, 6):
                t -= L6[m, i] * v[m]
            v[i] = t / L6[i, i]
        for i in range(6):
            X[i, j] = v[i]
    for i in range(n):  # N = I - J^T X
        for j in range(n):
            t = 1.0 if i == j else 0.0
            for m in range(6):
                t -= J[m, i] * X[m, j]
            Nm[i, j] = t
    for i in range(n - 6):
        best, jb = -1.0, 0
        for j in range(n):  # the column with most left after the vectors so far
            nn = 0.0
            for r in range(n):
                nn += Nm[r, j] * Nm[r, j]
            if nn > best:
                best, jb = nn, j
        d = np.sqrt(best)
        for r in range(n):
            v[r] = Nm[r, jb] / d
            Z[i, r] = v[r]
        for j in range(n):  # remove v from every column
            d = 0.0
            for r in range(n):
                d += v[r] * Nm[r, j]
            for r in range(n):
                Nm[r, j] -= d * v[r]


@kernel
def grasp_transpose(R, grasp_r):
    """``G^T = [G_1^T ... G_K^T]`` (6, 6K) at payload axes ``R``, grasp origins
    ``grasp_r`` (K, 3) in the payload's frame
    (`dualarm.control.spatial_internal.grasp_transpose`)."""
    K = grasp_r.shape[0]
    Gt = np.zeros((6, 6 * K))
    for k in range(K):
        rho = matvec(R, grasp_r[k])
        for i in range(6):
            Gt[i, 6 * k + i] = 1.0
        Gt[3:, 6 * k:6 * k + 3] = skew3(rho)  # (-[rho]x)^T
    return Gt


@kernel
def grasp_metric(R, grasp_r):
    """``(r (K, 3), l2)``: the grasp origins in world axes at payload axes ``R`` and
    the internal-wrench metric's ``l^2``, their mean squared distance from their
    centroid (1 if zero) (`dualarm.control.spatial_internal`'s ``W``)."""
    K = grasp_r.shape[0]
    r = np.empty((K, 3))
    for k in range(K):
        r[k] = matvec(R, grasp_r[k])
    c = np.zeros(3)
    for k in range(K):
        c += r[k] / K
    l2 = 0.0
    for k in range(K):
        d = r[k] - c
        l2 += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / K
    if not l2 > 0:
        l2 = 1.0
    return r, l2


@kernel
def internal_rows(R, grasp_r):
    """``B`` (6K - 6, 6K) with ``B F = 0`` exactly when the grasp wrenches ``F`` (6K,)
    have no internal part: ``N^T W``, ``W = blockdiag(I_3, I_3 / l^2)`` per grasp
    (`dualarm.control.spatial_internal.internal_rows`), with ``N`` a basis of the
    null space of ``G^T`` written out instead of numpy's SVD (the same rows up to an
    invertible combination, so the same constraints ``B F = B F_I`` and the same
    least-squares torques to rounding): column block ``k = 2..K`` has ``I_6`` in
    grasp k's rows and ``-G_1^-T G_k^T = -[[I, 0], [[d_k]x, I]]`` in grasp 1's,
    ``d_k = rho_k - rho_1``, since ``G_k^T = [[I, 0], [[rho_k]x, I]]``. Row block
    ``k - 1`` of ``B`` is therefore ``[[-I, [d_k]x / l^2], [0, -I / l^2]]`` at grasp 1
    and ``blockdiag(I, I / l^2)`` at grasp k."""
    K = grasp_r.shape[0]
    r, l2 = grasp_metric(R, grasp_r)
    B = np.zeros((6 * K - 6, 6 * K))
    for k in range(1, K):
        o = 6 * (k - 1)
        D = skew3(r[k] - r[0])
        for i in range(3):
            B[o + i, i] = -1.0
            B[o + 3 + i, 3 + i] = -1.0 / l2
            B[o + i, 6 * k + i] = 1.0
            B[o + 3 + i, 6 * k + 3 + i] = 1.0 / l2
            for j in range(3):
                B[o + i, 3 + j] = D[i, j] / l2
    return B


@kernel
def internal_part(R, grasp_r, F):
    """The internal part (K, 6) of the grasp wrenches ``F`` (K, 6) at payload axes ``R``:
    ``F - G_W^+ G^T F`` with ``G_W^+ = W^-1 G (G^T W^-1 G)^-1``
    (`dualarm.control.spatial_internal.internal_wrench`, its metric ``W``)."""
    K = grasp_r.shape[0]
    Gt = grasp_transpose(R, grasp_r)
    _, l2 = grasp_metric(R, grasp_r)
    wi = np.empty(6 * K)  # W^-1's diagonal
    for j in range(6 * K):
        wi[j] = 1.0 if j % 6 < 3 else l2
    A = np.zeros((6, 6))  # G^T W^-1 G
    for i in range(6):
        for j in range(6):
            t = 0.0
            for m in range(6 * K):
                t += Gt[i, m] * wi[m] * Gt[j, m]
            A[i, j] = t
    f = matvec(Gt, F.ravel().copy())
    x = np.linalg.solve(A, f)
    out = F.copy()
    for k in range(K):
        for i in range(6):
            m = 6 * k + i
            t = 0.0
            for j in range(6):
                t += Gt[j, m] * x[j]
            out[k, i] -= wi[m] * t
    return out


@kernel
def squeeze_wrench(R, grasp_r, squeeze):
    """Grasp wrenches (K, 6) squeezing a two-arm grasp by ``squeeze`` N along the line
    from grasp 1 to grasp 2 (zero for another K or no squeeze;
    `dualarm.control.spatial_internal.squeeze_wrench`)."""
    K = grasp_r.shape[0]
    F = np.zeros((K, 6))
    if squeeze != 0 and K == 2:
        d = matvec(R, grasp_r[1] - grasp_r[0])
        u = d / np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        F[0, :3] = squeeze * u
        F[1, :3] = -squeeze * u
    return F


@kernel
def distribute(Ms, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref, has_ref, wq, mass, com,
               inertia, gravity, R, V, a, f, mode, internal, squeeze):
    """Every arm's torques (N,) for the payload acceleration ``a`` (6,), and the
    payload rows' wrench ``w`` (6,) (`MODE_CT`, `MODE_ARMS`, `MODE_GRAVITY`).

    ``Ms`` (K, n, n) (the mass matrices' upper triangles are read), ``hs``, ``gs``
    (K, n) (``C qd + g`` and ``g``), ``Js`` (K, 6, n),
    ``jdqs`` (K, 6), ``qs``, ``qds`` (K, n) (`arm_arrays`), ``ns`` (K,) joints per
    arm, ``grasp_r`` (K, 3) the grasp origins in the payload's frame, ``q_ref``
    (K, n) the posture (``has_ref`` False: the self-motion damped only), ``wq``
    the posture's bandwidth (rad/s); the payload's ``mass``, ``com`` (3,),
    ``inertia`` (3, 3, about its c.m., body axes), ``gravity`` (3,), pose ``R``
    and twist ``V``; ``f`` (6,) the law's wrench
    (unused by `MODE_CT`)."""
    Ls, Minvs, JMis, Qs = arm_factors(Ms, Js, ns)
    return distribute_factored(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r,
                               q_ref, has_ref, wq, mass, com, inertia, gravity, R, V, a, f,
                               mode, internal, squeeze)


@kernel
def distribute_factored(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref,
                        has_ref, wq, mass, com, inertia, gravity, R, V, a, f, mode, internal,
                        squeeze):
    """`distribute` with the arms' factors given (`dualarm.model.spatial_kernels.arm_factors`'s
    ``Minvs``, ``JMis``, ``Qs``)."""
    K = ns.shape[0]
    nmax = Minvs.shape[1]
    N = 0
    extra = 0
    for k in range(K):
        N += ns[k]
        extra += max(ns[k] - 6, 0)
    w0_, w1_, w2_ = V[3], V[4], V[5]
    # the payload about its reference point, world axes (SpatialSystem.payload_terms)
    A, w0 = payload_terms(mass, com, inertia, gravity, R, V)
    n_int = 6 * K - 6 if internal else 0
    m = 6 + n_int + extra
    rows = np.zeros((m, N))
    rhs = np.zeros(m)
    wsum = np.zeros(6)
    if internal:
        B = internal_rows(R, grasp_r)
        BF = matvec(B, squeeze_wrench(R, grasp_r, squeeze).ravel())  # B F_I
    else:
        B = np.zeros((0, 6 * K))
        BF = np.zeros(0)
    rho = np.empty(3)
    drift = np.empty(6)
    Ga = np.empty(6)
    c0 = np.empty(6)
    t6 = np.empty(6)
    GQ = np.empty((6, 6))
    QJ = np.empty((6, nmax))
    BQ = np.empty((n_int, 6))
    P = np.empty((nmax, nmax))
    r = np.empty(nmax)
    qdd = np.empty(nmax)
    Z = np.empty((max(nmax - 6, 1), nmax))
    Nm = np.empty((nmax, nmax))
    A6 = np.empty((6, 6))
    L6 = np.zeros((6, 6))
    X = np.empty((6, nmax))
    v = np.empty(nmax)
    o = 0
    ri = 6 + n_int
    for k in range(K):
        n = ns[k]
        J = Js[k, :, :n]
        h = hs[k, :n]
        Minv = Minvs[k, :n, :n]
        JMi = JMis[k, :, :n]
        Q = Qs[k]
        matvec_into(R, grasp_r[k], rho)
        # drift = Jdot qd - Gdot V - J M^-1 h, Gdot V = (w x (w x rho), 0)
        matvec_into(JMi, h, t6)
        e0 = w1_ * rho[2] - w2_ * rho[1]
        e1 = w2_ * rho[0] - w0_ * rho[2]
        e2 = w0_ * rho[1] - w1_ * rho[0]
        drift[0] = jdqs[k, 0] - (w1_ * e2 - w2_ * e1) - t6[0]
        drift[1] = jdqs[k, 1] - (w2_ * e0 - w0_ * e2) - t6[1]
        drift[2] = jdqs[k, 2] - (w0_ * e1 - w1_ * e0) - t6[2]
        for i in range(3, 6):
            drift[i] = jdqs[k, i] - t6[i]
        # G^T Q with G = [[I, -[rho]x], [0, I]]: G^T = [[I, 0], [[rho]x, I]]
        for i in range(3):
            for j in range(6):
                GQ[i, j] = Q[i, j]
                GQ[3 + i, j] = Q[3 + i, j] + (rho[(i + 1) % 3] * Q[(i + 2) % 3, j]
                                              - rho[(i + 2) % 3] * Q[(i + 1) % 3, j])
        for i in range(6):  # A += G^T Q G
            for j in range(3):
                A[i, j] += GQ[i, j]
                A[i, 3 + j] += GQ[i, 3 + j] - (GQ[i, (j + 1) % 3] * rho[(j + 2) % 3]
                                               - GQ[i, (j + 2) % 3] * rho[(j + 1) % 3])
        # G a = (a_v + a_w x rho, a_w)
        Ga[0] = a[0] + a[4] * rho[2] - a[5] * rho[1]
        Ga[1] = a[1] + a[5] * rho[0] - a[3] * rho[2]
        Ga[2] = a[2] + a[3] * rho[1] - a[4] * rho[0]
        for i in range(3, 6):
            Ga[i] = a[i]
        for i in range(6):
            s0 = 0.0
            s1 = 0.0
            for j in range(6):
                s0 += GQ[i, j] * drift[j]
                s1 += GQ[i, j] * (Ga[j] - drift[j])
            w0[i] -= s0
            wsum[i] += s1
        matmul_into(GQ, JMi, rows[:6, o:o + n])
        matmul_into(Q, JMi, QJ[:, :n])
        for i in range(6):
            c0[i] = drift[i] - Ga[i]
        if internal:  # B F = B F_I with F_k = Q_k (J_k M_k^-1 (tau_k + tau0_k) + drift_k - G_k a)
            Bk = B[:, 6 * k:6 * k + 6]
            matmul_into(Bk, Q, BQ)
            matmul_into(BQ, JMi, rows[6:6 + n_int, o:o + n])
            if mode == MODE_GRAVITY:  # tau0 = g
                for i in range(6):
                    t = 0.0
                    for j in range(n):
                        t += JMi[i, j] * gs[k, j]
                    t6[i] = c0[i] + t
            else:
                for i in range(6):
                    t6[i] = c0[i]
            for i in range(n_int):
                t = 0.0
                for j in range(6):
                    t += BQ[i, j] * t6[j]
                BF[i] -= t
        if n > 6:  # the self-motion rows of a redundant arm
            Pk = P[:n, :n]
            matmul_into(JMi.T, QJ[:, :n], Pk)  # P = M^-1 - (J M^-1)^T Q J M^-1
            for i in range(n):
                for j in range(n):
                    Pk[i, j] = Minv[i, j] - Pk[i, j]
            matvec_into(Q, c0, t6)  # r = -M^-1 h - (J M^-1)^T Q (drift - G a)
            for i in range(n):
                t = 0.0
                for j in range(n):
                    t -= Minv[i, j] * h[j]
                for j in range(6):
                    t -= JMi[j, i] * t6[j]
                if mode == MODE_GRAVITY:
                    for j in range(n):
                        t += Pk[i, j] * gs[k, j]
                r[i] = t
            for i in range(n):
                if has_ref:
                    qdd[i] = -wq * wq * (qs[k, i] - q_ref[k, i]) - 2 * wq * qds[k, i]
                else:
                    qdd[i] = -2 * wq * qds[k, i]
                qdd[i] -= r[i]
            Zk = Z[:n - 6, :n]
            _null_basis_into(J, Zk, Nm[:n, :n], A6, L6, X[:, :n], v[:n])
            matmul_into(Zk, Pk, rows[ri:ri + n - 6, o:o + n])
            matvec_into(Zk, qdd[:n], rhs[ri:ri + n - 6])
            ri += n - 6
        o += n
    if mode == MODE_CT:
        w = matvec(A, a)
        for i in range(6):
            w[i] += w0[i]
    elif mode == MODE_ARMS:
        w = f + wsum
    else:
        w = f.copy()
    for i in range(6):
        rhs[i] = w[i]
    for i in range(n_int):
        rhs[6 + i] = BF[i]
    NN = np.empty((m, m))
    for i in range(m):  # rows rows^T (loops written out)
        for j in range(i, m):
            t = 0.0
            for c in range(N):
                t += rows[i, c] * rows[j, c]
            NN[i, j] = t
            NN[j, i] = t
    LN = np.zeros((m, m))
    if not cholesky_into(NN, LN):
        LN[:] = np.nan
    cho_solve_into(LN, rhs, rhs)
    tau = np.empty(N)
    for c in range(N):
        t = 0.0
        for i in range(m):
            t += rows[i, c] * rhs[i]
        tau[c] = t
    if mode == MODE_GRAVITY:
        o = 0
        for k in range(K):
            for i in range(ns[k]):
                tau[o + i] += gs[k, i]
            o += ns[k]
    return tau, w


@kernel
def _slotine_li(p, R, V, p_d, V_d, Vdot_d, E, eR, Jlog, lam):
    """Erratum 5's errors in SE(3) (`dualarm.control.spatial.slotine_li_se3`):
    ``(e, s, V_r, Vdot_r)``; ``E = R R_d^T``, ``eR = log E`` and ``Jlog`` Pinocchio's
    ``Jlog3(E)`` (so ``J_l^-1 = Jlog E^T``)."""
    wd = matvec(E, V_d[3:])
    wE = V[3:] - wd
    eR_dot = matvec(matmul(Jlog, E.T), wE)
    ep = p - p_d
    V_r = np.empty(6)
    V_r[:3] = V_d[:3] - lam * ep
    V_r[3:] = wd - lam * eR
    Vdot_r = np.empty(6)
    Vdot_r[:3] = Vdot_d[:3] - lam * (V[:3] - V_d[:3])
    Vdot_r[3:] = matvec(skew3(wE), wd) + matvec(E, Vdot_d[3:]) - lam * eR_dot
    e = np.empty(6)
    e[:3] = ep
    e[3:] = eR
    return e, V - V_r, V_r, Vdot_r


@kernel
def reduced_adaptive_step(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref,
                          has_ref, wq, mass, com, inertia, gravity, p, R, V, p_d, V_d, Vdot_d,
                          E, eR, Jlog, lam, c_hat, gamma, adapt, mode, internal, squeeze):
    """One step of `SpatialReducedAdaptive` (least squares, or the internal-wrench rule:
    `distribute`): ``(tau (N,), c_dot (10,), f (6,), s (6,))``. ``mass, com, inertia``
    are the model's payload (for the torque map's arm terms; the law's payload is the
    estimate ``c_hat``); ``Minvs, JMis, Qs``: the arms' factors
    (`dualarm.model.spatial_kernels.arm_factors`)."""
    _, s, V_r, Vdot_r = _slotine_li(p, R, V, p_d, V_d, Vdot_d, E, eR, Jlog, lam)
    a = Vdot_r - lam * s  # where the payload is meant to accelerate
    Y = payload_regressor(R, V, V_r, a, gravity)
    f = matvec(Y, c_hat)
    tau, _ = distribute_factored(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r,
                                 q_ref, has_ref, wq, mass, com, inertia, gravity, R, V, a, f,
                                 mode, internal, squeeze)
    c_dot = np.zeros(10)
    if adapt:
        c_dot = -matvec(Y.T, s) / gamma  # eq. (13)
    return tau, c_dot, f, s


@kernel
def computed_torque_step(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref,
                         has_ref, wq, mass, com, inertia, gravity, R, V, e, ed, Vdot_d, lam,
                         internal, squeeze):
    """One step of `SpatialComputedTorque` (`distribute`): ``(tau (N,), f (6,))``
    with ``a = Vdot_d - 2 lam (V - V_d) - lam^2 e`` and ``f = A a + w0``; ``Minvs, JMis,
    Qs``: the arms' factors (`dualarm.model.spatial_kernels.arm_factors`)."""
    a = Vdot_d - 2 * lam * ed - lam * lam * e
    return distribute_factored(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref,
                               has_ref, wq, mass, com, inertia, gravity, R, V, a, a, MODE_CT,
                               internal, squeeze)


class StepConstants(NamedTuple):
    """What a compiled step takes of the model and the posture (`step_constants`):
    ``ns`` (K,) joints per arm, ``grasp_r`` (K, 3), ``q_ref`` (K, n) padded (zeros
    and ``has_ref`` False without one), the model payload's ``mass``, ``com`` (3,),
    ``inertia`` (3, 3) and ``gravity`` (3,), and the model arms' tables
    (`dualarm.model.spatial_rnea.stack_tables`, read when the controller is built)."""

    ns: np.ndarray
    grasp_r: np.ndarray
    q_ref: np.ndarray
    has_ref: bool
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray
    tables: tuple = ()


class SpatialLaw(NamedTuple):
    """A spatial controller's law as compiled code takes it
    (`SpatialComputedTorque.spatial_law`, `SpatialReducedAdaptive.spatial_law`; the
    simulator's compiled closed loop, `dualarm.sim.spatial_loop`): ``law``
    (`LAW_CT` or `LAW_REDUCED`), the model's `StepConstants` ``k``, the bandwidths
    ``lam`` and ``wq`` (rad/s), ``gamma`` (10,) (Gamma's diagonal; ones for computed
    torque), ``adapt``, the payload rows' ``mode`` (`MODE_CT`, `MODE_ARMS`,
    `MODE_GRAVITY`), ``floor`` (10,): a rate that would take an estimate below its
    floor is set to zero there (``-inf``: no floor; `SpatialReducedAdaptive`'s
    ``projection=True``), and ``internal``, ``squeeze``: the internal-wrench rule
    (`distribute`, `internal_rule`)."""

    law: int
    k: StepConstants
    lam: float
    wq: float
    gamma: np.ndarray
    adapt: bool
    mode: int
    floor: np.ndarray
    internal: bool
    squeeze: float


def internal_rule(model, squeeze) -> tuple[bool, float] | None:
    """``(internal, squeeze)`` of a controller's ``squeeze`` option for the compiled
    steps (`distribute`): no rule for None or one arm (least norm), the rule with the
    squeeze's wrench otherwise; None where the compiled steps do not cover it (a
    non-zero squeeze of other than two arms, which the numpy form refuses)."""
    if squeeze is None or len(model.arms) < 2:
        return False, 0.0
    if squeeze != 0 and len(model.arms) != 2:
        return None
    return True, float(squeeze)


def contiguous(x) -> np.ndarray:
    """``x`` as a C-contiguous float array (a view of a state vector may not be one),
    so that the compiled steps are compiled for one array layout only."""
    return np.ascontiguousarray(x, dtype=float)


def step_constants(model, q_ref) -> StepConstants:
    """`StepConstants` of a `SpatialSystem` and a posture (per arm (n_k,), or None)."""
    ns = np.array([a.n for a in model.arms], dtype=np.int64)
    ref = np.zeros((ns.size, int(ns.max())))
    if q_ref is not None:
        sizes = [np.size(qk) for qk in q_ref]
        if sizes != ns.tolist():
            raise ValueError(f"q_ref must give one posture per arm of {ns.tolist()} joints, "
                             f"got {sizes}")
        for k, qk in enumerate(q_ref):
            ref[k, :ns[k]] = np.asarray(qk, dtype=float).reshape(-1)
    pl = model.payload
    return StepConstants(ns, np.array([r for r, _ in pl.grasps], dtype=float), ref,
                         q_ref is not None, float(pl.mass), np.array(pl.com, dtype=float),
                         np.array(pl.inertia, dtype=float),
                         np.array(model.gravity, dtype=float), stack_tables(model.arms))


def compiled_arrays(k: StepConstants, model, s) -> tuple[np.ndarray, ...]:
    """`arm_arrays`' ``(Ms, hs, gs, Js, jdqs, qs, qds)`` at state ``s`` from the arms'
    compiled terms (`dualarm.model.spatial_rnea.stacked_terms` over ``k.tables``)
    instead of Pinocchio's calls: the same numbers to rounding."""
    qs, qds = joint_arrays(model, s, k.ns)
    Ms, hs, gs, Js, jdqs, _, _ = stacked_terms(qs, qds, k.ns, *k.tables)
    return Ms, hs, gs, Js, jdqs, qs, qds


def joint_arrays(model, s, ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every arm's joints ``qs`` and rates ``qds`` at state ``s``, stacked and padded
    to the largest arm (K, n); a `ValueError` naming the arm whose sizes are wrong."""
    K, n = ns.size, int(ns.max())
    qs, qds = np.zeros((K, n)), np.zeros((K, n))
    for k, arm in enumerate(model.arms):
        m = arm.n
        q, qd = np.asarray(s.q[k], dtype=float), np.asarray(s.qd[k], dtype=float)
        if q.shape != (m,) or qd.shape != (m,):
            raise ValueError(f"arm '{arm.name}': q and qd must have {m} entries each")
        qs[k, :m], qds[k, :m] = q, qd
    return qs, qds


def arm_arrays(model, s, ns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every arm's Pinocchio terms at state ``s`` (`SpatialArm.control_terms`),
    stacked and padded to the largest arm: ``(Ms, hs, gs, Js, jdqs, qs, qds)``
    (`joint_arrays`)."""
    qs, qds = joint_arrays(model, s, ns)
    K, n = qs.shape
    Ms, Js = np.zeros((K, n, n)), np.zeros((K, 6, n))
    hs, gs = np.zeros((K, n)), np.zeros((K, n))
    jdqs = np.empty((K, 6))
    for k, arm in enumerate(model.arms):
        m = arm.n
        arm.control_terms(qs[k, :m], qds[k, :m], (Ms[k, :m, :m], hs[k, :m], gs[k, :m],
                                                  Js[k, :, :m], jdqs[k]))
    return Ms, hs, gs, Js, jdqs, qs, qds


def factored(arrays: tuple, ns: np.ndarray) -> tuple[np.ndarray, ...]:
    """`arm_arrays`' ``(Ms, hs, gs, Js, jdqs, qs, qds)`` with ``Ms`` replaced by the arms'
    factors ``Minvs, JMis, Qs`` (`dualarm.model.spatial_kernels.arm_factors`): the
    first arguments of `reduced_adaptive_step` and `computed_torque_step`."""
    Ms, hs, gs, Js, jdqs, qs, qds = arrays
    return (*arm_factors(Ms, Js, ns)[1:], hs, gs, Js, jdqs, qs, qds)


def warm_up() -> None:
    """Compile (or load) the three steps for the argument types the controllers pass, on
    made-up arrays of two 7-joint arms (no Pinocchio needed: the package's build
    calls this, `dualarm.study.kernel_cache`)."""
    K, n = 2, 7
    rng = np.random.default_rng(0)
    Ms = np.stack([np.eye(n)] * K)
    Js = rng.standard_normal((K, 6, n))
    z, e3, e6 = np.zeros((K, n)), np.zeros(3), np.zeros(6)
    ns = np.full(K, n, dtype=np.int64)
    common = (*factored((Ms, z.copy(), z.copy(), Js, np.zeros((K, 6)), z.copy(), z.copy()), ns),
              ns, np.zeros((K, 3)), z.copy(), True, 2.0, 1.0,
              e3.copy(), np.eye(3), np.array([0.0, 0.0, -9.81]))
    reduced_adaptive_step(*common, e3.copy(), np.eye(3), e6.copy(), e3.copy(), e6.copy(),
                          e6.copy(), np.eye(3), e3.copy(), np.eye(3), 5.0, np.ones(10),
                          np.ones(10), True, MODE_GRAVITY, True, 0.0)
    computed_torque_step(*common, np.eye(3), e6.copy(), e6.copy(), e6.copy(), e6.copy(), 5.0,
                         True, 0.0)
    internal_part(np.eye(3), np.ones((K, 3)), np.ones((K, 6)))  # the runs' outputs
