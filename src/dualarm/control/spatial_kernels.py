"""Compiled steps of the spatial controllers: what comes between and after
Pinocchio's calls in one control step of `SpatialComputedTorque`,
`SpatialReducedAdaptive` (least-squares distribution) and `SpatialFullAdaptive`,
over arrays the arms' Pinocchio calls filled (`SpatialArm.control_terms`,
`SpatialArm.jacobians`), padded to the largest arm.

The numpy forms (`dualarm.control.spatial`, `dualarm.control.spatial_adaptive`,
`dualarm.model.spatial_chain`, `dualarm.model.spatial_regressor`) are the
reference: these kernels compute the same equations (with Cholesky factorisations
and a Gram-Schmidt null-space basis where numpy uses LU and the SVD: the same
numbers to rounding), and the tests hold them to each other. Per arm ``k``:

* ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5 in 6-D), ``G_k``, the drift
  ``Jdot_k qd_k - Gdot_k V - J_k M_k^-1 h_k`` and the torque map
  ``A Vdot + w0 = E tau`` (eq. 9 in 6-D, `SpatialSystem.torque_map`);
* eq. (15) with 6-D wrenches and, for a redundant arm, its self-motion rows
  (`dualarm.control.spatial.redundant_least_squares`);
* Slotine-Li's errors in SE(3) (erratum 5, `slotine_li_se3`) and the payload's
  10-parameter regressor (eq. 10 in 6-D, `payload_regressor`), with the wrench
  ``f = Y p^`` (eq. 12) and ``dp^/dt = -Gamma^-1 Y^T s`` (eq. 13);
* for the full-order law, the joint reference rates that move each tool with its
  grasp and their derivative (`SpatialFullAdaptive.joint_references`), and the
  least-norm grasp wrenches of ``f``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model.jit import kernel
from ..model.linalg import cho_solve, cho_solve_jt, matmul, matmul_tn, matvec
from ..model.spatial_kernels import cross3, payload_terms, skew3, spd_factor, upper_sym

__all__ = ["MODE_CT", "MODE_ARMS", "MODE_GRAVITY", "LAW_CT", "LAW_REDUCED", "SpatialLaw",
           "internal_rule", "grasp_transpose", "internal_rows", "squeeze_wrench",
           "StepConstants", "step_constants",
           "joint_arrays", "arm_arrays", "contiguous", "distribute", "payload_regressor",
           "reduced_adaptive_step", "computed_torque_step", "full_references", "warm_up"]

#: What the payload rows of eq. (15) ask (`distribute`): computed torque's
#: ``E tau = A a + w0``; the reduced law with the arms' terms from the model,
#: ``E tau = f + sum_k G_k^T Q_k (G_k a - drift_k)``; the reduced law with the arms'
#: gravity compensated, ``tau = g + tau'`` with ``E tau' = f``.
MODE_CT = 0
MODE_ARMS = 1
MODE_GRAVITY = 2

#: The laws a compiled spatial closed loop runs (`SpatialLaw.law`):
#: `SpatialComputedTorque`'s and `SpatialReducedAdaptive`'s (least squares).
LAW_CT = 0
LAW_REDUCED = 1


@kernel
def _inertia_columns(x):
    """``L(x)`` (3, 6) with ``I x = L(x) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``."""
    L = np.zeros((3, 6))
    L[0, 0] = x[0]
    L[0, 1] = x[1]
    L[0, 3] = x[2]
    L[1, 1] = x[0]
    L[1, 2] = x[1]
    L[1, 4] = x[2]
    L[2, 3] = x[0]
    L[2, 4] = x[1]
    L[2, 5] = x[2]
    return L


@kernel
def payload_regressor(R, V, V_r, a, gravity):
    """``Y (6, 10)`` with ``Y p = M_e a + C_e(R, V) V_r + g_e`` (eq. 10 in 6-D; the
    numpy form is `dualarm.model.spatial_regressor.payload_regressor`)."""
    v, w = matvec(R.T, V[:3]), matvec(R.T, V[3:])
    vr, wr = matvec(R.T, V_r[:3]), matvec(R.T, V_r[3:])
    av, aw = matvec(R.T, a[:3]), matvec(R.T, a[3:])
    g = matvec(R.T, gravity)
    Sw, Swr, Sv = skew3(w), skew3(wr), skew3(v)
    Y = np.zeros((6, 10))  # body axes first
    Y[:3, 0] = av - g
    Y[:3, 1:4] = skew3(aw) + 0.5 * (matmul(Swr, Sw) + matmul(Sw, Swr))
    Y[3:, 1:4] = (-skew3(av) - 0.5 * (matmul(skew3(vr), Sw) + skew3(cross3(w, vr)))
                  + 0.5 * matmul(Swr, Sv) + skew3(g))
    Y[3:, 4:] = (_inertia_columns(aw) + 0.5 * (matmul(Sw, _inertia_columns(wr))
                 - _inertia_columns(cross3(w, wr)) + matmul(Swr, _inertia_columns(w))))
    out = np.empty((6, 10))
    out[:3] = matmul(R, Y[:3])
    out[3:] = matmul(R, Y[3:])
    return out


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
    Nm = np.eye(n) - matmul_tn(J, cho_solve_jt(spd_factor(matmul(J, J.T)), J.T))
    Z = np.zeros((n - 6, n))
    for i in range(n - 6):
        best, jb = -1.0, 0
        for j in range(n):  # the column with most left after the vectors so far
            nn = 0.0
            for r in range(n):
                nn += Nm[r, j] * Nm[r, j]
            if nn > best:
                best, jb = nn, j
        v = Nm[:, jb] / np.sqrt(best)
        Z[i] = v
        for j in range(n):  # remove v from every column
            d = 0.0
            for r in range(n):
                d += v[r] * Nm[r, j]
            for r in range(n):
                Nm[r, j] -= d * v[r]
    return Z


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
def internal_rows(R, grasp_r):
    """``B`` (6K - 6, 6K) with ``B F = 0`` exactly when the grasp wrenches ``F`` (6K,)
    have no internal part: ``N^T W``, ``N`` the null space of ``G^T`` (its SVD, as
    numpy's) and ``W = blockdiag(I_3, I_3 / l^2)`` per grasp
    (`dualarm.control.spatial_internal.internal_rows`)."""
    K = grasp_r.shape[0]
    Gt = grasp_transpose(R, grasp_r)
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
    Vt = np.linalg.svd(Gt)[2]
    B = np.empty((6 * K - 6, 6 * K))
    for i in range(6 * K - 6):
        for j in range(6 * K):
            B[i, j] = Vt[6 + i, j] / (1.0 if j % 6 < 3 else l2)
    return B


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
    K = ns.shape[0]
    N = 0
    extra = 0
    for k in range(K):
        N += ns[k]
        extra += max(ns[k] - 6, 0)
    w_ang = V[3:].copy()
    # the payload about its reference point, world axes (SpatialSystem.payload_terms)
    A, w0 = payload_terms(mass, com, inertia, gravity, R, V)
    n_int = 6 * K - 6 if internal else 0
    rows = np.zeros((6 + n_int + extra, N))
    rhs = np.zeros(6 + n_int + extra)
    wsum = np.zeros(6)
    if internal:
        B = internal_rows(R, grasp_r)
        BF = matvec(B, squeeze_wrench(R, grasp_r, squeeze).ravel())  # B F_I
    else:
        B = np.zeros((0, 6 * K))
        BF = np.zeros(0)
    o = 0
    ri = 6 + n_int
    for k in range(K):
        n = ns[k]
        M = upper_sym(Ms[k, :n, :n])  # CRBA's upper triangle (arm_arrays)
        J = Js[k, :, :n]
        h = hs[k, :n]
        Minv = _spd_inv(M)
        JMi = matmul(J, Minv)  # J M^-1 (6, n); M^-1 J^T is its transpose
        Q = _spd_inv(matmul(JMi, J.T))  # eq. (5) in 6-D
        rho = matvec(R, grasp_r[k])
        drift = jdqs[k].copy()  # Jdot qd - Gdot V - J M^-1 h
        drift[:3] -= cross3(w_ang, cross3(w_ang, rho))
        drift -= matvec(JMi, h)
        G = np.eye(6)
        G[:3, 3:] = -skew3(rho)
        GQ = matmul_tn(G, Q)
        A += matmul(GQ, G)
        w0 -= matvec(GQ, drift)
        rows[:6, o:o + n] = matmul(GQ, JMi)
        Ga = matvec(G, a)
        wsum += matvec(GQ, Ga - drift)
        if internal:  # B F = B F_I with F_k = Q_k (J_k M_k^-1 (tau_k + tau0_k) + drift_k - G_k a)
            Bk = np.ascontiguousarray(B[:, 6 * k:6 * k + 6])
            rows[6:6 + n_int, o:o + n] = matmul(matmul(Bk, Q), JMi)
            c0 = drift - Ga
            if mode == MODE_GRAVITY:  # tau0 = g
                c0 += matvec(JMi, gs[k, :n])
            BF -= matvec(Bk, matvec(Q, c0))
        if n > 6:  # the self-motion rows of a redundant arm
            P = Minv - matmul_tn(JMi, matmul(Q, JMi))
            r = -matvec(Minv, h) - matvec(JMi.T, matvec(Q, drift - Ga))
            if mode == MODE_GRAVITY:
                r += matvec(P, gs[k, :n])
            if has_ref:
                qdd = -wq * wq * (qs[k, :n] - q_ref[k, :n]) - 2 * wq * qds[k, :n]
            else:
                qdd = -2 * wq * qds[k, :n]
            Z = _null_basis(J)
            rows[ri:ri + n - 6, o:o + n] = matmul(Z, P)
            rhs[ri:ri + n - 6] = matvec(Z, qdd - r)
            ri += n - 6
        o += n
    if mode == MODE_CT:
        w = matvec(A, a) + w0
    elif mode == MODE_ARMS:
        w = f + wsum
    else:
        w = f.copy()
    rhs[:6] = w
    rhs[6:6 + n_int] = BF
    tau = matvec(rows.T, cho_solve(spd_factor(matmul(rows, rows.T)), rhs))
    if mode == MODE_GRAVITY:
        o = 0
        for k in range(K):
            tau[o:o + ns[k]] += gs[k, :ns[k]]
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
def reduced_adaptive_step(Ms, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref, has_ref, wq,
                          mass, com, inertia, gravity, p, R, V, p_d, V_d, Vdot_d, E, eR,
                          Jlog, lam, c_hat, gamma, adapt, mode, internal, squeeze):
    """One step of `SpatialReducedAdaptive` (least squares, or the internal-wrench rule:
    `distribute`): ``(tau (N,), c_dot (10,), f (6,), s (6,))``. ``mass, com, inertia``
    are the model's payload (for the torque map's arm terms; the law's payload is the
    estimate ``c_hat``)."""
    _, s, V_r, Vdot_r = _slotine_li(p, R, V, p_d, V_d, Vdot_d, E, eR, Jlog, lam)
    a = Vdot_r - lam * s  # where the payload is meant to accelerate
    Y = payload_regressor(R, V, V_r, a, gravity)
    f = matvec(Y, c_hat)
    tau, _ = distribute(Ms, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref, has_ref, wq,
                        mass, com, inertia, gravity, R, V, a, f, mode, internal, squeeze)
    c_dot = np.zeros(10)
    if adapt:
        c_dot = -matvec(Y.T, s) / gamma  # eq. (13)
    return tau, c_dot, f, s


@kernel
def computed_torque_step(Ms, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref, has_ref, wq,
                         mass, com, inertia, gravity, R, V, e, ed, Vdot_d, lam, internal,
                         squeeze):
    """One step of `SpatialComputedTorque` (`distribute`): ``(tau (N,), f (6,))``
    with ``a = Vdot_d - 2 lam (V - V_d) - lam^2 e`` and ``f = A a + w0``."""
    a = Vdot_d - 2 * lam * ed - lam * lam * e
    return distribute(Ms, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref, has_ref, wq, mass,
                      com, inertia, gravity, R, V, a, a, MODE_CT, internal, squeeze)


@kernel
def full_references(Js, Jds, qs, qds, ns, grasp_r, q_ref, has_ref, wq, p, R, V, p_d, V_d,
                    Vdot_d, E, eR, Jlog, lam, gravity, c_e):
    """What `SpatialFullAdaptive` needs before the links' regressors: Slotine-Li's
    ``s`` (6,), the payload's regressor ``Y_e`` (6, 10) at ``a = Vdot_r - lam s`` and
    its wrench ``f = Y_e c_e`` (6,), the least-norm grasp wrenches ``W`` (K, 6) with
    ``sum_k G_k^T W_k = f``, and every arm's joint reference rates ``qd_r``, their
    derivative ``qdd_r`` and ``s_k = qd - qd_r`` (K, n each; the numpy form is
    `SpatialFullAdaptive.joint_references`). ``Js``, ``Jds`` (K, 6, n): the tools'
    Jacobians and their rates (`SpatialArm.jacobians`)."""
    K = ns.shape[0]
    nmax = Js.shape[2]
    _, s, V_r, Vdot_r = _slotine_li(p, R, V, p_d, V_d, Vdot_d, E, eR, Jlog, lam)
    Ye = payload_regressor(R, V, V_r, Vdot_r - lam * s, gravity)
    f = matvec(Ye, c_e)
    w = V[3:].copy()
    Gt = grasp_transpose(R, grasp_r)
    lam_f = cho_solve(spd_factor(matmul(Gt, Gt.T)), f)
    W = matvec(Gt.T, lam_f).reshape(K, 6)
    qd_r = np.zeros((K, nmax))
    qdd_r = np.zeros((K, nmax))
    s_k = np.zeros((K, nmax))
    for k in range(K):
        n = ns[k]
        J = Js[k, :, :n]
        Jd = Jds[k, :, :n]
        q, qd = qs[k, :n], qds[k, :n]
        rho = matvec(R, grasp_r[k])
        G = np.eye(6)
        G[:3, 3:] = -skew3(rho)
        Gd = np.zeros((6, 6))
        Gd[:3, 3:] = -skew3(cross3(w, rho))
        b = matvec(G, V_r)  # the grasp's reference twist, and its rate
        b_dot = matvec(Gd, V_r) + matvec(G, Vdot_r)
        S = _spd_inv(matmul(J, J.T))
        Jp = matmul_tn(J, S)  # J^T (J J^T)^-1 (n, 6)
        N = np.eye(n) - matmul(Jp, J)
        if has_ref:
            z = -wq * (q - q_ref[k, :n])
        else:
            z = np.zeros(n)
        z_dot = -wq * qd if has_ref else np.zeros(n)
        # d(J^+)/dt
        Jp_dot = matmul_tn(Jd, S) - matmul(matmul(Jp, matmul(Jd, J.T) + matmul(J, Jd.T)), S)
        qd_r[k, :n] = matvec(Jp, b) + matvec(N, z)
        qdd_r[k, :n] = (matvec(Jp_dot, b - matvec(J, z)) + matvec(Jp, b_dot - matvec(Jd, z))
                        + matvec(N, z_dot))
        s_k[k, :n] = qd - qd_r[k, :n]
    return s, f, Ye, W, qd_r, qdd_r, s_k


class StepConstants(NamedTuple):
    """What a compiled step takes of the model and the posture (`step_constants`):
    ``ns`` (K,) joints per arm, ``grasp_r`` (K, 3), ``q_ref`` (K, n) padded (zeros
    and ``has_ref`` False without one), the model payload's ``mass``, ``com`` (3,),
    ``inertia`` (3, 3) and ``gravity`` (3,)."""

    ns: np.ndarray
    grasp_r: np.ndarray
    q_ref: np.ndarray
    has_ref: bool
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray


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
                         np.array(model.gravity, dtype=float))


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


def warm_up() -> None:
    """Compile (or load) the three steps for the argument types the controllers pass, on
    made-up arrays of two 7-joint arms (no Pinocchio needed: the package's build
    calls this, `dualarm.study.kernel_cache`)."""
    K, n = 2, 7
    rng = np.random.default_rng(0)
    Ms = np.stack([np.eye(n)] * K)
    Js = rng.standard_normal((K, 6, n))
    z, e3, e6 = np.zeros((K, n)), np.zeros(3), np.zeros(6)
    common = (Ms, z.copy(), z.copy(), Js, np.zeros((K, 6)), z.copy(), z.copy(),
              np.full(K, n, dtype=np.int64), np.zeros((K, 3)), z.copy(), True, 2.0, 1.0,
              e3.copy(), np.eye(3), np.array([0.0, 0.0, -9.81]))
    reduced_adaptive_step(*common, e3.copy(), np.eye(3), e6.copy(), e3.copy(), e6.copy(),
                          e6.copy(), np.eye(3), e3.copy(), np.eye(3), 5.0, np.ones(10),
                          np.ones(10), True, MODE_GRAVITY, True, 0.0)
    computed_torque_step(*common, np.eye(3), e6.copy(), e6.copy(), e6.copy(), e6.copy(), 5.0,
                         True, 0.0)
    full_references(Js, Js.copy(), z.copy(), z.copy(), np.full(K, n, dtype=np.int64),
                    np.zeros((K, 3)), z.copy(), True, 2.0, e3.copy(), np.eye(3), e6.copy(),
                    e3.copy(), e6.copy(), e6.copy(), np.eye(3), e3.copy(), np.eye(3), 5.0,
                    np.array([0.0, 0.0, -9.81]), np.ones(10))
