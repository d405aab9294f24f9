"""Compiled kernels of the control laws and force distribution rules.

Pure functions of float64 arrays and of the law record (`control.law.LawRecord`),
numba-compiled and cached. The documented API is in ``adaptive.py``,
``computed_torque.py`` and ``distribution.py``; `control_law` is the one entry
point that compiled simulation loops call.

Force distribution works from per-arm *model* quantities stacked in padded
arrays (``nmax`` = most links of any arm): ``M_all (K, nmax, nmax)``,
``h_all (K, nmax)``, ``J_all (K, 3, nmax)``, ``jdqd_all (K, 3)``, and the
grasp maps ``Je_all (K, 3, 3)``, ``jedxd_all (K, 3)``.

Distribution rule codes: ``DIST_LS`` least squares (eq. 15), ``DIST_WLS``
weighted least squares, ``DIST_INTERNAL`` internal-wrench regulation.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from ..model.kernels import (
    STATUS_OK,
    STATUS_SINGULAR,
    arm_jdot_qd,
    arm_terms,
    cho_solve_jt,
    cholesky,
    christoffel_matrix,
    grasp_jacobian,
    grasp_jdot_xd,
    inv3,
    kernel,
    matmul,
    matmul_tn,
    matvec,
    payload_coriolis_force,
    payload_mass_matrix,
)

DIST_LS = 0
DIST_WLS = 1
DIST_INTERNAL = 2


class Law(enum.IntEnum):
    """Identifiers of the compiled control laws (``LawRecord.law``).

    A new law adds its member here, its integer constant below and its line in
    `control_law` (``docs/extending.md``).
    """

    #: The paper's reduced-order adaptive tracker (eqs. 10-13, Appendix B).
    REDUCED_ORDER = 1
    #: Slotine-Li adaptive control on the full payload-space model of eq. (9).
    FULL_ORDER = 2
    #: Computed torque in payload coordinates with the model's eq. (9) (known parameters).
    COMPUTED_TORQUE = 3


#: The `Law` identifiers as plain integers (what compiled code compares).
LAW_REDUCED_ORDER = int(Law.REDUCED_ORDER)
LAW_FULL_ORDER = int(Law.FULL_ORDER)
LAW_COMPUTED_TORQUE = int(Law.COMPUTED_TORQUE)
#: Status of `control_law` for an identifier that names no law.
STATUS_UNKNOWN_LAW = 5


# --------------------------------------------------------------------------
# regressors
# --------------------------------------------------------------------------


@kernel
def payload_regressor(th, thd, a, v, printed):
    """Y_e (3, 4) with Y_e p_e = M_e(p_e) a + C_e(p_e, thd) v (Appendix B).

    ``printed`` replaces ``thd * v[2]`` by ``v[2]**2``: the printed appendix
    (erratum 6); the default (False) is its defining identity.
    """
    s = math.sin(th)
    c = math.cos(th)
    w = v[2] if printed else thd
    Y = np.zeros((3, 4))
    Y[0, 0] = a[0]
    Y[0, 2] = -s * a[2] - c * w * v[2]
    Y[0, 3] = -c * a[2] + s * w * v[2]
    Y[1, 0] = a[1]
    Y[1, 2] = c * a[2] - s * w * v[2]
    Y[1, 3] = -s * a[2] - c * w * v[2]
    Y[2, 1] = a[2]
    Y[2, 2] = -s * a[0] + c * a[1]
    Y[2, 3] = -c * a[0] - s * a[1]
    return Y


@kernel
def payload_wrench(pe, th, thd, a, v):
    """M_e(pe) a + C_e(pe, thd) v, (3,) (eqs. 10, 12)."""
    M = payload_mass_matrix(pe, th)
    out = matvec(M, a)
    s = math.sin(th)
    c = math.cos(th)
    out[0] += (-pe[2] * c + pe[3] * s) * thd * v[2]
    out[1] += (-pe[2] * s - pe[3] * c) * thd * v[2]
    return out


@kernel
def arm3_mass_parts(L, q):
    """The q-dependent parts M4, M5 of the Appendix A mass matrix (erratum 1)
    and their derivatives: M = p1 E1 + p2 E2 + p3 E3 + p4 M4 + p5 M5.
    Returns ``(M4, M5, D4, D5)`` with ``D[l] = dM/dq_l``.
    """
    l1 = L[0]
    l2 = L[1]
    s2 = math.sin(q[1])
    c2 = math.cos(q[1])
    s3 = math.sin(q[2])
    c3 = math.cos(q[2])
    s23 = math.sin(q[1] + q[2])
    c23 = math.cos(q[1] + q[2])
    M4 = np.zeros((3, 3))
    M4[0, 0] = 2 * l1 * c2
    M4[0, 1] = l1 * c2
    M4[1, 0] = l1 * c2
    M5 = np.zeros((3, 3))
    M5[0, 0] = 2 * l2 * c3 + 2 * l1 * c23
    M5[0, 1] = 2 * l2 * c3 + l1 * c23
    M5[0, 2] = l2 * c3 + l1 * c23
    M5[1, 1] = 2 * l2 * c3
    M5[1, 2] = l2 * c3
    D4 = np.zeros((3, 3, 3))
    D4[1, 0, 0] = -2 * l1 * s2
    D4[1, 0, 1] = -l1 * s2
    D4[1, 1, 0] = -l1 * s2
    D5 = np.zeros((3, 3, 3))
    D5[1, 0, 0] = -2 * l1 * s23
    D5[1, 0, 1] = -l1 * s23
    D5[1, 0, 2] = -l1 * s23
    D5[2, 0, 0] = -2 * l2 * s3 - 2 * l1 * s23
    D5[2, 0, 1] = -2 * l2 * s3 - l1 * s23
    D5[2, 0, 2] = -l2 * s3 - l1 * s23
    D5[2, 1, 1] = -2 * l2 * s3
    D5[2, 1, 2] = -l2 * s3
    for i in range(3):
        for j in range(i):
            M5[i, j] = M5[j, i]
            for l in range(3):
                D5[l, i, j] = D5[l, j, i]
    return M4, M5, D4, D5


@kernel
def arm3_mass_from_p(p, L, q):
    """Appendix A M(q) (3, 3) for parameters p (5,)."""
    M4, M5, D4, D5 = arm3_mass_parts(L, q)
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = p[3] * M4[i, j] + p[4] * M5[i, j]
    M[0, 0] += p[0]
    M[0, 1] += p[1]
    M[1, 0] += p[1]
    M[1, 1] += p[1]
    for i in range(3):
        M[i, 2] += p[2]
        if i < 2:
            M[2, i] += p[2]
    return M


@kernel
def arm3_regressor(L, q, qd, v, a):
    """Y (3, 5) with Y p_arm = M(q) a + C(q, qd) v for a 3-link arm
    (Appendix A; C from Christoffel symbols)."""
    M4, M5, D4, D5 = arm3_mass_parts(L, q)
    C4 = christoffel_matrix(D4, qd)
    C5 = christoffel_matrix(D5, qd)
    Y = np.zeros((3, 5))
    Y[0, 0] = a[0]
    Y[0, 1] = a[1]
    Y[1, 1] = a[0] + a[1]
    Y[0, 2] = a[2]
    Y[1, 2] = a[2]
    Y[2, 2] = a[0] + a[1] + a[2]
    for i in range(3):
        s4 = 0.0
        s5 = 0.0
        for j in range(3):
            s4 += M4[i, j] * a[j] + C4[i, j] * v[j]
            s5 += M5[i, j] * a[j] + C5[i, j] * v[j]
        Y[i, 3] = s4
        Y[i, 4] = s5
    return Y


@kernel
def arm_jacobian_dot(L, base, q, qd):
    """dJ/dt (3, n) of the tip Jacobian along (q, qd)."""
    n = L.shape[0]
    vx = np.zeros(n + 1)  # velocity of joint i (vx[n] is the tip)
    vy = np.zeros(n + 1)
    a = base[2]
    w = 0.0
    for i in range(n):
        a += q[i]
        w += qd[i]
        vx[i + 1] = vx[i] - L[i] * w * math.sin(a)
        vy[i + 1] = vy[i] + L[i] * w * math.cos(a)
    Jd = np.zeros((3, n))
    for j in range(n):
        Jd[0, j] = -(vy[n] - vy[j])
        Jd[1, j] = vx[n] - vx[j]
    return Jd


@kernel
def grasp_jacobian_dot(g, th, thd):
    """dJ_e/dt (3, 3) of a grasp map."""
    s = math.sin(th)
    c = math.cos(th)
    Jd = np.zeros((3, 3))
    Jd[0, 2] = (-c * g[0] + s * g[1]) * thd
    Jd[1, 2] = (-s * g[0] - c * g[1]) * thd
    return Jd


# --------------------------------------------------------------------------
# internal wrenches
# --------------------------------------------------------------------------


@kernel
def grasp_metric_length2(grasp, th):
    """Squared characteristic length of the grasp: mean squared distance of the
    grasp points from their centroid (1 m^2 when they coincide)."""
    K = grasp.shape[0]
    cx = 0.0
    cy = 0.0
    for k in range(K):
        cx += grasp[k, 0]
        cy += grasp[k, 1]
    cx /= K
    cy /= K
    l2 = 0.0
    for k in range(K):
        l2 += (grasp[k, 0] - cx) ** 2 + (grasp[k, 1] - cy) ** 2
    l2 /= K
    if l2 < 1e-12:
        l2 = 1.0
    return l2


@kernel
def motion_projection(Je_all, l2, wsum):
    """``G_W^+ wsum``: the motion-inducing distribution (K, 3) of a net payload
    wrench ``wsum`` (3,), ``G = [J_e1^T ... J_eK^T]``, metric
    ``W = blockdiag(diag(1, 1, 1/l2))``. Its grasp forces form a rigid field
    ``a + b R90 r_k`` (no squeeze along any line joining two grasps)."""
    K = Je_all.shape[0]
    H = np.zeros((3, 3))  # G W^-1 G^T
    for k in range(K):
        for i in range(3):
            for j in range(3):
                s = 0.0
                for r in range(3):
                    wr = l2 if r == 2 else 1.0
                    s += Je_all[k, r, i] * wr * Je_all[k, r, j]
                H[i, j] += s
    Hinv, det = inv3(H)
    lam = matvec(Hinv, wsum)
    out = np.empty((K, 3))
    for k in range(K):
        for r in range(3):
            wr = l2 if r == 2 else 1.0
            s = 0.0
            for i in range(3):
                s += Je_all[k, r, i] * lam[i]
            out[k, r] = wr * s
    return out


@kernel
def internal_part(Je_all, l2, w):
    """Internal (null-space) part (K, 3) of arm-on-payload wrenches w (K, 3)."""
    K = Je_all.shape[0]
    net = np.zeros(3)
    for k in range(K):
        for i in range(3):
            for r in range(3):
                net[i] += Je_all[k, r, i] * w[k, r]
    m = motion_projection(Je_all, l2, net)
    out = np.empty((K, 3))
    for k in range(K):
        for r in range(3):
            out[k, r] = w[k, r] - m[k, r]
    return out


# --------------------------------------------------------------------------
# force distribution
# --------------------------------------------------------------------------


@kernel
def _arm_wrench_map(M, h, J, jdqd, Je, jedxd):
    """For one arm (model): A' (3, n) = Q J M^-1, the map from joint torques to
    the wrench on the payload, Q (3, 3), and d (3,) = Q (b' + J M^-1 h) with
    b' = Jdot_e xd - Jdot qd, so that the arm-on-payload wrench is
    ``w = A' tau - Q J_e xdd - d`` (eqs. 7-8 with f = -w). Square arms use
    A' = J^-T and need no inverse of M. Returns ``(A', Q, d, ok)``."""
    n = M.shape[0]
    bprime = np.empty(3)
    for r in range(3):
        bprime[r] = jedxd[r] - jdqd[r]
    if n == 3:
        Jinv, det = inv3(J)
        Ap = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                Ap[i, j] = Jinv[j, i]
        if det == 0.0:
            return Ap, np.zeros((3, 3)), np.zeros(3), False
        Q = matmul(matmul(Ap, M), Jinv)
    else:
        Lc, ok = cholesky(M)
        if not ok:
            return np.zeros((3, n)), np.zeros((3, 3)), np.zeros(3), False
        X = cho_solve_jt(Lc, J)  # M^-1 J^T (n, 3)
        Q, det = inv3(matmul(J, X))
        if not det > 0.0:
            return np.zeros((3, n)), Q, np.zeros(3), False
        Ap = matmul(Q, X.T.copy())
    d = matvec(Q, bprime)
    Ah = matvec(Ap, h)
    for r in range(3):
        d[r] += Ah[r]
    return Ap, Q, d, True


@kernel
def distribute(n, M_all, h_all, J_all, jdqd_all, Je_all, jedxd_all, grasp, th,
               Me, ge, f, kind, weights, target):
    """Joint torques (N,) that make the modelled payload wrench equal ``f``.

    LS (eq. 15, K arms): tau_k = A_k (sum_j A_j^T A_j)^-1 f with
    A_k^T = J_ek^T Q_k J_k M_k^-1. WLS: tau_k = W_k^-1 A_k (sum_j A_j^T W_j^-1
    A_j)^-1 f. INTERNAL: the model's arm-on-payload wrenches get the internal
    part ``target`` (K, 3) and the motion part that produces f; needs the
    payload model (Me, ge) for the predicted payload acceleration.
    Returns ``(tau, status)``.
    """
    K = n.shape[0]
    N = 0
    for k in range(K):
        N += n[k]
    tau = np.zeros(N)
    nmax = M_all.shape[1]
    Aps = np.zeros((K, 3, nmax))
    Qs = np.zeros((K, 3, 3))
    ds = np.zeros((K, 3))
    for k in range(K):
        nk = n[k]
        Ap, Q, d, ok = _arm_wrench_map(
            M_all[k, :nk, :nk].copy(), h_all[k, :nk].copy(), J_all[k, :, :nk].copy(),
            jdqd_all[k], Je_all[k], jedxd_all[k])
        if not ok:
            return tau, STATUS_SINGULAR
        for r in range(3):
            ds[k, r] = d[r]
            for j in range(3):
                Qs[k, r, j] = Q[r, j]
            for i in range(nk):
                Aps[k, r, i] = Ap[r, i]
    if kind == DIST_LS or kind == DIST_WLS:
        # A_k^T = J_ek^T A'_k  (3, n_k)
        H = np.zeros((3, 3))
        s0 = 0
        for k in range(K):
            nk = n[k]
            AkT = matmul_tn(Je_all[k], Aps[k, :, :nk].copy())
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for c in range(nk):
                        wi = 1.0 / weights[s0 + c] if kind == DIST_WLS else 1.0
                        acc += AkT[i, c] * wi * AkT[j, c]
                    H[i, j] += acc
            s0 += nk
        Hinv, det = inv3(H)
        if not det > 0.0:
            return tau, STATUS_SINGULAR
        lam = matvec(Hinv, f)
        s0 = 0
        for k in range(K):
            nk = n[k]
            AkT = matmul_tn(Je_all[k], Aps[k, :, :nk].copy())
            for c in range(nk):
                wi = 1.0 / weights[s0 + c] if kind == DIST_WLS else 1.0
                acc = 0.0
                for i in range(3):
                    acc += AkT[i, c] * lam[i]
                tau[s0 + c] = wi * acc
            s0 += nk
        return tau, STATUS_OK
    # internal-wrench regulation: predicted payload acceleration from eq. (9)
    Ms = Me.copy()
    rhs = np.empty(3)
    for i in range(3):
        rhs[i] = f[i] - ge[i]
    for k in range(K):
        JeTQ = matmul_tn(Je_all[k], Qs[k])
        A = matmul(JeTQ, Je_all[k])
        for i in range(3):
            for j in range(3):
                Ms[i, j] += A[i, j]
        for i in range(3):
            for j in range(3):
                rhs[i] -= Je_all[k, j, i] * ds[k, j]
    Msinv, det = inv3(Ms)
    if not det > 0.0:
        return tau, STATUS_SINGULAR
    xdd = matvec(Msinv, rhs)
    # c_k = -Q_k J_ek xdd - d_k; net G c; desired w = G_W^+ (f + G c) + target
    c_all = np.empty((K, 3))
    net = f.copy()
    for k in range(K):
        a = matvec(Je_all[k], xdd)
        qa = matvec(Qs[k], a)
        for r in range(3):
            c_all[k, r] = -qa[r] - ds[k, r]
        for i in range(3):
            for r in range(3):
                net[i] += Je_all[k, r, i] * c_all[k, r]
    l2 = grasp_metric_length2(grasp, th)
    w_des = motion_projection(Je_all, l2, net)
    tgt = internal_part(Je_all, l2, target)  # only the internal part of target counts
    s0 = 0
    for k in range(K):
        nk = n[k]
        rk = np.empty(3)
        for r in range(3):
            rk[r] = w_des[k, r] + tgt[k, r] - c_all[k, r]
        Ap = Aps[k, :, :nk].copy()
        # minimum-norm tau_k with A'_k tau_k = rk
        AAT = np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for c in range(nk):
                    acc += Ap[i, c] * Ap[j, c]
                AAT[i, j] = acc
        Ainv, det = inv3(AAT)
        if not det > 0.0:
            return tau, STATUS_SINGULAR
        y = matvec(Ainv, rk)
        for c in range(nk):
            acc = 0.0
            for i in range(3):
                acc += Ap[i, c] * y[i]
            tau[s0 + c] = acc
        s0 += nk
    return tau, STATUS_OK


# --------------------------------------------------------------------------
# model terms of the arms
# --------------------------------------------------------------------------


@kernel
def model_terms_links(S, x, xd, q, qd):
    """Per-arm model quantities from link parameters (SystemArrays ``S``)."""
    K = S.n.shape[0]
    nmax = 0
    for k in range(K):
        nmax = max(nmax, S.n[k])
    M_all = np.zeros((K, nmax, nmax))
    h_all = np.zeros((K, nmax))
    J_all = np.zeros((K, 3, nmax))
    jdqd_all = np.zeros((K, 3))
    Je_all = np.zeros((K, 3, 3))
    jedxd_all = np.zeros((K, 3))
    for k in range(K):
        s0 = S.start[k]
        nk = S.n[k]
        M, h, J, jdqd = arm_terms(S.L[s0:s0 + nk], S.m[s0:s0 + nk], S.c[s0:s0 + nk],
                                  S.Ic[s0:s0 + nk], S.base[k], q[s0:s0 + nk],
                                  qd[s0:s0 + nk])
        Je = grasp_jacobian(S.grasp[k], x[2])
        jed = grasp_jdot_xd(S.grasp[k], x[2], xd[2])
        for i in range(nk):
            h_all[k, i] = h[i]
            for j in range(nk):
                M_all[k, i, j] = M[i, j]
            for r in range(3):
                J_all[k, r, i] = J[r, i]
        for r in range(3):
            jdqd_all[k, r] = jdqd[r]
            jedxd_all[k, r] = jed[r]
            for j in range(3):
                Je_all[k, r, j] = Je[r, j]
    return M_all, h_all, J_all, jdqd_all, Je_all, jedxd_all


# --------------------------------------------------------------------------
# the reduced-order adaptive controller (eqs. 10-13, Appendix B)
# --------------------------------------------------------------------------


@kernel
def slotine_li_errors(x, xd, xr, xdr, xddr, lam):
    """Erratum 5: x~ = x - x_d, dx_r = dx_d - lam x~, ddx_r = ddx_d - lam (dx - dx_d),
    s = dx - dx_r. Returns ``(s, a, v)`` with a = ddx_r - lam s and v = dx_r."""
    s = np.empty(3)
    a = np.empty(3)
    v = np.empty(3)
    for i in range(3):
        e = x[i] - xr[i]
        v[i] = xdr[i] - lam * e
        ddr = xddr[i] - lam * (xd[i] - xdr[i])
        s[i] = xd[i] - v[i]
        a[i] = ddr - lam * s[i]
    return s, a, v


@kernel
def reduced_order_law(P, x, xd, q, qd, xr, xdr, xddr, phat, terms):
    """Reduced-order adaptive control law (`Law.REDUCED_ORDER`).

    f_ec = M^_e (ddx_r - lam s) + C^_e dx_r (eq. 12, erratum 5), with the
    4-parameter payload model p^ (eq. 10); dp^/dt = -Gamma^-1 Y_e^T s
    (eq. 13, Appendix B; ``P.printed`` selects the regressor form, erratum 6).
    `control_law` turns f_ec into torques with the model arms (eqs. 11, 15).
    Returns ``(f_ec, pdot, s, p_e, status)``, p_e = p^ the payload model.
    """
    s, a, v = slotine_li_errors(x, xd, xr, xdr, xddr, P.lam)
    fec = payload_wrench(phat, x[2], xd[2], a, v)
    pdot = np.zeros(4)
    if P.adapt:
        Y = payload_regressor(x[2], xd[2], a, v, P.printed)
        for j in range(4):
            acc = 0.0
            for i in range(3):
                acc += Y[i, j] * s[i]
            pdot[j] = -P.ginv[j] * acc
    return fec, pdot, s, phat, STATUS_OK


# --------------------------------------------------------------------------
# the full-order adaptive controller (Slotine-Li on eq. 9)
# --------------------------------------------------------------------------


@kernel
def full_regressor(Sm, x, xd, q, qd, v, a, shared):
    """Payload-space regressor of the whole system (square 3-link arms).

    With T_k = J_k^-1 J_ek (dq_k/dx_e) the payload-space dynamics are
    M_x = M_e + sum_k T_k^T M_k T_k and
    C_x = C_e + sum_k T_k^T (M_k dT_k/dt + C_k T_k), so that
    Y (v, a) p = M_x a + C_x v with
    Y = [sum_k T_k^T Y_arm(q_k, qd_k, T_k v, T_k a + dT_k/dt v) | Y_e(a, v)].
    Columns: 5 shared arm parameters (or 5 per arm) then the 4 payload ones.
    Returns ``(Y, ok)``.
    """
    K = Sm.n.shape[0]
    na = 5 if shared else 5 * K
    Y = np.zeros((3, na + 4))
    for k in range(K):
        s0 = Sm.start[k]
        L = Sm.L[s0:s0 + 3]
        base = Sm.base[k]
        qk = q[s0:s0 + 3]
        qdk = qd[s0:s0 + 3]
        Jinv, det = inv3(_jac3(L, base, qk))
        if det == 0.0:
            return Y, False
        Je = grasp_jacobian(Sm.grasp[k], x[2])
        T = matmul(Jinv, Je)
        Jd = arm_jacobian_dot(L, base, qk, qdk)
        Jed = grasp_jacobian_dot(Sm.grasp[k], x[2], xd[2])
        Tv = matvec(T, v)
        # dT/dt v = J^-1 (dJe/dt v - dJ/dt T v)
        r1 = matvec(Jed, v)
        r2 = matvec(Jd, Tv)
        for i in range(3):
            r1[i] -= r2[i]
        Tdv = matvec(Jinv, r1)
        aq = matvec(T, a)
        for i in range(3):
            aq[i] += Tdv[i]
        Ya = arm3_regressor(L, qk, qdk, Tv, aq)
        TY = matmul_tn(T, Ya)
        off = 0 if shared else 5 * k
        for i in range(3):
            for j in range(5):
                Y[i, off + j] += TY[i, j]
    Ye = payload_regressor(x[2], xd[2], a, v, False)
    for i in range(3):
        for j in range(4):
            Y[i, na + j] = Ye[i, j]
    return Y, True


@kernel
def _jac3(L, base, q):
    a = base[2]
    px = np.empty(4)
    py = np.empty(4)
    px[0] = base[0]
    py[0] = base[1]
    for i in range(3):
        a += q[i]
        px[i + 1] = px[i] + L[i] * math.cos(a)
        py[i + 1] = py[i] + L[i] * math.sin(a)
    J = np.empty((3, 3))
    for j in range(3):
        J[0, j] = -(py[3] - py[j])
        J[1, j] = px[3] - px[j]
        J[2, j] = 1.0
    return J


@kernel
def model_terms_p(Sm, x, xd, q, qd, phat, shared):
    """Per-arm model quantities of square 3-link arms from Appendix A parameters."""
    K = Sm.n.shape[0]
    M_all = np.zeros((K, 3, 3))
    h_all = np.zeros((K, 3))
    J_all = np.zeros((K, 3, 3))
    jdqd_all = np.zeros((K, 3))
    Je_all = np.zeros((K, 3, 3))
    jedxd_all = np.zeros((K, 3))
    for k in range(K):
        s0 = Sm.start[k]
        L = Sm.L[s0:s0 + 3]
        base = Sm.base[k]
        qk = q[s0:s0 + 3]
        qdk = qd[s0:s0 + 3]
        off = 0 if shared else 5 * k
        p = phat[off:off + 5].copy()
        M = arm3_mass_from_p(p, L, qk)
        M4, M5, D4, D5 = arm3_mass_parts(L, qk)
        C4 = christoffel_matrix(D4, qdk)
        C5 = christoffel_matrix(D5, qdk)
        h = np.zeros(3)
        for i in range(3):
            for j in range(3):
                h[i] += (p[3] * C4[i, j] + p[4] * C5[i, j]) * qdk[j]
        J = _jac3(L, base, qk)
        jd = arm_jdot_qd(L, base, qk, qdk)
        Je = grasp_jacobian(Sm.grasp[k], x[2])
        jed = grasp_jdot_xd(Sm.grasp[k], x[2], xd[2])
        for i in range(3):
            h_all[k, i] = h[i]
            jdqd_all[k, i] = jd[i]
            jedxd_all[k, i] = jed[i]
            for j in range(3):
                M_all[k, i, j] = M[i, j]
                J_all[k, i, j] = J[i, j]
                Je_all[k, i, j] = Je[i, j]
    return M_all, h_all, J_all, jdqd_all, Je_all, jedxd_all


@kernel
def full_order_law(P, x, xd, q, qd, xr, xdr, xddr, phat, terms):
    """Full-order adaptive control law (`Law.FULL_ORDER`): f = Y(dx_r, ddx_r - lam s) p^,
    dp^/dt = -Gamma^-1 Y^T s; `control_law` distributes f with the current arm
    estimates (``model_terms_p``). Returns ``(f, pdot, s, p_e, status)``."""
    Sm = P.model
    s, a, v = slotine_li_errors(x, xd, xr, xdr, xddr, P.lam)
    m = phat.shape[0]
    pdot = np.zeros(m)
    Y, ok = full_regressor(Sm, x, xd, q, qd, v, a, P.shared)
    if not ok:
        return np.zeros(3), pdot, s, phat[m - 4:].copy(), STATUS_SINGULAR
    f = matvec(Y, phat)
    if P.adapt:
        for j in range(m):
            acc = 0.0
            for i in range(3):
                acc += Y[i, j] * s[i]
            pdot[j] = -P.ginv[j] * acc
    return f, pdot, s, phat[m - 4:].copy(), STATUS_OK


# --------------------------------------------------------------------------
# computed torque in payload coordinates (known parameters)
# --------------------------------------------------------------------------


@kernel
def computed_torque_law(P, x, xd, q, qd, xr, xdr, xddr, c, terms):
    """Computed torque on the model's eq. (9) (`Law.COMPUTED_TORQUE`).

    The commanded payload acceleration is
    ``a = xdd_d - K_d (xd - xd_d) - K_p (x - x_d)``. With the model arms'
    ``A'_k = Q_k J_k M_k^-1``, ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5) and
    ``d_k`` (`_arm_wrench_map`), the arm-on-payload wrenches are
    ``w_k = A'_k tau_k - Q_k J_ek xdd - d_k`` (eqs. 7-8), and the payload's
    eq. (2) becomes eq. (9):
    ``M xdd = sum_k A_k^T tau_k - g_e - sum_k J_ek^T d_k`` with
    ``M = M_e + sum_k J_ek^T Q_k J_ek`` and ``A_k^T = J_ek^T A'_k`` (eq. 11).
    The wrench ``f = M a + g_e + sum_k J_ek^T d_k``, distributed so that
    ``sum_k A_k^T tau_k = f`` (eq. 15 or another rule), gives ``xdd = a`` when
    the model is the plant: the error obeys ``e'' + K_d e' + K_p e = 0``.
    Returns ``(f, c_dot (0,), s, p_e, status)`` with
    ``s = (xd - xd_d) + lam (x - x_d)`` for logging and p_e the model payload.
    """
    Sm = P.model
    K = Sm.n.shape[0]
    s = np.empty(3)
    acc = np.empty(3)
    for i in range(3):
        e = x[i] - xr[i]
        ed = xd[i] - xdr[i]
        s[i] = ed + P.lam * e
        acc[i] = xddr[i] - P.kd[i] * ed - P.kp[i] * e
    M_all, h_all, J_all, jdqd_all, Je_all, jedxd_all = terms
    Me = payload_mass_matrix(Sm.pe, x[2])
    ge = payload_coriolis_force(Sm.pe, x[2], xd[2])
    Ms = Me.copy()
    f = ge.copy()
    for k in range(K):
        nk = Sm.n[k]
        _, Q, d, ok = _arm_wrench_map(
            M_all[k, :nk, :nk].copy(), h_all[k, :nk].copy(), J_all[k, :, :nk].copy(),
            jdqd_all[k], Je_all[k], jedxd_all[k])
        if not ok:
            return np.zeros(3), np.zeros(0), s, Sm.pe.copy(), STATUS_SINGULAR
        A = matmul(matmul_tn(Je_all[k], Q), Je_all[k])
        for i in range(3):
            for j in range(3):
                Ms[i, j] += A[i, j]
                f[i] += Je_all[k, j, i] * d[j]
    Ma = matvec(Ms, acc)
    for i in range(3):
        f[i] += Ma[i]
    return f, np.zeros(0), s, Sm.pe.copy(), STATUS_OK


# --------------------------------------------------------------------------
# the dispatcher: one entry point for every compiled law
# --------------------------------------------------------------------------


@kernel
def control_law(P, x, xd, q, qd, xr, xdr, xddr, c):
    """Evaluate the compiled law ``P.law`` (a `LawRecord`): joint torques ``tau (N,)``,
    the controller state's rate ``c_dot (m,)``, the commanded payload wrench
    ``f (3,)``, the sliding variable ``s (3,)`` and a status code.

    Every law has the signature ``law(P, x, xd, q, qd, xr, xdr, xddr, c, terms)``
    and returns ``(f, c_dot, s, p_e, status)``: the wrench the payload is to feel,
    with ``terms`` the model arms' quantities (`model_terms_links`, or the
    full-order law's estimated arms); the rule ``P.dist_rule`` then turns ``f``
    into torques (eqs. 11, 15) with the payload model ``p_e``. An identifier
    that is not a `Law` gives ``STATUS_UNKNOWN_LAW`` (and zeros).
    """
    Sm = P.model
    if P.law == LAW_FULL_ORDER:  # the arms as currently estimated
        terms = model_terms_p(Sm, x, xd, q, qd, c, P.shared)
    else:
        terms = model_terms_links(Sm, x, xd, q, qd)
    if P.law == LAW_REDUCED_ORDER:
        f, cdot, s, pe, st = reduced_order_law(P, x, xd, q, qd, xr, xdr, xddr, c, terms)
    elif P.law == LAW_FULL_ORDER:
        f, cdot, s, pe, st = full_order_law(P, x, xd, q, qd, xr, xdr, xddr, c, terms)
    elif P.law == LAW_COMPUTED_TORQUE:
        f, cdot, s, pe, st = computed_torque_law(P, x, xd, q, qd, xr, xdr, xddr, c, terms)
    else:
        return (np.zeros(Sm.L.shape[0]), np.zeros(c.shape[0]), np.zeros(3), np.zeros(3),
                STATUS_UNKNOWN_LAW)
    if st != STATUS_OK:
        return np.zeros(Sm.L.shape[0]), cdot, f, s, st
    M_all, h_all, J_all, jdqd_all, Je_all, jedxd_all = terms
    Me = payload_mass_matrix(pe, x[2])
    ge = payload_coriolis_force(pe, x[2], xd[2])
    tau, st = distribute(Sm.n, M_all, h_all, J_all, jdqd_all, Je_all, jedxd_all, Sm.grasp,
                         x[2], Me, ge, f, P.dist_rule, P.dist_weights, P.dist_target)
    return tau, cdot, f, s, st
