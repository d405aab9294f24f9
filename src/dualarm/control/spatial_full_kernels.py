"""The full-order spatial law compiled (`SpatialFullAdaptive`, docs/conventions.md,
"Spatial adaptive control"): the joint reference rates that move each tool with its
grasp and their derivative, the least-norm grasp wrenches (`full_references`), and
the whole step from the arms' tables (`full_adaptive_step`: the links' Slotine-Li
regressor and the tools' Jacobians and their rates, `dualarm.model.spatial_rnea`).
The numpy form (`SpatialFullAdaptive(compiled=False)`) is the reference the tests
hold these to.
"""

from __future__ import annotations

import numpy as np

from ..model.jit import kernel
from ..model.linalg import cho_solve, matmul, matmul_tn, matvec
from ..model.spatial_kernels import cross3, skew3, spd_factor
from ..model.spatial_rnea import jacobian_and_rate, made_up_tables, slotine_li_link_regressor
from .spatial_kernels import _slotine_li, _spd_inv, grasp_transpose, payload_regressor

__all__ = ["full_references", "full_adaptive_step", "warm_up"]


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


@kernel
def full_adaptive_step(parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
                       tool_joint, tool_R0, tool_p0, arm_gravity, qs, qds, ns, grasp_r, q_ref,
                       has_ref, wq, p, R, V, p_d, V_d, Vdot_d, E, eR, Jlog, lam, gravity, c,
                       gamma, adapt):
    """One step of `SpatialFullAdaptive` (least-norm grasp wrenches) in one compiled call
    from the arms' tables (`dualarm.model.spatial_rnea.stack_tables`: ``parent`` ...
    ``arm_gravity``): ``(tau (N,), c_dot (c.size,), f (6,), s (6,))``.

    The tools' ``J`` and ``Jdot`` (`dualarm.model.spatial_rnea.jacobian_and_rate`),
    the references (`full_references`), then per arm the links' Slotine-Li regressor
    ``Y_k`` at ``(qd_r, qdd_r - lam s_k)``
    (`dualarm.model.spatial_rnea.slotine_li_link_regressor`), ``tau_k = Y_k c_k +
    J_k^T W_k`` and ``dc_k/dt = -Gamma_k^-1 Y_k^T s_k`` (eq. 13 per link), and the
    payload's ``-Gamma_e^-1 Y_e^T s``; ``c`` holds every arm's 10 ``n_k`` link
    parameters, arm by arm, then the payload's 10."""
    K = ns.shape[0]
    nmax = parent.shape[1]
    N = 0
    for k in range(K):
        N += ns[k]
    Js = np.zeros((K, 6, nmax))
    Jds = np.zeros((K, 6, nmax))
    for k in range(K):
        n = ns[k]
        jacobian_and_rate(qs[k, :n], qds[k, :n], n, parent[k, :n], place_R[k, :n],
                          place_p[k, :n], axis[k, :n], tool_joint[k], tool_R0[k], tool_p0[k],
                          Js[k, :, :n], Jds[k, :, :n])
    m = c.size
    sv, f, Ye, W, qd_r, qdd_r, s_k = full_references(
        Js, Jds, qs, qds, ns, grasp_r, q_ref, has_ref, wq, p, R, V, p_d, V_d, Vdot_d, E, eR,
        Jlog, lam, gravity, c[m - 10:])
    tau = np.empty(N)
    c_dot = np.zeros(m)
    Y = np.empty((nmax, 10 * nmax))
    x = np.empty(nmax)
    o = 0
    po = 0
    for k in range(K):
        n = ns[k]
        for i in range(n):
            x[i] = qdd_r[k, i] - lam * s_k[k, i]
        Yk = Y[:n, :10 * n]
        slotine_li_link_regressor(qs[k, :n], qds[k, :n], qd_r[k, :n], x[:n], n, parent[k, :n],
                                  place_R[k, :n], place_p[k, :n], axis[k, :n], mass_l[k, :n],
                                  lever[k, :n], inertia_l[k, :n], armature[k, :n],
                                  tool_joint[k], tool_R0[k], tool_p0[k], arm_gravity[k], Yk)
        for i in range(n):
            t = 0.0
            for j in range(10 * n):
                t += Yk[i, j] * c[po + j]
            for j in range(6):
                t += Js[k, j, i] * W[k, j]
            tau[o + i] = t
        for j in range(10 * n):
            t = 0.0
            for i in range(n):
                t -= Yk[i, j] * s_k[k, i]
            c_dot[po + j] = t
        o += n
        po += 10 * n
    for j in range(10):
        t = 0.0
        for i in range(6):
            t -= Ye[i, j] * sv[i]
        c_dot[m - 10 + j] = t
    if adapt:
        for j in range(m):
            c_dot[j] /= gamma[j]
    else:
        for j in range(m):
            c_dot[j] = 0.0
    return tau, c_dot, f, sv


def warm_up() -> None:
    """Compile (or load) both kernels on made-up arrays of two 7-joint arms (no
    Pinocchio needed: the package's build calls this, `dualarm.study.kernel_cache`)."""
    K, n = 2, 7
    rng = np.random.default_rng(0)
    Js = rng.standard_normal((K, 6, n))
    z, e3, e6 = np.zeros((K, n)), np.zeros(3), np.zeros(6)
    ns = np.full(K, n, dtype=np.int64)
    full_adaptive_step(*made_up_tables(K, n), z.copy(), z.copy(), ns, np.zeros((K, 3)),
                       z.copy(), True, 2.0, e3.copy(), np.eye(3), e6.copy(), e3.copy(),
                       e6.copy(), e6.copy(), np.eye(3), e3.copy(), np.eye(3), 5.0,
                       np.array([0.0, 0.0, -9.81]), np.ones(10 * K * n + 10),
                       np.ones(10 * K * n + 10), True)
    full_references(Js, Js.copy(), z.copy(), z.copy(), ns, np.zeros((K, 3)), z.copy(), True,
                    2.0, e3.copy(), np.eye(3), e6.copy(), e3.copy(), e6.copy(), e6.copy(),
                    np.eye(3), e3.copy(), np.eye(3), 5.0, np.array([0.0, 0.0, -9.81]),
                    np.ones(10))
