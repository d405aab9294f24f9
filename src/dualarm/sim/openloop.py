"""Open-loop simulation of the closed chain under a joint-torque input.

The state is integrated in minimal (payload) coordinates
``y = [x, z, xd, zd]`` (see `dualarm.system`), so the loop closes exactly at
every instant. A run that must stop (an arm approaching a singular
configuration, or the integrator unable to continue) keeps every output
sample computed so far and says why in `SimulationResult.status`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..model import chain
from ..model import kernels as kern
from ..model.system import CooperativeSystem, CoopState, split_by_arm
from .guard import DEFAULT_GUARD, SingularityGuard, Status, run_status
from .integrate import Adaptive, FixedStep, integrate, sample_times
from .result import Execution, SimulationResult, applied_torques

__all__ = ["SimulationResult", "simulate", "DEFAULT_INTEGRATOR", "geometry"]

DEFAULT_INTEGRATOR = Adaptive()

TorqueInput = Callable[[float, CoopState], "np.ndarray | Sequence[np.ndarray]"]


def _tau_fn(system: CooperativeSystem, tau: TorqueInput | None):
    N = sum(system.n_joints)
    if tau is None:
        zero = np.zeros(N)
        return lambda t, state: zero
    if not callable(tau):
        raise TypeError("tau must be a callable tau(t, state) -> joint torques, or None")
    return lambda t, state: system.tau_vector(tau(t, state))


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
    Si, Sf = system.packed
    last_good = [t0]

    def fun(t, y):
        q, qd, st, _, _ = chain.joint_state(Si, Sf, y[0:3], y[3:3 + nzt], y[3 + nzt:6 + nzt],
                                           y[6 + nzt:])
        if st != kern.STATUS_OK:
            return np.full(y.size, np.nan)
        state = CoopState(y[0:3], y[3 + nzt:6 + nzt], split_by_arm(q, sizes),
                          split_by_arm(qd, sizes))
        ydot, st, _ = chain.minimal_derivative_q(Si, Sf, y, q, qd, torque(t, state))
        if st == kern.STATUS_OK and t > last_good[0]:
            last_good[0] = t
        return ydot

    t_out = sample_times(t0, t_final, output_rate)
    out = integrate(fun, y0, t0, t_final, t_out, integrator=integrator,
                    breakpoints=breakpoints, guard=guard.event(system, y0.size))
    status = run_status(system, guard, out, last_good[0])
    return _assemble(system, torque, out, status)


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
    sat = applied_torques(system.arrays.tau_max, tau)
    return SimulationResult(
        t=out.t.copy(), x=x, xd=xd, xdd=xdd, q=q, qd=qd, qdd=qdd, wrenches=wr,
        **{"tau": tau, **sat}, status=status, t_end=out.t_end, y_end=out.y_end,
        arm_names=system.arm_names, n_joints=system.n_joints, nfev=out.nfev,
        geometry=geometry(system),
        execution=Execution("python", "the open loop calls its torque function from Python"))


def geometry(system: CooperativeSystem) -> dict:
    """Arm bases, link lengths and grasp frames of a system (for drawing)."""
    return {
        "arms": [{"name": a.name, "base": list(a.base), "lengths": a.lengths.tolist()}
                 for a in system.arms],
        "grasps": [g.as_array().tolist() for g in system.payload.grasps],
    }
