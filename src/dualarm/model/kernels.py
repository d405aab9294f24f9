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

from .jit import hot_kernel, inline_kernel, kernel  # re-exported: every kernel module uses them
from .linalg import nan_fill1, store3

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
        "tau_max",  # float64 (N,): actuator torque limits (inf: none)
        "base",  # float64 (K, 3): base pose (x0, y0, phi0)
        "grasp",  # float64 (K, 3): grasp frame in payload frame (gx, gy, alpha)
        "elbow",  # float64 (K,): +1 / -1, sign of sin(q[n-2]) (elbow branch)
        "pe",  # float64 (4,): payload parameters (m_e, I_e, m_e x_cme, m_e y_cme)
        "trig",  # float64 (K, 4): cos, sin of the base angle phi0, cos, sin of alpha
    ],
)


def pack_system(S) -> tuple[np.ndarray, np.ndarray]:
    """The record ``S`` in two flat buffers ``(Si, Sf)``, what `unpack_system` reads.

    ``Si`` (3K,) int64: ``n``, ``start``, ``zstart``. ``Sf`` (5N + 11K + 4,) float64:
    ``L``, ``m``, ``c``, ``Ic``, ``tau_max``, ``base`` and ``grasp`` (row by row), ``elbow``,
    ``pe``, ``trig`` (row by row). A kernel called from Python takes these two arrays instead of the
    record: numba checks the type of every array of a tuple argument in Python
    on every call (11 arrays: 1.7 us), of a plain array in C (about 0.06 us).
    """
    Si = np.concatenate([S.n, S.start, S.zstart]).astype(np.int64)
    Sf = np.concatenate([S.L, S.m, S.c, S.Ic, S.tau_max, S.base.ravel(), S.grasp.ravel(), S.elbow,
                         S.pe, S.trig.ravel()]).astype(np.float64)
    return Si, Sf


@inline_kernel
def unpack_system(Si, Sf):
    """The `SystemArrays` record as views of its buffers (`pack_system`), in compiled
    code: no copy."""
    K = Si.shape[0] // 3
    N = (Sf.shape[0] - 11 * K - 4) // 5
    o = 5 * N
    e = o + 7 * K + 4
    return SystemArrays(
        Si[0:K], Si[K:2 * K], Si[2 * K:3 * K],
        Sf[0:N], Sf[N:2 * N], Sf[2 * N:3 * N], Sf[3 * N:4 * N], Sf[4 * N:o],
        Sf[o:o + 3 * K].reshape((K, 3)), Sf[o + 3 * K:o + 6 * K].reshape((K, 3)),
        Sf[o + 6 * K:o + 7 * K], Sf[o + 7 * K:e], Sf[e:e + 4 * K].reshape((K, 4)),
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
    phi, _, _, Px, Py = arm_link_kinematics(L, base, q)
    for i in range(n + 1):
        P[i, 0] = Px[i]
        P[i, 1] = Py[i]
    return P, phi


@kernel
def arm_link_kinematics(L, base, q):
    """`arm_kinematics_into` into fresh arrays: ``(phi, cs, sn, Px, Py)``."""
    n = L.shape[0]
    phi = np.empty(n)
    cs = np.empty(n)
    sn = np.empty(n)
    Px = np.empty(n + 1)
    Py = np.empty(n + 1)
    arm_kinematics_into(L, base, q, 0, phi, cs, sn, Px, Py)
    return phi, cs, sn, Px, Py


@hot_kernel
def arm_kinematics_into(L, base, q, i0, phi, cs, sn, Px, Py):
    """Absolute link angles ``phi``, their cosines ``cs`` and sines ``sn`` (n,), and the
    joint positions ``Px, Py`` (n+1,) (``[0]`` the base, ``[n]`` the tip), from link
    ``i0`` on (the entries before ``i0`` are taken as already computed). Each link's
    trigonometry is evaluated once here and reused by `arm_dynamics_into`.
    """
    n = L.shape[0]
    if i0 == 0:
        x = base[0]
        y = base[1]
        a = base[2]
        Px[0] = x
        Py[0] = y
    else:
        x = Px[i0]
        y = Py[i0]
        a = phi[i0 - 1]
    for i in range(i0, n):
        a += q[i]
        phi[i] = a
        ca = math.cos(a)
        sa = math.sin(a)
        cs[i] = ca
        sn[i] = sa
        x += L[i] * ca
        y += L[i] * sa
        Px[i + 1] = x
        Py[i + 1] = y


@hot_kernel
def tip_jacobian_into(Px, Py, J):
    """Tip Jacobian J (3, n) from the joint positions (`arm_kinematics_into`)."""
    n = J.shape[1]
    for j in range(n):
        J[0, j] = -(Py[n] - Py[j])
        J[1, j] = Px[n] - Px[j]
        J[2, j] = 1.0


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
    _, _, _, Px, Py = arm_link_kinematics(L, base, q)
    J = np.empty((3, L.shape[0]))
    tip_jacobian_into(Px, Py, J)
    return J


@kernel
def arm_jdot_qd(L, base, q, qd):
    """Tip bias acceleration Jdot(q, qd) qd, shape (3,)."""
    _, cs, sn, _, _ = arm_link_kinematics(L, base, q)
    out = np.empty(3)
    arm_jdot_qd_into(L, cs, sn, qd, out)
    return out


@inline_kernel
def arm_jdot_qd_into(L, cs, sn, qd, out):
    """`arm_jdot_qd` into ``out`` (3,), from the links' absolute-angle cosines ``cs`` and
    sines ``sn`` (n,) of `arm_kinematics_into`: -sum_i L_i (sum_{j<=i} qd_j)^2
    (cos phi_i, sin phi_i)."""
    n = L.shape[0]
    w = 0.0
    for r in range(3):
        out[r] = 0.0
    for i in range(n):
        w += qd[i]
        out[0] -= L[i] * w * w * cs[i]
        out[1] -= L[i] * w * w * sn[i]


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
    C = np.empty((n, n))
    christoffel_matrix_into(D, qd, C)
    return C


@hot_kernel
def christoffel_matrix_into(D, qd, C):
    """`christoffel_matrix` into ``C`` (n, n)."""
    n = qd.shape[0]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for l in range(n):
                s += (D[l, i, j] + D[j, i, l] - D[i, j, l]) * qd[l]
            C[i, j] = 0.5 * s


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
    _, cs, sn, Px, Py = arm_link_kinematics(L, base, q)
    M = np.empty((n, n))
    h = np.empty(n)
    J = np.empty((3, n))
    jdqd = np.empty(3)
    tip_jacobian_into(Px, Py, J)
    arm_dynamics_into(L, m, c, Ic, cs, sn, Px, Py, qd, M, h, jdqd, np.empty((4, n)))
    return M, h, J, jdqd


@hot_kernel
def arm_dynamics_into(L, m, c, Ic, cs, sn, Px, Py, qd, M, h, jdqd, G):
    """M(q) (n, n), h = C(q, qd) qd (n,) and Jdot qd (3,) from the arm's kinematics
    (`arm_kinematics_into`: ``cs``, ``sn``, ``Px``, ``Py``); ``G`` (4, n) is scratch.

    Eq. (1)'s terms by the formulas of `arm_mass_matrix` (c.m. Jacobian products) and
    `arm_coriolis_force` (c.m. bias accelerations), with the arm's trigonometry given.
    """
    n = L.shape[0]
    Gx = G[0]  # c.m. positions
    Gy = G[1]
    ax = G[2]  # c.m. bias accelerations
    ay = G[3]
    w = 0.0
    sx = 0.0
    sy = 0.0
    for i in range(n):
        Gx[i], Gy[i], ax[i], ay[i], w, sx, sy = link_terms(L[i], c[i], cs[i], sn[i], Px[i],
                                                           Py[i], qd[i], w, sx, sy)
    if n == 3:
        _arm3_mass_coriolis_into(m, Ic, Gx, Gy, ax, ay, Px, Py, M, h)
    else:
        _arm_mass_coriolis_into(n, m, Ic, Gx, Gy, ax, ay, Px, Py, M, h)
    jdqd[0] = sx
    jdqd[1] = sy
    jdqd[2] = 0.0


@inline_kernel
def link_terms(Li, ci, ca, sa, px, py, qdi, w, sx, sy):
    """One link of `arm_dynamics_into`'s loop: with the running sums ``w`` (the link's
    absolute rate, before this joint's ``qdi``) and ``sx``, ``sy`` (the bias acceleration
    of the joint, sum over earlier links of -L w^2 (cos, sin)), returns the link's
    c.m. position and bias acceleration and the sums after it:
    ``(gx, gy, ax, ay, w, sx, sy)``."""
    w = w + qdi
    return (px + ci * ca, py + ci * sa, sx - ci * w * w * ca, sy - ci * w * w * sa, w,
            sx - Li * w * w * ca, sy - Li * w * w * sa)


@inline_kernel
def _arm_mass_coriolis_into(n, m, Ic, Gx, Gy, ax, ay, Px, Py, M, h):
    """`arm_dynamics_into`'s M (n, n) and h (n,) of eq. (1), from the links' c.m. positions
    ``Gx``, ``Gy``, their bias accelerations ``ax``, ``ay`` and the joints' positions
    ``Px``, ``Py``: M_ij = sum_{k >= i, j} m_k (d_ki . d_kj) + Ic_k with
    d_ki = G_k - P_i, h_i = sum_{k >= i} m_k (d_ki x a_k)."""
    for i in range(n):
        h[i] = 0.0
        for j in range(n):
            M[i, j] = 0.0
    for k in range(n):
        gx = Gx[k]
        gy = Gy[k]
        for i in range(k + 1):
            h[i] += _bias_term(m[k], gx, gy, Px[i], Py[i], ax[k], ay[k])
            for j in range(i, k + 1):
                M[i, j] += _mass_term(m[k], Ic[k], gx, gy, Px[i], Py[i], Px[j], Py[j])
    for i in range(n):
        for j in range(i):
            M[i, j] = M[j, i]


@inline_kernel
def _mass_term(mk, Ick, gx, gy, pxi, pyi, pxj, pyj):
    """Link k's term m_k (d_ki . d_kj) + Ic_k of M_ij (`_arm_mass_coriolis_into`)."""
    return mk * ((gx - pxi) * (gx - pxj) + (gy - pyi) * (gy - pyj)) + Ick


@inline_kernel
def _bias_term(mk, gx, gy, pxi, pyi, axk, ayk):
    """Link k's term m_k (d_ki x a_k) of h_i (`_arm_mass_coriolis_into`)."""
    return mk * (-(gy - pyi) * axk + (gx - pxi) * ayk)


@inline_kernel
def _arm3_mass_coriolis_into(m, Ic, Gx, Gy, ax, ay, Px, Py, M, h):
    """`_arm_mass_coriolis_into` for a 3-link arm, in scalars (`arm3_terms`)."""
    Mt, ht = arm3_terms(m[0], m[1], m[2], Ic[0], Ic[1], Ic[2], Gx[0], Gx[1], Gx[2], Gy[0],
                        Gy[1], Gy[2], Px[0], Px[1], Px[2], Py[0], Py[1], Py[2], ax[0],
                        ax[1], ax[2], ay[0], ay[1], ay[2])
    store3(Mt, M)
    h[0], h[1], h[2] = ht


@inline_kernel
def arm3_terms(m0, m1, m2, I0, I1, I2, g0x, g1x, g2x, g0y, g1y, g2y, p0x, p1x, p2x, p0y,
               p1y, p2y, a0x, a1x, a2x, a0y, a1y, a2y):
    """A 3-link arm's M (nine scalars, `mm3`'s order) and h (three) of eq. (1), as
    `_arm_mass_coriolis_into` sums them (the same terms in the same order: the same
    bits), from the links' masses, inertias, c.m. positions ``g`` and bias
    accelerations ``a`` and the joints' positions ``p``."""
    M00 = (0.0 + _mass_term(m0, I0, g0x, g0y, p0x, p0y, p0x, p0y)
           + _mass_term(m1, I1, g1x, g1y, p0x, p0y, p0x, p0y)
           + _mass_term(m2, I2, g2x, g2y, p0x, p0y, p0x, p0y))
    M01 = (0.0 + _mass_term(m1, I1, g1x, g1y, p0x, p0y, p1x, p1y)
           + _mass_term(m2, I2, g2x, g2y, p0x, p0y, p1x, p1y))
    M02 = 0.0 + _mass_term(m2, I2, g2x, g2y, p0x, p0y, p2x, p2y)
    M11 = (0.0 + _mass_term(m1, I1, g1x, g1y, p1x, p1y, p1x, p1y)
           + _mass_term(m2, I2, g2x, g2y, p1x, p1y, p1x, p1y))
    M12 = 0.0 + _mass_term(m2, I2, g2x, g2y, p1x, p1y, p2x, p2y)
    M22 = 0.0 + _mass_term(m2, I2, g2x, g2y, p2x, p2y, p2x, p2y)
    h0 = (0.0 + _bias_term(m0, g0x, g0y, p0x, p0y, a0x, a0y)
          + _bias_term(m1, g1x, g1y, p0x, p0y, a1x, a1y)
          + _bias_term(m2, g2x, g2y, p0x, p0y, a2x, a2y))
    h1 = (0.0 + _bias_term(m1, g1x, g1y, p1x, p1y, a1x, a1y)
          + _bias_term(m2, g2x, g2y, p1x, p1y, a2x, a2y))
    h2 = 0.0 + _bias_term(m2, g2x, g2y, p2x, p2y, a2x, a2y)
    return (M00, M01, M02, M01, M11, M12, M02, M12, M22), (h0, h1, h2)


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
    q = np.empty(3)
    status, excess, s2 = ik3_into(L, base, tip, elbow, q)
    return q, status, excess, s2


@hot_kernel
def ik3_into(L, base, tip, elbow, q):
    """`ik3` with the joint angles written into ``q`` (3,) (NaN when out of reach);
    returns ``(status, excess, s2)``."""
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
    outer = d - (l1 + l2)
    inner = abs(l1 - l2) - d
    c2 = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if c2 > 1.0:
        nan_fill1(q)
        return STATUS_OUT_OF_REACH, outer, 0.0
    if c2 < -1.0:
        nan_fill1(q)
        return STATUS_TOO_CLOSE, inner, 0.0
    s2 = elbow * math.sqrt(max(0.0, 1.0 - c2 * c2))
    q2 = math.atan2(s2, c2)
    q1 = math.atan2(ry, rx) - math.atan2(l2 * s2, l1 + l2 * c2)
    q1 = math.atan2(math.sin(q1), math.cos(q1))
    q3 = tip[2] - base[2] - q1 - q2
    q3 = math.atan2(math.sin(q3), math.cos(q3))
    q[0] = q1
    q[1] = q2
    q[2] = q3
    return STATUS_OK, max(outer, inner), s2


@hot_kernel
def ik3_trig_into(L, bx, by, cb, sb, tx, ty, ct, st, elbow, q, cs, sn, angles):
    """`ik3_into` for a chain whose base angle and tip angle are given by their cosines
    and sines (``cb``, ``sb``; ``ct``, ``st``), with the absolute link angles' cosines
    and sines written into ``cs``, ``sn`` (3,) by algebra instead of trigonometry.

    ``L`` (3,): link lengths; ``(bx, by)``: the chain's base; ``(tx, ty)``: its tip;
    ``elbow``: the sign of sin q2. In the base frame the wrist is
    ``r = (l1 + l2 e^{i q2}) e^{i q1}``, so with ``k = l1 + l2 c2 + i l2 s2``
    (``|k| = |r|``) ``e^{i q1} = r conj(k) / |r|^2``; link angles add as unit complex
    numbers. The angles ``q`` (3,), in (-pi, pi], take one ``atan2`` each (`ik3_into`
    takes five, and eight sines and cosines, and `arm_kinematics_into` six more);
    with ``angles`` False they are not computed (``q`` is NaN): a caller that needs
    only the links' cosines and sines. Returns ``(status, s2)`` (``s2``: sin q2; NaN
    angles when out of reach).
    """
    st_, s2, c1, s1, c2, cs0, sn0, cs1, sn1 = ik3_trig(L[0], L[1], L[2], bx, by, cb, sb, tx,
                                                       ty, ct, st, elbow)
    if st_ != STATUS_OK:
        nan_fill1(q)
        return st_, s2
    cs[0] = cs0  # link 1: phi0 + q1
    sn[0] = sn0
    cs[1] = cs1  # link 2: + q2
    sn[1] = sn1
    cs[2] = ct  # link 3: the tip's angle
    sn[2] = st
    if angles:
        q[0], q[1], q[2] = ik3_angles(s1, c1, s2, c2, cs1, sn1, ct, st)
    else:
        nan_fill1(q)
    return STATUS_OK, s2


@inline_kernel
def ik3_trig(l1, l2, l3, bx, by, cb, sb, tx, ty, ct, st, elbow):
    """`ik3_trig_into`'s algebra in scalars: ``(status, s2, c1, s1, c2, cs0, sn0, cs1,
    sn1)``, the cosines and sines of q2, q1 and of links 1 and 2 (link 3's are
    ``ct``, ``st``); out of reach: the status, ``s2`` 0 and the rest NaN."""
    wx = tx - l3 * ct - bx
    wy = ty - l3 * st - by
    rx = cb * wx + sb * wy
    ry = -sb * wx + cb * wy
    d2 = rx * rx + ry * ry
    c2 = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if c2 > 1.0 or c2 < -1.0:
        nan = np.nan
        return (STATUS_OUT_OF_REACH if c2 > 1.0 else STATUS_TOO_CLOSE, 0.0, nan, nan, nan,
                nan, nan, nan, nan)
    s2 = elbow * math.sqrt(max(0.0, 1.0 - c2 * c2))
    k1 = l1 + l2 * c2
    k2 = l2 * s2
    if d2 > 0.0:
        c1 = (rx * k1 + ry * k2) / d2
        s1 = (ry * k1 - rx * k2) / d2
    else:  # wrist on the base (l1 = l2, folded): atan2(0, 0) - atan2(0, 0) = 0
        c1 = 1.0
        s1 = 0.0
    cs0 = cb * c1 - sb * s1  # link 1: phi0 + q1
    sn0 = sb * c1 + cb * s1
    return STATUS_OK, s2, c1, s1, c2, cs0, sn0, cs0 * c2 - sn0 * s2, sn0 * c2 + cs0 * s2


@inline_kernel
def ik3_angles(s1, c1, s2, c2, cs1, sn1, ct, st):
    """The joint angles (q1, q2, q3), in (-pi, pi], from `ik3_trig`'s cosines and
    sines: one ``atan2`` each."""
    return (math.atan2(s1, c1), math.atan2(s2, c2),
            math.atan2(st * cs1 - ct * sn1, ct * cs1 + st * sn1))


# --------------------------------------------------------------------------
# payload and grasps (Appendix A; erratum 2). The ``*_into`` forms take the sine
# ``s`` and cosine ``co`` of the payload angle theta, evaluated once by the caller.
# --------------------------------------------------------------------------


@kernel
def payload_mass_matrix(pe, th):
    """Payload mass matrix M_e(theta), (3, 3) (Appendix A)."""
    M = np.empty((3, 3))
    payload_mass_matrix_into(pe, math.sin(th), math.cos(th), M)
    return M


@hot_kernel
def payload_mass_matrix_into(pe, s, co, M):
    """`payload_mass_matrix` into ``M`` (3, 3)."""
    M[0, 0] = pe[0]
    M[0, 1] = 0.0
    M[1, 0] = 0.0
    M[1, 1] = pe[0]
    M[0, 2] = -pe[2] * s - pe[3] * co
    M[1, 2] = pe[2] * co - pe[3] * s
    M[2, 0] = M[0, 2]
    M[2, 1] = M[1, 2]
    M[2, 2] = pe[1]


@kernel
def payload_coriolis_force(pe, th, thd):
    """Payload Coriolis force g_e = C_e(theta, thetadot) xd_e, (3,) (Appendix A)."""
    g = np.empty(3)
    payload_coriolis_force_into(pe, math.sin(th), math.cos(th), thd, g)
    return g


@hot_kernel
def payload_coriolis_force_into(pe, s, co, thd, g):
    """`payload_coriolis_force` into ``g`` (3,)."""
    g[0] = (-pe[2] * co + pe[3] * s) * thd * thd
    g[1] = (-pe[2] * s - pe[3] * co) * thd * thd
    g[2] = 0.0


@kernel
def grasp_pose(g, x):
    """Tip pose demanded by grasp ``g`` = (gx, gy, alpha) at payload pose x."""
    out = np.empty(3)
    grasp_pose_into(g, x, math.sin(x[2]), math.cos(x[2]), out)
    return out


@hot_kernel
def grasp_pose_into(g, x, s, co, out):
    """`grasp_pose` into ``out`` (3,)."""
    out[0] = x[0] + co * g[0] - s * g[1]
    out[1] = x[1] + s * g[0] + co * g[1]
    out[2] = x[2] + g[2]


@kernel
def grasp_jacobian(g, th):
    """J_e = d(tip pose)/d(x_e), (3, 3) (erratum 2: derived from the geometry)."""
    Je = np.empty((3, 3))
    grasp_jacobian_into(g, math.sin(th), math.cos(th), Je)
    return Je


@hot_kernel
def grasp_jacobian_into(g, s, co, Je):
    """`grasp_jacobian` into ``Je`` (3, 3)."""
    for i in range(3):
        for j in range(3):
            Je[i, j] = 1.0 if i == j else 0.0
    Je[0, 2] = -s * g[0] - co * g[1]
    Je[1, 2] = co * g[0] - s * g[1]


@kernel
def grasp_jdot_xd(g, th, thd):
    """Grasp bias acceleration Jdot_e(theta, thetadot) xd_e, (3,)."""
    out = np.empty(3)
    grasp_jdot_xd_into(g, math.sin(th), math.cos(th), thd, out)
    return out


@hot_kernel
def grasp_jdot_xd_into(g, s, co, thd, out):
    """`grasp_jdot_xd` into ``out`` (3,)."""
    out[0] = -(co * g[0] - s * g[1]) * thd * thd
    out[1] = -(s * g[0] + co * g[1]) * thd * thd
    out[2] = 0.0
