"""Square (3-link) arms in scalars: the joint state, the arm terms and eq. (9)'s
per-arm terms of `model.chain` when every arm of the system has three links (the
paper's system).

Each function performs the general code's operations in the same order (the same
bits), but indexes the arm's rows and keeps its quantities in local scalars instead
of taking a dozen array views per arm: a loop over such views kept their pointers in
step, and the compiled code spent most of its instructions moving them between
registers and the stack (5-s paper run 4.1-4.4 -> 2.8-3.1 ms). ``S`` is the system's
arrays, ``W`` the plant's workspace (`model.chain.PlantWork`), ``k`` the arm.
"""

from __future__ import annotations

import numpy as np

from .jit import inline_kernel
from .kernels import (
    STATUS_NOT_PD,
    STATUS_OK,
    STATUS_SINGULAR,
    arm3_terms,
    grasp_jdot_xd_into,
    ik3_angles,
    ik3_trig,
    link_terms,
)
from .linalg import add3, inv3_scalars, mm3, store3, tn3

__all__ = ["all_square", "square_joint_state", "square_plant_terms", "square_wrench_share",
           "square_accelerations", "square_wrench_terms_into", "grasp_terms_into",
           "positive_definite3"]


@inline_kernel
def all_square(S):
    """Whether every arm of the system ``S`` has three links (this module's case)."""
    return S.n.shape[0] * 3 == S.L.shape[0]


@inline_kernel
def square_joint_state(S, W, k, x, xd, sth, cth, angles):
    """`model.chain.joint_state_into` for arm ``k`` (every arm square, so no
    self-motion): the grasp's pose (eq. 3), the IK (`ik3_trig`), the joint positions,
    J, J_e, J^-1 and qd = J^-1 J_e xd into ``W``. Returns the arm's status."""
    s0 = S.start[k]
    l1 = S.L[s0]
    l2 = S.L[s0 + 1]
    l3 = S.L[s0 + 2]
    bx = S.base[k, 0]
    by = S.base[k, 1]
    W.Px[k, 0] = bx
    W.Py[k, 0] = by
    g0 = S.grasp[k, 0]
    g1 = S.grasp[k, 1]
    ca = S.trig[k, 2]  # the tip's angle theta + alpha_k
    sa = S.trig[k, 3]
    ct = cth * ca - sth * sa
    st = sth * ca + cth * sa
    status, s2, c1, s1, c2, cs0, sn0, cs1, sn1 = ik3_trig(  # the grasp's pose (eq. 3)
        l1, l2, l3, bx, by, S.trig[k, 0], S.trig[k, 1], x[0] + cth * g0 - sth * g1,
        x[1] + sth * g0 + cth * g1, ct, st, S.elbow[k])
    W.margin[k] = abs(s2)
    W.jdet[k] = 0.0
    if status != STATUS_OK:
        for i in range(3):
            W.q[s0 + i] = np.nan
            W.qd[s0 + i] = np.nan
        return status
    W.cs[s0] = cs0
    W.sn[s0] = sn0
    W.cs[s0 + 1] = cs1
    W.sn[s0 + 1] = sn1
    W.cs[s0 + 2] = ct
    W.sn[s0 + 2] = st
    nan = np.nan
    q1, q2, q3 = ik3_angles(s1, c1, s2, c2, cs1, sn1, ct, st) if angles else (nan, nan, nan)
    W.q[s0] = q1
    W.q[s0 + 1] = q2
    W.q[s0 + 2] = q3
    a = S.base[k, 2] + q1  # the link angles and joint positions
    W.phi[s0] = a
    a += q2
    W.phi[s0 + 1] = a
    W.phi[s0 + 2] = a + q3
    x1 = bx + l1 * cs0
    y1 = by + l1 * sn0
    x2 = x1 + l2 * cs1
    y2 = y1 + l2 * sn1
    x3 = x2 + l3 * ct
    y3 = y2 + l3 * st
    W.Px[k, 1] = x1
    W.Py[k, 1] = y1
    W.Px[k, 2] = x2
    W.Py[k, 2] = y2
    W.Px[k, 3] = x3
    W.Py[k, 3] = y3
    j00 = -(y3 - by)  # the tip Jacobian (`tip_jacobian_into`)
    j01 = -(y3 - y1)
    j02 = -(y3 - y2)
    j10 = x3 - bx
    j11 = x3 - x1
    j12 = x3 - x2
    store3((j00, j01, j02, j10, j11, j12, 1.0, 1.0, 1.0), W.J[k])
    e02 = -sth * g0 - cth * g1  # the grasp Jacobian (`grasp_jacobian_into`)
    e12 = cth * g0 - sth * g1
    store3((1.0, 0.0, e02, 0.0, 1.0, e12, 0.0, 0.0, 1.0), W.Je[k])
    xd0, xd1, xd2 = xd[0], xd[1], xd[2]
    v0 = 1.0 * xd0 + 0.0 * xd1 + e02 * xd2  # J_e xd, as `matvec_into` sums it
    v1 = 0.0 * xd0 + 1.0 * xd1 + e12 * xd2
    v2 = 0.0 * xd0 + 0.0 * xd1 + 1.0 * xd2
    det, ji = inv3_scalars(j00, j01, j02, j10, j11, j12, 1.0, 1.0, 1.0)
    W.jdet[k] = det
    store3(ji, W.Jinv[k])
    if det == 0.0:
        for i in range(3):
            W.qd[s0 + i] = np.nan
        return STATUS_SINGULAR
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = ji
    W.qd[s0] = i00 * v0 + i01 * v1 + i02 * v2  # J^-1 J_e xd
    W.qd[s0 + 1] = i10 * v0 + i11 * v1 + i12 * v2
    W.qd[s0 + 2] = i20 * v0 + i21 * v1 + i22 * v2
    return STATUS_OK


@inline_kernel
def square_plant_terms(S, W, k, thd, sth, cth):
    """`plant_terms_into` for arm ``k`` when every arm is square (3 links): the links'
    terms (`link_terms`) and M, h (`arm3_terms`) in scalars, the arm's rows indexed (as
    `square_joint_state`); the same operations in the same order."""
    s0 = S.start[k]
    Px = W.Px[k]
    Py = W.Py[k]
    g0x, g0y, a0x, a0y, w, sx, sy = link_terms(S.L[s0], S.c[s0], W.cs[s0], W.sn[s0], Px[0],
                                               Py[0], W.qd[s0], 0.0, 0.0, 0.0)
    g1x, g1y, a1x, a1y, w, sx, sy = link_terms(S.L[s0 + 1], S.c[s0 + 1], W.cs[s0 + 1],
                                               W.sn[s0 + 1], Px[1], Py[1], W.qd[s0 + 1],
                                               w, sx, sy)
    g2x, g2y, a2x, a2y, w, sx, sy = link_terms(S.L[s0 + 2], S.c[s0 + 2], W.cs[s0 + 2],
                                               W.sn[s0 + 2], Px[2], Py[2], W.qd[s0 + 2],
                                               w, sx, sy)
    Mt, ht = arm3_terms(S.m[s0], S.m[s0 + 1], S.m[s0 + 2], S.Ic[s0], S.Ic[s0 + 1],
                        S.Ic[s0 + 2], g0x, g1x, g2x, g0y, g1y, g2y, Px[0], Px[1], Px[2],
                        Py[0], Py[1], Py[2], a0x, a1x, a2x, a0y, a1y, a2y)
    store3(Mt, W.M[k])
    W.h[k, 0], W.h[k, 1], W.h[k, 2] = ht
    W.jdqd[k, 0] = sx
    W.jdqd[k, 1] = sy
    W.jdqd[k, 2] = 0.0
    grasp_jdot_xd_into(S.grasp[k], sth, cth, thd, W.jed[k])


@inline_kernel
def square_wrench_share(S, W, k, tau, Ms, rhs):
    """`reduced_dynamics_into`'s terms of arm ``k`` when every arm is square: its
    saturated torques less h, the checks, Q_k and c_k (`square_wrench_terms_into`) and
    its share of eq. (9) (`grasp_terms_into`), the rows indexed. Returns a status."""
    s0 = S.start[k]
    r_ = W.r
    for i in range(3):  # the actuators saturate at their limits
        t = tau[s0 + i]
        lim = S.tau_max[s0 + i]
        if t > lim:
            t = lim
        elif t < -lim:
            t = -lim
        r_[i] = t - W.h[k, i]
    if W.jdet[k] == 0.0:
        return STATUS_SINGULAR
    M = W.M[k]
    if not positive_definite3(M):
        return STATUS_NOT_PD
    square_wrench_terms_into(W.Jinv[k], M, W.jed[k], W.jdqd[k], r_, W.Q[k], W.b[k])
    grasp_terms_into(W.Je[k], W.Q[k], W.b[k], Ms, rhs)
    return STATUS_OK


@inline_kernel
def square_accelerations(S, W, k, xdd):
    """Arm ``k``'s wrench f_k = Q_k J_ek xdd + c_k and joint accelerations
    qdd_k = J_k^-1 (J_ek xdd + Jdot_ek xd - Jdot_k qd_k) (`reduced_dynamics_into`, every
    arm square), in scalars: the sums of `matvec_into` in its order."""
    Je = W.Je[k]
    Q = W.Q[k]
    x0, x1, x2 = xdd[0], xdd[1], xdd[2]
    a0 = Je[0, 0] * x0 + Je[0, 1] * x1 + Je[0, 2] * x2  # the grasp's acceleration
    a1 = Je[1, 0] * x0 + Je[1, 1] * x1 + Je[1, 2] * x2
    a2 = Je[2, 0] * x0 + Je[2, 1] * x1 + Je[2, 2] * x2
    for i in range(3):
        W.f[k, i] = W.b[k, i] + Q[i, 0] * a0 + Q[i, 1] * a1 + Q[i, 2] * a2
    a0 += W.jed[k, 0] - W.jdqd[k, 0]
    a1 += W.jed[k, 1] - W.jdqd[k, 1]
    a2 += W.jed[k, 2] - W.jdqd[k, 2]
    Ji = W.Jinv[k]
    s0 = S.start[k]
    for i in range(3):
        W.qdd[s0 + i] = Ji[i, 0] * a0 + Ji[i, 1] * a1 + Ji[i, 2] * a2


@inline_kernel
def square_wrench_terms_into(Jinv, M, jed, jdqd, r, Q, c):
    """A square (3-link) arm's terms of eq. (9) (`reduced_dynamics_into`):
    ``Q = J^-T M J^-1`` (3, 3) (eq. 5) and ``c = Q (Jdot_e xd - Jdot qd) - J^-T r``
    (3,) (eqs. 7-8) from ``Jinv`` = J^-1, M (3, 3), ``jed`` = Jdot_e xd, ``jdqd`` =
    Jdot qd and ``r = tau - h`` (3,). In scalars (`linalg.mm3`), so that the products
    stay in registers: the sums of `matmul_into` and `matvec_into`, in their order (the
    same bits)."""
    q = mm3(tn3(Jinv, M), Jinv)
    store3(q, Q)
    q00, q01, q02, q10, q11, q12, q20, q21, q22 = q
    v0 = jed[0] - jdqd[0]
    v1 = jed[1] - jdqd[1]
    v2 = jed[2] - jdqd[2]
    r0, r1, r2 = r[0], r[1], r[2]
    c[0] = q00 * v0 + q01 * v1 + q02 * v2 - Jinv[0, 0] * r0 - Jinv[1, 0] * r1 - Jinv[2, 0] * r2
    c[1] = q10 * v0 + q11 * v1 + q12 * v2 - Jinv[0, 1] * r0 - Jinv[1, 1] * r1 - Jinv[2, 1] * r2
    c[2] = q20 * v0 + q21 * v1 + q22 * v2 - Jinv[0, 2] * r0 - Jinv[1, 2] * r1 - Jinv[2, 2] * r2


@inline_kernel
def grasp_terms_into(Je, Q, c, Ms, rhs):
    """Arm k's share of eq. (9): ``Ms += J_e^T Q J_e`` (3, 3) and ``rhs -= J_e^T c``
    (3,), from its grasp Jacobian ``Je``, Q_k (3, 3) and c_k (3,)
    (`reduced_dynamics_into`). In scalars, as `square_wrench_terms_into` (the sums of
    `matmul_tn_into` and `matmul_into` in their order)."""
    add3(mm3(tn3(Je, Q), Je), Ms)
    c0, c1, c2 = c[0], c[1], c[2]
    rhs[0] = rhs[0] - Je[0, 0] * c0 - Je[1, 0] * c1 - Je[2, 0] * c2
    rhs[1] = rhs[1] - Je[0, 1] * c0 - Je[1, 1] * c1 - Je[2, 1] * c2
    rhs[2] = rhs[2] - Je[0, 2] * c0 - Je[1, 2] * c1 - Je[2, 2] * c2


@inline_kernel
def positive_definite3(M):
    """Whether the symmetric 3x3 ``M`` is positive definite (its leading minors)."""
    m2 = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
           - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
           + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    return M[0, 0] > 0.0 and m2 > 0.0 and det > 0.0
