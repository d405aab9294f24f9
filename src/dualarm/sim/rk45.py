"""Compiled Dormand-Prince 5(4) for the plant between a sampled-data run's samples.

Between two samples the torques are held (`dualarm.sim.sampled`), so the plant
alone is integrated over one short period at a time. At the default tolerances
(rtol 1e-9) a 5th-order pair covers a 1-ms period in one step of 6
evaluations where DOP853 spends 12, and over periods up to 0.2 s it needs no
more evaluations than DOP853 (measured on the paper's plant: 8 against 14
per 1-ms period, the initial-step probe included; 24 against 26 per 0.2 s).
`integrator.method = "RK45"` selects it for sampled runs.

`rk45_segment` is scipy's ``RK45`` (Dormand & Prince, "A family of embedded
Runge-Kutta formulae", J. Comput. Appl. Math. 6(1), 1980; scipy's coefficients,
initial step selection, error norm and step-size control, and the rejection of
a step whose stages return NaN) on the plant's minimal state with the held
torques, step for step with ``solve_ivp(method="RK45")`` on the same interval
(a test checks it, the evaluation counts included). A period whose steps carry
the elbow margin through zero is integrated again by the DOP853 of
`dop853._segment`, which locates the event on its dense output.
"""

from __future__ import annotations

import numpy as np

from ..model.chain import dynamics_on, joint_state_into, minimal_derivative_into, plant_terms_on
from ..model.jit import inline_kernel
from ..model.kernels import STATUS_OK, hot_kernel, kernel
from .dop853 import (
    DONE,
    FAILED,
    GUARD,
    _pymin,
    budget_reason,
    first_step,
    grown_step,
    margin,
    probe_norm,
    second_step,
    shrunk_step,
    solution_into,
    stage_into,
    start_norms_into,
    step_to,
)

__all__ = ["rk45_segment", "rk45_work"]

# scipy's RK45 tableau (scipy.integrate.RK45: C, A, B, E); a test checks it bit for bit
C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
])
B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
N_STAGES = 6
ERROR_ORDER = 4
ERROR_EXPONENT = -1.0 / (ERROR_ORDER + 1)


@kernel
def rk45_work(n):
    """The scratch arrays `rk45_segment` steps in, for a plant state of size ``n``:
    ``(y_new, f, ytmp, scale, ks (n,), K (7, n))``."""
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
            np.empty((N_STAGES + 1, n)))


@inline_kernel
def held_rhs_into(S, Wk, y, ydot):
    """d/dt of the plant's minimal state ``y`` (ny,) under the held torques
    ``Wk.tau_held`` (a `dop853.LoopWork`): the joint state (coordinate partitioning),
    the arms' terms (eq. 1) and eq. (9). ``ydot`` is all NaN where the state is
    invalid (an arm out of reach or singular). Returns the status. (The arms' terms
    and eq. 9 are called, not inlined: as fast, measured, and 5 s less of the
    first compile; the joint state is inlined to skip the angles, which the plant
    does not read.)"""
    W = Wk.plant
    ny = y.shape[0]
    nzt = (ny - 6) // 2
    xd = y[3 + nzt:6 + nzt]
    st, _ = joint_state_into(S, W, y[0:3], y[3:3 + nzt], xd, y[6 + nzt:ny], False)
    if st == STATUS_OK:
        plant_terms_on(S, W, xd)
        st, _ = dynamics_on(S, W, xd, Wk.tau_held)
    if st == STATUS_OK:
        minimal_derivative_into(S, W, y, ny, ydot)
    else:
        for i in range(ny):
            ydot[i] = np.nan
    return st


@hot_kernel
def rk45_segment(S, Wk, opt, a, b, y, y_new, f, ytmp, scale, ks, K, nfev_a, last_a):
    """Integrate the plant's minimal state ``y`` (ny,) in place from ``a`` to ``b``
    under the held torques ``Wk.tau_held`` (module docstring), with the tolerances,
    guard and limits of ``opt`` (`dop853.DOP853Settings`).

    Advances the counters ``nfev_a`` (evaluations) and ``last_a`` (the last time the
    plant state was valid). Returns ``(reason, t)``: `dop853.DONE` at ``t = b``;
    `GUARD` when an accepted step ending at ``t`` took the elbow margin through zero
    (``y`` is then the state at ``t``: the caller locates the event); `FAILED` (the
    step fell below 10 ulp of the time), `BUDGET`, `CLOCK` or `STOPPED` with ``y``
    the last accepted state at ``t``.
    """
    rtol = opt.rtol
    atol = opt.atol
    n = y.size
    Wm = Wk.plant
    nfev = nfev_a[0]
    last_good = last_a[0]
    t = a
    reason = DONE
    # RungeKutta.__init__: f(t0), then select_initial_step's probe
    phase = 0
    h0 = 0.0
    d1 = 0.0
    h_abs = 0.0
    h = 0.0
    g = 0.0
    s = 0
    tq = a
    t_new = a
    rejected = False
    for i in range(n):
        ytmp[i] = y[i]
    while True:
        st = held_rhs_into(S, Wk, ytmp, ks)
        nfev += 1
        reason = budget_reason(nfev, opt)
        if reason != DONE:
            break
        if st == STATUS_OK and tq > last_good:
            last_good = tq
        if phase == 0:
            for i in range(n):
                f[i] = ks[i]
            d0, d1 = start_norms_into(y, f, atol, rtol, scale)
            h0 = _pymin(first_step(d0, d1), abs(b - a))
            for i in range(n):
                ytmp[i] = y[i] + h0 * f[i]
            tq = a + h0
            phase = 1
            continue
        if phase == 1:
            h1 = second_step(h0, d1, probe_norm(ks, f, scale, h0), ERROR_ORDER)
            h_abs = _pymin(_pymin(_pymin(100.0 * h0, h1), abs(b - a)), opt.max_step)
            g = margin(S, Wm, y, n, opt.elbows, opt.min_sin_elbow)
            phase = 2
            s = -1  # start a step
        else:
            for i in range(n):
                K[s, i] = ks[i]
            if s == N_STAGES:  # the step is complete: error control
                err = 0.0
                for i in range(n):
                    ya = abs(y[i])
                    yb = abs(y_new[i])
                    sc = atol + (yb if (yb > ya or yb != yb) else ya) * rtol
                    e = 0.0
                    for j in range(N_STAGES + 1):
                        e += K[j, i] * E[j]
                    err += (e * h / sc) ** 2
                err = np.sqrt(err) / np.sqrt(n)
                if err < 1:
                    h_abs = grown_step(h_abs, err, rejected, ERROR_EXPONENT)
                    t = t_new
                    for i in range(n):
                        y[i] = y_new[i]
                        f[i] = K[N_STAGES, i]
                    g_new = margin(S, Wm, y, n, opt.elbows, opt.min_sin_elbow)
                    if g >= 0 and g_new <= 0:
                        reason = GUARD
                        break
                    g = g_new
                    if t - b >= 0:
                        break
                    s = -1
                else:  # includes a NaN error: a stage left the workspace
                    h_abs = shrunk_step(h_abs, err, ERROR_EXPONENT)
                    rejected = True
                    s = -2  # retry the step, smaller
        # the next evaluation
        if s < 0:  # a new step (s = -1) or a retry (s = -2): RungeKutta._step_impl
            if s == -1:
                rejected = False
            ok, t_new, h, h_abs = step_to(t, b, h_abs, opt.max_step, s == -1)
            if not ok:
                reason = FAILED
                break
            for i in range(n):
                K[0, i] = f[i]
            s = 0
        s += 1
        if s < N_STAGES:
            stage_into(K, A, s, s, y, h, ytmp)
            tq = t + C[s] * h
        else:  # s == N_STAGES: the solution and f at t + h
            solution_into(K, B, y, h, y_new, ytmp)
            tq = t + h
    nfev_a[0] = nfev
    last_a[0] = last_good
    return reason, t
