"""Compiled kernels of the cooperative system in payload (minimal) coordinates.

The closed chain of K arms holding one payload (``kernels.SystemArrays``): the
joint state from the minimal state (coordinate partitioning), the reduced
dynamics of eq. (9) for K arms, its mass matrix, and the minimal state's time
derivative.

Each quantity has two forms. The ``*_into`` kernels are the hot path: they read
and write a `PlantWork`, a workspace of preallocated arrays that a simulation
makes once per run (`plant_work`), and allocate nothing, so a right-hand-side
evaluation makes no runtime allocation. Each link's trigonometry is evaluated
once per evaluation (`joint_state_into` keeps it in the workspace for
`plant_terms_into`), and the payload angle's once. The allocating forms
(`joint_state`, `reduced_dynamics`, ...), called from Python with the system packed
in two arrays (`kernels.pack_system`), make a fresh workspace and call the same
kernels, so both give the same bits.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .jit import c_view, hot_kernel, inline_kernel
from .kernels import (
    STATUS_NOT_PD,
    STATUS_OK,
    STATUS_SINGULAR,
    arm_dynamics_into,
    arm_kinematics_into,
    grasp_jacobian_into,
    grasp_jdot_xd_into,
    grasp_pose_into,
    ik3_trig_into,
    kernel,
    payload_coriolis_force_into,
    payload_mass_matrix_into,
    tip_jacobian_into,
    unpack_system,
)
from .linalg import (
    cho_solve_into,
    cho_solve_jt_into,
    cholesky_into,
    copy1,
    inv3_into,
    matmul_into,
    matvec_into,
    nan_fill1,
)
from .square import (
    all_square,
    grasp_terms_into,
    positive_definite3,
    square_accelerations,
    square_joint_state,
    square_plant_terms,
    square_wrench_share,
    square_wrench_terms_into,
)

__all__ = ["PlantWork", "plant_work", "plant_views", "plant_work_size", "joint_state",
           "reach_status", "joint_state_into",
           "joint_state_on", "plant_terms_on", "terms_on", "dynamics_on", "kinematics_into",
           "plant_terms_into", "reduced_dynamics", "reduced_dynamics_into",
           "system_mass_matrix", "minimal_derivative", "minimal_derivative_q",
           "minimal_derivative_into", "positive_definite3"]

#: The plant's workspace: per-evaluation quantities, overwritten by every evaluation
#: (K arms, N joints in all, ``nmax`` links on the longest arm; arm k's entries are
#: the first ``n_k`` of its row).
PlantWork = namedtuple(
    "PlantWork",
    [
        "q", "qd",  # (N,): joint angles and rates (`joint_state_into`)
        "phi", "cs", "sn",  # (N,): absolute link angles, their cosines and sines
        "Px", "Py",  # (K, nmax + 1): joint positions ([0] the base, [n_k] the tip)
        "J",  # (K, 3, nmax): tip Jacobians
        "Jinv", "jdet",  # (K, 3, 3), (K,): inverse and determinant of J's last 3 columns
        "margin",  # (K,): |sin| of each arm's terminal elbow angle
        "M", "h", "jdqd",  # (K, nmax, nmax), (K, nmax), (K, 3): eq. (1)'s terms
        "Je", "jed",  # (K, 3, 3), (K, 3): grasp Jacobians (with J), Jdot_e xd_e
        "Lc", "X", "u", "Q", "b",  # Cholesky of M, M^-1 J^T, M^-1 (tau - h), eq. (5), Q_k b_k
        "Ms", "rhs", "Minv",  # (3, 3), (3,), (3, 3): eq. (9)'s mass matrix, right side
        "xdd", "qdd", "f",  # (3,), (N,), (K, 3): the accelerations and tip wrenches
        "G",  # (4, nmax): scratch of `arm_dynamics_into`
        "r",  # (nmax,): scratch
        "v3", "w3", "t3",  # (3,): scratch
        "A3", "B3",  # (3, 3): scratch
        "trig",  # (2,): sin and cos of the payload angle of this evaluation
    ],
)


@inline_kernel
def plant_work_size(K, N, nmax):
    """Length of the buffer of a `PlantWork` (K arms, N joints, ``nmax`` links on the
    longest arm)."""
    m1 = nmax + 1
    return (5 * N + 2 * K * m1 + 3 * K * nmax + 9 * K + K + K + K * nmax * nmax + K * nmax + 3 * K
            + 9 * K + 3 * K + K * nmax * nmax + 3 * K * nmax + K * nmax + 9 * K + 3 * K
            + 9 + 3 + 9 + 3 + N + 3 * K + 4 * nmax + nmax + 3 * 3 + 2 * 9 + 2)


@inline_kernel
def _sizes(n):
    """``(K, N, nmax)`` of a system with ``n[k]`` links on arm k."""
    N = 0
    nmax = 0
    for k in range(n.shape[0]):
        N += n[k]
        nmax = max(nmax, n[k])
    return n.shape[0], N, nmax


@inline_kernel
def plant_views(S, buf):
    """A `PlantWork` for the system ``S`` as views into ``buf`` (at least
    `plant_work_size` long): no allocation."""
    K, N, nmax = _sizes(S.n)
    if buf.shape[0] < plant_work_size(K, N, nmax):
        raise ValueError("plant_views: the buffer is shorter than plant_work_size")
    m1 = nmax + 1
    o = 0
    q, o = _take1(buf, o, N)
    qd, o = _take1(buf, o, N)
    phi, o = _take1(buf, o, N)
    cs, o = _take1(buf, o, N)
    sn, o = _take1(buf, o, N)
    Px, o = _take2(buf, o, K, m1)
    Py, o = _take2(buf, o, K, m1)
    J, o = _take3(buf, o, K, 3, nmax)
    Jinv, o = _take3(buf, o, K, 3, 3)
    jdet, o = _take1(buf, o, K)
    margin, o = _take1(buf, o, K)
    M, o = _take3(buf, o, K, nmax, nmax)
    h, o = _take2(buf, o, K, nmax)
    jdqd, o = _take2(buf, o, K, 3)
    Je, o = _take3(buf, o, K, 3, 3)
    jed, o = _take2(buf, o, K, 3)
    Lc, o = _take3(buf, o, K, nmax, nmax)
    X, o = _take3(buf, o, K, nmax, 3)
    u, o = _take2(buf, o, K, nmax)
    Q, o = _take3(buf, o, K, 3, 3)
    b, o = _take2(buf, o, K, 3)
    Ms, o = _take2(buf, o, 3, 3)
    rhs, o = _take1(buf, o, 3)
    Minv, o = _take2(buf, o, 3, 3)
    xdd, o = _take1(buf, o, 3)
    qdd, o = _take1(buf, o, N)
    f, o = _take2(buf, o, K, 3)
    G, o = _take2(buf, o, 4, nmax)
    r, o = _take1(buf, o, nmax)
    v3, o = _take1(buf, o, 3)
    w3, o = _take1(buf, o, 3)
    t3, o = _take1(buf, o, 3)
    A3, o = _take2(buf, o, 3, 3)
    B3, o = _take2(buf, o, 3, 3)
    trig, o = _take1(buf, o, 2)
    return PlantWork(q, qd, phi, cs, sn, Px, Py, J, Jinv, jdet, margin, M, h, jdqd, Je, jed,
                     Lc, X, u, Q, b, Ms, rhs, Minv, xdd, qdd, f, G, r, v3, w3, t3, A3, B3, trig)


@kernel
def plant_work(S):
    """A fresh `PlantWork` for the system ``S``, zeroed: views into one buffer, its only
    allocation (35 arrays allocated one by one took 2.5 us, more than an evaluation)."""
    K, N, nmax = _sizes(S.n)
    return plant_views(S, np.zeros(plant_work_size(K, N, nmax)))


@inline_kernel
def _take1(buf, o, n):
    """The view ``buf[o:o + n]`` and the next offset."""
    return buf[o:o + n], o + n


@inline_kernel
def _take2(buf, o, a, b):
    """``buf[o:...]`` viewed as (a, b), and the next offset (`plant_views` has checked
    the buffer's length)."""
    return c_view(buf[o:o + a * b], (a, b)), o + a * b


@inline_kernel
def _take3(buf, o, a, b, c):
    """``buf[o:...]`` viewed as (a, b, c), and the next offset (as `_take2`)."""
    return c_view(buf[o:o + a * b * c], (a, b, c)), o + a * b * c


@inline_kernel
def _arm(S, W, k):
    """Arm k's slices of the link arrays and of the workspace's per-joint rows."""
    s0 = S.start[k]
    e = s0 + S.n[k]
    return (S.L[s0:e], S.m[s0:e], S.c[s0:e], S.Ic[s0:e], S.base[k], W.q[s0:e], W.qd[s0:e],
            W.phi[s0:e], W.cs[s0:e], W.sn[s0:e])


@inline_kernel
def joint_state_into(S, W, x, z, xd, zd, angles):
    """Joint angles and rates of every arm from the minimal state, into ``W``.

    ``x``, ``xd`` (3,): payload pose and velocity; ``z``, ``zd``: the
    self-motion coordinates of redundant arms (the first n-3 joint angles of
    each arm with n > 3, concatenated; empty for 3-link arms).

    The last three joints of each arm follow from the analytic IK of its
    terminal 3-link chain (coordinate partitioning), so the loop closes
    exactly; their rates from J3^-1 (J_e xd - Jz zd). Writes ``W.q``, ``W.qd``,
    the arms' kinematics (``phi``, ``cs``, ``sn``, ``Px``, ``Py``, ``J``, J3^-1 and
    its determinant in ``Jinv``, ``jdet``, the grasp Jacobians ``Je``), the elbow
    margins and the payload angle's ``trig``; an arm out of reach or
    singular gets NaN angles or rates. With ``angles`` False the angles of each
    arm's terminal 3-link chain and their ``phi`` are not computed (NaN): what
    follows needs only the links' cosines and sines (the closed loop's right-hand
    side, when its law does not read the joint angles).

    Returns ``(status, arm)``: the first failure's status code and arm (-1: none).
    """
    K = S.n.shape[0]
    status = STATUS_OK
    bad = -1
    sth = math.sin(x[2])
    cth = math.cos(x[2])
    W.trig[0] = sth
    W.trig[1] = cth
    if all_square(S):  # in scalars, no per-arm views (`model.square`)
        for k in range(K):
            st = square_joint_state(S, W, k, x, xd, sth, cth, angles)
            if st != STATUS_OK and status == STATUS_OK:
                status = st
                bad = k
        return status, bad
    tip = W.t3
    v = W.v3
    J3 = W.A3
    for k in range(K):
        n = S.n[k]
        L, _, _, _, base, q, qd, phi, cs, sn = _arm(S, W, k)
        Px = W.Px[k]
        Py = W.Py[k]
        J = W.J[k, :, :n]
        nz = n - 3
        zs = S.zstart[k]
        for i in range(nz):
            q[i] = z[zs + i]
        # base of the terminal 3-link chain: its position, angle, and the angle's
        # cosine and sine
        if nz > 0:
            arm_kinematics_into(L[:nz], base, q, 0, phi, cs, sn, Px, Py)
            bx = Px[nz]
            by = Py[nz]
            a = phi[nz - 1]
            cb = cs[nz - 1]
            sb = sn[nz - 1]
        else:
            bx = base[0]
            by = base[1]
            a = base[2]
            cb = S.trig[k, 0]
            sb = S.trig[k, 1]
            Px[0] = bx
            Py[0] = by
        grasp_pose_into(S.grasp[k], x, sth, cth, tip)
        ca = S.trig[k, 2]  # the tip's angle theta + alpha_k
        sa = S.trig[k, 3]
        st, s2 = ik3_trig_into(L[nz:], bx, by, cb, sb, tip[0], tip[1], cth * ca - sth * sa,
                               sth * ca + cth * sa, S.elbow[k], q[nz:], cs[nz:], sn[nz:],
                               angles)
        W.margin[k] = abs(s2)
        W.jdet[k] = 0.0
        if st != STATUS_OK:
            if status == STATUS_OK:
                status = st
                bad = k
            for i in range(n):
                q[i] = np.nan
                qd[i] = np.nan
            continue
        for i in range(nz, n):  # the terminal chain's link angles and joint positions
            a += q[i]
            phi[i] = a
            bx += L[i] * cs[i]
            by += L[i] * sn[i]
            Px[i + 1] = bx
            Py[i + 1] = by
        tip_jacobian_into(Px, Py, J)
        grasp_jacobian_into(S.grasp[k], sth, cth, W.Je[k])
        matvec_into(W.Je[k], xd, v)
        for i in range(nz):
            qd[i] = zd[zs + i]
            for r in range(3):
                v[r] -= J[r, i] * zd[zs + i]
        det = _terminal_inverse(J, nz, J3, W.Jinv[k])
        W.jdet[k] = det
        if det == 0.0:
            if status == STATUS_OK:
                status = STATUS_SINGULAR
                bad = k
            for i in range(n):
                qd[i] = np.nan
            continue
        matvec_into(W.Jinv[k], v, qd[nz:])
    return status, bad


@inline_kernel
def _terminal_inverse(J, nz, J3, Jinv):
    """The inverse of the last three columns of ``J`` (3, nz + 3) into ``Jinv``, through
    the scratch ``J3``; returns their determinant (0: singular)."""
    for r in range(3):
        for i in range(3):
            J3[r, i] = J[r, nz + i]
    return inv3_into(J3, Jinv)


@inline_kernel
def kinematics_into(S, W, x, q, qd):
    """``W.q``, ``W.qd`` from given joint angles and rates (N,), and the arms'
    kinematics and the payload angle's ``trig`` from them (what `joint_state_into`
    leaves in ``W``, for callers that know the joint state)."""
    sth = math.sin(x[2])
    cth = math.cos(x[2])
    W.trig[0] = sth
    W.trig[1] = cth
    for i in range(q.shape[0]):
        W.q[i] = q[i]
        W.qd[i] = qd[i]
    for k in range(S.n.shape[0]):
        n = S.n[k]
        L, _, _, _, base, qk, _, phi, cs, sn = _arm(S, W, k)
        arm_kinematics_into(L, base, qk, 0, phi, cs, sn, W.Px[k], W.Py[k])
        tip_jacobian_into(W.Px[k], W.Py[k], W.J[k, :, :n])
        W.jdet[k] = _terminal_inverse(W.J[k, :, :n], n - 3, W.A3, W.Jinv[k])
        grasp_jacobian_into(S.grasp[k], sth, cth, W.Je[k])


@inline_kernel
def plant_terms_into(S, W, xd):
    """Every arm's M, h = C qd and Jdot qd (eq. 1) and grasp term Jdot_e xd_e, into
    ``W``, from the kinematics `joint_state_into` (or `kinematics_into`) left there
    (with the grasp Jacobians J_e). ``xd`` (3,): the payload velocity."""
    sth = W.trig[0]
    cth = W.trig[1]
    if all_square(S):  # in scalars (`model.square`)
        for k in range(S.n.shape[0]):
            square_plant_terms(S, W, k, xd[2], sth, cth)
        return
    for k in range(S.n.shape[0]):
        n = S.n[k]
        L, m, c, Ic, _, _, qd, _, cs, sn = _arm(S, W, k)
        arm_dynamics_into(L, m, c, Ic, cs, sn, W.Px[k], W.Py[k], qd, W.M[k, :n, :n],
                          W.h[k, :n], W.jdqd[k], W.G[:, :n])
        grasp_jdot_xd_into(S.grasp[k], sth, cth, xd[2], W.jed[k])


@inline_kernel
def reduced_dynamics_into(S, W, xd, tau):
    """Payload-coordinate dynamics of the closed chain, eq. (9) for K arms, into ``W``
    (``W.xdd`` (3,), ``W.qdd`` (N,), ``W.f`` (K, 3)), from the terms
    `plant_terms_into` left there; ``tau`` (N,) the joint torques, saturated at the
    actuator limits ``S.tau_max`` (the applied torques; ``tau`` itself is not changed).

    For every arm k (eq. 5): Q_k = (J_k M_k^-1 J_k^T)^-1. With
    u_k = M_k^-1 (tau_k - h_k) and b_k = Jdot_ek xd - Jdot_k qd_k - J_k u_k,
    the interaction wrench (eqs. 7-8, erratum 4) is
    f_k = Q_k J_ek xdd + c_k, c_k = Q_k b_k, and the payload equation (2) becomes
    eq. (9): (M_e + sum_k J_ek^T Q_k J_ek) xdd = -g_e - sum_k J_ek^T c_k.
    Joint accelerations follow from eq. (1): qdd_k = u_k + M_k^-1 J_k^T f_k.
    A square (3-link) arm needs no inverse of M: Q_k = J_k^-T M_k J_k^-1,
    c_k = Q_k (Jdot_ek xd - Jdot_k qd_k) - J_k^-T (tau_k - h_k), and its joint
    accelerations follow from the grasp's (the derivative of eq. 3):
    qdd_k = J_k^-1 (J_ek xdd + Jdot_ek xd - Jdot_k qd_k); its M_k is checked positive
    definite by its leading minors.
    ``f[k]`` is the wrench (fx, fy, moment) the payload exerts on arm k's tip;
    ``W.Ms`` is left holding eq. (9)'s mass matrix (`system_mass_matrix`).

    Returns ``(status, arm)`` (arm -1: none, or the payload equation itself).
    """
    K = S.n.shape[0]
    sth = W.trig[0]
    cth = W.trig[1]
    Ms = W.Ms
    rhs = W.rhs
    payload_mass_matrix_into(S.pe, sth, cth, Ms)
    payload_coriolis_force_into(S.pe, sth, cth, xd[2], rhs)
    for r in range(3):
        rhs[r] = -rhs[r]
    square = all_square(S)  # in scalars (`model.square`)
    A = W.B3
    v = W.v3
    for k in range(K):
        if square:
            st = square_wrench_share(S, W, k, tau, Ms, rhs)
            if st != STATUS_OK:
                return st, k
            continue
        s0 = S.start[k]
        n = S.n[k]
        M = W.M[k, :n, :n]
        J = W.J[k, :, :n]
        Q = W.Q[k]
        c = W.b[k]
        r_ = W.r[:n]
        for i in range(n):  # the actuators saturate at their limits
            t = tau[s0 + i]
            lim = S.tau_max[s0 + i]
            if t > lim:
                t = lim
            elif t < -lim:
                t = -lim
            r_[i] = t - W.h[k, i]
        if n == 3:
            if W.jdet[k] == 0.0:
                return STATUS_SINGULAR, k
            if not positive_definite3(M):
                return STATUS_NOT_PD, k
            square_wrench_terms_into(W.Jinv[k], M, W.jed[k], W.jdqd[k], r_, Q, c)
        else:
            Lc = W.Lc[k, :n, :n]
            if not cholesky_into(M, Lc):
                return STATUS_NOT_PD, k
            u = W.u[k, :n]
            cho_solve_into(Lc, r_, u)
            Xk = W.X[k, :n]
            cho_solve_jt_into(Lc, J, Xk, r_)  # M^-1 J^T, (n, 3)
            matmul_into(J, Xk, A)
            det = inv3_into(A, Q)
            if not det > 0.0:
                return STATUS_SINGULAR, k
            matvec_into(J, u, c)
            for i in range(3):
                v[i] = W.jed[k, i] - W.jdqd[k, i] - c[i]  # b_k
            matvec_into(Q, v, c)
        grasp_terms_into(W.Je[k], Q, c, Ms, rhs)
    det = inv3_into(Ms, W.Minv)
    if not det > 0.0:
        return STATUS_SINGULAR, -1
    xdd = W.xdd
    matvec_into(W.Minv, rhs, xdd)
    if square:
        for k in range(K):
            square_accelerations(S, W, k, xdd)
        return STATUS_OK, -1
    a = W.v3
    for k in range(K):
        s0 = S.start[k]
        n = S.n[k]
        matvec_into(W.Je[k], xdd, a)  # the grasp's acceleration J_e xdd
        for i in range(3):
            s_ = W.b[k, i]
            for j in range(3):
                s_ += W.Q[k, i, j] * a[j]
            W.f[k, i] = s_
        if n == 3:
            for i in range(3):
                a[i] += W.jed[k, i] - W.jdqd[k, i]
            matvec_into(W.Jinv[k], a, W.qdd[s0:s0 + 3])
        else:
            for i in range(n):
                s_ = W.u[k, i]
                for j in range(3):
                    s_ += W.X[k, i, j] * W.f[k, j]
                W.qdd[s0 + i] = s_
    return STATUS_OK, -1


@inline_kernel
def minimal_derivative_into(S, W, y, ny, ydot):
    """Time derivative of the plant's minimal state ``y[:ny]`` = [x, z, xd, zd] into
    ``ydot[:ny]``, from the accelerations `reduced_dynamics_into` left in ``W``."""
    nzt = (ny - 6) // 2
    for i in range(3 + nzt):
        ydot[i] = y[3 + nzt + i]
    for i in range(3):
        ydot[3 + nzt + i] = W.xdd[i]
    for k in range(S.n.shape[0]):
        nz = S.n[k] - 3
        for i in range(nz):
            ydot[6 + nzt + S.zstart[k] + i] = W.qdd[S.start[k] + i]


# --------------------------------------------------------------------------
# allocating forms (the public API's engine): a fresh workspace, the same kernels
# --------------------------------------------------------------------------


# The hot path's kernels above are inlined into their callers (`inline_kernel`).
# Each caller then compiles its own copy, so the callers that are not the hot path
# (the allocating forms below, the guard, the open loop, the Python-driven closed
# loop) call these instead: one compiled copy each, called like a function.


@hot_kernel
def joint_state_on(S, W, x, z, xd, zd):
    """`joint_state_into`, called (not inlined)."""
    return joint_state_into(S, W, x, z, xd, zd, True)


@hot_kernel
def plant_terms_on(S, W, xd):
    """`plant_terms_into`, called (not inlined)."""
    plant_terms_into(S, W, xd)


@hot_kernel
def terms_on(S, W, x, xd, q, qd):
    """`kinematics_into` then `plant_terms_into` at a given joint state (N,), called."""
    kinematics_into(S, W, x, q, qd)
    plant_terms_into(S, W, xd)


@hot_kernel
def dynamics_on(S, W, xd, tau):
    """`reduced_dynamics_into`, called (not inlined)."""
    return reduced_dynamics_into(S, W, xd, tau)


@hot_kernel
def _derivative_on(S, W, y, tau, ydot, given):
    """`minimal_derivative`'s work: from the minimal state (``given`` False: the joint
    state by IK) or from the joint state already in ``W`` (``given`` True)."""
    ny = y.shape[0]
    nzt = (ny - 6) // 2
    xd = y[3 + nzt:6 + nzt]
    st = STATUS_OK
    arm = -1
    if not given:
        st, arm = joint_state_on(S, W, y[0:3], y[3:3 + nzt], xd, y[6 + nzt:])
        if st == STATUS_OK:
            plant_terms_on(S, W, xd)
    if st == STATUS_OK:
        st, arm = dynamics_on(S, W, xd, tau)
    if st != STATUS_OK:
        nan_fill1(ydot)
        return st, arm
    minimal_derivative_into(S, W, y, ny, ydot)
    return st, arm


@hot_kernel
def _reach_on(S, W, xs, z, xd):
    for i in range(xs.shape[0]):
        st, arm = joint_state_on(S, W, xs[i], z, xd, z)
        if st != STATUS_OK:
            return i, st, arm
    return -1, STATUS_OK, -1


# The allocating forms take the system packed (``Si``, ``Sf``: `kernels.pack_system`):
# they are called from Python, where passing the 11 arrays of a record costs more
# than an evaluation. Each is a shell that allocates its outputs and a zeroed buffer
# (`_plant_buffer`), and a body without numba's runtime (``_*_body``) that views the
# record and the workspace in them (`kernels.unpack_system`, `plant_views`: views
# made with the runtime cost an atomic reference count each) and calls the kernels
# above.


@inline_kernel
def _plant_buffer(Si):
    """A zeroed buffer for the `PlantWork` of the packed system ``Si`` (inlined into
    the allocating shells)."""
    K, N, nmax = _sizes(Si[0:Si.shape[0] // 3])
    return np.zeros(plant_work_size(K, N, nmax))


@hot_kernel
def _joint_state_body(Si, Sf, buf, x, z, xd, zd, q, qd, margin):
    S = unpack_system(Si, Sf)
    W = plant_views(S, buf)
    st, arm = joint_state_on(S, W, x, z, xd, zd)
    copy1(W.q, q)
    copy1(W.qd, qd)
    copy1(W.margin, margin)
    return st, arm


@kernel
def joint_state(Si, Sf, x, z, xd, zd):
    """`joint_state_into` on a fresh workspace, for the packed system ``Si``, ``Sf``.

    Returns ``(q, qd, status, arm, margin)``: concatenated joint angles and
    rates (N,), a status code, the arm index it refers to (-1 if none), and
    per-arm |sin| of the terminal elbow angle (K,) (0 where out of reach).
    """
    K, N, _ = _sizes(Si[0:Si.shape[0] // 3])
    q = np.empty(N)
    qd = np.empty(N)
    margin = np.empty(K)
    st, arm = _joint_state_body(Si, Sf, _plant_buffer(Si), x, z, xd, zd, q, qd, margin)
    return q, qd, st, arm, margin


@hot_kernel
def _reach_body(Si, Sf, buf, xs, z, xd):
    S = unpack_system(Si, Sf)
    return _reach_on(S, plant_views(S, buf), xs, z, xd)


@kernel
def reach_status(Si, Sf, xs):
    """The payload poses ``xs`` (T, 3) that a plant of 3-link arms cannot take:
    ``(index, status, arm)`` of the first pose whose joint state (`joint_state_into`,
    at rest) fails, or ``(-1, STATUS_OK, -1)``. One compiled call for a whole
    trajectory's samples (a scenario check)."""
    return _reach_body(Si, Sf, _plant_buffer(Si), xs, np.zeros(0), np.zeros(3))


@hot_kernel
def _dynamics_body(Si, Sf, buf, s, tau, out):
    S = unpack_system(Si, Sf)
    W = plant_views(S, buf)
    K = S.n.shape[0]
    N = S.L.shape[0]
    xd = s[3:6]
    # inlined, not the `*_on` calls: passing the two records' 48 arrays to each call
    # cost about 0.4 us of the 1.7 us here
    kinematics_into(S, W, s[0:3], s[6:6 + N], s[6 + N:6 + 2 * N])
    plant_terms_into(S, W, xd)
    st, arm = reduced_dynamics_into(S, W, xd, tau)
    if st != STATUS_OK:
        nan_fill1(out)
        return st, arm
    copy1(W.xdd, out[0:3])
    copy1(W.qdd, out[3:3 + N])
    for k in range(K):
        copy1(W.f[k], out[3 + N + 3 * k:6 + N + 3 * k])
    for i in range(3):
        for j in range(3):
            out[3 + N + 3 * K + 3 * i + j] = W.Ms[i, j]
    return st, arm


@kernel
def reduced_dynamics(Si, Sf, s, tau):
    """Eq. (9) for K arms (`reduced_dynamics_into`) at the state
    ``s = [x (3), xd (3), q (N), qd (N)]`` (a given joint state), for the packed
    system ``Si``, ``Sf``.

    Returns ``(out, status, arm)``: ``out = [xdd (3), qdd (N), f (3K), Ms (9)]``
    (``f`` arm by arm, ``Ms`` eq. (9)'s mass matrix row by row; NaN where it failed).
    One array in and one out: from Python, each array passed or returned costs about
    0.1 us.
    """
    N = (s.shape[0] - 6) // 2
    out = np.empty(3 + N + Si.shape[0] + 9)
    st, arm = reduced_dynamics_to(Si, Sf, s, tau, out)
    return out, st, arm


@inline_kernel
def _check_dynamics_sizes(Si, Sf, s, tau, out):
    """ValueError unless ``s``, ``tau`` and ``out`` have the sizes of the packed
    system's `reduced_dynamics` (the body reads and writes them unchecked)."""
    K, N, _ = _sizes(Si[0:Si.shape[0] // 3])
    if s.shape[0] != 6 + 2 * N or tau.shape[0] != N or out.shape[0] != 3 + N + 3 * K + 9:
        raise ValueError("reduced_dynamics: the state, torque or output size does not "
                         "match the system")


@kernel
def reduced_dynamics_to(Si, Sf, s, tau, out):
    """`reduced_dynamics` into the caller's ``out`` (``3 + N + 3 K + 9``,); returns
    ``(status, arm)``. From Python, an array passed in costs less than one returned
    (`CooperativeSystem.forward_dynamics`)."""
    _check_dynamics_sizes(Si, Sf, s, tau, out)
    return _dynamics_body(Si, Sf, _plant_buffer(Si), s, tau, out)


@kernel
def system_mass_matrix(Si, Sf, x, q):
    """Coefficient of xdd_e in eq. (9): M_e + sum_k J_ek^T Q_k J_ek, (3, 3), for the
    packed system ``Si``, ``Sf`` (`reduced_dynamics` at rest).

    Returns ``(M, status, arm)``.
    """
    N = q.shape[0]
    s = np.zeros(6 + 2 * N)
    s[0:3] = x
    s[6:6 + N] = q
    out, st, arm = reduced_dynamics(Si, Sf, s, np.zeros(N))
    return out[out.shape[0] - 9:].reshape((3, 3)), st, arm


@hot_kernel
def _derivative_body(Si, Sf, buf, y, q, qd, tau, ydot):
    """The joint state ``q``, ``qd`` is given, or (empty) found by IK. (A flag argument
    would be a literal, and numba would compile a copy for each value.)"""
    S = unpack_system(Si, Sf)
    W = plant_views(S, buf)
    given = q.shape[0] > 0
    if given:
        nzt = (y.shape[0] - 6) // 2
        terms_on(S, W, y[0:3], y[3 + nzt:6 + nzt], q, qd)
    return _derivative_on(S, W, y, tau, ydot, given)


@kernel
def minimal_derivative(Si, Sf, y, tau):
    """Time derivative of the minimal state y = [x, z, xd, zd] (open loop), for the
    packed system ``Si``, ``Sf``.

    Returns ``(ydot, status, arm)``; ``ydot`` is NaN when the state is outside
    the workspace or singular (an adaptive integrator then retries smaller).
    """
    ydot = np.empty(y.shape[0])
    st, arm = _derivative_body(Si, Sf, _plant_buffer(Si), y, y[0:0], y[0:0], tau, ydot)
    return ydot, st, arm


@kernel
def minimal_derivative_q(Si, Sf, y, q, qd, tau):
    """`minimal_derivative` with the joint state (from `joint_state`) given."""
    ydot = np.empty(y.shape[0])
    st, arm = _derivative_body(Si, Sf, _plant_buffer(Si), y, q, qd, tau, ydot)
    return ydot, st, arm
