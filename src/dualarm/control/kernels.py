"""Compiled building blocks of the control laws: regressors, the Slotine-Li errors,
internal wrenches and the full-order law's model of the arms.

Pure functions of float64 arrays, numba-compiled and cached; the laws themselves
and the dispatcher `control_law` that compiled simulation loops call are in
``control/dispatch.py``. The documented API is in ``adaptive.py``,
``computed_torque.py`` and ``distribution.py``.

Distribution rule codes: ``DIST_LS`` least squares (eq. 15), ``DIST_WLS``
weighted least squares, ``DIST_INTERNAL`` internal-wrench regulation.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from ..model.kernels import (
    arm_jdot_qd,
    christoffel_matrix,
    grasp_jacobian,
    grasp_jdot_xd,
    hot_kernel,
    kernel,
    payload_mass_matrix_into,
)
from ..model.linalg import inv3, matmul, matmul_tn, matvec, matvec_into

DIST_LS = 0
DIST_WLS = 1
DIST_INTERNAL = 2


class Law(enum.IntEnum):
    """Identifiers of the compiled control laws (``LawRecord.law``).

    A new law adds its member here, its integer constant below and its line in
    `dispatch.control_law_into` (``docs/extending.md``).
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
    Y = np.empty((3, 4))
    payload_regressor_into(math.sin(th), math.cos(th), thd, a, v, printed, Y)
    return Y


@hot_kernel
def payload_regressor_into(s, c, thd, a, v, printed, Y):
    """`payload_regressor` into ``Y`` (3, 4), from the sine ``s`` and cosine ``c`` of
    the payload angle."""
    w = v[2] if printed else thd
    for i in range(3):
        for j in range(4):
            Y[i, j] = 0.0
    Y[0, 0] = a[0]
    Y[0, 2] = -s * a[2] - c * w * v[2]
    Y[0, 3] = -c * a[2] + s * w * v[2]
    Y[1, 0] = a[1]
    Y[1, 2] = c * a[2] - s * w * v[2]
    Y[1, 3] = -s * a[2] - c * w * v[2]
    Y[2, 1] = a[2]
    Y[2, 2] = -s * a[0] + c * a[1]
    Y[2, 3] = -c * a[0] - s * a[1]


@kernel
def payload_wrench(pe, th, thd, a, v):
    """M_e(pe) a + C_e(pe, thd) v, (3,) (eqs. 10, 12)."""
    out = np.empty(3)
    payload_wrench_into(pe, math.sin(th), math.cos(th), thd, a, v, np.empty((3, 3)), out)
    return out


@hot_kernel
def payload_wrench_into(pe, s, c, thd, a, v, M, out):
    """`payload_wrench` into ``out`` (3,), with ``M`` (3, 3) as scratch."""
    payload_mass_matrix_into(pe, s, c, M)
    matvec_into(M, a, out)
    out[0] += (-pe[2] * c + pe[3] * s) * thd * v[2]
    out[1] += (-pe[2] * s - pe[3] * c) * thd * v[2]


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
# the reduced-order adaptive controller (eqs. 10-13, Appendix B)
# --------------------------------------------------------------------------


@kernel
def slotine_li_errors(x, xd, xr, xdr, xddr, lam):
    """Erratum 5: x~ = x - x_d, dx_r = dx_d - lam x~, ddx_r = ddx_d - lam (dx - dx_d),
    s = dx - dx_r. Returns ``(s, a, v)`` with a = ddx_r - lam s and v = dx_r."""
    s = np.empty(3)
    a = np.empty(3)
    v = np.empty(3)
    slotine_li_errors_into(x, xd, xr, xdr, xddr, lam, s, a, v)
    return s, a, v


@hot_kernel
def slotine_li_errors_into(x, xd, xr, xdr, xddr, lam, s, a, v):
    """`slotine_li_errors` into ``s``, ``a``, ``v`` (3,)."""
    for i in range(3):
        e = x[i] - xr[i]
        v[i] = xdr[i] - lam * e
        ddr = xddr[i] - lam * (xd[i] - xdr[i])
        s[i] = xd[i] - v[i]
        a[i] = ddr - lam * s[i]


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
def model_terms_p_into(Sm, T, x, xd, phat, shared):
    """Per-arm model quantities of square 3-link arms from Appendix A parameters
    ``phat`` (the full-order law's estimates), into the `model.chain.PlantWork` ``T``
    (``M``, ``h``, ``J``, ``jdqd``, ``Je``, ``jed``) at its joint state ``T.q``, ``T.qd``."""
    K = Sm.n.shape[0]
    q = T.q
    qd = T.qd
    M_all = T.M
    h_all = T.h
    J_all = T.J
    jdqd_all = T.jdqd
    Je_all = T.Je
    jedxd_all = T.jed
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
