"""A closed-loop run's per-sample signals, computed in compiled code.

After a run with a compiled law, `closed_loop_signals` evaluates, at every
output sample of ``y = [plant minimal state, controller state]``, what the
Python reconstruction (`closedloop._assemble_python`) evaluates through the public
API: the joint state (inverse kinematics, `joint_state_into`), the law's torques,
commanded wrench and sliding variable (`control_law_into`), the payload
acceleration and arm-tip wrenches of eq. (9) and its mass matrix's diagonal (for
Fig. 4's rho; `reduced_dynamics_into`), and the internal part of the wrenches
(`internal_part`). The same compiled kernels as the public API's, in the same
order, on one workspace (`dop853.loop_work`), about 100 times faster than the Python
loop. The signals agree to rounding (a test checks it): here the links' cosines and
sines come from the inverse kinematics' algebra, as in the right-hand side, in the
public API from the joint angles of a `CoopState`.
"""

from __future__ import annotations

import numpy as np

from ..control.dispatch import control_law_into
from ..control.kernels import grasp_metric_length2, internal_part_into
from ..model.chain import joint_state_into, plant_terms_into, reduced_dynamics_into
from ..model.jit import inline_kernel
from ..model.kernels import STATUS_OK, hot_kernel, kernel
from .dop853 import loop_work

__all__ = ["closed_loop_signals", "dynamics_signals_into"]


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
    q_out = np.empty((T, N))
    qd_out = np.empty((T, N))
    tau_out = np.empty((T, N))
    xdd_out = np.empty((T, 3))
    f_out = np.empty((T, 3))
    s_out = np.empty((T, 3))
    wr_out = np.empty((T, K, 3))
    int_out = np.empty((T, K, 3))
    m_out = np.full((T, 3), np.nan)
    scratch = (np.empty((K, 3)), np.empty((K, 3)), np.empty((K, 3)), np.empty(3),
               np.empty((3, 3)), np.empty((3, 3)), np.empty(3))
    bad, st = _signals_into(S, P, loop_work(S, P), ys, ny, xr, xdr, xddr, with_mass, q_out,
                            qd_out, tau_out, xdd_out, f_out, s_out, wr_out, int_out, m_out,
                            scratch)
    return q_out, qd_out, tau_out, xdd_out, f_out, s_out, wr_out, int_out, m_out, bad, st


@hot_kernel
def _signals_into(S, P, Wk, ys, ny, xr, xdr, xddr, with_mass, q_out, qd_out, tau_out, xdd_out,
                  f_out, s_out, wr_out, int_out, m_out, scratch):
    """`closed_loop_signals`' loop over the samples, into its output arrays, without
    numba's runtime. The hot path's kernels are inlined here (their own compiled copy:
    about 14 s more of the first compile, done when the package is built; called
    instead of inlined, a 5-s paper run took 3.2 ms instead of 2.9)."""
    T = ys.shape[0]
    N = S.L.shape[0]
    nzt = (ny - 6) // 2
    W = Wk.plant
    Lw = Wk.law
    bad = -1
    st = STATUS_OK
    for i in range(T):
        y = ys[i]
        x = y[0:3]
        xd = y[3 + nzt:6 + nzt]
        st, _ = joint_state_into(S, W, x, y[3:3 + nzt], xd, y[6 + nzt:ny], True)
        if st == STATUS_OK:
            plant_terms_into(S, W, xd)
            st = control_law_into(P, Lw, Wk.extra, W, x, xd, xr[i], xdr[i], xddr[i], y[ny:])
        if st == STATUS_OK:
            st, _ = reduced_dynamics_into(S, W, xd, Lw.tau)
        if st != STATUS_OK:
            bad = i
            break
        dynamics_signals_into(S, W, x[2], i, with_mass, xdd_out, wr_out, int_out, m_out,
                              scratch)
        for j in range(N):
            q_out[i, j] = W.q[j]
            qd_out[i, j] = W.qd[j]
            tau_out[i, j] = Lw.tau[j]
        for r in range(3):
            f_out[i, r] = Lw.f[r]
            s_out[i, r] = Lw.s[r]
    return bad, st


@inline_kernel
def dynamics_signals_into(S, W, th, i, with_mass, xdd_out, wr_out, int_out, m_out, scratch):
    """Sample ``i``'s signals of eq. (9), after `reduced_dynamics_into` left them in ``W``
    (payload angle ``th``): the payload acceleration, the tip wrenches, the internal part
    of the arms' wrenches on the payload and (``with_mass``) the diagonal of eq. (9)'s
    mass matrix, into the outputs' row ``i``. ``scratch``: as `closed_loop_signals`'."""
    K = S.n.shape[0]
    w, internal, m, net, H, Hinv, lam = scratch
    if with_mass:
        for r in range(3):
            m_out[i, r] = W.Ms[r, r]
    for k in range(K):
        for r in range(3):
            w[k, r] = -W.f[k, r]
    internal_part_into(W.Je, grasp_metric_length2(S.grasp, th), w, internal, m, net, H, Hinv,
                       lam)
    for r in range(3):
        xdd_out[i, r] = W.xdd[r]
        for k in range(K):
            wr_out[i, k, r] = W.f[k, r]
            int_out[i, k, r] = internal[k, r]
