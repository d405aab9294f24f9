"""Open-loop simulation of the closed chain under a joint-torque input.

The state is integrated in minimal (payload) coordinates
``y = [x, z, xd, zd]`` (see `dualarm.system`), so the loop closes exactly at
every instant. A run that must stop (an arm approaching a singular
configuration, or the integrator unable to continue) keeps every output
sample computed so far and says why in `SimulationResult.status`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import SingularityError
from ..model import kernels as kern
from ..model.system import CooperativeSystem, CoopState, _split
from . import dop853 as ode
from .integrate import Adaptive, FixedStep, integrate, sample_times

__all__ = ["SingularityGuard", "Status", "SimulationResult", "simulate"]

TorqueInput = Callable[[float, CoopState], "np.ndarray | Sequence[np.ndarray]"]


@dataclass(frozen=True)
class SingularityGuard:
    """When a run stops because an arm is too close to a singularity.

    Parameters
    ----------
    min_sin_elbow : float
        Stop when ``|sin|`` of any arm's elbow angle (the second-to-last joint,
        q2 for a 3-link arm) falls to this value: the elbow straightening
        (or folding) is where a 3-link arm's Jacobian, and the minimal
        coordinates of a redundant arm, become singular. 0.05 is about 2.9
        degrees from straight. Must be in [0, 1).
    max_condition : float or None
        Also stop when the condition number of any arm's tip Jacobian, with
        its orientation row scaled by the arm's reach to make the rows
        commensurate, exceeds this value. ``None`` disables the test.
    """

    min_sin_elbow: float = 0.05
    max_condition: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_sin_elbow < 1.0:
            raise ValueError(
                f"SingularityGuard.min_sin_elbow must be in [0, 1), got {self.min_sin_elbow}"
            )
        if self.max_condition is not None and not self.max_condition > 1.0:
            raise ValueError(
                f"SingularityGuard.max_condition must be > 1 or None, got {self.max_condition}"
            )

    def margins(self, system: CooperativeSystem, state: CoopState) -> np.ndarray:
        """Per-arm margin, (K,): positive while the arm may go on moving."""
        out = system.elbow_margins(state) - self.min_sin_elbow
        if self.max_condition is not None:
            for k, arm in enumerate(system.arms):
                J = arm.jacobian(state.q[k]).copy()
                J[2] *= arm.reach
                cond = np.linalg.cond(J)
                out[k] = min(out[k], (self.max_condition - cond) / self.max_condition)
        return out

    def check_start(self, system: CooperativeSystem, state: CoopState) -> None:
        """Raise SingularityError if ``state`` already violates the guard."""
        margins = self.margins(system, state)
        if np.any(margins <= 0):
            k = int(np.argmin(margins))
            raise SingularityError(
                "initial state: " + self.describe(system, state, k)
                + "; start from a pose where the elbow is bent", arm=system.arms[k].name)

    def event(self, system: CooperativeSystem, ny: int) -> Callable[[float, np.ndarray], float]:
        """``g(t, y)``: the smallest margin of the plant state ``y[:ny]`` (an
        integration event; -1 outside the workspace)."""
        if self.max_condition is None:  # the elbow test alone: the compiled integrator's
            S, elbows, lo = system._S, elbow_joints(system), self.min_sin_elbow

            def g_elbow(t, y):
                return float(ode.margin(S, y, ny, elbows, lo))

            return g_elbow

        def g(t, y):
            try:
                state = system.from_minimal(y[:ny])
            except ValueError:
                return -1.0
            return float(np.min(self.margins(system, state)))

        return g

    def describe(self, system: CooperativeSystem, state: CoopState, k: int) -> str:
        """Why arm k tripped the guard, in words."""
        arm = system.arms[k]
        s = abs(math.sin(state.q[k][-2]))
        text = (f"arm '{arm.name}' is near a singular configuration: |sin q{arm.n - 1}| = "
                f"{s:.4g} (elbow angle {state.q[k][-2]:.4g} rad), guard min_sin_elbow = "
                f"{self.min_sin_elbow:g}")
        if self.max_condition is not None:
            J = arm.jacobian(state.q[k]).copy()
            J[2] *= arm.reach
            text += (f"; Jacobian condition number {np.linalg.cond(J):.4g} "
                     f"(max {self.max_condition:g})")
        return text


def elbow_joints(system: CooperativeSystem) -> np.ndarray:
    """Index of each arm's elbow (its second-to-last joint) in the joint vector, (K,)."""
    starts = np.cumsum((0, *system.n_joints[:-1]))
    return np.array([s + n - 2 for s, n in zip(starts, system.n_joints, strict=True)])


DEFAULT_GUARD = SingularityGuard()
DEFAULT_INTEGRATOR = Adaptive()


@dataclass(frozen=True)
class Status:
    """How a run ended.

    Attributes
    ----------
    code : str
        ``"completed"``; ``"singular"`` (an arm reached the singularity
        guard); ``"workspace"`` (the payload left an arm's reach);
        ``"failed"`` (the integrator could not continue).
    message : str
        One sentence: what happened, where, and when.
    time : float
        Time the run ended (s).
    arm : str or None
        The arm concerned, if any.
    """

    code: str
    message: str
    time: float
    arm: str | None = None

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self.code == "completed"


@dataclass(frozen=True)
class SimulationResult:
    """Samples of an open-loop run, one row per output time.

    Attributes
    ----------
    t : ndarray, shape (S,)
        Sample times (s).
    x, xd, xdd : ndarray, shape (S, 3)
        Payload pose, velocity and acceleration.
    q, qd, qdd : ndarray, shape (S, N)
        Joint angles, rates and accelerations of all arms, concatenated arm
        by arm (use `arm_slice`). Angles are unwrapped in time.
    tau : ndarray, shape (S, N)
        Joint torques applied (N m).
    wrenches : ndarray, shape (S, K, 3)
        Wrench the payload exerts on each arm's tip (eqs. 7-8).
    status : Status
    t_end : float
        Time the run ended (s); samples cover [t0, t_end].
    y_end : ndarray
        Minimal state where the run ended.
    arm_names : tuple of str
    n_joints : tuple of int
    nfev : int
        Right-hand-side evaluations.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    wrenches: np.ndarray
    status: Status
    t_end: float
    y_end: np.ndarray
    arm_names: tuple[str, ...]
    n_joints: tuple[int, ...]
    nfev: int

    def arm_slice(self, arm: str | int) -> slice:
        """Columns of `q`, `qd`, `qdd`, `tau` that belong to one arm."""
        k = self.arm_names.index(arm) if isinstance(arm, str) else int(arm)
        s = sum(self.n_joints[:k])
        return slice(s, s + self.n_joints[k])


def _tau_fn(system: CooperativeSystem, tau: TorqueInput | None):
    N = sum(system.n_joints)
    if tau is None:
        zero = np.zeros(N)
        return lambda t, state: zero
    if not callable(tau):
        raise TypeError("tau must be a callable tau(t, state) -> joint torques, or None")
    return lambda t, state: system._tau_vector(tau(t, state))


def simulate(
    system: CooperativeSystem,
    tau: TorqueInput | None,
    state0: CoopState,
    t_final: float,
    *,
    t0: float = 0.0,
    integrator: Adaptive | FixedStep = DEFAULT_INTEGRATOR,
    output_rate: float = 100.0,
    breakpoints: Sequence[float] = (),
    guard: SingularityGuard = DEFAULT_GUARD,
) -> SimulationResult:
    """Simulate the closed chain open loop.

    Parameters
    ----------
    system : CooperativeSystem
    tau : callable or None
        ``tau(t, state) -> torques``: joint torques of every arm (flat (N,)
        array or one array per arm) from the time and the `CoopState`. It is
        called many times per step (and for rejected trial steps): it must be
        a pure function. ``None`` applies zero torque.
    state0 : CoopState
        Consistent initial state (`CooperativeSystem.state`).
    t_final : float
        End time (s).
    t0 : float
        Start time (s).
    integrator : Adaptive or FixedStep
        Integration strategy and its tolerances or step.
    output_rate : float
        Samples per second of the result (100 Hz by default).
    breakpoints : sequence of float
        Times where ``tau`` is discontinuous; no step straddles one.
    guard : SingularityGuard
        When to stop because an arm approaches a singularity.

    Returns
    -------
    SimulationResult
        ``status.code`` is ``"completed"`` or the reason the run stopped;
        every sample up to then is kept.

    Raises
    ------
    SingularityError
        If the initial state already violates the guard.
    """
    torque = _tau_fn(system, tau)
    y0 = system.minimal(state0)
    guard.check_start(system, state0)
    sizes = system.n_joints
    nzt = system.n_self_motion
    S = system._S
    last_good = [t0]

    def fun(t, y):
        q, qd, st, _, _ = kern.joint_state(S, y[0:3], y[3:3 + nzt], y[3 + nzt:6 + nzt],
                                           y[6 + nzt:])
        if st != kern.STATUS_OK:
            return np.full(y.size, np.nan)
        state = CoopState(y[0:3], y[3 + nzt:6 + nzt], _split(q, sizes), _split(qd, sizes))
        ydot, st, _ = kern.minimal_derivative_q(S, y, q, qd, torque(t, state))
        if st == kern.STATUS_OK and t > last_good[0]:
            last_good[0] = t
        return ydot

    t_out = sample_times(t0, t_final, output_rate)
    out = integrate(fun, y0, t0, t_final, t_out, integrator=integrator,
                    breakpoints=breakpoints, guard=guard.event(system, y0.size))
    status = _status(system, guard, out, last_good[0])
    return _assemble(system, torque, out, status)


def _status(system, guard, out, last_good_t) -> Status:
    if out.reason == "completed":
        return Status("completed", f"reached t = {out.t_end:.6g} s", out.t_end)
    if out.reason == "guard":
        state = system.from_minimal(out.y_end)
        k = int(np.argmin(guard.margins(system, state)))
        return Status(
            "singular",
            f"stopped at t = {out.t_end:.6g} s: " + guard.describe(system, state, k)
            + "; samples up to then are kept",
            out.t_end, system.arms[k].name)
    # the integrator gave up: find out whether the payload left the workspace
    t_fail = max(out.t_end, last_good_t)
    try:
        state = system.from_minimal(out.y_end)
        margins = system.elbow_margins(state)
        k = int(np.argmin(margins))
        where = (f"; arm '{system.arms[k].name}' |sin elbow| = {margins[k]:.3g} at the last "
                 "kept sample")
    except ValueError as exc:
        return Status("workspace", f"stopped near t = {t_fail:.6g} s: {exc}", t_fail,
                      getattr(exc, "arm", None) or None)
    return Status("failed", f"the integrator stopped near t = {t_fail:.6g} s: {out.message}"
                  + where, t_fail, None)


def _assemble(system: CooperativeSystem, torque, out, status: Status) -> SimulationResult:
    S = len(out.t)
    K = system.n_arms
    N = sum(system.n_joints)
    x = np.empty((S, 3))
    xd = np.empty((S, 3))
    xdd = np.empty((S, 3))
    q = np.empty((S, N))
    qd = np.empty((S, N))
    qdd = np.empty((S, N))
    tau = np.empty((S, N))
    wr = np.empty((S, K, 3))
    for i, (t, y) in enumerate(zip(out.t, out.y, strict=False)):
        state = system.from_minimal(y)
        tq = torque(float(t), state)
        dyn = system.forward_dynamics(state, tq)
        x[i], xd[i], xdd[i] = state.x, state.xd, dyn.xdd
        q[i], qd[i], qdd[i] = state.q_all, state.qd_all, np.concatenate(dyn.qdd)
        tau[i] = tq
        wr[i] = dyn.wrenches
    if S > 1:
        q = np.unwrap(q, axis=0)
    return SimulationResult(
        out.t.copy(), x, xd, xdd, q, qd, qdd, tau, wr, status, out.t_end, out.y_end,
        tuple(a.name for a in system.arms), system.n_joints, out.nfev,
    )
