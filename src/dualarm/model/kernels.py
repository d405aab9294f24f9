"""Compiled kernels: planar serial-arm kinematics and dynamics, and the
closed-chain (cooperative) dynamics in payload coordinates.

Everything here is a pure function of plain float64 arrays, compiled with
numba (``cache=True``: the first import compiles and stores machine code next
to this file; later imports load it). The public, documented API lives in
``arm.py``, ``payload.py`` and ``system.py``; these kernels are its engine and
are also meant to be called from other compiled code (simulation loops).

Conventions (docs/conventions.md): link ``i`` has length ``L[i]``, mass
``m[i]``, centre of mass at distance ``c[i]`` from its proximal joint along
the link, and rotational inertia ``Ic[i]`` about its centre of mass. The base
pose is ``base = (x0, y0, phi0)``; the absolute angle of link ``i`` is
``phi0 + q[0] + ... + q[i]``. Angles counter-clockwise, SI units.

Status codes returned by the kernels (see ``STATUS_*``) are small integers so
that compiled loops can report them without raising.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .jit import kernel  # re-exported: every kernel module uses it
from .linalg import (
    cho_solve,
    cho_solve_jt,
    cholesky,
    inv3,
    matmul,
    matmul_tn,
    matvec,
    nan_fill1,
    nan_fill2,
)

# Status codes shared by the kernels and the Python layer.
STATUS_OK = 0
STATUS_OUT_OF_REACH = 1  # wrist beyond l1 + l2 of the terminal 3-link chain
STATUS_TOO_CLOSE = 2  # wrist inside |l1 - l2|
STATUS_NOT_PD = 3  # a mass matrix failed its Cholesky factorisation
STATUS_SINGULAR = 4  # a Jacobian (or a matrix built from it) is singular

SystemArrays = namedtuple(
    "SystemArrays",
    [
        "n",  # int64 (K,): links per arm
        "start",  # int64 (K,): offset of arm k's links in the link arrays
        "zstart",  # int64 (K,): offset of arm k's self-motion coordinates
        "L",  # float64 (N,): link lengths
        "m",  # float64 (N,): link masses
        "c",  # float64 (N,): c.m. distance from the proximal joint
        "Ic",  # float64 (N,): inertia about the c.m.
        "base",  # float64 (K, 3): base pose (x0, y0, phi0)
        "grasp",  # float64 (K, 3): grasp frame in payload frame (gx, gy, alpha)
        "elbow",  # float64 (K,): +1 / -1, sign of sin(q[n-2]) (elbow branch)
        "pe",  # float64 (4,): payload parameters (m_e, I_e, m_e x_cme, m_e y_cme)
    ],
)


# --------------------------------------------------------------------------
# single planar arm
# --------------------------------------------------------------------------


@kernel
def arm_points(L, base, q):
    """Joint positions and absolute link angles.

    Returns ``P`` (n+1, 2): ``P[0]`` the base (joint 1), ``P[i]`` joint i+1
    (proximal end of link i), ``P[n]`` the tip; and ``phi`` (n,): absolute
    angle of each link.
    """
    n = L.shape[0]
    P = np.empty((n + 1, 2))
    phi = np.empty(n)
    x = base[0]
    y = base[1]
    a = base[2]
    P[0, 0] = x
    P[0, 1] = y
    for i in range(n):
        a += q[i]
        phi[i] = a
        x += L[i] * math.cos(a)
        y += L[i] * math.sin(a)
        P[i + 1, 0] = x
        P[i + 1, 1] = y
    return P, phi


@kernel
def arm_tip(L, base, q):
    """Tip pose (x, y, phi), shape (3,)."""
    P, phi = arm_points(L, base, q)
    n = L.shape[0]
    out = np.empty(3)
    out[0] = P[n, 0]
    out[1] = P[n, 1]
    out[2] = phi[n - 1]
    return out


@kernel
def arm_jacobian(L, base, q):
    """Tip Jacobian J = d(x, y, phi)/dq, shape (3, n) (Appendix A, J)."""
    P, phi = arm_points(L, base, q)
    n = L.shape[0]
    J = np.empty((3, n))
    for j in range(n):
        J[0, j] = -(P[n, 1] - P[j, 1])
        J[1, j] = P[n, 0] - P[j, 0]
        J[2, j] = 1.0
    return J


@kernel
def arm_jdot_qd(L, base, q, qd):
    """Tip bias acceleration Jdot(q, qd) qd, shape (3,)."""
    n = L.shape[0]
    a = base[2]
    w = 0.0
    out = np.zeros(3)
    for i in range(n):
        a += q[i]
        w += qd[i]
        out[0] -= L[i] * w * w * math.cos(a)
        out[1] -= L[i] * w * w * math.sin(a)
    return out


@kernel
def _com_points(L, c, base, q):
    """Joint positions P (n+1, 2), c.m. positions G (n, 2), angles phi (n,)."""
    P, phi = arm_points(L, base, q)
    n = L.shape[0]
    G = np.empty((n, 2))
    for k in range(n):
        G[k, 0] = P[k, 0] + c[k] * math.cos(phi[k])
        G[k, 1] = P[k, 1] + c[k] * math.sin(phi[k])
    return P, G, phi


@kernel
def arm_mass_matrix(L, m, c, Ic, base, q):
    """Joint-space mass matrix M(q), shape (n, n).

    M_ij = sum_{k >= max(i, j)} m_k (G_k - P_i).(G_k - P_j) + Ic_k, the sum of
    the links' c.m. Jacobian products (each column of a planar c.m. Jacobian
    is the 90-degree rotation of G_k - P_j, and rotations keep dot products).
    """
    P, G, phi = _com_points(L, c, base, q)
    n = L.shape[0]
    M = np.zeros((n, n))
    for k in range(n):
        for i in range(k + 1):
            dix = G[k, 0] - P[i, 0]
            diy = G[k, 1] - P[i, 1]
            for j in range(i, k + 1):
                djx = G[k, 0] - P[j, 0]
                djy = G[k, 1] - P[j, 1]
                M[i, j] += m[k] * (dix * djx + diy * djy) + Ic[k]
    for i in range(n):
        for j in range(i):
            M[i, j] = M[j, i]
    return M


@kernel
def arm_mass_matrix_derivative(L, m, c, Ic, base, q):
    """Partial derivatives dM/dq_l, shape (n, n, n) with ``D[l] = dM/dq_l``.

    With d_ki = G_k - P_i: d(d_ki)/dq_l = R90 d_ki for l < i, R90 d_kl for
    i <= l <= k, and 0 for l > k; R90 v . v = 0 keeps the algebra short.
    """
    P, G, phi = _com_points(L, c, base, q)
    n = L.shape[0]
    D = np.zeros((n, n, n))
    for k in range(n):
        for i in range(k + 1):
            dix = G[k, 0] - P[i, 0]
            diy = G[k, 1] - P[i, 1]
            for j in range(i, k + 1):
                djx = G[k, 0] - P[j, 0]
                djy = G[k, 1] - P[j, 1]
                for l in range(k + 1):
                    # derivative of d_ki
                    if l < i:
                        ax, ay = -diy, dix
                    else:
                        ax = -(G[k, 1] - P[l, 1])
                        ay = G[k, 0] - P[l, 0]
                    # derivative of d_kj
                    if l < j:
                        bx, by = -djy, djx
                    else:
                        bx = -(G[k, 1] - P[l, 1])
                        by = G[k, 0] - P[l, 0]
                    D[l, i, j] += m[k] * (ax * djx + ay * djy + dix * bx + diy * by)
    for l in range(n):
        for i in range(n):
            for j in range(i):
                D[l, i, j] = D[l, j, i]
    return D


@kernel
def christoffel_matrix(D, qd):
    """Coriolis matrix from Christoffel symbols of the first kind.

    C_ij = sum_l 1/2 (dM_ij/dq_l + dM_il/dq_j - dM_jl/dq_i) qd_l, which makes
    dM/dt - 2C skew-symmetric. ``D`` is (n, n, n) with ``D[l] = dM/dq_l``.
    """
    n = qd.shape[0]
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for l in range(n):
                s += (D[l, i, j] + D[j, i, l] - D[i, j, l]) * qd[l]
            C[i, j] = 0.5 * s
    return C


@kernel
def arm_coriolis_matrix(L, m, c, Ic, base, q, qd):
    """Coriolis/centripetal matrix C(q, qd), shape (n, n) (Christoffel form)."""
    D = arm_mass_matrix_derivative(L, m, c, Ic, base, q)
    return christoffel_matrix(D, qd)


@kernel
def arm_coriolis_force(L, m, c, Ic, base, q, qd):
    """Coriolis/centripetal joint force h = C(q, qd) qd, shape (n,).

    This is the paper's ``g`` of eq. (1) (there is no gravity). Computed in
    O(n^2) from the c.m. bias accelerations
    a_k = -sum_{j<k} L_j w_j^2 e(phi_j) - c_k w_k^2 e(phi_k), with w_j the
    absolute link rates: h_i = sum_{k>=i} m_k (R90 (G_k - P_i)) . a_k.
    """
    P, G, phi = _com_points(L, c, base, q)
    n = L.shape[0]
    ax = np.empty(n)
    ay = np.empty(n)
    sx = 0.0  # accumulated bias acceleration of joint k
    sy = 0.0
    w = 0.0
    for k in range(n):
        w += qd[k]
        cw = math.cos(phi[k])
        sw = math.sin(phi[k])
        ax[k] = sx - c[k] * w * w * cw
        ay[k] = sy - c[k] * w * w * sw
        sx -= L[k] * w * w * cw
        sy -= L[k] * w * w * sw
    h = np.zeros(n)
    for i in range(n):
        s = 0.0
        for k in range(i, n):
            rx = -(G[k, 1] - P[i, 1])
            ry = G[k, 0] - P[i, 0]
            s += m[k] * (rx * ax[k] + ry * ay[k])
        h[i] = s
    return h


@kernel
def arm_terms(L, m, c, Ic, base, q, qd):
    """M(q), h = C(q, qd) qd, J(q) and Jdot qd in one pass (hot path).

    Same formulas as `arm_mass_matrix`, `arm_coriolis_force`, `arm_jacobian`
    and `arm_jdot_qd`, sharing the trigonometry. Returns ``(M, h, J, jdqd)``.
    """
    n = L.shape[0]
    Px = np.empty(n + 1)
    Py = np.empty(n + 1)
    Gx = np.empty(n)
    Gy = np.empty(n)
    ax = np.empty(n)  # c.m. bias accelerations
    ay = np.empty(n)
    x = base[0]
    y = base[1]
    a = base[2]
    w = 0.0
    sx = 0.0
    sy = 0.0
    Px[0] = x
    Py[0] = y
    for i in range(n):
        a += q[i]
        w += qd[i]
        ca = math.cos(a)
        sa = math.sin(a)
        Gx[i] = x + c[i] * ca
        Gy[i] = y + c[i] * sa
        ax[i] = sx - c[i] * w * w * ca
        ay[i] = sy - c[i] * w * w * sa
        sx -= L[i] * w * w * ca
        sy -= L[i] * w * w * sa
        x += L[i] * ca
        y += L[i] * sa
        Px[i + 1] = x
        Py[i + 1] = y
    M = np.zeros((n, n))
    h = np.zeros(n)
    J = np.empty((3, n))
    for k in range(n):
        for i in range(k + 1):
            dix = Gx[k] - Px[i]
            diy = Gy[k] - Py[i]
            h[i] += m[k] * (-diy * ax[k] + dix * ay[k])
            for j in range(i, k + 1):
                M[i, j] += m[k] * (dix * (Gx[k] - Px[j]) + diy * (Gy[k] - Py[j])) + Ic[k]
    for i in range(n):
        for j in range(i):
            M[i, j] = M[j, i]
        J[0, i] = -(y - Py[i])
        J[1, i] = x - Px[i]
        J[2, i] = 1.0
    jdqd = np.zeros(3)
    jdqd[0] = sx
    jdqd[1] = sy
    return M, h, J, jdqd


# --------------------------------------------------------------------------
# inverse kinematics of a 3-link chain
# --------------------------------------------------------------------------


@kernel
def ik3(L, base, tip, elbow):
    """Analytic inverse kinematics of a planar 3-link chain.

    Parameters: ``L`` (3,) link lengths, ``base`` (3,) base pose, ``tip`` (3,)
    target tip pose, ``elbow`` = +1 or -1 (sign of sin q[1]).

    Returns ``(q, status, excess, s2)``: joint angles (3,) with q[0], q[2]
    wrapped to (-pi, pi]; a status code; how far (m) the wrist is beyond the
    reachable annulus (<= 0 when reachable); and sin q[1].
    """
    l1 = L[0]
    l2 = L[1]
    l3 = L[2]
    wx = tip[0] - l3 * math.cos(tip[2]) - base[0]
    wy = tip[1] - l3 * math.sin(tip[2]) - base[1]
    cb = math.cos(base[2])
    sb = math.sin(base[2])
    rx = cb * wx + sb * wy
    ry = -sb * wx + cb * wy
    d2 = rx * rx + ry * ry
    d = math.sqrt(d2)
    q = np.empty(3)
    outer = d - (l1 + l2)
    inner = abs(l1 - l2) - d
    c2 = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if c2 > 1.0:
        nan_fill1(q)
        return q, STATUS_OUT_OF_REACH, outer, 0.0
    if c2 < -1.0:
        nan_fill1(q)
        return q, STATUS_TOO_CLOSE, inner, 0.0
    s2 = elbow * math.sqrt(max(0.0, 1.0 - c2 * c2))
    q2 = math.atan2(s2, c2)
    q1 = math.atan2(ry, rx) - math.atan2(l2 * s2, l1 + l2 * c2)
    q1 = math.atan2(math.sin(q1), math.cos(q1))
    q3 = tip[2] - base[2] - q1 - q2
    q3 = math.atan2(math.sin(q3), math.cos(q3))
    q[0] = q1
    q[1] = q2
    q[2] = q3
    return q, STATUS_OK, max(outer, inner), s2


# --------------------------------------------------------------------------
# payload and grasps (Appendix A; erratum 2)
# --------------------------------------------------------------------------


@kernel
def payload_mass_matrix(pe, th):
    """Payload mass matrix M_e(theta), (3, 3) (Appendix A)."""
    s = math.sin(th)
    co = math.cos(th)
    M = np.zeros((3, 3))
    M[0, 0] = pe[0]
    M[1, 1] = pe[0]
    M[0, 2] = -pe[2] * s - pe[3] * co
    M[1, 2] = pe[2] * co - pe[3] * s
    M[2, 0] = M[0, 2]
    M[2, 1] = M[1, 2]
    M[2, 2] = pe[1]
    return M


@kernel
def payload_coriolis_force(pe, th, thd):
    """Payload Coriolis force g_e = C_e(theta, thetadot) xd_e, (3,) (Appendix A)."""
    s = math.sin(th)
    co = math.cos(th)
    g = np.zeros(3)
    g[0] = (-pe[2] * co + pe[3] * s) * thd * thd
    g[1] = (-pe[2] * s - pe[3] * co) * thd * thd
    return g


@kernel
def grasp_pose(g, x):
    """Tip pose demanded by grasp ``g`` = (gx, gy, alpha) at payload pose x."""
    s = math.sin(x[2])
    co = math.cos(x[2])
    out = np.empty(3)
    out[0] = x[0] + co * g[0] - s * g[1]
    out[1] = x[1] + s * g[0] + co * g[1]
    out[2] = x[2] + g[2]
    return out


@kernel
def grasp_jacobian(g, th):
    """J_e = d(tip pose)/d(x_e), (3, 3) (erratum 2: derived from the geometry)."""
    s = math.sin(th)
    co = math.cos(th)
    Je = np.zeros((3, 3))
    Je[0, 0] = 1.0
    Je[1, 1] = 1.0
    Je[2, 2] = 1.0
    Je[0, 2] = -s * g[0] - co * g[1]
    Je[1, 2] = co * g[0] - s * g[1]
    return Je


@kernel
def grasp_jdot_xd(g, th, thd):
    """Grasp bias acceleration Jdot_e(theta, thetadot) xd_e, (3,)."""
    s = math.sin(th)
    co = math.cos(th)
    out = np.zeros(3)
    out[0] = -(co * g[0] - s * g[1]) * thd * thd
    out[1] = -(s * g[0] + co * g[1]) * thd * thd
    return out


# --------------------------------------------------------------------------
# the cooperative system in payload (minimal) coordinates
# --------------------------------------------------------------------------


@kernel
def _arm_slices(S, k):
    s = S.start[k]
    e = s + S.n[k]
    return S.L[s:e], S.m[s:e], S.c[s:e], S.Ic[s:e], S.base[k]


@kernel
def joint_state(S, x, z, xd, zd):
    """Joint angles and rates of every arm from the minimal state.

    ``x``, ``xd`` (3,): payload pose and velocity; ``z``, ``zd``: the
    self-motion coordinates of redundant arms (the first n-3 joint angles of
    each arm with n > 3, concatenated; empty for 3-link arms).

    The last three joints of each arm follow from the analytic IK of its
    terminal 3-link chain (coordinate partitioning), so the loop closes
    exactly; their rates from J3^-1 (J_e xd - Jz zd).

    Returns ``(q, qd, status, arm, margin)``: concatenated joint angles and
    rates (N,), a status code, the arm index it refers to (-1 if none), and
    per-arm |sin| of the terminal elbow angle (K,) (0 where out of reach).
    """
    K = S.n.shape[0]
    N = S.L.shape[0]
    q = np.empty(N)
    qd = np.empty(N)
    margin = np.zeros(K)
    status = STATUS_OK
    bad = -1
    sub = np.empty(3)
    J3 = np.empty((3, 3))
    for k in range(K):
        n = S.n[k]
        s0 = S.start[k]
        L = S.L[s0 : s0 + n]
        base = S.base[k]
        nz = n - 3
        zs = S.zstart[k]
        for i in range(nz):
            q[s0 + i] = z[zs + i]
        # base pose of the terminal 3-link chain
        if nz > 0:
            P, phi = arm_points(L[:nz], base, z[zs : zs + nz])
            sub[0] = P[nz, 0]
            sub[1] = P[nz, 1]
            sub[2] = phi[nz - 1]
        else:
            sub[0] = base[0]
            sub[1] = base[1]
            sub[2] = base[2]
        tip = grasp_pose(S.grasp[k], x)
        q3, st, excess, s2 = ik3(L[nz:], sub, tip, S.elbow[k])
        margin[k] = abs(s2)
        if st != STATUS_OK:
            if status == STATUS_OK:
                status = st
                bad = k
            for i in range(n):
                q[s0 + i] = np.nan
                qd[s0 + i] = np.nan
            continue
        for i in range(3):
            q[s0 + nz + i] = q3[i]
        J = arm_jacobian(L, base, q[s0 : s0 + n])
        v = matvec(grasp_jacobian(S.grasp[k], x[2]), xd)
        for i in range(nz):
            qd[s0 + i] = zd[zs + i]
            for r in range(3):
                v[r] -= J[r, i] * zd[zs + i]
        for r in range(3):
            for i in range(3):
                J3[r, i] = J[r, nz + i]
        J3inv, det = inv3(J3)
        if det == 0.0:
            if status == STATUS_OK:
                status = STATUS_SINGULAR
                bad = k
            for i in range(n):
                qd[s0 + i] = np.nan
            continue
        w = matvec(J3inv, v)
        for i in range(3):
            qd[s0 + nz + i] = w[i]
    return q, qd, status, bad, margin


@kernel
def _failed(K, N, status, k):
    xdd = np.empty(3)
    qdd = np.empty(N)
    f = np.empty((K, 3))
    nan_fill1(xdd)
    nan_fill1(qdd)
    nan_fill2(f)
    return xdd, qdd, f, status, k


@kernel
def reduced_dynamics(S, x, xd, q, qd, tau):
    """Payload-coordinate dynamics of the closed chain, eq. (9) for K arms.

    For every arm k (eq. 5): Q_k = (J_k M_k^-1 J_k^T)^-1. With
    u_k = M_k^-1 (tau_k - h_k) and b_k = Jdot_ek xd - Jdot_k qd_k - J_k u_k,
    the interaction wrench (eqs. 7-8, erratum 4) is
    f_k = Q_k (J_ek xdd + b_k), and the payload equation (2) becomes eq. (9):
    (M_e + sum_k J_ek^T Q_k J_ek) xdd = -g_e - sum_k J_ek^T Q_k b_k.
    Joint accelerations follow from eq. (1): qdd_k = u_k + M_k^-1 J_k^T f_k.

    Returns ``(xdd (3,), qdd (N,), f (K, 3), status, arm)``; ``f[k]`` is the
    wrench (fx, fy, moment) the payload exerts on arm k's tip.
    """
    K = S.n.shape[0]
    N = S.L.shape[0]
    Ms = payload_mass_matrix(S.pe, x[2])
    gE = payload_coriolis_force(S.pe, x[2], xd[2])
    rhs = np.empty(3)
    for r in range(3):
        rhs[r] = -gE[r]
    Qs = np.empty((K, 3, 3))
    Bs = np.empty((K, 3))
    Jes = np.empty((K, 3, 3))
    U = np.empty(N)  # M_k^-1 (tau_k - h_k), concatenated
    X = np.empty((N, 3))  # M_k^-1 J_k^T, stacked
    b = np.empty(3)
    for k in range(K):
        L, m, c, Ic, base = _arm_slices(S, k)
        s0 = S.start[k]
        n = S.n[k]
        M, h, J, jdqd = arm_terms(L, m, c, Ic, base, q[s0 : s0 + n], qd[s0 : s0 + n])
        Lc, ok = cholesky(M)
        if not ok:
            return _failed(K, N, STATUS_NOT_PD, k)
        r_ = np.empty(n)
        for i in range(n):
            r_[i] = tau[s0 + i] - h[i]
        u = cho_solve(Lc, r_)
        Xk = cho_solve_jt(Lc, J)  # M^-1 J^T, (n, 3)
        Q, det = inv3(matmul(J, Xk))
        if not det > 0.0:
            return _failed(K, N, STATUS_SINGULAR, k)
        Je = grasp_jacobian(S.grasp[k], x[2])
        gj = grasp_jdot_xd(S.grasp[k], x[2], xd[2])
        Ju = matvec(J, u)
        for r in range(3):
            b[r] = gj[r] - jdqd[r] - Ju[r]
        JeTQ = matmul_tn(Je, Q)
        A = matmul(JeTQ, Je)
        Ab = matvec(JeTQ, b)
        for i in range(3):
            rhs[i] -= Ab[i]
            Bs[k, i] = b[i]
            for j in range(3):
                Ms[i, j] += A[i, j]
                Qs[k, i, j] = Q[i, j]
                Jes[k, i, j] = Je[i, j]
        for i in range(n):
            U[s0 + i] = u[i]
            for j in range(3):
                X[s0 + i, j] = Xk[i, j]
    Minv, det = inv3(Ms)
    if not det > 0.0:
        return _failed(K, N, STATUS_SINGULAR, -1)
    xdd = matvec(Minv, rhs)
    qdd = np.empty(N)
    f = np.empty((K, 3))
    a = np.empty(3)
    for k in range(K):
        s0 = S.start[k]
        n = S.n[k]
        for i in range(3):
            s_ = Bs[k, i]
            for j in range(3):
                s_ += Jes[k, i, j] * xdd[j]
            a[i] = s_
        for i in range(3):
            s_ = 0.0
            for j in range(3):
                s_ += Qs[k, i, j] * a[j]
            f[k, i] = s_
        for i in range(n):
            s_ = U[s0 + i]
            for j in range(3):
                s_ += X[s0 + i, j] * f[k, j]
            qdd[s0 + i] = s_
    return xdd, qdd, f, STATUS_OK, -1


@kernel
def system_mass_matrix(S, x, q):
    """Coefficient of xdd_e in eq. (9): M_e + sum_k J_ek^T Q_k J_ek, (3, 3).

    Returns ``(M, status, arm)``.
    """
    K = S.n.shape[0]
    Ms = payload_mass_matrix(S.pe, x[2])
    for k in range(K):
        L, m, c, Ic, base = _arm_slices(S, k)
        s0 = S.start[k]
        qk = q[s0 : s0 + S.n[k]]
        M = arm_mass_matrix(L, m, c, Ic, base, qk)
        Lc, ok = cholesky(M)
        if not ok:
            return Ms, STATUS_NOT_PD, k
        J = arm_jacobian(L, base, qk)
        Q, det = inv3(matmul(J, cho_solve_jt(Lc, J)))
        if not det > 0.0:
            return Ms, STATUS_SINGULAR, k
        Je = grasp_jacobian(S.grasp[k], x[2])
        A = matmul(matmul_tn(Je, Q), Je)
        for i in range(3):
            for j in range(3):
                Ms[i, j] += A[i, j]
    return Ms, STATUS_OK, -1


@kernel
def minimal_derivative(S, y, tau):
    """Time derivative of the minimal state y = [x, z, xd, zd] (open loop).

    Returns ``(ydot, status, arm)``; ``ydot`` is NaN when the state is outside
    the workspace or singular (an adaptive integrator then retries smaller).
    """
    nzt = (y.shape[0] - 6) // 2
    q, qd, st, arm, margin = joint_state(
        S, y[0:3], y[3 : 3 + nzt], y[3 + nzt : 6 + nzt], y[6 + nzt :]
    )
    if st != STATUS_OK:
        ydot = np.empty(y.shape[0])
        nan_fill1(ydot)
        return ydot, st, arm
    return minimal_derivative_q(S, y, q, qd, tau)


@kernel
def minimal_derivative_q(S, y, q, qd, tau):
    """`minimal_derivative` with the joint state (from `joint_state`) given."""
    nzt = (y.shape[0] - 6) // 2
    ydot = np.empty(y.shape[0])
    xdd, qdd, f, st, arm = reduced_dynamics(S, y[0:3], y[3 + nzt : 6 + nzt], q, qd, tau)
    if st != STATUS_OK:
        nan_fill1(ydot)
        return ydot, st, arm
    for i in range(3 + nzt):
        ydot[i] = y[3 + nzt + i]
    for i in range(3):
        ydot[3 + nzt + i] = xdd[i]
    K = S.n.shape[0]
    for k in range(K):
        nz = S.n[k] - 3
        for i in range(nz):
            ydot[6 + nzt + S.zstart[k] + i] = qdd[S.start[k] + i]
    return ydot, st, arm
