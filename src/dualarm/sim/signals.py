"""A closed-loop run's per-sample signals, computed in compiled code.

After a run with a compiled law, `closed_loop_signals` evaluates, at every
output sample of ``y = [plant minimal state, controller state]``, what the
Python reconstruction (`closedloop._assemble_python`) evaluates through the public
API: the joint state (inverse kinematics, `joint_state`), the law's torques,
commanded wrench and sliding variable (`control_law`), the payload acceleration
and arm-tip wrenches of eq. (9) (`reduced_dynamics`), the internal part of the
wrenches (`internal_part`) and the diagonal of eq. (9)'s mass matrix
(`system_mass_matrix`, for Fig. 4's rho). The same compiled functions in the
same order: the signals are equal bit for bit (a test checks it), about 100
times faster than the Python loop.
"""

from __future__ import annotations

import numpy as np

from ..control.kernels import control_law, grasp_metric_length2, internal_part
from ..model.kernels import (
    STATUS_OK,
    grasp_jacobian,
    joint_state,
    kernel,
    reduced_dynamics,
    system_mass_matrix,
)

__all__ = ["closed_loop_signals"]


@kernel
def closed_loop_signals(S, P, ys, ny, xr, xdr, xddr, with_mass):
    """Signals at every sample of a closed-loop run of plant ``S`` under law ``P``.

    Parameters
    ----------
    S, P : SystemArrays, LawRecord
    ys : (T, ny + m) samples of ``[x, z, xd, zd, c]``
    ny : the plant's minimal state size
    xr, xdr, xddr : (T, 3) the reference at the samples
    with_mass : also return the diagonal of eq. (9)'s mass matrix

    Returns
    -------
    ``(q, qd, tau (T, N), xdd, f, s (T, 3), wrenches, internal (T, K, 3),
    m_diag (T, 3), bad, status)``: ``bad`` is the first sample where a step failed
    (-1: none) and ``status`` its status code, so that the caller can say why
    (the Python path raises there).
    """
    T = ys.shape[0]
    K = S.n.shape[0]
    N = S.L.shape[0]
    nzt = (ny - 6) // 2
    q_out = np.empty((T, N))
    qd_out = np.empty((T, N))
    tau_out = np.empty((T, N))
    xdd_out = np.empty((T, 3))
    f_out = np.empty((T, 3))
    s_out = np.empty((T, 3))
    wr_out = np.empty((T, K, 3))
    int_out = np.empty((T, K, 3))
    m_out = np.full((T, 3), np.nan)
    Je_all = np.empty((K, 3, 3))
    w = np.empty((K, 3))
    bad = -1
    st = STATUS_OK
    for i in range(T):
        y = ys[i]
        x = y[0:3].copy()
        xd = y[3 + nzt:6 + nzt].copy()
        q, qd, st, _, _ = joint_state(S, x, y[3:3 + nzt].copy(), xd, y[6 + nzt:ny].copy())
        if st == STATUS_OK:
            tau, _, f, s, st = control_law(P, x, xd, q, qd, xr[i].copy(), xdr[i].copy(),
                                           xddr[i].copy(), y[ny:].copy())
        if st == STATUS_OK:
            xdd, _, fw, st, _ = reduced_dynamics(S, x, xd, q, qd, tau)
        if st == STATUS_OK and with_mass:
            M, st, _ = system_mass_matrix(S, x, q)
            for r in range(3):
                m_out[i, r] = M[r, r]
        if st != STATUS_OK:
            bad = i
            break
        for k in range(K):
            Je = grasp_jacobian(S.grasp[k], x[2])
            for r in range(3):
                w[k, r] = -fw[k, r]
                for j in range(3):
                    Je_all[k, r, j] = Je[r, j]
        internal = internal_part(Je_all, grasp_metric_length2(S.grasp, x[2]), w)
        for j in range(N):
            q_out[i, j] = q[j]
            qd_out[i, j] = qd[j]
            tau_out[i, j] = tau[j]
        for r in range(3):
            xdd_out[i, r] = xdd[r]
            f_out[i, r] = f[r]
            s_out[i, r] = s[r]
            for k in range(K):
                wr_out[i, k, r] = fw[k, r]
                int_out[i, k, r] = internal[k, r]
    return q_out, qd_out, tau_out, xdd_out, f_out, s_out, wr_out, int_out, m_out, bad, st
