"""The spatial closed loop integrated in compiled code (docs/conventions.md, "Spatial
simulation").

`simulate_spatial` integrates scipy's DOP853 piece by piece between the reference's
breakpoints. When the whole right-hand side is one compiled call
(`dualarm.sim.spatial_loop.segments_dy`: a `SpatialLoop` whose reference is a move
or waypoints), `dop853_piece` runs the same algorithm around it in compiled code,
so that no evaluation returns to Python: ``scipy.integrate.DOP853`` as scipy
implements it (its coefficients, `dualarm.sim.dop853_tableau`; its initial step
selection, error norm and step-size control; its 7th-order dense output for the
output times; a step whose stages give NaN rejected), with ``solve_ivp``'s output
at ``t_eval`` (every output time in ``(t_old, t]`` from the step that reaches it;
the first, at the piece's start, from the first step). As `dualarm.sim.dop853`
does for the planar loop. The results equal scipy's to rounding (sums in another
order), with the same steps; a test checks this.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from ..model.jit import kernel
from .dop853 import (
    _A,
    _A_EXTRA,
    _B,
    _C,
    _C_EXTRA,
    _D,
    _E3,
    _E5,
    EPS,
    ERROR_EXPONENT,
    ERROR_ORDER,
    N_STAGES,
    _dense_into,
    _pymin,
    first_step,
    grown_step,
    second_step,
    shrunk_step,
    step_error,
)
from .spatial_loop import SpatialLoop, made_up_args, segments_dy

__all__ = ["dop853_piece", "integrate_piece", "Piece", "TOO_SMALL_STEP", "warm_up"]

#: scipy's message when the step falls below 10 ulp of the time (``solve_ivp``'s).
TOO_SMALL_STEP = "Required step size is less than spacing between numbers."


@kernel
def _norm(x):
    """scipy's ``norm``: ``np.linalg.norm(x) / x.size ** 0.5`` (BLAS's dot, as numpy's)."""
    return np.sqrt(np.dot(x, x)) / x.size ** 0.5


@kernel
def dop853_piece(y0, a, b, t_eval, rtol, atol, args):
    """``solve_ivp(segments_dy, (a, b), y0, method="DOP853", t_eval=t_eval, rtol=rtol,
    atol=atol)`` over `segments_dy`'s arguments ``args`` (`SpatialLoop`'s), in one
    compiled call (module docstring): scipy's array operations in the same order
    (its products through BLAS, as numpy's). Returns ``(ys (t_eval.size, n), done,
    t, ok, nfev)``: the samples at the first ``done`` output times, the time
    reached, False when the step became too small (`TOO_SMALL_STEP`), and the
    evaluations.

    One evaluation per pass of the loop, from one call site: `segments_dy` is
    compiled into this function once (each call site would be a copy, and its
    compilation a minute more). ``phase``: 0 ``f(t0)``, 1 the initial step's probe,
    2 a step's stages (``s`` = 1..12, 12 the solution's rate), 3 the dense output's
    (``s`` = 13..15)."""
    n = y0.size
    n_eval = t_eval.size
    ys = np.empty((n_eval, n))
    y = y0.copy()
    K = np.empty((16, n))  # scipy's K_extended; K[:13] its K
    f = y.copy()
    y_new = y.copy()
    scale = np.empty(n)
    interval = abs(b - a)
    nfev = 0
    done = 0
    t = a
    t_new = a
    t_old = a
    y_old = y
    h = 0.0
    h0 = 0.0
    d1 = 0.0
    h_abs = 0.0
    min_step = 0.0
    rejected = False
    phase = 0
    s = 0
    tq = a
    yq = y
    while True:
        ks = segments_dy(tq, yq, *args)
        nfev += 1
        begin = 0  # 1: a new step; 2: the same step again, smaller
        if phase == 0:  # select_initial_step
            f = ks
            scale = atol + np.abs(y) * rtol
            d0 = _norm(y / scale)
            d1 = _norm(f / scale)
            h0 = _pymin(first_step(d0, d1), interval)
            yq = y + h0 * f
            tq = a + h0
            phase = 1
            continue
        if phase == 1:
            d2 = _norm((ks - f) / scale) / h0
            h_abs = _pymin(_pymin(100.0 * h0, second_step(h0, d1, d2, ERROR_ORDER)), interval)
            begin = 1
        elif phase == 2:  # rk_step
            K[s] = ks
            if s < N_STAGES - 1:
                s += 1
                yq = y + np.dot(K[:s].T, _A[s, :s]) * h
                tq = t + _C[s] * h
                continue
            if s == N_STAGES - 1:
                s = N_STAGES
                y_new = y + h * np.dot(K[:N_STAGES].T, _B)
                yq = y_new
                tq = t + h
                continue
            # s == N_STAGES: K[12] = f_new; the error and the step size
            # (np.maximum: a NaN stage value propagates, and the step is rejected)
            scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
            err5 = np.dot(K[:N_STAGES + 1].T, _E5) / scale
            err3 = np.dot(K[:N_STAGES + 1].T, _E3) / scale
            n5 = np.sqrt(np.dot(err5, err5)) ** 2
            n3 = np.sqrt(np.dot(err3, err3)) ** 2
            err = step_error(n5, n3, h, n)
            if err < 1:
                h_abs = grown_step(h_abs, err, rejected, ERROR_EXPONENT)
                t_old = t
                y_old = y
                t = t_new
                y = y_new
                f = ks
                last = done  # solve_ivp: the output times in (t_old, t] from this step
                while last < n_eval and t_eval[last] <= t:
                    last += 1
                if last > done:  # Dop853's dense output: three more stages
                    phase = 3
                    s = N_STAGES + 1
                    yq = y_old + np.dot(K[:s].T, _A_EXTRA[0, :s]) * h
                    tq = t_old + _C_EXTRA[0] * h
                    continue
                if t - b >= 0:
                    return ys, done, t, True, nfev
                begin = 1
            else:
                h_abs = shrunk_step(h_abs, err, ERROR_EXPONENT)
                rejected = True
                begin = 2
        else:  # phase 3
            K[s] = ks
            if s < 15:
                s += 1
                r = s - N_STAGES - 1
                yq = y_old + np.dot(K[:s].T, _A_EXTRA[r, :s]) * h
                tq = t_old + _C_EXTRA[r] * h
                continue
            F = np.empty((7, n))
            delta = y - y_old
            F[0] = delta
            F[1] = h * K[0] - delta
            F[2] = 2 * delta - h * (f + K[0])
            F[3:] = h * np.dot(_D, K)
            while done < n_eval and t_eval[done] <= t:
                _dense_into(F, y_old, t_old, t - t_old, t_eval[done], ys[done])
                done += 1
            if t - b >= 0:
                return ys, done, t, True, nfev
            begin = 1
        if begin == 1:  # RungeKutta._step_impl (no largest step)
            min_step = 10 * abs(np.nextafter(t, np.inf) - t)
            if h_abs < min_step:
                h_abs = min_step
            rejected = False
        if not h_abs >= min_step:  # (a NaN step too: scipy would loop forever)
            return ys, done, t, False, nfev
        t_new = t + h_abs
        if t_new - b > 0:
            t_new = b
        h = t_new - t
        h_abs = abs(h)
        K[0] = f
        phase = 2
        s = 1
        yq = y + np.dot(K[:1].T, _A[1, :1]) * h
        tq = t + _C[1] * h


class Piece(NamedTuple):
    """What `integrate_piece` returns, as ``solve_ivp``'s result: ``t`` (m,) the output
    times reached, ``y`` (n, m), ``success``, ``message``, ``t_end`` the time reached
    and ``nfev``."""

    t: np.ndarray
    y: np.ndarray
    success: bool
    message: str
    t_end: float
    nfev: int


def integrate_piece(loop: SpatialLoop, a: float, b: float, y0, t_eval, rtol: float,
                    atol: float) -> Piece:
    """`dop853_piece` over ``loop``'s right-hand side from ``a`` to ``b`` (the loop's
    reference a move or waypoints, its arm terms compiled: `SpatialLoop.compiled_rhs`)."""
    if not atol >= 0:
        raise ValueError(f"atol must be >= 0, got {atol!r}")
    if rtol < 100 * EPS:  # as solve_ivp
        warnings.warn(f"rtol {rtol!r} is too small: using {100 * EPS!r}", stacklevel=2)
        rtol = 100 * EPS
    t_eval = np.ascontiguousarray(t_eval, dtype=float)
    ys, done, t_end, ok, nfev = dop853_piece(np.ascontiguousarray(y0, dtype=float), float(a),
                                             float(b), t_eval, float(rtol), float(atol),
                                             loop.rhs_args())
    return Piece(t_eval[:done], ys[:done].T, bool(ok), "" if ok else TOO_SMALL_STEP,
                 float(t_end), int(nfev))


def warm_up() -> None:
    """Compile (or load) `dop853_piece` over made-up arms (`made_up_args`)."""
    K, n = 2, 7
    y = np.zeros(4 * n + 18 + 10)
    y[2 * K * n + 3:2 * K * n + 12] = np.eye(3).ravel()
    y[2 * K * n + 18] = 1.0
    dop853_piece(y, 0.0, 1e-3, np.array([0.0, 1e-3]), 1e-7, 1e-9, made_up_args(K, n))
