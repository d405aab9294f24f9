"""Full-coordinate dynamics of the closed chain with Lagrange multipliers.

An independent formulation of the same physics as eq. (9), used to check it.
Coordinates are all joint angles of all arms plus the payload pose,
``(q_1, ..., q_K, x_e)``. The loop constraints are
``phi_k = h_k(q_k) - G_k(x_e) = 0`` (eq. 3: the tip of arm k sits on its
grasp frame), with Jacobian ``[J_k, -J_ek]``. The equations of motion are
eqs. (1)-(2) with the interaction wrenches ``f_k`` as multipliers, plus the
constraints differentiated twice:

    M_k qdd_k            - J_k^T f_k        = tau_k - g_k          (eq. 1)
    M_e xdd_e + sum_k J_ek^T f_k            = -g_e                 (eq. 2)
    J_k qdd_k - J_ek xdd_e                  = Jdot_ek xd_e - Jdot_k qd_k

which is one symmetric-indefinite (KKT) linear system solved at once.
"""

from __future__ import annotations

import numpy as np

from .system import CoopDynamics, CooperativeSystem, CoopState, split_by_arm

__all__ = ["full_coordinate_dynamics", "constraint_residual"]


def full_coordinate_dynamics(system: CooperativeSystem, state: CoopState, tau) -> CoopDynamics:
    """Solve the full-coordinate KKT system at a state.

    Parameters
    ----------
    system : CooperativeSystem
    state : CoopState
        Must be consistent (position and velocity constraints satisfied).
    tau : array_like, shape (N,), or sequence of (n_k,) arrays

    Returns
    -------
    CoopDynamics
        Payload and joint accelerations and the multipliers ``f_k`` (the
        wrench the payload exerts on arm k's tip).
    """
    t = system.tau_vector(tau)
    sizes = system.n_joints
    N = sum(sizes)
    K = system.n_arms
    nv = N + 3
    nc = 3 * K
    A = np.zeros((nv + nc, nv + nc))
    b = np.zeros(nv + nc)
    pay = system.payload
    th, thd = state.x[2], state.xd[2]
    A[N:nv, N:nv] = pay.mass_matrix(th)
    b[N:nv] = -pay.coriolis_force(th, thd)
    taus = split_by_arm(t, sizes)
    s = 0
    for k, arm in enumerate(system.arms):
        n = arm.n
        q, qd = state.q[k], state.qd[k]
        J = arm.jacobian(q)
        Je = pay.grasp_jacobian(k, th)
        rows = slice(nv + 3 * k, nv + 3 * k + 3)
        A[s : s + n, s : s + n] = arm.mass_matrix(q)
        b[s : s + n] = taus[k] - arm.coriolis_force(q, qd)
        # generalised force of the multiplier: +J^T f on the arm, -Je^T f on the payload
        A[s : s + n, rows] = -J.T
        A[N:nv, rows] = Je.T
        # acceleration-level constraint
        A[rows, s : s + n] = J
        A[rows, N:nv] = -Je
        b[rows] = pay.grasp_jdot_xd(k, th, thd) - arm.jdot_qd(q, qd)
        s += n
    sol = np.linalg.solve(A, b)
    qdd = sol[:N]
    xdd = sol[N:nv]
    f = sol[nv:].reshape(K, 3)
    return CoopDynamics(xdd, split_by_arm(qdd, sizes), f)


def constraint_residual(
    system: CooperativeSystem, state: CoopState
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity loop-closure residuals, each (K, 3).

    ``h_k(q_k) - G_k(x_e)`` (angle wrapped to (-pi, pi]) and
    ``J_k qd_k - J_ek xd_e``.
    """
    K = system.n_arms
    pos = np.empty((K, 3))
    vel = np.empty((K, 3))
    for k, arm in enumerate(system.arms):
        r = arm.forward_kinematics(state.q[k]) - system.payload.grasp_pose(k, state.x)
        r[2] = np.arctan2(np.sin(r[2]), np.cos(r[2]))
        pos[k] = r
        vel[k] = arm.jacobian(state.q[k]) @ state.qd[k] - system.payload.grasp_jacobian(
            k, state.x[2]) @ state.xd
    return pos, vel
