"""Compiled closed-loop integration: scipy's DOP853, step for step, around the fused RHS.

`integrate` (``integrate.py``) drives scipy's ``solve_ivp`` from Python, which
costs about as much per step as the compiled right-hand side itself. For any
controller with a compiled law (a `dualarm.control.law.LawRecord`, evaluated
through `dualarm.control.dispatch.control_law_into`) and the elbow singularity guard,
`dop853_closed_loop` runs the same algorithm in compiled code: Hairer's DOP853 as scipy
implements it (`scipy.integrate.DOP853`: the same coefficients, initial step
selection, error norm, step-size control, 7th-order dense output, and the
rejection of a step whose stages return NaN), with solve_ivp's handling of
output times and of a terminal event located by Brent's method
(``xtol = rtol = 4 eps``), and `integrate`'s splitting at breakpoints with the
left limit at each segment end. Results agree with the scipy path to rounding
(the order of floating-point sums differs); a test checks this, step counts
included.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..control.dispatch import (
    control_law_into,
    control_law_on,
    law_reads_joint_angles,
    law_work,
)
from ..control.trajectory import trajectory_eval_into
from ..model.chain import (
    dynamics_on,
    joint_state_into,
    joint_state_on,
    minimal_derivative_into,
    plant_terms_into,
    plant_terms_on,
    plant_work,
    reduced_dynamics_into,
)
from ..model.jit import inline_kernel, monotonic
from ..model.kernels import STATUS_OK, hot_kernel, kernel
from . import dop853_tableau as tableau
from .integrate import CHECK_EVERY

# the method's tableau: scipy's DOP853 coefficients, written out (dop853_tableau.py)
_A = tableau.A  # (12, 12)
_B = tableau.B  # (12,)
_C = tableau.C  # (12,)
_E3 = tableau.E3  # (13,)
_E5 = tableau.E5  # (13,)
_D = tableau.D  # (4, 16)
_A_EXTRA = tableau.A_EXTRA  # (3, 16)
_C_EXTRA = tableau.C_EXTRA  # (3,)
N_STAGES = 12
ERROR_ORDER = 7  # the order of DOP853's error estimator
ERROR_EXPONENT = -1.0 / (ERROR_ORDER + 1)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
EPS = float(np.finfo(float).eps)

#: Outcome codes of `dop853_closed_loop` (mapped to `dualarm.sim.RunStatus`): done,
#: stopped by the guard, failed, and stopped short: at the evaluation budget, at the
#: wall-clock deadline, or asked to stop.
DONE, GUARD, FAILED, BUDGET, CLOCK, STOPPED = 0, 1, 2, 3, 4, 5
#: The `integrate.stopped_short` reason of each code that stops a run short.
SHORT = {BUDGET: "budget", CLOCK: "clock", STOPPED: "stop"}

#: Settings of `dop853_closed_loop`: the tolerances of `integrate.Adaptive`
#: (``rtol`` clamped as solve_ivp clamps it), the largest step (s), and the elbow
#: guard: the index of each arm's elbow joint ``elbows (K,)`` (int64) and the
#: threshold ``min_sin_elbow`` of `SingularityGuard`; the run stops short when it has
#: used ``max_evaluations`` right-hand-side evaluations (`BUDGET`), and, checked
#: every `integrate.CHECK_EVERY` evaluations, when ``stop (1,)`` (int64, a
#: `integrate.StopFlag`'s array) is nonzero (`STOPPED`) or the clock passes
#: ``deadline`` (``time.monotonic()`` seconds: `CLOCK`).
DOP853Settings = namedtuple("DOP853Settings",
                            ["rtol", "atol", "max_step", "elbows", "min_sin_elbow",
                             "max_evaluations", "deadline", "stop"])


#: The closed loop's workspace: the plant's (`model.chain.PlantWork`), the law's
#: (`control.dispatch.LawWork` and `LawExtra`) and the reference at the evaluation's
#: time ``ref`` (3, 3) (rows x_d, xd_d, xdd_d). Made once per run (`loop_work`);
#: every evaluation overwrites it, so a right-hand-side evaluation allocates nothing.
#: A sampled-data run (`dualarm.sim.sampled`) sets ``held[0]`` to 1: the right-hand
#: side then applies the torques ``tau_held`` (N,) instead of evaluating the law, and
#: the controller state stays constant (zero-order hold between samples).
LoopWork = namedtuple("LoopWork", ["plant", "law", "extra", "ref", "held", "tau_held"])


@kernel
def loop_work(S, P):
    """A fresh `LoopWork` for plant ``S`` and law record ``P`` (not held)."""
    Lw, Xw = law_work(S, P)
    return LoopWork(plant_work(S), Lw, Xw, np.zeros((3, 3)), np.zeros(1),
                    np.zeros(S.L.shape[0]))


@inline_kernel
def closed_loop_rhs_into(S, P, ref, Wk, y, t, ydot):
    """d/dt of ``y = [plant minimal state, controller state]`` under the compiled law
    ``P`` (a `LawRecord`) tracking the trajectory ``ref`` (`RefTables`), into ``ydot``,
    with the workspace ``Wk`` (`LoopWork`).

    The joint state (coordinate partitioning; the joint angles themselves only if
    the law reads them, `law_reads_joint_angles`), the plant's arm terms (eq. 1; the
    model's too when the law's model arms are the plant's), the law and its torque
    distribution (`control_law_into`), then eq. (9) (`reduced_dynamics_into`).
    Returns ``(status, arm)``; ``ydot`` is all NaN when the plant state is invalid,
    the model singular or the law unknown (an adaptive integrator then retries the
    step smaller, and fails if it cannot). Held (``Wk.held[0]``, a sampled-data run):
    the torques ``Wk.tau_held`` instead of the law, and the controller state's rate
    stays the zeros of ``Wk.law.cdot`` (the law never runs on this workspace).
    """
    W = Wk.plant
    Lw = Wk.law
    ny = y.shape[0] - P.n_state
    nzt = (ny - 6) // 2
    x = y[0:3]
    xd = y[3 + nzt:6 + nzt]
    held = Wk.held[0] != 0.0
    st, arm = joint_state_into(S, W, x, y[3:3 + nzt], xd, y[6 + nzt:ny],
                               law_reads_joint_angles(P, Lw))
    if st == STATUS_OK:
        plant_terms_into(S, W, xd)
        if not held:
            r = Wk.ref
            trajectory_eval_into(ref.breaks, ref.coeffs, t, r[0], r[1], r[2])
            st = control_law_into(P, Lw, Wk.extra, W, x, xd, r[0], r[1], r[2], y[ny:])
            arm = -1
    if st == STATUS_OK:
        st, arm = reduced_dynamics_into(S, W, xd, Wk.tau_held if held else Lw.tau)
    _rhs_output(S, W, Lw, y, ny, st, ydot)
    return st, arm


@inline_kernel
def _rhs_output(S, W, Lw, y, ny, st, ydot):
    """The right-hand side's result into ``ydot``: the plant's minimal-state derivative
    and the controller state's rate when ``st`` is OK, else all NaN."""
    if st == STATUS_OK:
        minimal_derivative_into(S, W, y, ny, ydot)
        for i in range(Lw.cdot.shape[0]):
            ydot[ny + i] = Lw.cdot[i]
    else:
        for i in range(y.shape[0]):
            ydot[i] = np.nan


@kernel
def closed_loop_rhs(S, P, ref, y, t):
    """`closed_loop_rhs_into` on a fresh workspace, for integrators driven from Python:
    returns ``(ydot, status, arm)``. (Making the workspace here costs less than
    passing one in: numba unboxes every array of an argument at each call.)"""
    ydot = np.empty(y.shape[0])
    st, arm = closed_loop_rhs_on(S, P, ref, loop_work(S, P), y, t, ydot)
    return ydot, st, arm


@hot_kernel
def closed_loop_rhs_on(S, P, ref, Wk, y, t, ydot):
    """`closed_loop_rhs_into` made of calls to the `*_on` kernels instead of inlined
    ones, the same steps in the same order (the same bits), for the Python-driven
    integrators' `closed_loop_rhs`: their call costs far more than inlining saves,
    and a second inlined copy of the right-hand side costs about 11 s of the first
    compile (measured)."""
    W = Wk.plant
    Lw = Wk.law
    ny = y.shape[0] - P.n_state
    nzt = (ny - 6) // 2
    x = y[0:3]
    xd = y[3 + nzt:6 + nzt]
    st, arm = joint_state_on(S, W, x, y[3:3 + nzt], xd, y[6 + nzt:ny])
    if st == STATUS_OK:
        plant_terms_on(S, W, xd)
        r = Wk.ref
        trajectory_eval_into(ref.breaks, ref.coeffs, t, r[0], r[1], r[2])
        st = control_law_on(P, Lw, Wk.extra, W, x, xd, r[0], r[1], r[2], y[ny:])
        arm = -1
    if st == STATUS_OK:
        st, arm = dynamics_on(S, W, xd, Lw.tau)
    _rhs_output(S, W, Lw, y, ny, st, ydot)
    return st, arm


@kernel
def _pymax(a, b):  # Python's max(a, b): b only if b > a (a NaN b gives a)
    return b if b > a else a


@kernel
def _pymin(a, b):
    return b if b < a else a


@kernel
def first_step(d0, d1):
    """scipy's ``select_initial_step``, its first guess ``h0`` from the scaled norms of
    the state ``d0`` and of its rate ``d1`` (before it is clipped to the interval)."""
    return 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1


@kernel
def second_step(h0, d1, d2, order):
    """scipy's ``select_initial_step``, its second guess ``h1`` from ``d1`` and the
    scaled rate change ``d2`` over the first guess ``h0``, for a method whose error
    estimator has order ``order`` (DOP853: `ERROR_ORDER`)."""
    if d1 <= 1e-15 and d2 <= 1e-15:
        return _pymax(1e-6, h0 * 1e-3)
    return (0.01 / _pymax(d1, d2)) ** (1.0 / (order + 1))


@kernel
def step_error(n5, n3, h, n):
    """scipy's ``DOP853._estimate_error_norm``: the step's error norm from the squared
    scaled norms ``n5`` and ``n3`` of its 5th- and 3rd-order estimates, the step ``h``
    and the state size ``n``. A NaN stage gives NaN (the step is rejected)."""
    if n5 == 0 and n3 == 0:
        return 0.0
    return abs(h) * n5 / np.sqrt((n5 + 0.01 * n3) * n)


@kernel
def grown_step(h_abs, err, rejected, exponent):
    """The next step after an accepted one of error ``err < 1`` (scipy's
    ``RungeKutta._step_impl``): grown by at most `MAX_FACTOR`, and not grown after a
    rejection in the same step; ``exponent`` -1 / (error estimator order + 1)
    (DOP853: `ERROR_EXPONENT`)."""
    if err == 0:
        factor = MAX_FACTOR
    else:
        factor = _pymin(MAX_FACTOR, SAFETY * err ** exponent)
    if rejected:
        factor = _pymin(1.0, factor)
    return h_abs * factor


@kernel
def shrunk_step(h_abs, err, exponent):
    """The retried step after a rejected one (``err >= 1`` or NaN: scipy's
    ``RungeKutta._step_impl``), shrunk by at most `MIN_FACTOR`; ``exponent`` as in
    `grown_step`."""
    return h_abs * _pymax(MIN_FACTOR, SAFETY * err ** exponent)


@inline_kernel
def budget_reason(nfev, opt):
    """Whether a run may go on after its ``nfev``-th right-hand-side evaluation, under
    the limits of ``opt`` (`DOP853Settings`): `BUDGET` at ``opt.max_evaluations``;
    every `integrate.CHECK_EVERY` evaluations `STOPPED` when ``opt.stop`` is set and
    `CLOCK` past ``opt.deadline``; else `DONE` (go on)."""
    if nfev >= opt.max_evaluations:
        return BUDGET
    if nfev % CHECK_EVERY == 0:
        # the flag is read after an external call, so it is read afresh each time
        now = monotonic()
        if opt.stop[0] != 0:
            return STOPPED
        if now > opt.deadline:
            return CLOCK
    return DONE


@inline_kernel
def start_norms_into(y, f, atol, rtol, scale):
    """scipy's ``select_initial_step``, its start: the scale ``atol + |y| rtol`` into
    ``scale`` (n,) and the scaled RMS norms ``(d0, d1)`` of the state ``y`` and of
    its rate ``f``."""
    n = y.size
    for i in range(n):
        scale[i] = atol + abs(y[i]) * rtol
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        d0 += (y[i] / scale[i]) ** 2
        d1 += (f[i] / scale[i]) ** 2
    return np.sqrt(d0) / np.sqrt(n), np.sqrt(d1) / np.sqrt(n)


@inline_kernel
def probe_norm(f1, f0, scale, h0):
    """scipy's ``select_initial_step``, its ``d2``: the scaled RMS norm of the rate's
    change ``f1 - f0`` over the probe step ``h0``."""
    n = f0.size
    d2 = 0.0
    for i in range(n):
        d2 += ((f1[i] - f0[i]) / scale[i]) ** 2
    return np.sqrt(d2) / np.sqrt(n) / h0


@inline_kernel
def step_to(t, b, h_abs, max_step, new):
    """scipy's ``RungeKutta._step_impl``, the size of the step from ``t`` toward ``b``
    (about ``h_abs``; a ``new`` step, not a retry, first clamped into [10 ulp of
    ``t``, ``max_step``]). Returns ``(ok, t_new, h, h_abs)``, not ok when the step is
    below 10 ulp of ``t`` or NaN (scipy would loop forever on a NaN)."""
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    if new:
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
    if not h_abs >= min_step:
        return False, t, 0.0, h_abs
    t_new = t + h_abs
    if t_new - b > 0:
        t_new = b
    h = t_new - t
    return True, t_new, h, abs(h)


@inline_kernel
def stage_into(K, A, row, s, y, h, ytmp):
    """A Runge-Kutta stage's argument ``ytmp = y + (sum_{j < s} A[row, j] K[j]) h``
    (scipy's ``rk_step``, element by element)."""
    for i in range(y.size):
        acc = 0.0
        for j in range(s):
            acc += K[j, i] * A[row, j]
        ytmp[i] = y[i] + acc * h


@inline_kernel
def solution_into(K, B, y, h, y_new, ytmp):
    """A Runge-Kutta step's solution ``y_new = y + h sum_j B[j] K[j]`` (scipy's
    ``rk_step``), also into ``ytmp`` (where the right-hand side evaluates it)."""
    for i in range(y.size):
        acc = 0.0
        for j in range(B.size):
            acc += K[j, i] * B[j]
        y_new[i] = y[i] + h * acc
        ytmp[i] = y_new[i]


@hot_kernel
def margin(S, W, y, ny, elbows, lo):
    """The elbow guard's event value (`SingularityGuard.event`): the smallest
    ``|sin q_elbow| - lo`` over the arms of the plant state ``y[:ny]``; -1 where the
    state is invalid. ``W``: a `model.chain.PlantWork` to work in."""
    nzt = (ny - 6) // 2
    st, _ = joint_state_on(S, W, y[0:3], y[3:3 + nzt], y[3 + nzt:6 + nzt], y[6 + nzt:ny])
    if st != STATUS_OK:
        return -1.0
    q = W.q
    for v in q:
        if not np.isfinite(v):
            return -1.0
    m = np.inf
    for k in elbows:
        v = abs(np.sin(q[k])) - lo
        if v < m:
            m = v
    return m


@kernel
def elbow_margin(S, y, ny, elbows, lo):
    """`margin` on a fresh workspace (for Python callers: cheaper than passing one in)."""
    return margin(S, plant_work(S), y, ny, elbows, lo)


@hot_kernel
def _dense_into(F, y_old, t_old, h, t, y):
    """scipy's Dop853DenseOutput at t, into ``y`` (scipy's array operations, element by
    element, in the same order)."""
    x = (t - t_old) / h
    n = y_old.size
    for j in range(n):
        y[j] = 0.0
    for i in range(F.shape[0]):
        r = F.shape[0] - 1 - i
        w = x if i % 2 == 0 else 1.0 - x
        for j in range(n):
            y[j] = (y[j] + F[r, j]) * w
    for j in range(n):
        y[j] = y[j] + y_old[j]


@kernel
def dop853_closed_loop(S, P, ref, y0, edges, t_out, opt):
    """Integrate plant ``S`` (`SystemArrays`) + compiled law ``P`` (`LawRecord`)
    tracking ``ref`` (`RefTables`) from ``edges[0]`` to ``edges[-1]``, with the
    `DOP853Settings` ``opt``; ``y0 = [plant minimal state, controller state]``.

    Segments end at the breakpoints ``edges[1:-1]``; within a segment that
    ends at b the right-hand side sees times clamped below b. Samples at
    ``t_out`` come from the dense output; the run stops where the elbow
    margin (`margin`) falls through zero.

    Returns ``(ts, ys, t_end, y_end, reason, nfev, last_good)``: the samples
    reached, where the run ended, `DONE` / `GUARD` / `FAILED` (a step below
    the spacing of floats) / `BUDGET` / `CLOCK` / `STOPPED`, the number of
    right-hand-side evaluations and the last time the plant state was valid.
    (Scalar loops rather than array expressions: the same arithmetic, in the same
    order, compiles faster.)
    """
    ny = y0.size - P.n_state
    n = y0.size
    Wk = loop_work(S, P)
    ts = np.empty(t_out.size)
    ys = np.empty((t_out.size, n))
    m = 0
    nfev_a = np.zeros(1, dtype=np.int64)  # evaluations so far
    last_a = np.full(1, edges[0])  # the last time the plant state was valid
    y = y0.copy()
    y_new, y_old, f, ytmp, scale, K, F, ks, ybuf = segment_work(n)
    n_seg = edges.size - 1
    for iseg in range(n_seg):
        a = edges[iseg]
        b = edges[iseg + 1]
        last = iseg == n_seg - 1
        b_left = np.inf if last else np.nextafter(b, -np.inf)
        # this segment's output times; b itself is always evaluated
        j0 = m
        j1 = j0
        while j1 < t_out.size and (t_out[j1] <= b if last else t_out[j1] < b):
            j1 += 1
        n_te = j1 - j0
        append_b = n_te == 0 or t_out[j1 - 1] < b
        n_eval = n_te + (1 if append_b else 0)
        t_eval = np.empty(n_eval)
        for i in range(n_te):
            t_eval[i] = t_out[j0 + i]
        if append_b:
            t_eval[n_eval - 1] = b
        y_eval = np.empty((n_eval, n))
        y_start = y.copy()
        reason, t_end, i_eval = _segment(S, P, ref, Wk, opt, ny, a, b, b_left, t_eval, y_eval,
                                         y, y_new, y_old, f, ytmp, scale, K, F, ks, ybuf,
                                         nfev_a, last_a)
        if reason != DONE and reason != GUARD:
            # solve_ivp keeps the samples reached; the last is the latest state
            if i_eval > 0:
                t_end = t_eval[i_eval - 1]
                y = y_eval[i_eval - 1].copy()
            else:
                t_end = a
                y = y_start
        # keep the segment's own output times (not an appended b)
        for i in range(min(i_eval, n_te)):
            ts[m] = t_eval[i]
            ys[m] = y_eval[i]
            m += 1
        if reason != DONE:
            return ts[:m], ys[:m], t_end, y, reason, nfev_a[0], last_a[0]
        y = y_eval[n_eval - 1].copy()
    return ts[:m], ys[:m], edges[-1], y, DONE, nfev_a[0], last_a[0]


@kernel
def segment_work(n):
    """The scratch arrays `_segment` steps in, for a state of size ``n``: ``(y_new,
    y_old, f, ytmp, scale (n,), K (16, n), F (7, n), ks, ybuf (n,))``."""
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
            np.empty((16, n)), np.empty((7, n)), np.empty(n), np.empty(n))


@hot_kernel
def _segment(S, P, ref, Wk, opt, ny, a, b, b_left, t_eval, y_eval, y, y_new, y_old, f, ytmp,
             scale, K, F, ks, ybuf, nfev_a, last_a):
    """One segment ``[a, b]`` of `dop853_closed_loop`: the steps, the guard's event and
    the samples at ``t_eval`` (into ``y_eval``), on preallocated arrays and without
    numba's runtime, so that the right-hand side (`closed_loop_rhs_into`) is inlined
    here. Advances ``y`` in place and the counters ``nfev_a``, ``last_a``; returns
    ``(reason, t_end, i_eval)``: why the segment ended, where, and how many samples
    it wrote."""
    rtol = opt.rtol
    atol = opt.atol
    max_step = opt.max_step
    elbows = opt.elbows
    lo = opt.min_sin_elbow
    n = y.size
    n_eval = t_eval.size
    Wm = Wk.plant  # the guard's workspace between steps
    nfev = nfev_a[0]
    last_good = last_a[0]
    reason = DONE
    t_end = b
    i_eval = 0
    t = a
    t_old = a
    hd = 0.0
    # one right-hand-side evaluation per pass: init f(t0), the initial-step
    # probe, the 12 stages of a step, the 3 dense-output stages
    for i in range(n):
        ytmp[i] = y[i]
    tq = a
    phase = 0  # 0: f(t0), 1: probe, 2: step stages, 3: dense stages
    s = 0
    h = 0.0
    h0 = 0.0
    h_abs = 0.0
    d1 = 0.0
    g = 0.0
    t_new = a
    rejected = False
    while True:
        tc = tq if tq < b_left else b_left
        st, _ = closed_loop_rhs_into(S, P, ref, Wk, ytmp, tc, ks)
        nfev += 1
        why = budget_reason(nfev, opt)
        if why != DONE:  # (reason may hold GUARD here, through the dense stages)
            reason = why
            break
        if st == STATUS_OK and tc > last_good:
            last_good = tc
        if phase == 0:  # RungeKutta.__init__ then select_initial_step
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
            h_abs = _pymin(_pymin(_pymin(100.0 * h0, h1), abs(b - a)), max_step)
            g = margin(S, Wm, y, ny, elbows, lo)
            phase = 2
            s = -1  # start a step
        elif phase == 2:
            for i in range(n):
                K[s, i] = ks[i]
            if s == N_STAGES:  # the step is complete: error control
                for i in range(n):
                    ya = abs(y[i])
                    yb = abs(y_new[i])
                    # np.maximum: a NaN stage value propagates (the step is rejected)
                    scale[i] = atol + (yb if (yb > ya or yb != yb) else ya) * rtol
                n5 = 0.0
                n3 = 0.0
                for i in range(n):
                    e5 = 0.0
                    e3 = 0.0
                    for j in range(N_STAGES + 1):
                        e5 += K[j, i] * _E5[j]
                        e3 += K[j, i] * _E3[j]
                    n5 += (e5 / scale[i]) ** 2
                    n3 += (e3 / scale[i]) ** 2
                n5 = np.sqrt(n5) ** 2
                n3 = np.sqrt(n3) ** 2
                err = step_error(n5, n3, h, n)
                if err < 1:
                    h_abs = grown_step(h_abs, err, rejected, ERROR_EXPONENT)
                    # accepted: advance, then events and samples (solve_ivp)
                    t_old = t
                    for i in range(n):
                        y_old[i] = y[i]
                        y[i] = y_new[i]
                        f[i] = K[N_STAGES, i]
                    t = t_new
                    g_new = margin(S, Wm, y, ny, elbows, lo)
                    stop = g >= 0 and g_new <= 0
                    g = g_new
                    if stop or (i_eval < n_eval and t_eval[i_eval] <= t):
                        phase = 3
                        s = N_STAGES
                        reason = GUARD if stop else DONE
                    else:
                        if t - b >= 0:
                            break
                        s = -1
                else:  # includes a NaN error: a stage left the workspace
                    h_abs = shrunk_step(h_abs, err, ERROR_EXPONENT)
                    rejected = True
                    s = -2  # retry the step, smaller
        else:  # phase 3: dense output stages
            for i in range(n):
                K[s, i] = ks[i]
            if s == 15:
                for i in range(n):
                    delta = y[i] - y_old[i]
                    F[0, i] = delta
                    F[1, i] = h * K[0, i] - delta
                    F[2, i] = 2 * delta - h * (f[i] + K[0, i])
                    for r in range(4):
                        acc = 0.0
                        for j in range(16):
                            acc += K[j, i] * _D[r, j]
                        F[3 + r, i] = h * acc
                hd = t - t_old
                t_stop = t
                if reason == GUARD:
                    t_stop = _brent_margin(S, Wm, ny, elbows, lo, F, y_old, t_old, hd, t_old, t,
                                        ybuf)
                while i_eval < n_eval and t_eval[i_eval] <= t_stop:
                    _dense_into(F, y_old, t_old, hd, t_eval[i_eval], y_eval[i_eval])
                    i_eval += 1
                if reason == GUARD:
                    t_end = t_stop
                    _dense_into(F, y_old, t_old, hd, t_stop, ybuf)
                    for i in range(n):
                        y[i] = ybuf[i]
                    break
                if t - b >= 0:
                    break
                phase = 2
                s = -1
        # the next evaluation
        if phase == 2:
            if s < 0:  # a new step (s = -1) or a retry (s = -2): RungeKutta._step_impl
                if s == -1:
                    rejected = False
                ok, t_new, h, h_abs = step_to(t, b, h_abs, max_step, s == -1)
                if not ok:
                    reason = FAILED
                    break
                for i in range(n):
                    K[0, i] = f[i]
                s = 0
            s += 1
            if s < N_STAGES:
                stage_into(K, _A, s, s, y, h, ytmp)
                tq = t + _C[s] * h
            else:  # s == N_STAGES: the solution and f at t + h
                solution_into(K, _B, y, h, y_new, ytmp)
                tq = t + h
        else:  # phase 3
            s += 1
            row = s - N_STAGES - 1
            stage_into(K, _A_EXTRA, row, s, y_old, h, ytmp)
            tq = t_old + _C_EXTRA[row] * h
    nfev_a[0] = nfev
    last_a[0] = last_good
    return reason, t_end, i_eval


@hot_kernel
def _brent_margin(S, W, ny, elbows, lo, F, y_old, t_old, h, xa, xb, ybuf):
    """scipy's brentq (xtol = rtol = 4 eps, 100 iterations) on the margin along the
    dense output (evaluated into the scratch ``ybuf``)."""
    xtol = 4 * EPS
    rtol = 4 * EPS
    xpre = xa
    xcur = xb
    xblk = 0.0
    fblk = 0.0
    spre = 0.0
    scur = 0.0
    _dense_into(F, y_old, t_old, h, xpre, ybuf)
    fpre = margin(S, W, ybuf, ny, elbows, lo)
    _dense_into(F, y_old, t_old, h, xcur, ybuf)
    fcur = margin(S, W, ybuf, ny, elbows, lo)
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    for _ in range(100):
        if fpre != 0 and fcur != 0 and ((fpre < 0) != (fcur < 0)):
            xblk = xpre
            fblk = fpre
            spre = xcur - xpre
            scur = spre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre = scur
                scur = stry
            else:
                spre = sbis
                scur = sbis
        else:
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        _dense_into(F, y_old, t_old, h, xcur, ybuf)
        fcur = margin(S, W, ybuf, ny, elbows, lo)
    return xcur
