"""Time integration shared by the open- and closed-loop simulators.

Two strategies, chosen by the object passed as ``integrator``:

* `Adaptive`: scipy's ``solve_ivp`` (DOP853 by default, or RK45) with
  relative/absolute tolerances. A trial stage that lands outside the
  workspace makes the right-hand side return NaN; the step's error estimate
  is then NaN, so ``solve_ivp`` rejects the step and retries it smaller.
* `FixedStep`: classical 4th-order Runge-Kutta with a fixed step.

Both split the integration at known input discontinuities (``breakpoints``,
e.g. the jumps of a bang-bang reference acceleration) so that no step
straddles one, and both stop cleanly when a guard function (the singularity
margin) crosses zero, keeping every output sample computed so far.

Closed-loop runs of compiled control laws with DOP853 and the elbow guard use
a compiled port of this same path (`dualarm.sim.dop853`: scipy's DOP853 step
for step, about 2.5 times faster); everything else comes here.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

__all__ = ["Adaptive", "FixedStep", "IntegrationOutcome", "RunStatus", "StopFlag", "Limits",
           "MAX_EVALUATIONS"]

#: The default budget of right-hand-side evaluations of one run (about two minutes of
#: a closed loop at 11 us an evaluation).
MAX_EVALUATIONS = 10_000_000


class RunStatus(enum.StrEnum):
    """How a run (or one case of a study or sweep) ended: the one status vocabulary."""

    #: The run reached its final time.
    COMPLETED = "completed"
    #: The singularity guard stopped it (an arm near a straight or folded elbow).
    SINGULAR = "singular"
    #: The payload left an arm's reach.
    WORKSPACE = "workspace"
    #: The integrator could not continue (a step below the spacing of floats).
    FAILED = "failed"
    #: The run used its budget of right-hand-side evaluations or its wall-clock time
    #: limit (a runaway case).
    TIMED_OUT = "timed_out"
    #: It was asked to stop (`StopFlag`: a second Ctrl-C) before its end.
    INTERRUPTED = "interrupted"
    #: A study or sweep case raised instead of running (its message says why).
    ERROR = "error"

    @property
    def measured(self) -> bool:
        """The run's samples describe the motion asked for, up to its end: it
        completed, or the guard stopped it at a singular arm. A run that failed
        (integrator, workspace, error) has no trustworthy metrics."""
        return self in (RunStatus.COMPLETED, RunStatus.SINGULAR)


@dataclass(frozen=True)
class Status:
    """How a run ended.

    Attributes
    ----------
    code : RunStatus
        ``completed``; ``singular`` (an arm reached the singularity guard);
        ``workspace`` (the payload left an arm's reach); ``failed`` (the
        integrator could not continue). A `RunStatus` is a str: it compares
        equal to, and prints as, its value.
    message : str
        One sentence: what happened, where, and when.
    time : float
        Time the run ended (s).
    arm : str or None
        The arm concerned, if any.
    """

    code: RunStatus
    message: str
    time: float
    arm: str | None = None

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self.code == RunStatus.COMPLETED

    def __post_init__(self) -> None:
        object.__setattr__(self, "code", RunStatus(self.code))


@dataclass(frozen=True)
class Adaptive:
    """Adaptive Runge-Kutta integration with scipy's ``solve_ivp``.

    Parameters
    ----------
    method : {"DOP853", "RK45"}
        Explicit Runge-Kutta pair (orders 8(5,3) or 5(4)).
    rtol, atol : float
        Relative and absolute local error tolerances.
    max_step : float
        Largest step (s); ``inf`` lets the error control decide.
    max_evaluations : int
        Stop (status ``timed_out``) after this many right-hand-side evaluations:
        the budget of a runaway case (the paper's runs need 1 000 to 5 000).
    """

    method: Literal["DOP853", "RK45"] = "DOP853"
    rtol: float = 1e-9
    atol: float = 1e-11
    max_step: float = math.inf
    max_evaluations: int = MAX_EVALUATIONS

    def __post_init__(self) -> None:
        if self.method not in ("DOP853", "RK45"):
            raise ValueError(f"Adaptive.method must be 'DOP853' or 'RK45', got {self.method!r}")
        if not (self.rtol > 0 and self.atol > 0):
            raise ValueError(
                f"Adaptive tolerances must be > 0, got rtol={self.rtol}, atol={self.atol}")
        if not self.max_step > 0:
            raise ValueError(f"Adaptive.max_step must be > 0 s, got {self.max_step}")
        _check_budget(self.max_evaluations)


@dataclass(frozen=True)
class FixedStep:
    """Classical fixed-step 4th-order Runge-Kutta.

    Parameters
    ----------
    dt : float
        Step (s). Steps are shortened where needed to land exactly on output
        samples and breakpoints.
    max_evaluations : int
        As for `Adaptive` (four per step).
    """

    dt: float = 1e-3
    max_evaluations: int = MAX_EVALUATIONS

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"FixedStep.dt must be a positive number of seconds, got {self.dt}")
        _check_budget(self.max_evaluations)


class StopFlag:
    """Asks runs in progress to stop: `set` it (from any thread, e.g. the one that
    handles Ctrl-C) and every run given this flag ends at its next check, within
    64 right-hand-side evaluations, with status ``interrupted`` and the samples it
    reached. Compiled integrations read it too (they run without the GIL).
    """

    def __init__(self) -> None:
        self.array = np.zeros(1, dtype=np.int64)  # what compiled code reads

    def set(self) -> None:
        """Ask every run given this flag to stop."""
        self.array[0] = 1

    def clear(self) -> None:
        """Let runs go on (a run started while the flag is set stops at once)."""
        self.array[0] = 0

    @property
    def is_set(self) -> bool:
        return bool(self.array[0])


#: How often (in right-hand-side evaluations) a run looks at its clock and stop flag.
CHECK_EVERY = 64


@dataclass(frozen=True)
class Limits:
    """When a run must stop short of its end, besides the integrator's evaluation
    budget: a wall-clock ``deadline`` (``time.monotonic()`` seconds; ``inf``: none),
    set from a ``time_limit`` (s) when the run starts, and a `StopFlag`."""

    time_limit: float = math.inf
    deadline: float = math.inf
    stop: StopFlag = field(default_factory=StopFlag)

    @classmethod
    def start(cls, time_limit: float | None = None, stop: StopFlag | None = None) -> Limits:
        """The limits of a run starting now."""
        limit = math.inf if time_limit is None else float(time_limit)
        if not limit > 0:
            raise ValueError(f"time_limit must be > 0 s, got {time_limit}")
        return cls(limit, time.monotonic() + limit, stop if stop is not None else StopFlag())

    def reached(self) -> str | None:
        """``"stop"`` (the flag is set) or ``"clock"`` (past the deadline) if the run
        must stop now, else None."""
        if self.stop.is_set:
            return "stop"
        return "clock" if time.monotonic() > self.deadline else None


def stopped_short(why: str, opt, limits: Limits) -> tuple[RunStatus, str]:
    """The status and message of a run that stopped short: ``why`` is ``"budget"``
    (the integrator's ``max_evaluations``), ``"clock"`` or ``"stop"`` (`Limits`)."""
    if why == "stop":
        return RunStatus.INTERRUPTED, ("interrupted: its stop flag was set (a second Ctrl-C) "
                                       "before its end")
    if why == "clock":
        return RunStatus.TIMED_OUT, (
            f"it ran past its wall-clock limit of {limits.time_limit:g} s (--case-timeout): a "
            "runaway case (tiny steps: a stiff or absurd setting)")
    return RunStatus.TIMED_OUT, budget_message(opt)


def _check_budget(n) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"max_evaluations must be a positive integer, got {n!r}")


@dataclass
class IntegrationOutcome:
    """Raw outcome of `integrate` (internal; simulators wrap it)."""

    t: np.ndarray  # (S,) output sample times reached
    y: np.ndarray  # (S, n) states at those times
    t_end: float  # where integration stopped
    y_end: np.ndarray  # (n,) state there
    reason: RunStatus  # COMPLETED, SINGULAR (the guard stopped it) or FAILED
    message: str
    nfev: int


def sample_times(t0: float, t_final: float, rate: float) -> np.ndarray:
    """Output grid ``t0, t0 + 1/rate, ...`` up to ``t_final`` (inclusive when on it)."""
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"output_rate must be a positive number of samples per second, got {rate}")
    n = int(math.floor((t_final - t0) * rate + 1e-9))
    return t0 + np.arange(n + 1) / rate


def integrate(
    fun: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    t0: float,
    t_final: float,
    t_out: np.ndarray,
    *,
    integrator: Adaptive | FixedStep,
    breakpoints=(),
    guard: Callable[[float, np.ndarray], float] | None = None,
    limits: Limits | None = None,
) -> IntegrationOutcome:
    """Integrate ``y' = fun(t, y)`` from t0 to t_final, sampling at ``t_out``.

    ``fun`` returns NaN where the state is invalid (outside the workspace).
    ``guard(t, y)`` is positive while the motion may go on; integration stops
    where it crosses zero (adaptive: located by root finding on the dense
    output; fixed step: at the first step where it is <= 0).

    Inputs are taken as right-continuous at a breakpoint b (the value for
    ``t >= b`` is the new one): within the segment that ends at b, ``fun`` is
    called with ``t`` clamped to the float just below b, so its last stages
    see the left limit.

    The run stops short (status ``timed_out`` or ``interrupted``, keeping its
    samples) at the integrator's ``max_evaluations`` or at the `Limits`.
    """
    edges = segment_edges(t0, t_final, breakpoints)
    limits = Limits() if limits is None else limits
    if isinstance(integrator, Adaptive):
        return _integrate_adaptive(fun, y0, edges, t_out, integrator, guard, limits)
    if isinstance(integrator, FixedStep):
        return _integrate_rk4(fun, y0, edges, t_out, integrator, guard, limits)
    raise TypeError(f"integrator must be Adaptive or FixedStep, got {type(integrator).__name__}")


def segment_edges(t0: float, t_final: float, breakpoints=()) -> list[float]:
    """``[t0, breakpoints strictly inside (t0, t_final) in order, t_final]``."""
    if not t_final > t0:
        raise ValueError(f"t_final must be after t0 = {t0} s, got {t_final}")
    cuts = sorted({float(b) for b in breakpoints if t0 < float(b) < t_final})
    return [t0, *cuts, t_final]


def _left_of(fun, b):
    """``fun`` with times clamped below ``b`` (the left limit at a breakpoint)."""
    b_left = float(np.nextafter(b, -np.inf))

    def f(t, y):
        return fun(t if t < b_left else b_left, y)

    return f


class _TerminalEvent:
    """A ``solve_ivp`` event: stop where ``g(t, y)`` falls through zero."""

    terminal = True
    direction = -1

    def __init__(self, g):
        self.g = g

    def __call__(self, t, y):
        return self.g(t, y)


def _segment_samples(t_out, a, b, last):
    if last:
        return t_out[(t_out >= a) & (t_out <= b)]
    return t_out[(t_out >= a) & (t_out < b)]


def _budgeted(fun, budget: int, limits: Limits):
    """``fun`` that counts its calls and returns NaN once the run must stop (its
    ``budget``-th call, or `Limits.reached`): solve_ivp then rejects its steps
    until it gives up, keeping the samples reached. ``f.why`` says why."""
    calls = [0]

    def f(t, y):
        calls[0] += 1
        if f.why is None:
            if calls[0] >= budget:
                f.why = "budget"
            elif calls[0] % CHECK_EVERY == 0:
                f.why = limits.reached()
        if f.why is not None:
            return np.full(np.shape(y), np.nan)
        return fun(t, y)

    f.calls = calls  # type: ignore[attr-defined]
    f.why = None  # type: ignore[attr-defined]
    return f


def _integrate_adaptive(fun, y0, edges, t_out, opt: Adaptive, guard, limits
                        ) -> IntegrationOutcome:
    ts, ys = [], []
    nfev = 0
    y = np.array(y0, dtype=float)
    events = None if guard is None else [_TerminalEvent(guard)]
    from scipy.integrate import solve_ivp  # only this path needs it (0.3 s to import)

    fun = _budgeted(fun, opt.max_evaluations, limits)
    for i in range(len(edges) - 1):
        a, b = edges[i], edges[i + 1]
        last = i == len(edges) - 2
        te = _segment_samples(t_out, a, b, last)
        # b is always evaluated, so the next segment starts from y(b)
        t_eval = np.append(te, b) if (te.size == 0 or te[-1] < b) else te
        sol = solve_ivp(
            fun if last else _left_of(fun, b), (a, b), y, method=opt.method, t_eval=t_eval,
            rtol=opt.rtol, atol=opt.atol, max_step=opt.max_step, events=events,
        )
        nfev += sol.nfev
        # a terminal event before the first t_eval point: solve_ivp returns t and y
        # as empty lists
        t_s = np.asarray(sol.t, dtype=float).reshape(-1)
        y_s = np.asarray(sol.y, dtype=float).reshape(y.size, t_s.size)
        keep = np.isin(t_s, te)
        ts.append(t_s[keep])
        ys.append(y_s.T[keep])
        if sol.status == 1 and sol.t_events and sol.t_events[0].size:
            t_end = float(sol.t_events[0][0])
            return _outcome(ts, ys, t_end, sol.y_events[0][0], RunStatus.SINGULAR, "", nfev, y.size)
        if sol.status != 0:
            # solve_ivp keeps only the t_eval points reached; the last of them is
            # the latest state it returns
            t_end = float(t_s[-1]) if t_s.size else a
            y_end = y_s[:, -1] if t_s.size else y
            if fun.why is not None:
                status, message = stopped_short(fun.why, opt, limits)
                return _outcome(ts, ys, t_end, y_end, status, message, nfev, y.size)
            return _outcome(ts, ys, t_end, y_end, RunStatus.FAILED, sol.message, nfev, y.size)
        y = y_s[:, -1].copy()
    return _outcome(ts, ys, edges[-1], y, RunStatus.COMPLETED, "", nfev, y.size)


def budget_message(opt) -> str:
    """Why a run stopped at its evaluation budget."""
    return (f"it used its budget of {opt.max_evaluations:,} right-hand-side evaluations "
            "(integrator.max_evaluations): a runaway case (tiny steps: a stiff or absurd "
            "setting)")



def _outcome(ts, ys, t_end, y_end, reason, message, nfev, n):
    t = np.concatenate(ts) if ts else np.zeros(0)
    y = np.concatenate(ys) if ys else np.zeros((0, n))
    return IntegrationOutcome(t, y, float(t_end), np.array(y_end, dtype=float), reason,
                              message, nfev)


def _integrate_rk4(fun, y0, edges, t_out, opt: FixedStep, guard, limits) -> IntegrationOutcome:
    stops = np.union1d(np.asarray(edges, dtype=float), t_out)
    stops = stops[(stops >= edges[0]) & (stops <= edges[-1])]
    out_set = {float(t) for t in t_out}
    ts, ys = [], []
    y = np.array(y0, dtype=float)
    t = float(stops[0])
    nfev = 0
    if t in out_set:
        ts.append(np.array([t]))
        ys.append(y[None, :].copy())
    cut_set = {float(e) for e in edges[1:-1]}
    for b in stops[1:]:
        b = float(b)
        m = max(1, int(math.ceil((b - t) / opt.dt - 1e-9)))
        h = (b - t) / m
        f = _left_of(fun, b) if b in cut_set else fun
        for j in range(m):
            k1 = f(t, y)
            k2 = f(t + 0.5 * h, y + 0.5 * h * k1)
            k3 = f(t + 0.5 * h, y + 0.5 * h * k2)
            k4 = f(t + h, y + h * k3)
            nfev += 4
            why = "budget" if nfev >= opt.max_evaluations else (
                limits.reached() if nfev % CHECK_EVERY == 0 else None)
            if why is not None:
                status, message = stopped_short(why, opt, limits)
                return _outcome(ts, ys, t, y, status, message, nfev, y.size)
            y_new = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            t_new = b if j == m - 1 else t + h
            if not np.all(np.isfinite(y_new)):
                return _outcome(ts, ys, t, y, RunStatus.FAILED,
                                f"a Runge-Kutta stage of the step from t = {t:.6g} s left the "
                                f"workspace or hit a singular state; reduce FixedStep.dt "
                                f"(now {opt.dt:g} s)", nfev, y.size)
            if guard is not None and not guard(t_new, y_new) > 0.0:
                return _outcome(ts, ys, t_new, y_new, RunStatus.SINGULAR, "", nfev, y.size)
            t, y = t_new, y_new
        if b in out_set:
            ts.append(np.array([b]))
            ys.append(y[None, :].copy())
    return _outcome(ts, ys, t, y, RunStatus.COMPLETED, "", nfev, y.size)
