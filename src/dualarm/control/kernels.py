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
from collections import namedtuple

import numpy as np

from ..model.chain import kinematics_into, plant_work
from ..model.kernels import (
    arm_jdot_qd_into,
    arm_link_kinematics,
    christoffel_matrix_into,
    grasp_jdot_xd_into,
    hot_kernel,
    inline_kernel,
    kernel,
    payload_mass_matrix_into,
)
from ..model.linalg import inv3_into, matmul_into, matmul_tn_into, matvec_into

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

#: ``LawRecord.adapt_opts[4]``: the anti-windup rule's code
#: (`dualarm.control.adaptive.Adaptation.anti_windup`).
ANTI_WINDUP_NONE = 0.0
ANTI_WINDUP_SCALE = 1.0
ANTI_WINDUP_COMPENSATED = 2.0
#: The ``Adaptation.anti_windup`` names and their codes.
ANTI_WINDUP_CODES = {"none": ANTI_WINDUP_NONE, "scale": ANTI_WINDUP_SCALE,
                     "compensated": ANTI_WINDUP_COMPENSATED}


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
    M4 = np.empty((3, 3))
    M5 = np.empty((3, 3))
    D4 = np.empty((3, 3, 3))
    D5 = np.empty((3, 3, 3))
    arm3_mass_parts_into(L, q, M4, M5, D4, D5)
    return M4, M5, D4, D5


@hot_kernel
def arm3_mass_parts_into(L, q, M4, M5, D4, D5):
    """`arm3_mass_parts` into ``M4``, ``M5`` (3, 3) and ``D4``, ``D5`` (3, 3, 3)."""
    l1 = L[0]
    l2 = L[1]
    s2 = math.sin(q[1])
    c2 = math.cos(q[1])
    s3 = math.sin(q[2])
    c3 = math.cos(q[2])
    s23 = math.sin(q[1] + q[2])
    c23 = math.cos(q[1] + q[2])
    for i in range(3):
        for j in range(3):
            M4[i, j] = 0.0
            M5[i, j] = 0.0
            for l in range(3):
                D4[i, j, l] = 0.0
                D5[i, j, l] = 0.0
    M4[0, 0] = 2 * l1 * c2
    M4[0, 1] = l1 * c2
    M4[1, 0] = l1 * c2
    M5[0, 0] = 2 * l2 * c3 + 2 * l1 * c23
    M5[0, 1] = 2 * l2 * c3 + l1 * c23
    M5[0, 2] = l2 * c3 + l1 * c23
    M5[1, 1] = 2 * l2 * c3
    M5[1, 2] = l2 * c3
    D4[1, 0, 0] = -2 * l1 * s2
    D4[1, 0, 1] = -l1 * s2
    D4[1, 1, 0] = -l1 * s2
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


@kernel
def arm3_mass_from_p(p, L, q):
    """Appendix A M(q) (3, 3) for parameters p (5,)."""
    M4, M5, D4, D5 = arm3_mass_parts(L, q)
    M = np.empty((3, 3))
    arm3_mass_from_parts_into(p, M4, M5, M)
    return M


@hot_kernel
def arm3_mass_from_parts_into(p, M4, M5, M):
    """Appendix A M(q) (3, 3) into ``M`` for parameters p (5,), from the parts of
    `arm3_mass_parts` at q."""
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


@kernel
def arm3_regressor(L, q, qd, v, a):
    """Y (3, 5) with Y p_arm = M(q) a + C(q, qd) v for a 3-link arm
    (Appendix A; C from Christoffel symbols)."""
    F = full_work(0)
    arm3_coriolis_parts_into(L, q, qd, F)
    arm3_regressor_from_parts_into(F, v, a, F.Ya)
    return F.Ya


@inline_kernel
def arm3_coriolis_parts_into(L, q, qd, F):
    """Appendix A's q-dependent parts of a 3-link arm at (q, qd), into the `FullWork`
    ``F``: ``M4``, ``M5`` (`arm3_mass_parts_into`, erratum 1) and their Christoffel
    matrices ``C4``, ``C5`` (C = p4 C4 + p5 C5), which are all that M(q), C(q, qd) qd
    and the arm regressor need besides the parameters."""
    arm3_mass_parts_into(L, q, F.M4, F.M5, F.D4, F.D5)
    christoffel_matrix_into(F.D4, qd, F.C4)
    christoffel_matrix_into(F.D5, qd, F.C5)


@inline_kernel
def arm3_regressor_from_parts_into(F, v, a, Y):
    """`arm3_regressor` into ``Y`` (3, 5), from the parts `arm3_coriolis_parts_into`
    left in ``F``."""
    M4 = F.M4
    M5 = F.M5
    C4 = F.C4
    C5 = F.C5
    for i in range(3):
        for j in range(5):
            Y[i, j] = 0.0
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


@kernel
def arm_jacobian_dot(L, base, q, qd):
    """dJ/dt (3, n) of the tip Jacobian along (q, qd)."""
    n = L.shape[0]
    _, cs, sn, _, _ = arm_link_kinematics(L, base, q)
    Jd = np.empty((3, n))
    arm_jacobian_dot_into(L, cs, sn, qd, np.empty(n + 1), np.empty(n + 1), Jd)
    return Jd


@inline_kernel
def arm_jacobian_dot_into(L, cs, sn, qd, vx, vy, Jd):
    """`arm_jacobian_dot` into ``Jd`` (3, n), from the links' absolute-angle cosines
    ``cs`` and sines ``sn`` (n,) of `arm_kinematics_into`, with ``vx``, ``vy`` (n + 1,)
    as scratch: the velocities of the joints (``[n]``: the tip)."""
    n = L.shape[0]
    vx[0] = 0.0
    vy[0] = 0.0
    w = 0.0
    for i in range(n):
        w += qd[i]
        vx[i + 1] = vx[i] - L[i] * w * sn[i]
        vy[i + 1] = vy[i] + L[i] * w * cs[i]
    for j in range(n):
        Jd[0, j] = -(vy[n] - vy[j])
        Jd[1, j] = vx[n] - vx[j]
        Jd[2, j] = 0.0


@kernel
def grasp_jacobian_dot(g, th, thd):
    """dJ_e/dt (3, 3) of a grasp map."""
    Jd = np.empty((3, 3))
    grasp_jacobian_dot_into(g, math.sin(th), math.cos(th), thd, Jd)
    return Jd


@hot_kernel
def grasp_jacobian_dot_into(g, s, c, thd, Jd):
    """`grasp_jacobian_dot` into ``Jd`` (3, 3), from the sine and cosine of theta."""
    for i in range(3):
        for j in range(3):
            Jd[i, j] = 0.0
    Jd[0, 2] = (-c * g[0] + s * g[1]) * thd
    Jd[1, 2] = (-s * g[0] - c * g[1]) * thd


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
    out = np.empty((Je_all.shape[0], 3))
    motion_projection_into(Je_all, l2, wsum, out, np.empty((3, 3)), np.empty((3, 3)),
                           np.empty(3))
    return out


@hot_kernel
def motion_projection_into(Je_all, l2, wsum, out, H, Hinv, lam):
    """`motion_projection` into ``out`` (K, 3), with ``H``, ``Hinv`` (3, 3) and ``lam``
    (3,) as scratch."""
    K = Je_all.shape[0]
    for i in range(3):
        for j in range(3):
            H[i, j] = 0.0  # G W^-1 G^T
    for k in range(K):
        for i in range(3):
            for j in range(3):
                s = 0.0
                for r in range(3):
                    wr = l2 if r == 2 else 1.0
                    s += Je_all[k, r, i] * wr * Je_all[k, r, j]
                H[i, j] += s
    inv3_into(H, Hinv)
    matvec_into(Hinv, wsum, lam)
    for k in range(K):
        for r in range(3):
            wr = l2 if r == 2 else 1.0
            s = 0.0
            for i in range(3):
                s += Je_all[k, r, i] * lam[i]
            out[k, r] = wr * s


@kernel
def internal_part(Je_all, l2, w):
    """Internal (null-space) part (K, 3) of arm-on-payload wrenches w (K, 3)."""
    K = Je_all.shape[0]
    out = np.empty((K, 3))
    internal_part_into(Je_all, l2, w, out, np.empty((K, 3)), np.empty(3), np.empty((3, 3)),
                       np.empty((3, 3)), np.empty(3))
    return out


@hot_kernel
def internal_part_into(Je_all, l2, w, out, m, net, H, Hinv, lam):
    """`internal_part` into ``out`` (K, 3) (not ``w``), with ``m`` (K, 3), ``net``,
    ``lam`` (3,), ``H``, ``Hinv`` (3, 3) as scratch."""
    K = Je_all.shape[0]
    for i in range(3):
        net[i] = 0.0
    for k in range(K):
        for i in range(3):
            for r in range(3):
                net[i] += Je_all[k, r, i] * w[k, r]
    motion_projection_into(Je_all, l2, net, m, H, Hinv, lam)
    for k in range(K):
        for r in range(3):
            out[k, r] = w[k, r] - m[k, r]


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


#: The full-order law's scratch (``LawExtra.full``): an arm's Appendix A parts and their
#: Christoffel matrices, the 3x3 maps of `full_order_terms_into`, the velocities of the
#: joints and its regressor ``Y`` (3, m).
FullWork = namedtuple(
    "FullWork",
    ["M4", "M5", "D4", "D5", "C4", "C5", "T", "Jd", "Jed", "Ya", "TY", "Y", "Ye", "px",
     "py", "v1", "v2", "v3", "v4", "v5"])


@kernel
def full_work(m):
    """A fresh `FullWork` for a regressor of m columns."""
    return FullWork(
        np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3, 3)), np.zeros((3, 3, 3)),
        np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)),
        np.zeros((3, 3)), np.zeros((3, 5)), np.zeros((3, 5)), np.zeros((3, m)),
        np.zeros((3, 4)), np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), np.zeros(3),
        np.zeros(3), np.zeros(3))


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
    m = (5 if shared else 5 * K) + 4
    F = full_work(m)
    T = plant_work(Sm)
    kinematics_into(Sm, T, x, q, qd)
    ok = full_order_terms_into(Sm, T, F, xd, np.zeros(m), v, a, shared)
    return F.Y, ok


@inline_kernel
def full_order_terms_into(Sm, T, F, xd, phat, v, a, shared):
    """The full-order law's model of the arms and its regressor, for square 3-link arms,
    from the arms' kinematics in the `model.chain.PlantWork` ``T`` (what
    `model.chain.kinematics_into` leaves there: joint state, link cosines and sines, J,
    J^-1, its determinant, J_e, the payload angle's sine and cosine), with the
    `FullWork` ``F`` as scratch. Each arm's Appendix A parts are computed once, for both:

    * the model arms with the parameters ``phat`` (m,) (the estimates: 5 shared, or 5
      per arm, then the payload's 4), into ``T``: ``M`` (Appendix A, erratum 1),
      ``h = C qd``, ``jdqd``, ``jed``;
    * `full_regressor`'s ``Y`` (3, m) at (``v``, ``a``), into ``F.Y``.

    ``xd`` (3,): the payload velocity. Returns ok (False: an arm Jacobian is singular).
    """
    K = Sm.n.shape[0]
    na = 5 if shared else 5 * K
    sth = T.trig[0]
    cth = T.trig[1]
    Y = F.Y
    zero_columns_into(Y, na + 4)
    for k in range(K):
        s0 = Sm.start[k]
        L = Sm.L[s0:s0 + 3]
        qk = T.q[s0:s0 + 3]
        qdk = T.qd[s0:s0 + 3]
        cs = T.cs[s0:s0 + 3]
        sn = T.sn[s0:s0 + 3]
        off = 0 if shared else 5 * k
        p = phat[off:off + 5]
        arm3_coriolis_parts_into(L, qk, qdk, F)
        arm3_mass_from_parts_into(p, F.M4, F.M5, T.M[k])
        h = T.h[k]
        for i in range(3):
            h[i] = 0.0
            for j in range(3):
                h[i] += (p[3] * F.C4[i, j] + p[4] * F.C5[i, j]) * qdk[j]
        arm_jdot_qd_into(L, cs, sn, qdk, T.jdqd[k])
        Je = T.Je[k]
        grasp_jdot_xd_into(Sm.grasp[k], sth, cth, xd[2], T.jed[k])
        if T.jdet[k] == 0.0:
            return False
        # the regressor's columns of arm k
        Jinv = T.Jinv[k]
        Tk = F.T
        matmul_into(Jinv, Je, Tk)
        arm_jacobian_dot_into(L, cs, sn, qdk, F.px, F.py, F.Jd)
        grasp_jacobian_dot_into(Sm.grasp[k], sth, cth, xd[2], F.Jed)
        Tv = F.v1
        matvec_into(Tk, v, Tv)
        # dT/dt v = J^-1 (dJe/dt v - dJ/dt T v)
        r1 = F.v2
        r2 = F.v3
        matvec_into(F.Jed, v, r1)
        matvec_into(F.Jd, Tv, r2)
        for i in range(3):
            r1[i] -= r2[i]
        Tdv = F.v4
        matvec_into(Jinv, r1, Tdv)
        aq = F.v5
        matvec_into(Tk, a, aq)
        for i in range(3):
            aq[i] += Tdv[i]
        arm3_regressor_from_parts_into(F, Tv, aq, F.Ya)
        matmul_tn_into(Tk, F.Ya, F.TY)
        for i in range(3):
            for j in range(5):
                Y[i, off + j] += F.TY[i, j]
    payload_columns_into(sth, cth, xd[2], a, v, F, na)
    return True


@inline_kernel
def zero_columns_into(Y, m):
    """The first ``m`` columns of the regressor ``Y`` (3, >= m) set to zero."""
    for i in range(3):
        for j in range(m):
            Y[i, j] = 0.0


@inline_kernel
def payload_columns_into(s, c, thd, a, v, F, na):
    """The full-order regressor's payload columns ``F.Y[:, na:na + 4]``: Y_e at (a, v)
    (`payload_regressor_into`, into ``F.Ye``), from the payload angle's sine ``s`` and
    cosine ``c`` and its rate ``thd``."""
    payload_regressor_into(s, c, thd, a, v, False, F.Ye)
    for i in range(3):
        for j in range(4):
            F.Y[i, na + j] = F.Ye[i, j]
