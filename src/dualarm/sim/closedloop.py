"""Closed-loop simulation: plant + controller + reference trajectory.

The plant's minimal state and the controller's state are integrated together
as one ODE with the same integrators as the open-loop simulator, split at the
trajectory's breakpoints, and stopped cleanly by the singularity guard.

Which code runs is chosen from the controller and the settings, and reported
on the result (`Execution`):

* ``"compiled"``: a controller with a compiled law (`Controller.compiled_law`),
  DOP853 and the elbow guard: the whole integration runs in compiled code, a
  port of scipy's DOP853 that takes the same steps (`dualarm.sim.dop853`);
* ``"compiled-rhs"``: a compiled law with another integrator or the
  condition-number guard: the compiled right-hand side under scipy's
  ``solve_ivp`` or the Python RK4;
* ``"python"``: a controller without a compiled law: its `compute` is called
  from Python at every stage.

With ``sampling`` (`dualarm.sim.sampled.Sampling`) the controller is digital: it
runs at a fixed period on what the sensors read, and the torques are held
between samples (``"compiled"``: one compiled loop, the plant between samples by
the compiled DOP853 or, with ``integrator.method = "RK45"``, Dormand-Prince 5(4)
(`dualarm.sim.rk45`); ``"python"``: the `ControllerRuntime` from Python, the
plant between samples by ``integrate``).

The result is a `SimulationResult` (`dualarm.sim.result`), the one time-series
type of open and closed loops; it exports to a tidy CSV (the columns are listed
in ``docs/signals.md``) and reads back from it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..control.base import Controller
from ..control.distribution import internal_wrench
from ..control.kernels import Law
from ..control.runtime import ControllerRuntime
from ..control.trajectory import Trajectory
from ..errors import SingularityError
from ..model import chain
from ..model import kernels as kern
from ..model.system import CooperativeSystem, CoopState, split_by_arm
from . import dop853 as ode
from .guard import DEFAULT_GUARD, SingularityGuard, elbow_joints, run_status
from .integrate import (
    Adaptive,
    FixedStep,
    IntegrationOutcome,
    Limits,
    RunStatus,
    StopFlag,
    integrate,
    sample_times,
    segment_edges,
    stopped_short,
)
from .openloop import DEFAULT_INTEGRATOR, geometry
from .result import Execution, SimulationResult, applied_torques
from .sampled import COMPILED_SAMPLED, Sampling, SensorModel, dop853_sampled
from .signals import closed_loop_signals

__all__ = ["ClosedLoopResult", "TrackingResult", "simulate_closed_loop", "simulate_tracking"]


#: The compiled integrator's outcome codes that end a run as run statuses (the
#: codes of a run stopped short: `ode.SHORT`).
ODE_OUTCOME = {ode.DONE: RunStatus.COMPLETED, ode.GUARD: RunStatus.SINGULAR,
               ode.FAILED: RunStatus.FAILED}


#: The closed loop's result is the one time-series type of dualarm.
ClosedLoopResult = SimulationResult
#: What `simulate_tracking` returns: a `SimulationResult` with ``x``, ``x_ref``, ``error``.
TrackingResult = SimulationResult


def simulate_closed_loop(
    system: CooperativeSystem,
    controller: Controller,
    trajectory: Trajectory,
    *,
    state0: CoopState | None = None,
    t_final: float | None = None,
    integrator: Adaptive | FixedStep = DEFAULT_INTEGRATOR,
    output_rate: float = 100.0,
    guard: SingularityGuard = DEFAULT_GUARD,
    time_limit: float | None = None,
    stop: StopFlag | None = None,
    sampling: Sampling | None = None,
) -> ClosedLoopResult:
    """Simulate the plant under a controller tracking a payload trajectory.

    Parameters
    ----------
    system : CooperativeSystem
        The plant (its parameters may differ from the controller's model).
    controller : Controller
        Built-in (`ReducedOrderAdaptive`, `FullOrderAdaptive`: one compiled
        right-hand side) or any user `Controller`.
    trajectory : Trajectory
        Desired payload motion; its breakpoints split the integration.
    state0 : CoopState, optional
        Initial plant state; default: at rest at the trajectory's start pose.
    t_final : float, optional
        End time; default the trajectory's end.
    integrator, output_rate, guard
        As in `dualarm.simulate`.
    time_limit : float, optional
        Wall-clock seconds the run may take; past them it stops with status
        ``timed_out`` (checked every 64 right-hand-side evaluations, compiled
        code included). The integrator's ``max_evaluations`` bounds it too.
    stop : StopFlag, optional
        Setting it (from another thread) stops the run at its next check with
        status ``interrupted``.
    sampling : Sampling, optional
        A digital controller (`dualarm.sim.sampled`): its period, delay and
        sensors; the run then records every sample nearest the output rate
        (at most ``output_rate`` a second), with what the sensors read
        (``q_meas``, ``qd_meas``) and the commanded torques (``tau_cmd``). The
        span must be a whole number of periods.

    Returns
    -------
    ClosedLoopResult
    """
    if sampling is not None:
        return _run_sampled(system, controller, trajectory, sampling, state0, t_final,
                            integrator, output_rate, guard, Limits.start(time_limit, stop))
    out, ny, status, execution = _run(system, controller, trajectory, state0, t_final,
                                      integrator, output_rate, guard,
                                      Limits.start(time_limit, stop))
    if controller.compiled_law() is not None:
        return _assemble(system, controller, trajectory, out, ny, status, execution)
    return _assemble_python(system, controller, trajectory, out, ny, status, execution)


def simulate_tracking(
    system: CooperativeSystem,
    controller: Controller,
    trajectory: Trajectory,
    *,
    state0: CoopState | None = None,
    t_final: float | None = None,
    integrator: Adaptive | FixedStep = DEFAULT_INTEGRATOR,
    output_rate: float = 100.0,
    guard: SingularityGuard = DEFAULT_GUARD,
    time_limit: float | None = None,
    stop: StopFlag | None = None,
) -> TrackingResult:
    """The same run as `simulate_closed_loop`, recording only the payload's tracking.

    The fast path of sweeps: the payload pose is part of the integrated state
    (``y = [x, z, xd, zd]``), so the per-sample reconstruction of joint
    states, torques and wrenches is skipped. Parameters (``time_limit`` and
    ``stop`` included) as in `simulate_closed_loop`.
    """
    out, ny, status, execution = _run(system, controller, trajectory, state0, t_final,
                                      integrator, output_rate, guard,
                                      Limits.start(time_limit, stop))
    x = out.y[:, 0:3].copy()
    x_ref = trajectory.sample(out.t)[0]
    return SimulationResult(t=out.t.copy(), x=x, x_ref=x_ref, error=x - x_ref, status=status,
                            t_end=out.t_end, y_end=out.y_end, arm_names=system.arm_names,
                            n_joints=system.n_joints, nfev=out.nfev, execution=execution,
                            estimates=out.y[:, ny:].copy(),
                            estimate_names=tuple(controller.state_names))


def _run(system, controller, trajectory, state0, t_final, integrator, output_rate, guard,
         limits: Limits | None = None, compiled=True):
    """Integrate plant + controller; returns the integration outcome, the plant's
    state size, the run's status and its `Execution`.

    ``compiled=False`` keeps a compiled law off the compiled integrator (the
    tests compare it with scipy's ``solve_ivp`` on the same right-hand side).
    """
    limits = Limits() if limits is None else limits
    t0 = trajectory.t_start
    tf = trajectory.t_final if t_final is None else float(t_final)
    if state0 is None:
        ref0 = trajectory(t0)
        state0 = system.state(ref0.x, ref0.xd)
    guard.check_start(system, state0)
    c0 = np.asarray(controller.initial_state(), dtype=float).reshape(-1)
    m = c0.size
    if m != len(controller.state_names):
        raise ValueError(f"controller initial_state has {m} entries but "
                         f"{len(controller.state_names)} state_names")
    yp0 = system.minimal(state0)
    ny = yp0.size
    y0 = np.concatenate([yp0, c0])
    S = system.arrays
    Si, Sf = system.packed
    sizes = system.n_joints
    nzt = system.n_self_motion
    ref = trajectory.tables
    last_good = [t0]
    law = controller.compiled_law()
    if law is not None:
        if int(law.law) not in set(Law):
            raise ValueError(f"{type(controller).__name__}: its compiled law names no law "
                             f"(law = {int(law.law)}; known: "
                             f"{', '.join(f'{w.name} = {w.value}' for w in Law)})")
        if law.n_state != m:
            raise ValueError(f"{type(controller).__name__}: its compiled law has "
                             f"{law.n_state} state entries but the controller {m}")

    if law is not None:
        def fun(t, y):
            ydot, st, _ = ode.closed_loop_rhs(S, law, ref, y, t)
            if st == 0 and t > last_good[0]:
                last_good[0] = t
            return ydot
    else:
        def fun(t, y):
            q, qd, st, _, _ = chain.joint_state(Si, Sf, y[0:3], y[3:3 + nzt], y[3 + nzt:6 + nzt],
                                               y[6 + nzt:ny])
            if st != kern.STATUS_OK:
                return np.full(y.size, np.nan)
            state = CoopState(y[0:3], y[3 + nzt:6 + nzt], split_by_arm(q, sizes),
                              split_by_arm(qd, sizes))
            c = y[ny:].copy()
            c.setflags(write=False)
            out = controller.compute(t, state, c, trajectory(t))
            tau = system.tau_vector(out.tau)
            ydot_p, st, _ = chain.minimal_derivative_q(Si, Sf, y[:ny].copy(), q, qd, tau)
            if st == kern.STATUS_OK and t > last_good[0]:
                last_good[0] = t
            return np.concatenate([ydot_p, np.asarray(out.c_dot, dtype=float).reshape(m)])

    t_out = sample_times(t0, tf, output_rate)
    execution = _execution(controller, law, integrator, guard, compiled)
    if execution.path == "compiled":  # (it stops on a non-finite start by itself)
        out = _integrate_compiled(system, law, y0, t0, tf, t_out, trajectory, integrator,
                                  guard, last_good, limits)
    else:
        ydot0 = fun(t0, y0)  # scipy would shrink a NaN step for ever
        if not np.all(np.isfinite(ydot0)):
            raise SingularityError(
                f"t = {t0:.6g} s: the closed loop's state derivative is not finite at the "
                f"start (its entries {np.flatnonzero(~np.isfinite(ydot0)).tolist()}): the "
                "controller or the plant is singular there, or the controller returned "
                "non-finite values")
        out = integrate(fun, y0, t0, tf, t_out, integrator=integrator,
                        breakpoints=trajectory.breakpoints, guard=guard.event(system, ny),
                        limits=limits)
    plant_out = dataclasses.replace(out, y_end=out.y_end[:ny])
    return out, ny, run_status(system, guard, plant_out, last_good[0]), execution


def _execution(controller, law, integrator, guard, compiled: bool,
               sampled: bool = False) -> Execution:
    """The path a run takes (see the module docstring) and why no faster one."""
    if law is None:
        return Execution("python", f"{type(controller).__name__} has no compiled law "
                         "(Controller.compiled_law() returns None)")
    methods = COMPILED_SAMPLED if sampled else ("DOP853",)
    if not (isinstance(integrator, Adaptive) and integrator.method in methods):
        name = integrator.method if isinstance(integrator, Adaptive) else "RK4 (FixedStep)"
        return Execution("compiled-rhs", f"the compiled integrator is {' or '.join(methods)}; "
                         f"{name} runs from Python")
    if guard.max_condition is not None:
        return Execution("compiled-rhs", "the condition-number guard (max_condition) runs "
                         "from Python")
    if not compiled:
        return Execution("compiled-rhs", "compiled integration switched off by the caller")
    return Execution("compiled")


def _integrate_compiled(system, law, y0, t0, tf, t_out, trajectory, integrator, guard,
                        last_good, limits) -> IntegrationOutcome:
    """`integrate` with the elbow guard, in compiled code (`dop853.dop853_closed_loop`)."""
    edges = np.array(segment_edges(t0, tf, trajectory.breakpoints))
    ts, ys, t_end, y_end, reason, nfev, good = ode.dop853_closed_loop(
        system.arrays, law, trajectory.tables, y0, edges, t_out,
        _dop853_settings(system, integrator, guard, limits))
    last_good[0] = max(last_good[0], good)
    word, message = _outcome(reason, integrator, limits,
                             "Required step size is less than spacing between numbers.")
    return IntegrationOutcome(ts, ys, float(t_end), y_end, word, message, int(nfev))


def _dop853_settings(system, integrator, guard, limits) -> ode.DOP853Settings:
    """The compiled DOP853's settings from the integrator, the guard and the limits."""
    return ode.DOP853Settings(
        max(integrator.rtol, 100 * np.finfo(float).eps),  # as solve_ivp clamps it
        float(integrator.atol), float(integrator.max_step), elbow_joints(system),
        float(guard.min_sin_elbow), int(integrator.max_evaluations), float(limits.deadline),
        limits.stop.array)


def _outcome(reason: int, integrator, limits, failed: str) -> tuple[RunStatus, str]:
    """The run status and message of a compiled loop's outcome code (``failed``: the
    message of `ode.FAILED`)."""
    if reason in ode.SHORT:
        return stopped_short(ode.SHORT[reason], integrator, limits)
    return ODE_OUTCOME[reason], failed if reason == ode.FAILED else ""


def _assemble(system, controller, trajectory, out, ny, status, execution
              ) -> ClosedLoopResult:
    """The result's per-sample signals from compiled code (`signals.closed_loop_signals`),
    equal to `_assemble_python`'s to rounding."""
    est = out.y[:, ny:].copy()
    has_payload = controller.payload_estimate(np.asarray(controller.initial_state())) is not None
    xr, xdr, xddr = trajectory.sample(out.t)
    q, qd, tau, xdd, f, s, wr, internal, m_diag, bad, st = closed_loop_signals(
        system.arrays, controller.compiled_law(), np.ascontiguousarray(out.y), ny,
        np.ascontiguousarray(xr), np.ascontiguousarray(xdr), np.ascontiguousarray(xddr),
        has_payload)
    if bad >= 0:  # say why as the public API does
        return _assemble_python(system, controller, trajectory, out, ny, status, execution)
    rho = None
    if has_payload:
        p = controller.payload_estimates(est)
        rho = np.column_stack([p[:, 0] / m_diag[:, 0], p[:, 0] / m_diag[:, 1],
                               p[:, 1] / m_diag[:, 2]])
    nzt = system.n_self_motion
    return _result(system, controller, out, status, execution, x=out.y[:, 0:3].copy(),
                   xd=out.y[:, 3 + nzt:6 + nzt].copy(), xdd=xdd, x_ref=xr, xd_ref=xdr,
                   xdd_ref=xddr, s=s, q=q, qd=qd, tau=tau, wrenches=wr, internal=internal,
                   f_ec=f, estimates=est, rho=rho)


def _result(system, controller, out, status, execution, *, q, x, x_ref, **signals
            ) -> ClosedLoopResult:
    """The `SimulationResult` of a closed-loop run from its per-sample signals (joint
    angles unwrapped in time, the tracking error ``x - x_ref``, the applied torques
    within the actuator limits) and its run data."""
    signals.update(applied_torques(system.arrays.tau_max, signals.get("tau")))
    return SimulationResult(
        t=out.t.copy(), x=x, x_ref=x_ref, error=x - x_ref,
        q=np.unwrap(q, axis=0) if len(out.t) > 1 else q, **signals, status=status,
        t_end=out.t_end, y_end=out.y_end, arm_names=system.arm_names,
        n_joints=system.n_joints, estimate_names=tuple(controller.state_names),
        nfev=out.nfev, geometry=geometry(system), execution=execution,
    )


def _assemble_python(system, controller, trajectory, out, ny, status, execution
                     ) -> ClosedLoopResult:
    """The result's per-sample signals through the public API, for any controller."""
    S = len(out.t)
    K = system.n_arms
    N = sum(system.n_joints)
    m = out.y.shape[1] - ny  # controller state size (out.y is always 2-D)
    arr = {k: np.full((S, 3), np.nan) for k in ("x", "xd", "xdd", "xr", "xdr", "xddr", "s", "f")}
    q = np.empty((S, N))
    qd = np.empty((S, N))
    tau = np.empty((S, N))
    wr = np.empty((S, K, 3))
    internal = np.empty((S, K, 3))
    est = np.empty((S, m))
    has_payload = controller.payload_estimate(np.asarray(controller.initial_state())) is not None
    rho = np.empty((S, 3)) if has_payload else None
    for i, (t, y) in enumerate(zip(out.t, out.y, strict=True)):
        state = system.from_minimal(y[:ny])
        ref = trajectory(float(t))
        c = y[ny:].copy()
        c.setflags(write=False)
        o = controller.compute(float(t), state, c, ref)
        tq = system.tau_vector(o.tau)
        dyn = system.forward_dynamics(state, tq)
        arr["x"][i], arr["xd"][i], arr["xdd"][i] = state.x, state.xd, dyn.xdd
        arr["xr"][i], arr["xdr"][i], arr["xddr"][i] = ref.x, ref.xd, ref.xdd
        if o.s is not None:
            arr["s"][i] = o.s
        if o.f_ec is not None:
            arr["f"][i] = o.f_ec
        q[i], qd[i], tau[i] = state.q_all, state.qd_all, tq
        wr[i] = dyn.wrenches
        internal[i] = internal_wrench(system, state, dyn.wrenches)
        est[i] = y[ny:]
        if rho is not None:
            p = controller.payload_estimate(y[ny:])
            M = system.mass_matrix(state)
            rho[i] = (p[0] / M[0, 0], p[0] / M[1, 1], p[1] / M[2, 2])
    return _result(system, controller, out, status, execution, x=arr["x"], xd=arr["xd"],
                   xdd=arr["xdd"], x_ref=arr["xr"], xd_ref=arr["xdr"], xdd_ref=arr["xddr"],
                   s=arr["s"], q=q, qd=qd, tau=tau, wrenches=wr, internal=internal,
                   f_ec=arr["f"], estimates=est, rho=rho)


# ---------------------------------------------------------------------------
# sampled-data runs


def _run_sampled(system, controller, trajectory, sampling, state0, t_final, integrator,
                 output_rate, guard, limits) -> ClosedLoopResult:
    """A sampled-data closed loop (`dualarm.sim.sampled`): compiled for a compiled law,
    DOP853 and the elbow guard, else from Python (`_sampled_python`)."""
    if not isinstance(sampling, Sampling):
        raise TypeError(f"sampling must be a dualarm Sampling, got {type(sampling).__name__}")
    t0 = trajectory.t_start
    tf = trajectory.t_final if t_final is None else float(t_final)
    n_per = sampling.n_periods(t0, tf)
    if not (output_rate > 0 and np.isfinite(output_rate)):
        raise ValueError(f"output_rate must be a positive number of samples per second, got "
                         f"{output_rate}")
    stride = max(1, int(round(1.0 / (output_rate * sampling.period))))
    if state0 is None:
        ref0 = trajectory(t0)
        state0 = system.state(ref0.x, ref0.xd)
    guard.check_start(system, state0)
    c0 = np.asarray(controller.initial_state(), dtype=float).reshape(-1)
    if c0.size != len(controller.state_names):
        raise ValueError(f"controller initial_state has {c0.size} entries but "
                         f"{len(controller.state_names)} state_names")
    law = controller.compiled_law()
    if sampling.update != "euler" and law is None:
        raise ValueError(f"sampling: update {sampling.update!r} needs a compiled controller; "
                         f"{type(controller).__name__} computes in Python: use 'euler'")
    yp0 = system.minimal(state0)
    ny = yp0.size
    y0 = np.concatenate([yp0, c0])
    execution = _execution(controller, law, integrator, guard, True, sampled=True)
    near = float(trajectory(t0).x[2])
    if execution.path == "compiled":
        rec, out, last_good = _sampled_compiled(system, law, trajectory, sampling, y0, t0,
                                                n_per, stride, near, integrator, guard, limits)
    else:
        execution = Execution("python", execution.reason)
        rec, out, last_good = _sampled_python(system, controller, trajectory, sampling, y0,
                                              ny, t0, n_per, stride, integrator, guard, limits)
    plant_out = dataclasses.replace(out, y_end=out.y_end[:ny])
    status = run_status(system, guard, plant_out, last_good)
    ts, ys = out.t, out.y
    nzt = system.n_self_motion
    xr, xdr, xddr = trajectory.sample(ts)
    est = ys[:, ny:].copy()
    rho = None
    if controller.payload_estimate(np.asarray(controller.initial_state())) is not None:
        p = controller.payload_estimates(est)
        m_diag = rec["m_diag"]
        rho = np.column_stack([p[:, 0] / m_diag[:, 0], p[:, 0] / m_diag[:, 1],
                               p[:, 1] / m_diag[:, 2]])
    return _result(system, controller, out, status, execution, x=ys[:, 0:3].copy(),
                   xd=ys[:, 3 + nzt:6 + nzt].copy(), xdd=rec["xdd"], x_ref=xr, xd_ref=xdr,
                   xdd_ref=xddr, s=rec["s"], q=rec["q"], qd=rec["qd"], tau=rec["tau"],
                   wrenches=rec["wr"], internal=rec["internal"], f_ec=rec["f"], estimates=est,
                   rho=rho, q_meas=rec["qm"], qd_meas=rec["qdm"], tau_cmd=rec["tau_cmd"])


_RECORDED = ("q", "qd", "qm", "qdm", "tau", "tau_cmd", "xdd", "f", "s", "wr", "internal",
             "m_diag")


def _sampled_compiled(system, law, trajectory, sampling, y0, t0, n_per, stride, near,
                      integrator, guard, limits):
    """`dop853_sampled`: the recorded signals, the outcome and the last valid time."""
    r = dop853_sampled(system.arrays, law, trajectory.tables, y0, float(t0), sampling.period,
                       n_per, stride, sampling.delay, 1 if sampling.update == "bounded" else 0,
                       np.ones(system.n_arms), near, sampling.settings(), sampling.seed,
                       _dop853_settings(system, integrator, guard, limits),
                       COMPILED_SAMPLED.index(integrator.method))
    ts, ys = r[0], r[1]
    rec = dict(zip(_RECORDED, r[2:14], strict=True))
    t_end, y_end, reason, nfev, good = r[14:]
    word, message = _outcome(reason, integrator, limits,
                             f"at the sample t = {float(t_end):.6g} s the controller's model is "
                             "singular at the measured state, or the step size fell below the "
                             "spacing of floats")
    out = IntegrationOutcome(ts, ys, float(t_end), y_end, word, message, int(nfev))
    return rec, out, max(float(good), float(ts[-1]) if ts.size else t0)


def _sampled_python(system, controller, trajectory, sampling, y0, ny, t0, n_per, stride,
                    integrator, guard, limits):
    """The sampled-data loop from Python: the `ControllerRuntime` at every sample (with
    the sensors of `Sampling`, NumPy's legacy generator drawing the noise in the compiled
    loop's order) and the plant between samples by ``integrate`` with the torques held."""
    T = sampling.period
    N = int(system.arrays.L.shape[0])
    K = system.n_arms
    model = getattr(controller, "model", None)
    rt = ControllerRuntime(controller, trajectory, T, update=sampling.update,
                           model=model if isinstance(model, CooperativeSystem) else system)
    rt.reset(y0[ny:])
    sensors = SensorModel(sampling, N)
    Si, Sf = system.packed
    nzt = system.n_self_motion
    names = _RECORDED
    rec: dict[str, list] = {k: [] for k in names}
    ts, ys = [], []
    y = y0[:ny].copy()
    c = y0[ny:].copy()
    nfev = 0
    word, message, t_end = RunStatus.COMPLETED, "", t0
    event = guard.event(system, ny)
    for k in range(n_per + 1):
        t = t0 + k * T
        q, qd, st, _, _ = chain.joint_state(Si, Sf, y[0:3], y[3:3 + nzt], y[3 + nzt:6 + nzt],
                                            y[6 + nzt:ny])
        qm, qdm = sensors.read(k, q, qd)
        c = rt.estimate
        try:
            cmd = rt.step(t, qm, qdm)
        except SingularityError as exc:
            word, message, t_end = RunStatus.FAILED, str(exc), t
            break
        held = sensors.apply(k, cmd)
        if k % stride == 0 or k == n_per:
            state = CoopState(y[0:3].copy(), y[3 + nzt:6 + nzt].copy(),
                              split_by_arm(q, system.n_joints), split_by_arm(qd, system.n_joints))
            dyn = system.forward_dynamics(state, held)
            ts.append(t)
            ys.append(np.concatenate([y, c]))
            for key, v in (("q", q), ("qd", qd), ("qm", qm), ("qdm", qdm), ("tau", held),
                           ("tau_cmd", cmd), ("xdd", dyn.xdd), ("s", rt.sliding_variable),
                           ("f", rt.commanded_wrench), ("wr", dyn.wrenches),
                           ("internal", internal_wrench(system, state, dyn.wrenches)),
                           ("m_diag", np.diag(system.mass_matrix(state)))):
                rec[key].append(np.array(v, dtype=float))
        t_end = t
        if k == n_per:
            break
        c = rt.estimate  # the next period's, held in the state over it

        def fun(_t, yy, tau=held):
            return system.derivative(yy, tau)[0]

        seg = integrate(fun, y, t, t + T, np.array([t + T]), integrator=integrator, guard=event,
                        limits=limits)
        nfev += seg.nfev
        if seg.reason != RunStatus.COMPLETED:
            word, message = seg.reason, seg.message
            if seg.reason == RunStatus.SINGULAR:
                t_end, y = seg.t_end, seg.y_end
            break
        y = seg.y_end
    n_rec = len(ts)
    shapes = {"xdd": (3,), "f": (3,), "s": (3,), "wr": (K, 3), "internal": (K, 3),
              "m_diag": (3,)}
    arrays = {key: (np.array(v) if v else np.zeros((0, *shapes.get(key, (N,)))))
              for key, v in rec.items()}
    y_end = np.concatenate([y, c])
    out = IntegrationOutcome(np.array(ts), np.array(ys).reshape(n_rec, -1), float(t_end), y_end,
                             word, message, nfev)
    return arrays, out, float(t_end)
