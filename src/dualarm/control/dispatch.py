"""The compiled control laws, the force distribution, and the one dispatcher
`control_law_into` that compiled simulation loops call.

A law reads the model arms' quantities from a `dualarm.model.chain.PlantWork`
(``T``: joint state, M, h, J, Jdot qd, J_e, Jdot_e xd_e) and writes its results
into a `LawWork`, the law's workspace of preallocated arrays that a simulation
makes once per run (`law_work`), so that an evaluation allocates nothing. When
the controller's model arms are the plant's (the paper's case: the arms are
known, the payload is not), ``T`` is the plant's own workspace and the arm
terms are computed once per evaluation for both; otherwise
`LawExtra` holds the model's (``LawExtra.model``). Quantities a rule does not use
are not computed (least squares needs neither Q_k nor d_k of a square arm).

The hot path's kernels are `inline_kernel`s: inlined into the right-hand side, so
that their workspaces are not passed call by call (numba passes every array of a
tuple argument one by one). Callers off the hot path call one compiled copy
(`control_law_on`). The allocating forms (`control_law`, `distribute`,
`model_terms_links`) make fresh workspaces and call the same kernels: both give
the same bits.

Distribution rule codes (``control.kernels``): ``DIST_LS`` least squares
(eq. 15), ``DIST_WLS`` weighted least squares, ``DIST_INTERNAL`` internal-wrench
regulation.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..model.chain import (
    kinematics_into,
    plant_terms_into,
    plant_terms_on,
    plant_work,
    terms_on,
)
from ..model.jit import inline_kernel
from ..model.kernels import (
    STATUS_OK,
    STATUS_SINGULAR,
    hot_kernel,
    kernel,
    payload_coriolis_force_into,
    payload_mass_matrix_into,
)
from ..model.linalg import (
    cho_solve_jt_into,
    cholesky_into,
    inv3_into,
    matmul_into,
    matmul_tn_into,
    matvec_into,
    store3,
    tn3,
)
from .bounded import bounded_distribution_into
from .kernels import (
    ANTI_WINDUP_COMPENSATED,
    ANTI_WINDUP_SCALE,
    DIST_INTERNAL,
    DIST_LS,
    DIST_WLS,
    LAW_COMPUTED_TORQUE,
    LAW_FULL_ORDER,
    LAW_REDUCED_ORDER,
    STATUS_UNKNOWN_LAW,
    full_work,
    grasp_metric_length2,
    internal_part_into,
    motion_projection_into,
    payload_regressor_into,
    payload_wrench_into,
    slotine_li_errors_into,
)
from .square import square_full_order_terms

__all__ = ["LawWork", "LawExtra", "InternalWork", "law_work", "least_squares_into",
           "control_law_into", "control_law_on", "law_reads_joint_angles", "control_law",
           "model_law_work",
           "distribute", "distribute_into", "model_terms_links"]

#: A law's workspace (K arms, N joints, ``nmax`` links on the longest arm, m the
#: size of the controller state). It holds only what every law and rule may use:
#: a compiled call passes every array of a workspace argument one by one, so the
#: scratch of a few laws lives apart, in `LawExtra`.
LawWork = namedtuple(
    "LawWork",
    [
        "shared",  # (1,) int64: 1 when the model arms and grasps are the plant's
        "Ap", "AT",  # (K, 3, nmax): A'_k = Q_k J_k M_k^-1 and A_k^T = J_ek^T A'_k (eq. 11)
        "Q", "d",  # (K, 3, 3), (K, 3): eq. (5)'s Q_k and d_k of `wrench_maps_into`
        "H", "Hinv", "lam",  # (3, 3), (3, 3), (3,): the distribution's normal equations
        "s", "a", "v", "f",  # (3,): sliding variable, ddx_r - lam s, dx_r, commanded wrench
        "Y",  # (3, 4): the payload regressor (eq. 13, Appendix B)
        "cdot",  # (m,): rate of the controller state
        "tau",  # (N,): joint torques
        "pe",  # (4,): the payload parameters the distribution assumes
        "Me", "ge",  # (3, 3), (3,): that payload's M_e and g_e
        "Lc",  # (nmax, nmax): scratch Cholesky factor
        "X",  # (nmax, 3): scratch M^-1 J^T
        "r",  # (nmax,): scratch
        "A3", "B3",  # (3, 3): scratch
        "v3", "w3",  # (3,): scratch
        "scale",  # (1,): the factor the torque limits scaled the commanded wrench by (1: none)
        "Eb", "ub", "zb", "sb", "Jb", "Jbi", "rb", "db", "tb",  # `bounded_distribution_into`'s
    ],
)

#: The scratch only some laws and rules use, passed only to them: the controller
#: model's own arm terms (a `PlantWork`, used when the model arms are not the
#: plant's), the full-order law's (`kernels.FullWork`) and the internal-wrench
#: rule's (`InternalWork`).
LawExtra = namedtuple("LawExtra", ["model", "full", "internal"])

#: The internal-wrench rule's scratch (``LawExtra.internal``; K arms).
InternalWork = namedtuple(
    "InternalWork",
    ["Ms", "Msinv", "JeTQ", "A", "AAT", "Ainv", "H", "Hinv",  # (3, 3)
     "rhs", "xdd", "net", "net2", "a", "qa", "rk", "y", "lam",  # (3,)
     "c_all", "w_des", "tgt", "m"])  # (K, 3)


@kernel
def _new_law_work(K, N, nmax, m, pe):
    z33 = np.zeros((3, 3))
    return LawWork(
        np.zeros(1, dtype=np.int64), np.zeros((K, 3, nmax)), np.zeros((K, 3, nmax)),
        np.zeros((K, 3, 3)), np.zeros((K, 3)), z33.copy(), z33.copy(), np.zeros(3),
        np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((3, 4)), np.zeros(m),
        np.zeros(N), pe, z33.copy(), np.zeros(3), np.zeros((nmax, nmax)),
        np.zeros((nmax, 3)), np.zeros(nmax), z33.copy(), z33.copy(), np.zeros(3),
        np.zeros(3), np.ones(1), np.zeros((3, N)), np.zeros(N), np.zeros(N), np.zeros(N),
        z33.copy(), z33.copy(), np.zeros(3), np.zeros(3), np.zeros(3))


@kernel
def _new_law_extra(K, m, model):
    z33 = np.zeros((3, 3))
    iw = InternalWork(z33.copy(), z33.copy(), z33.copy(), z33.copy(), z33.copy(), z33.copy(),
                      z33.copy(), z33.copy(), np.zeros(3), np.zeros(3), np.zeros(3),
                      np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
                      np.zeros(3), np.zeros((K, 3)), np.zeros((K, 3)), np.zeros((K, 3)),
                      np.zeros((K, 3)))
    return LawExtra(model, full_work(max(m, 4)), iw)


@kernel
def _same_arms(S, Sm):
    """Whether the plant ``S`` and the model ``Sm`` have the same arms and grasps
    (then their arm terms at a joint state are the same numbers)."""
    if S.n.shape[0] != Sm.n.shape[0] or S.L.shape[0] != Sm.L.shape[0]:
        return False
    for k in range(S.n.shape[0]):
        if S.n[k] != Sm.n[k]:
            return False
        for j in range(3):
            if S.base[k, j] != Sm.base[k, j] or S.grasp[k, j] != Sm.grasp[k, j]:
                return False
    for i in range(S.L.shape[0]):
        if (S.L[i] != Sm.L[i] or S.m[i] != Sm.m[i] or S.c[i] != Sm.c[i]
                or S.Ic[i] != Sm.Ic[i]):
            return False
    return True


@kernel
def law_work(S, P):
    """A fresh `LawWork` and `LawExtra` for the law record ``P`` on the plant ``S``
    (their only allocation); ``shared`` is set when the model's arms are the plant's
    and the law uses the arms as given (not the full-order law, which estimates
    them)."""
    Sm = P.model
    model = plant_work(Sm)
    K = Sm.n.shape[0]
    Lw = _new_law_work(K, Sm.L.shape[0], model.M.shape[1], P.n_state, np.zeros(4))
    if P.law != LAW_FULL_ORDER and _same_arms(S, Sm):
        Lw.shared[0] = 1
    return Lw, _new_law_extra(K, P.n_state, model)


# --------------------------------------------------------------------------
# force distribution (eqs. 5, 7-8, 11, 14-15)
# --------------------------------------------------------------------------


@inline_kernel
def wrench_maps_into(n, T, Lw, need_qd):
    """For every model arm: A'_k (3, n_k) = Q_k J_k M_k^-1, the map from joint torques
    to the wrench on the payload, into ``Lw.Ap``; with ``need_qd`` also Q_k (eq. 5)
    and d_k = Q_k (b'_k + J_k M_k^-1 h_k), b'_k = Jdot_ek xd - Jdot_k qd_k, into
    ``Lw.Q``, ``Lw.d``, so that the arm-on-payload wrench is
    ``w_k = A'_k tau_k - Q_k J_ek xdd - d_k`` (eqs. 7-8 with f = -w). Square arms
    use A' = J^-T (``T.Jinv``) and need no inverse of M. ``T`` holds the arm terms.
    Returns ok.
    """
    for k in range(n.shape[0]):
        nk = n[k]
        M = T.M[k, :nk, :nk]
        J = T.J[k, :, :nk]
        Ap = Lw.Ap[k, :, :nk]
        Q = Lw.Q[k]
        if nk == 3:
            Jinv = T.Jinv[k]  # J^-1, from the joint state (`model.chain.joint_state_into`)
            for i in range(3):
                for j in range(3):
                    Ap[i, j] = Jinv[j, i]
            if T.jdet[k] == 0.0:
                return False
            if need_qd:
                matmul_into(Ap, M, Lw.B3)
                matmul_into(Lw.B3, Jinv, Q)
        else:
            Lc = Lw.Lc[:nk, :nk]
            if not cholesky_into(M, Lc):
                return False
            X = Lw.X[:nk]
            cho_solve_jt_into(Lc, J, X, Lw.r[:nk])  # M^-1 J^T (n, 3)
            matmul_into(J, X, Lw.A3)
            det = inv3_into(Lw.A3, Q)
            if not det > 0.0:
                return False
            matmul_into(Q, X.T, Ap)
        if need_qd:
            bprime = Lw.v3
            for r in range(3):
                bprime[r] = T.jed[k, r] - T.jdqd[k, r]
            d = Lw.d[k]
            matvec_into(Q, bprime, d)
            Ah = Lw.w3
            matvec_into(Ap, T.h[k, :nk], Ah)
            for r in range(3):
                d[r] += Ah[r]
    return True


@hot_kernel
def distribute_into(n, T, Lw, Iw, grasp, th, kind, weights, target, f, limits):
    """Joint torques ``Lw.tau`` (N,) that make the modelled payload wrench equal ``f``,
    from the maps `wrench_maps_into` left in ``Lw`` (with Q_k, d_k for the internal rule).

    LS and WLS: `least_squares_into`, within the torque limits ``limits`` (N,).
    INTERNAL (which does not know the limits: the plant saturates its torques): the
    model's arm-on-payload wrenches get the internal part ``target`` (K, 3) and the
    motion part that produces f; it needs the payload model (``Lw.Me``, ``Lw.ge``)
    for the predicted payload acceleration, and ``Iw`` (`InternalWork`) as scratch.
    Returns a status code.
    """
    if kind == DIST_LS or kind == DIST_WLS:
        return least_squares_into(n, T.Je, Lw.Ap, Lw.AT, Lw.H, Lw.Hinv, Lw.lam, kind,
                                  weights, f, Lw.tau, limits, Lw)
    return _internal_rule(n, T, Lw, Iw, grasp, th, target, f)


@inline_kernel
def least_squares_into(n, Je, Ap, AT, H, Hinv, lam, kind, weights, f, tau, limits, Lw):
    """The (weighted) least-squares distribution into ``tau`` (N,); returns a status.

    LS (eq. 15, K arms): tau_k = A_k (sum_j A_j^T A_j)^-1 f with
    A_k^T = J_ek^T Q_k J_k M_k^-1 (eq. 11), from ``Je`` (K, 3, 3) and
    ``Ap`` (K, 3, nmax) = A'_k = Q_k J_k M_k^-1. WLS: tau_k = W_k^-1 A_k
    (sum_j A_j^T W_j^-1 A_j)^-1 f, ``weights`` (N,) the diagonal of W. ``AT``, ``H``,
    ``Hinv``, ``lam``: scratch (A_k^T, the normal matrix, its inverse, its solution).
    Where eq. (15)'s torques exceed the limits ``limits`` (N,), the bounded
    least-squares torques instead (`dualarm.control.bounded`; ``Lw``: its scratch, and
    ``Lw.scale[0]`` the factor the wrench was scaled by when it is beyond the limits).
    """
    K = n.shape[0]
    wls = kind == DIST_WLS
    for i in range(3):
        for j in range(3):
            H[i, j] = 0.0
    s0 = 0
    for k in range(K):
        nk = n[k]
        if nk == 3 and not wls:
            _square_normal_into(Je[k], Ap[k], AT[k], H)
            s0 += 3
            continue
        AkT = AT[k, :, :nk]
        matmul_tn_into(Je[k], Ap[k, :, :nk], AkT)
        for i in range(3):
            for j in range(i, 3):  # H is symmetric: the (j, i) sum is the same products
                acc = 0.0
                if wls:
                    for c in range(nk):
                        acc += AkT[i, c] * (1.0 / weights[s0 + c]) * AkT[j, c]
                else:
                    for c in range(nk):
                        acc += AkT[i, c] * AkT[j, c]
                H[i, j] += acc
        s0 += nk
    for i in range(3):
        for j in range(i):
            H[i, j] = H[j, i]
    det = inv3_into(H, Hinv)
    if not det > 0.0:
        for i in range(tau.shape[0]):
            tau[i] = 0.0
        return STATUS_SINGULAR
    matvec_into(Hinv, f, lam)
    l0, l1, l2 = lam[0], lam[1], lam[2]
    s0 = 0
    for k in range(K):
        nk = n[k]
        for c in range(nk):
            acc = AT[k, 0, c] * l0 + AT[k, 1, c] * l1 + AT[k, 2, c] * l2
            tau[s0 + c] = (1.0 / weights[s0 + c]) * acc if wls else acc
        s0 += nk
    for i in range(tau.shape[0]):
        if abs(tau[i]) > limits[i]:  # a limit binds (a NaN torque does not get here)
            st, alpha = bounded_distribution_into(AT, n, weights, wls, limits, f, lam, tau,
                                                  Lw.Eb, Lw.ub, Lw.zb, Lw.sb, Lw.Jb, Lw.Jbi,
                                                  Lw.rb, Lw.db, Lw.tb)
            Lw.scale[0] = alpha
            return st
    Lw.scale[0] = 1.0
    return STATUS_OK


@inline_kernel
def _square_normal_into(Je, Ap, AT, H):
    """`least_squares_into`'s share of a square (3-link) arm, unweighted:
    ``AT[:, :3] = J_e^T A'`` (A_k^T, eq. 11) and ``H += A_k^T A_k`` (its upper triangle),
    in scalars (`model.linalg.tn3`): the sums of `matmul_tn_into` and of the general
    loop, in their order (the same bits)."""
    t = tn3(Je, Ap)
    store3(t, AT)
    t00, t01, t02, t10, t11, t12, t20, t21, t22 = t
    H[0, 0] += 0.0 + t00 * t00 + t01 * t01 + t02 * t02
    H[0, 1] += 0.0 + t00 * t10 + t01 * t11 + t02 * t12
    H[0, 2] += 0.0 + t00 * t20 + t01 * t21 + t02 * t22
    H[1, 1] += 0.0 + t10 * t10 + t11 * t11 + t12 * t12
    H[1, 2] += 0.0 + t10 * t20 + t11 * t21 + t12 * t22
    H[2, 2] += 0.0 + t20 * t20 + t21 * t21 + t22 * t22


@inline_kernel
def _internal_rule(n, T, Lw, iw, grasp, th, target, f):
    """`distribute_into`'s internal-wrench rule, with ``iw`` (`InternalWork`) as scratch.

    Inlined, although only the internal rule runs it: as a compiled call on a branch
    the paper's runs never take, it made every right-hand side slower (the paper's
    5-s run 3.95-4.84 ms against 3.28-3.72 inlined, in alternation; the call passes
    ``T`` and ``Lw``, 70 arrays, field by field)."""
    K = n.shape[0]
    tau = Lw.tau
    for i in range(tau.shape[0]):
        tau[i] = 0.0
    # internal-wrench regulation: predicted payload acceleration from eq. (9)
    Ms = iw.Ms
    rhs = iw.rhs
    for i in range(3):
        rhs[i] = f[i] - Lw.ge[i]
        for j in range(3):
            Ms[i, j] = Lw.Me[i, j]
    for k in range(K):
        matmul_tn_into(T.Je[k], Lw.Q[k], iw.JeTQ)
        matmul_into(iw.JeTQ, T.Je[k], iw.A)
        for i in range(3):
            for j in range(3):
                Ms[i, j] += iw.A[i, j]
        for i in range(3):
            for j in range(3):
                rhs[i] -= T.Je[k, j, i] * Lw.d[k, j]
    det = inv3_into(Ms, iw.Msinv)
    if not det > 0.0:
        return STATUS_SINGULAR
    xdd = iw.xdd
    matvec_into(iw.Msinv, rhs, xdd)
    # c_k = -Q_k J_ek xdd - d_k; net G c; desired w = G_W^+ (f + G c) + target
    c_all = iw.c_all
    net = iw.net
    for i in range(3):
        net[i] = f[i]
    a = iw.a
    qa = iw.qa
    for k in range(K):
        matvec_into(T.Je[k], xdd, a)
        matvec_into(Lw.Q[k], a, qa)
        for r in range(3):
            c_all[k, r] = -qa[r] - Lw.d[k, r]
        for i in range(3):
            for r in range(3):
                net[i] += T.Je[k, r, i] * c_all[k, r]
    l2 = grasp_metric_length2(grasp, th)
    w_des = iw.w_des
    motion_projection_into(T.Je, l2, net, w_des, iw.H, iw.Hinv, iw.lam)
    tgt = iw.tgt  # only the internal part of target counts
    internal_part_into(T.Je, l2, target, tgt, iw.m, iw.net2, iw.H, iw.Hinv, iw.lam)
    s0 = 0
    rk = iw.rk
    AAT = iw.AAT
    for k in range(K):
        nk = n[k]
        for r in range(3):
            rk[r] = w_des[k, r] + tgt[k, r] - c_all[k, r]
        Ap = Lw.Ap[k, :, :nk]
        # minimum-norm tau_k with A'_k tau_k = rk
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for c in range(nk):
                    acc += Ap[i, c] * Ap[j, c]
                AAT[i, j] = acc
        det = inv3_into(AAT, iw.Ainv)
        if not det > 0.0:
            return STATUS_SINGULAR
        matvec_into(iw.Ainv, rk, iw.y)
        for c in range(nk):
            acc = 0.0
            for i in range(3):
                acc += Ap[i, c] * iw.y[i]
            tau[s0 + c] = acc
        s0 += nk
    return STATUS_OK


# --------------------------------------------------------------------------
# the laws: law(P, Lw, T, x, xd, xr, xdr, xddr, c) -> status, writing Lw.f (the
# payload wrench to produce), Lw.cdot, Lw.s and Lw.pe (the payload its distribution
# assumes)
# --------------------------------------------------------------------------


@hot_kernel
def _dead_zone(v, d):
    """``v`` moved towards 0 by ``d`` >= 0 (0 inside the zone); ``v`` itself for ``d = 0``."""
    if d == 0.0:
        return v
    return v - d if v > d else (v + d if v < -d else 0.0)


@hot_kernel
def adaptation_rate_into(P, Y, s, c, cdot):
    """The adaptation law dp^/dt = -Gamma^-1 Y^T s (eq. 13) into ``cdot`` (m,), for the
    regressor ``Y`` (3, >= m), the sliding variable ``s`` (3,), the estimates ``c`` (m,)
    and the diagonal of Gamma^-1 ``P.ginv``, with the robust options of the record
    (`dualarm.control.adaptive.Adaptation`; all off: eq. 13 itself): a dead zone on each
    component of ``s`` (``P.adapt_opts[1:4]``), leakage ``-Gamma^-1 sigma (p^ - p_ref)``
    (sigma-modification, ``P.adapt_opts[0]``), and projection onto the box
    ``[P.p_lo, P.p_hi]`` (a rate that would leave it at its boundary is zero)."""
    ginv = P.ginv
    opts = P.adapt_opts
    s0 = _dead_zone(s[0], opts[1])
    s1 = _dead_zone(s[1], opts[2])
    s2 = _dead_zone(s[2], opts[3])
    sigma = opts[0]
    for j in range(cdot.shape[0]):
        acc = Y[0, j] * s0 + Y[1, j] * s1 + Y[2, j] * s2
        if sigma != 0.0:
            acc += sigma * (c[j] - P.p_ref[j])
        v = -ginv[j] * acc
        if (c[j] <= P.p_lo[j] and v < 0.0) or (c[j] >= P.p_hi[j] and v > 0.0):
            v = 0.0
        cdot[j] = v


@inline_kernel
def reduced_order_law(P, Lw, T, x, xd, xr, xdr, xddr, phat):
    """Reduced-order adaptive control law (`Law.REDUCED_ORDER`).

    f_ec = M^_e (ddx_r - lam s) + C^_e dx_r (eq. 12, erratum 5), with the
    4-parameter payload model p^ (eq. 10); dp^/dt = -Gamma^-1 Y_e^T s
    (eq. 13, Appendix B; ``P.printed`` selects the regressor form, erratum 6).
    `control_law_into` turns f_ec into torques with the model arms (eqs. 11, 15).
    """
    sth = T.trig[0]
    cth = T.trig[1]
    slotine_li_errors_into(x, xd, xr, xdr, xddr, P.lam, Lw.s, Lw.a, Lw.v)
    payload_wrench_into(phat, sth, cth, xd[2], Lw.a, Lw.v, Lw.A3, Lw.f)
    for j in range(4):
        Lw.pe[j] = phat[j]
    for j in range(phat.shape[0]):
        Lw.cdot[j] = 0.0
    if P.adapt:
        payload_regressor_into(sth, cth, xd[2], Lw.a, Lw.v, P.printed, Lw.Y)
        s = Lw.s
        if P.adapt_opts[4] == ANTI_WINDUP_COMPENSATED:
            # adapt on the compensated error s - chi (`compensation_rate_into`)
            s = Lw.w3
            for i in range(3):
                s[i] = Lw.s[i] - phat[4 + i]
        adaptation_rate_into(P, Lw.Y, s, phat[:4], Lw.cdot[:4])
    return STATUS_OK


@inline_kernel
def n_estimates(P):
    """How many entries of the controller state are estimates (the rest, 3 with the
    compensated anti-windup, are its filter state chi)."""
    return P.n_state - 3 if P.adapt_opts[4] == ANTI_WINDUP_COMPENSATED else P.n_state


@hot_kernel
def compensation_rate_into(P, Lw, sth, cth, thd, chi, chid):
    """The compensated anti-windup's filter into ``chid`` (3,) = chi' (Karason &
    Annaswamy, "Adaptive control in the presence of input constraints", IEEE TAC
    39(11), 1994, applied to the Slotine-Li law; `Adaptation`).

    With the torque limits scaling the commanded wrench f to ``alpha f``
    (`dualarm.control.bounded`), the payload feels ``Delta = (alpha - 1) f`` less
    than commanded. On the reduced-order law's own model of the closed chain, one
    rigid body with the payload's parameters (eqs. 10, 12), the sliding variable
    answers that as ``M_e chi' + C_e chi + lam M_e chi = Delta``: the filter, with the
    controller model's nominal payload (always physical). The estimates adapt on
    ``s - chi``, the part of ``s`` the saturation does not explain; with no
    saturation chi decays to zero at the rate lam.
    """
    pe = P.model.pe
    M = Lw.A3
    r = Lw.v3
    payload_mass_matrix_into(pe, sth, cth, M)
    dl = Lw.scale[0] - 1.0
    lam = P.lam
    r[0] = dl * Lw.f[0] - (-pe[2] * cth + pe[3] * sth) * thd * chi[2]
    r[1] = dl * Lw.f[1] - (-pe[2] * sth - pe[3] * cth) * thd * chi[2]
    r[2] = dl * Lw.f[2]
    inv3_into(M, Lw.B3)  # M_e of a physical payload is positive definite
    matvec_into(Lw.B3, r, chid)
    for i in range(3):
        chid[i] -= lam * chi[i]


@inline_kernel
def full_order_law(P, Lw, T, F, x, xd, xr, xdr, xddr, phat):
    """Full-order adaptive control law (`Law.FULL_ORDER`): f = Y(dx_r, ddx_r - lam s) p^,
    dp^/dt = -Gamma^-1 Y^T s, with the regressor of `kernels.full_order_terms_into`
    (in scalars: `square.square_full_order_terms`; the `FullWork` ``F`` holds ``Y``),
    which also leaves in ``T`` the model arms as currently estimated, with which
    `control_law_into` distributes f. ``T`` holds the model arms' kinematics at the
    plant's joint state (`model.chain.kinematics_into`)."""
    Sm = P.model
    slotine_li_errors_into(x, xd, xr, xdr, xddr, P.lam, Lw.s, Lw.a, Lw.v)
    m = phat.shape[0]
    for j in range(4):
        Lw.pe[j] = phat[m - 4 + j]
    for j in range(m):
        Lw.cdot[j] = 0.0
    if not square_full_order_terms(Sm, T, F, xd, phat, Lw.v, Lw.a, P.shared):
        for i in range(3):
            Lw.f[i] = 0.0
        return STATUS_SINGULAR
    Y = F.Y[:, :m]
    matvec_into(Y, phat, Lw.f)
    if P.adapt:
        adaptation_rate_into(P, Y, Lw.s, phat, Lw.cdot)
    return STATUS_OK


@hot_kernel
def _full_order_into(P, Lw, T, F, q, qd, x, xd, xr, xdr, xddr, c):
    """The full-order law with its model arms ``T`` (a `model.chain.PlantWork`) at the
    plant's joint state ``q``, ``qd`` (N,), and their maps A'_k, A_k^T
    (`wrench_maps_into`); returns ``(ok, status)`` as `control_law_into` uses them.

    One compiled call, not inlined into the right-hand side: the other laws' code in
    the integrator then stays as small as without the full-order law (inlined, the
    larger function slowed the paper's reduced-order runs by about 8 %)."""
    Sm = P.model
    kinematics_into(Sm, T, x, q, qd)
    st = full_order_law(P, Lw, T, F, x, xd, xr, xdr, xddr, c)
    if st != STATUS_OK:
        return False, st
    return wrench_maps_into(Sm.n, T, Lw, P.dist_rule == DIST_INTERNAL), st


@inline_kernel
def computed_torque_law(P, Lw, T, x, xd, xr, xdr, xddr, c):
    """Computed torque on the model's eq. (9) (`Law.COMPUTED_TORQUE`).

    The commanded payload acceleration is
    ``a = xdd_d - K_d (xd - xd_d) - K_p (x - x_d)``. With the model arms'
    ``A'_k = Q_k J_k M_k^-1``, ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5) and
    ``d_k`` (`wrench_maps_into`, called with Q_k and d_k before the law), the
    arm-on-payload wrenches are ``w_k = A'_k tau_k - Q_k J_ek xdd - d_k`` (eqs. 7-8),
    and the payload's eq. (2) becomes eq. (9):
    ``M xdd = sum_k A_k^T tau_k - g_e - sum_k J_ek^T d_k`` with
    ``M = M_e + sum_k J_ek^T Q_k J_ek`` and ``A_k^T = J_ek^T A'_k`` (eq. 11).
    The wrench ``f = M a + g_e + sum_k J_ek^T d_k``, distributed so that
    ``sum_k A_k^T tau_k = f`` (eq. 15 or another rule), gives ``xdd = a`` when
    the model is the plant: the error obeys ``e'' + K_d e' + K_p e = 0``.
    ``Lw.s = (xd - xd_d) + lam (x - x_d)`` for logging; the payload is the model's.
    """
    Sm = P.model
    K = Sm.n.shape[0]
    acc = Lw.a
    for i in range(3):
        e = x[i] - xr[i]
        ed = xd[i] - xdr[i]
        Lw.s[i] = ed + P.lam * e
        acc[i] = xddr[i] - P.kd[i] * ed - P.kp[i] * e
    for j in range(4):
        Lw.pe[j] = Sm.pe[j]
    sth = T.trig[0]
    cth = T.trig[1]
    Ms = Lw.H
    f = Lw.f
    payload_mass_matrix_into(Sm.pe, sth, cth, Ms)
    payload_coriolis_force_into(Sm.pe, sth, cth, xd[2], f)
    JeTQ = Lw.A3
    A = Lw.B3
    for k in range(K):
        matmul_tn_into(T.Je[k], Lw.Q[k], JeTQ)
        matmul_into(JeTQ, T.Je[k], A)
        for i in range(3):
            for j in range(3):
                Ms[i, j] += A[i, j]
                f[i] += T.Je[k, j, i] * Lw.d[k, j]
    Ma = Lw.v3
    matvec_into(Ms, acc, Ma)
    for i in range(3):
        f[i] += Ma[i]
    return STATUS_OK


# --------------------------------------------------------------------------
# the dispatcher: one entry point for every compiled law
# --------------------------------------------------------------------------


@inline_kernel
def law_reads_joint_angles(P, Lw):
    """Whether `control_law_into` reads the plant's joint angles ``W.q`` (and not only
    the arm terms computed from their cosines and sines): the full-order law (its
    regressor), and any law whose model arms are not the plant's (their kinematics)."""
    return P.law == LAW_FULL_ORDER or Lw.shared[0] != 1


@inline_kernel
def control_law_into(P, Lw, Xw, W, x, xd, xr, xdr, xddr, c):
    """Evaluate the compiled law ``P.law`` (a `LawRecord`) into ``Lw``: joint torques
    ``Lw.tau (N,)``, the controller state's rate ``Lw.cdot (m,)``, the commanded payload
    wrench ``Lw.f (3,)`` and the sliding variable ``Lw.s (3,)``; returns a status code.

    ``W`` is the plant's workspace after `model.chain.joint_state_into` and
    `model.chain.plant_terms_into` (its joint state, and its arm terms, which are the
    model's when ``Lw.shared``). The model arms' terms ``T``: the plant's, the
    model's own (`model.chain.plant_terms_into` on ``Xw.model``), or the full-order
    law's current estimates (`kernels.full_order_terms_into` on ``Xw.model``, in one
    compiled call, `_full_order_into`). The law gives the wrench ``f`` the payload is
    to feel; the rule ``P.dist_rule`` turns it into torques (eqs. 11, 15) with the
    payload model ``Lw.pe``. ``Xw`` (`LawExtra`) is passed on only to the laws and
    rules that use it. An identifier that is not a `Law` gives
    ``STATUS_UNKNOWN_LAW`` (and zero torques).
    """
    Sm = P.model
    rule = P.dist_rule
    if P.law == LAW_FULL_ORDER:  # the arms as currently estimated
        T = Xw.model
        ok, st = _full_order_into(P, Lw, T, Xw.full, W.q, W.qd, x, xd, xr, xdr, xddr, c)
    else:
        if Lw.shared[0] == 1:
            T = W
        else:
            T = Xw.model
            kinematics_into(Sm, T, x, W.q, W.qd)
            plant_terms_into(Sm, T, xd)
        need_qd = P.law == LAW_COMPUTED_TORQUE or rule == DIST_INTERNAL
        ok = wrench_maps_into(Sm.n, T, Lw, need_qd)
        if P.law == LAW_REDUCED_ORDER:
            st = reduced_order_law(P, Lw, T, x, xd, xr, xdr, xddr, c)
        elif P.law == LAW_COMPUTED_TORQUE:
            st = (computed_torque_law(P, Lw, T, x, xd, xr, xdr, xddr, c) if ok
                  else STATUS_SINGULAR)
        else:
            st = STATUS_UNKNOWN_LAW
    if st == STATUS_OK and not ok:
        st = STATUS_SINGULAR
    if st != STATUS_OK:
        for i in range(Lw.tau.shape[0]):
            Lw.tau[i] = 0.0
        if st == STATUS_UNKNOWN_LAW:
            for i in range(Lw.cdot.shape[0]):
                Lw.cdot[i] = 0.0
            for i in range(3):
                Lw.f[i] = 0.0
                Lw.s[i] = 0.0
        return st
    if rule == DIST_INTERNAL:
        sth = math.sin(x[2])
        cth = math.cos(x[2])
        payload_mass_matrix_into(Lw.pe, sth, cth, Lw.Me)
        payload_coriolis_force_into(Lw.pe, sth, cth, xd[2], Lw.ge)
        return _internal_rule(Sm.n, T, Lw, Xw.internal, Sm.grasp, x[2], P.dist_target, Lw.f)
    st = least_squares_into(Sm.n, T.Je, Lw.Ap, Lw.AT, Lw.H, Lw.Hinv, Lw.lam, rule,
                            P.dist_weights, Lw.f, Lw.tau, Sm.tau_max, Lw)
    if P.adapt_opts[4] == ANTI_WINDUP_COMPENSATED:
        if P.adapt and P.law == LAW_REDUCED_ORDER:
            compensation_rate_into(P, Lw, T.trig[0], T.trig[1], xd[2], c[4:7], Lw.cdot[4:7])
    elif P.adapt_opts[4] == ANTI_WINDUP_SCALE and Lw.scale[0] < 1.0:
        # anti-windup: the limits scaled the wrench down by alpha, and the tracking error
        # is partly the saturation's: adapt alpha times as fast (continuous in the state,
        # so an integrator does not chatter as it would on a freeze;
        # `dualarm.control.adaptive.Adaptation`)
        a = Lw.scale[0]
        for i in range(Lw.cdot.shape[0]):
            Lw.cdot[i] *= a
    return st


# --------------------------------------------------------------------------
# allocating forms
# --------------------------------------------------------------------------


@kernel
def model_law_work(P):
    """Fresh workspaces ``(W, Lw, Xw)`` for evaluating the law record ``P`` at a joint
    state of its own model (`_control_law_on`): the model's `PlantWork`, serving as both
    plant and model, the law's `LawWork` and `LawExtra`."""
    Sm = P.model
    W = plant_work(Sm)
    K = Sm.n.shape[0]
    Lw = _new_law_work(K, Sm.L.shape[0], W.M.shape[1], P.n_state, np.zeros(4))
    Xw = _new_law_extra(K, P.n_state, W)
    return W, Lw, Xw


@kernel
def control_law(P, x, xd, q, qd, xr, xdr, xddr, c):
    """`control_law_into` at the joint state ``q``, ``qd`` (N,) with fresh workspaces.

    Returns ``(tau (N,), c_dot (m,), f (3,), s (3,), status)``.
    """
    W, Lw, Xw = model_law_work(P)
    st = _control_law_on(P, Lw, Xw, W, x, xd, q, qd, xr, xdr, xddr, c)
    return Lw.tau, Lw.cdot, Lw.f, Lw.s, st


@hot_kernel
def _control_law_on(P, Lw, Xw, W, x, xd, q, qd, xr, xdr, xddr, c):
    """`control_law`'s work, without numba's runtime."""
    Sm = P.model
    kinematics_into(Sm, W, x, q, qd)
    if P.law != LAW_FULL_ORDER:
        Lw.shared[0] = 1
        plant_terms_on(Sm, W, xd)
    return control_law_on(P, Lw, Xw, W, x, xd, xr, xdr, xddr, c)


@hot_kernel
def control_law_on(P, Lw, Xw, W, x, xd, xr, xdr, xddr, c):
    """`control_law_into`, called (not inlined: one compiled copy for the callers that
    are not the hot path)."""
    return control_law_into(P, Lw, Xw, W, x, xd, xr, xdr, xddr, c)


@kernel
def model_terms_links(S, x, xd, q, qd):
    """The model arms' terms at a joint state: a `model.chain.PlantWork` of ``S``
    after `model.chain.plant_terms_into` (``M``, ``h``, ``J``, ``jdqd``, ``Je``, ``jed``)."""
    W = plant_work(S)
    terms_on(S, W, x, xd, q, qd)
    return W


@kernel
def distribute(S, T, pe, th, xd_th, f, kind, weights, target):
    """Joint torques (N,) that make the modelled payload wrench equal ``f`` (eq. 15
    and the other rules, `distribute_into`), with the model arms' terms ``T``
    (`model_terms_links`) and the payload parameters ``pe`` (4,) (used by the
    internal rule). Returns ``(tau, status)``."""
    nmax = T.M.shape[1]
    K = S.n.shape[0]
    Lw = _new_law_work(K, S.L.shape[0], nmax, 0, pe.copy())
    Xw = _new_law_extra(K, 0, T)
    st = _distribute_on(S, T, Lw, Xw, pe, th, xd_th, f, kind, weights, target)
    return Lw.tau, st


@hot_kernel
def _distribute_on(S, T, Lw, Xw, pe, th, xd_th, f, kind, weights, target):
    """`distribute`'s work, without numba's runtime (`wrench_maps_into` is inlined)."""
    if not wrench_maps_into(S.n, T, Lw, kind == DIST_INTERNAL):
        return STATUS_SINGULAR
    if kind == DIST_INTERNAL:
        s = math.sin(th)
        c = math.cos(th)
        payload_mass_matrix_into(pe, s, c, Lw.Me)
        payload_coriolis_force_into(pe, s, c, xd_th, Lw.ge)
    return distribute_into(S.n, T, Lw, Xw.internal, S.grasp, th, kind, weights, target, f,
                           S.tau_max)
