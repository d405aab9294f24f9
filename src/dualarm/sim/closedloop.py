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

The result is a `ClosedLoopResult`; it exports to a tidy CSV (one row per
sample, one column per named signal, SI units; the columns are listed in
``docs/signals.md``) and reads back from it.
"""

from __future__ import annotations

import dataclasses
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..control.base import Controller
from ..control.distribution import internal_wrench
from ..control.kernels import Law
from ..control.trajectory import Trajectory
from ..errors import SingularityError
from ..files import atomic_write
from ..model import kernels as kern
from ..model.system import CooperativeSystem, CoopState, split_by_arm
from . import dop853 as ode
from .guard import DEFAULT_GUARD, SingularityGuard, Status, elbow_joints, run_status
from .integrate import (
    Adaptive,
    FixedStep,
    IntegrationOutcome,
    RunStatus,
    integrate,
    sample_times,
    segment_edges,
)
from .openloop import DEFAULT_INTEGRATOR

__all__ = ["ClosedLoopResult", "Execution", "TrackingResult", "simulate_closed_loop",
           "simulate_tracking"]

CSV_MAGIC = "# dualarm closed-loop run"


#: The compiled integrator's outcome codes as run statuses.
ODE_OUTCOME = {ode.DONE: RunStatus.COMPLETED, ode.GUARD: RunStatus.SINGULAR,
               ode.FAILED: RunStatus.FAILED}


@dataclass(frozen=True)
class Execution:
    """Which code ran a closed loop, and why no faster path was taken.

    Attributes
    ----------
    path : {"compiled", "compiled-rhs", "python"}
        The whole integration compiled; the compiled right-hand side under a
        Python-driven integrator; or the controller's `compute` from Python.
    reason : str
        Empty for ``"compiled"``; else what kept the run off the faster path.
    """

    path: str
    reason: str = ""


@dataclass(frozen=True)
class ClosedLoopResult:
    """Samples of a closed-loop run, one row per output time.

    Attributes
    ----------
    t : ndarray, shape (S,)
        Sample times (s).
    x, xd, xdd : ndarray, shape (S, 3)
        Payload pose, velocity and acceleration.
    x_ref, xd_ref, xdd_ref : ndarray, shape (S, 3)
        Desired pose, velocity and acceleration.
    error : ndarray, shape (S, 3)
        Tracking error ``x - x_ref`` (m, m, rad).
    s : ndarray, shape (S, 3)
        Sliding variable ``s = xd - xd_r`` (NaN where the controller reports none).
    q, qd, tau : ndarray, shape (S, N)
        Joint angles (unwrapped in time), rates and torques, arm by arm.
    wrenches : ndarray, shape (S, K, 3)
        Interaction wrench the payload exerts on each arm's tip (eqs. 7-8).
    internal : ndarray, shape (S, K, 3)
        Internal part of the wrenches the arms exert on the payload.
    f_ec : ndarray, shape (S, 3)
        Commanded payload wrench (NaN where the controller reports none).
    estimates : ndarray, shape (S, m)
        Controller state (e.g. parameter estimates), named by `estimate_names`.
    rho : ndarray, shape (S, 3) or None
        Normalised payload estimates ``[p1/M11, p1/M22, p2/M33]`` with M the
        system mass matrix of eq. (9) (paper notes item 13), for controllers
        with payload estimates.
    status : Status
    t_end : float
    y_end : ndarray
        Plant minimal state and controller state where the run ended.
    arm_names : tuple of str
    n_joints : tuple of int
    estimate_names : tuple of str
    nfev : int
    geometry : dict
        What drawing the run needs: per arm its name, base pose and link
        lengths; the grasp frames ``[x, y, angle]`` in the payload frame.
    execution : Execution
        Which code ran the integration.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    x_ref: np.ndarray
    xd_ref: np.ndarray
    xdd_ref: np.ndarray
    error: np.ndarray
    s: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    wrenches: np.ndarray
    internal: np.ndarray
    f_ec: np.ndarray
    estimates: np.ndarray
    rho: np.ndarray | None
    status: Status
    t_end: float
    y_end: np.ndarray
    arm_names: tuple[str, ...]
    n_joints: tuple[int, ...]
    estimate_names: tuple[str, ...]
    nfev: int
    geometry: dict
    execution: Execution = Execution("python", "not recorded")

    def arm_slice(self, arm: str | int) -> slice:
        """Columns of `q`, `qd`, `tau` that belong to one arm."""
        k = self.arm_names.index(arm) if isinstance(arm, str) else int(arm)
        s = sum(self.n_joints[:k])
        return slice(s, s + self.n_joints[k])

    # ------------------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as a named column (the CSV's columns, in order)."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        for name, arr in (("", self.x), ("v", self.xd), ("a", self.xdd)):
            for j, axis in enumerate(_AXES[name]):
                cols[axis] = arr[:, j]
        for suffix, arr in (("ref", self.x_ref), ("ref_v", self.xd_ref), ("ref_a", self.xdd_ref)):
            key = {"ref": "", "ref_v": "v", "ref_a": "a"}[suffix]
            for j, axis in enumerate(_AXES[key]):
                cols[f"{axis}_ref"] = arr[:, j]
        for j, axis in enumerate(("x", "y", "theta")):
            cols[f"e_{axis}"] = self.error[:, j]
        for j, axis in enumerate(("x", "y", "theta")):
            cols[f"s_{axis}"] = self.s[:, j]
        tags = [_tag(a) for a in self.arm_names]
        for sig, arr in (("q", self.q), ("qd", self.qd), ("tau", self.tau)):
            for k, tag in enumerate(tags):
                sl = self.arm_slice(k)
                for i in range(self.n_joints[k]):
                    cols[f"{sig}_{tag}{i + 1}"] = arr[:, sl.start + i]
        for sig, arr in (("f", self.wrenches), ("fint", self.internal)):
            for k, tag in enumerate(tags):
                for j, comp in enumerate(("x", "y", "m")):
                    cols[f"{sig}_{tag}_{comp}"] = arr[:, k, j]
        for j, comp in enumerate(("x", "y", "m")):
            cols[f"fec_{comp}"] = self.f_ec[:, j]
        order = sorted(range(len(self.estimate_names)),
                       key=lambda i: (not self.estimate_names[i].startswith("p_hat"), i))
        for i in order:
            cols[self.estimate_names[i]] = self.estimates[:, i]
        if self.rho is not None:
            for j in range(3):
                cols[f"rho{j + 1}"] = self.rho[:, j]
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the tidy CSV atomically; see ``docs/signals.md`` for the columns."""
        return atomic_write(path, self.csv_text())

    def csv_text(self) -> str:
        """The text `to_csv` writes."""
        cols = self.columns()
        header = [
            CSV_MAGIC,
            f"# dualarm_version: {__version__}",
            f"# status: {self.status.code}",
            f"# status_message: {self.status.message}",
            f"# status_arm: {self.status.arm or ''}",
            f"# t_end: {self.t_end!r}",
            "# arms: " + ",".join(f"{a}:{n}" for a, n in zip(self.arm_names, self.n_joints,
                                                             strict=True)),
            "# estimates: " + ",".join(self.estimate_names),
            "# y_end: " + " ".join(repr(float(v)) for v in self.y_end),
            f"# nfev: {self.nfev}",
            f"# execution: {self.execution.path}",
            f"# execution_reason: {self.execution.reason}",
            "# geometry: " + json.dumps(self.geometry, separators=(",", ":")),
        ]
        buf = io.StringIO()
        buf.write("\n".join(header) + "\n")
        buf.write(",".join(cols) + "\n")
        data = np.column_stack(list(cols.values())) if self.t.size else np.zeros((0, len(cols)))
        for row in data:
            buf.write(",".join(repr(float(v)) for v in row) + "\n")
        return buf.getvalue()

    @classmethod
    def from_csv(cls, path: str | Path) -> ClosedLoopResult:
        """Read a result written by `to_csv`."""
        text = Path(path).read_text(encoding="utf-8")
        lines = text.splitlines()
        if not lines or lines[0] != CSV_MAGIC:
            raise ValueError(f"{path}: not a dualarm closed-loop CSV (first line must be "
                             f"{CSV_MAGIC!r})")
        meta = {}
        i = 1
        while i < len(lines) and lines[i].startswith("# "):
            key, _, value = lines[i][2:].partition(": ")
            meta[key] = value
            i += 1
        names = lines[i].split(",")
        rows = [ln for ln in lines[i + 1:] if ln]
        data = np.array([[float(v) for v in ln.split(",")] for ln in rows]).reshape(-1, len(names))
        col = {n: data[:, j] for j, n in enumerate(names)}
        arms = [a.split(":") for a in meta["arms"].split(",")]
        arm_names = tuple(a for a, _ in arms)
        n_joints = tuple(int(n) for _, n in arms)
        est = tuple(e for e in meta["estimates"].split(",") if e)
        tags = [_tag(a) for a in arm_names]

        def stack(keys):
            return np.column_stack([col[k] for k in keys]) if keys else np.zeros((len(data), 0))

        per_arm = {sig: stack([f"{sig}_{tag}{i + 1}" for tag, n in zip(tags, n_joints,
                                                                        strict=True)
                               for i in range(n)]) for sig in ("q", "qd", "tau")}
        wr = {sig: np.stack([stack([f"{sig}_{tag}_{c}" for c in ("x", "y", "m")]) for tag in tags],
                            axis=1) for sig in ("f", "fint")}
        status = Status(meta["status"], meta["status_message"], float(meta["t_end"]),
                        meta["status_arm"] or None)
        return cls(
            t=col["t"],
            x=stack(list(_AXES[""])), xd=stack(list(_AXES["v"])), xdd=stack(list(_AXES["a"])),
            x_ref=stack([f"{a}_ref" for a in _AXES[""]]),
            xd_ref=stack([f"{a}_ref" for a in _AXES["v"]]),
            xdd_ref=stack([f"{a}_ref" for a in _AXES["a"]]),
            error=stack(["e_x", "e_y", "e_theta"]), s=stack(["s_x", "s_y", "s_theta"]),
            q=per_arm["q"], qd=per_arm["qd"], tau=per_arm["tau"],
            wrenches=wr["f"], internal=wr["fint"],
            f_ec=stack(["fec_x", "fec_y", "fec_m"]),
            estimates=stack(list(est)),
            rho=stack(["rho1", "rho2", "rho3"]) if "rho1" in col else None,
            status=status, t_end=float(meta["t_end"]),
            y_end=np.array([float(v) for v in meta["y_end"].split()]),
            arm_names=arm_names, n_joints=n_joints, estimate_names=est,
            nfev=int(meta["nfev"]), geometry=json.loads(meta["geometry"]),
            execution=Execution(meta.get("execution", "python"),
                                meta.get("execution_reason", "not recorded")),
        )


_AXES = {"": ("x", "y", "theta"), "v": ("vx", "vy", "omega"), "a": ("ax", "ay", "alpha")}


def _tag(name: str) -> str:
    """Column tag of an arm: its name in lower case, non-alphanumerics as '_'."""
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_") or "arm"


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

    Returns
    -------
    ClosedLoopResult
    """
    out, ny, status, execution = _run(system, controller, trajectory, state0, t_final,
                                      integrator, output_rate, guard)
    return _assemble(system, controller, trajectory, out, ny, status, execution)


@dataclass(frozen=True)
class TrackingResult:
    """The payload's tracking of a closed-loop run, without the other signals.

    Attributes
    ----------
    t : ndarray, shape (S,)
        Sample times (s).
    x, x_ref : ndarray, shape (S, 3)
        Payload pose and desired pose (m, m, rad).
    error : ndarray, shape (S, 3)
        ``x - x_ref``, equal bit for bit to `ClosedLoopResult.error` of the
        same run.
    status : Status
    t_end : float
    nfev : int
    execution : Execution
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    error: np.ndarray
    status: Status
    t_end: float
    nfev: int
    execution: Execution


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
) -> TrackingResult:
    """The same run as `simulate_closed_loop`, recording only the payload's tracking.

    The fast path of sweeps: the payload pose is part of the integrated state
    (``y = [x, z, xd, zd]``), so the per-sample reconstruction of joint
    states, torques and wrenches is skipped. Parameters as in
    `simulate_closed_loop`.
    """
    out, _, status, execution = _run(system, controller, trajectory, state0, t_final,
                                     integrator, output_rate, guard)
    x = out.y[:, 0:3].copy()
    x_ref = trajectory.sample(out.t)[0]
    return TrackingResult(t=out.t.copy(), x=x, x_ref=x_ref, error=x - x_ref, status=status,
                          t_end=out.t_end, nfev=out.nfev, execution=execution)


def _run(system, controller, trajectory, state0, t_final, integrator, output_rate, guard,
         compiled=True):
    """Integrate plant + controller; returns the integration outcome, the plant's
    state size, the run's status and its `Execution`.

    ``compiled=False`` keeps a compiled law off the compiled integrator (the
    tests compare it with scipy's ``solve_ivp`` on the same right-hand side).
    """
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
            q, qd, st, _, _ = kern.joint_state(S, y[0:3], y[3:3 + nzt], y[3 + nzt:6 + nzt],
                                               y[6 + nzt:ny])
            if st != kern.STATUS_OK:
                return np.full(y.size, np.nan)
            state = CoopState(y[0:3], y[3 + nzt:6 + nzt], split_by_arm(q, sizes),
                              split_by_arm(qd, sizes))
            c = y[ny:].copy()
            c.setflags(write=False)
            out = controller.compute(t, state, c, trajectory(t))
            tau = system.tau_vector(out.tau)
            ydot_p, st, _ = kern.minimal_derivative_q(S, y[:ny].copy(), q, qd, tau)
            if st == kern.STATUS_OK and t > last_good[0]:
                last_good[0] = t
            return np.concatenate([ydot_p, np.asarray(out.c_dot, dtype=float).reshape(m)])

    ydot0 = fun(t0, y0)
    if not np.all(np.isfinite(ydot0)):
        raise SingularityError(
            f"t = {t0:.6g} s: the closed loop's state derivative is not finite at the start "
            f"(its entries {np.flatnonzero(~np.isfinite(ydot0)).tolist()}): the controller "
            "or the plant is singular there, or the controller returned non-finite values")
    t_out = sample_times(t0, tf, output_rate)
    execution = _execution(controller, law, integrator, guard, compiled)
    if execution.path == "compiled":
        out = _integrate_compiled(system, law, y0, t0, tf, t_out, trajectory, integrator,
                                  guard, last_good)
    else:
        out = integrate(fun, y0, t0, tf, t_out, integrator=integrator,
                        breakpoints=trajectory.breakpoints, guard=guard.event(system, ny))
    plant_out = dataclasses.replace(out, y_end=out.y_end[:ny])
    return out, ny, run_status(system, guard, plant_out, last_good[0]), execution


def _execution(controller, law, integrator, guard, compiled: bool) -> Execution:
    """The path a run takes (see the module docstring) and why no faster one."""
    if law is None:
        return Execution("python", f"{type(controller).__name__} has no compiled law "
                         "(Controller.compiled_law() returns None)")
    if not (isinstance(integrator, Adaptive) and integrator.method == "DOP853"):
        name = integrator.method if isinstance(integrator, Adaptive) else "RK4 (FixedStep)"
        return Execution("compiled-rhs", f"the compiled integrator is DOP853; {name} runs "
                         "from Python")
    if guard.max_condition is not None:
        return Execution("compiled-rhs", "the condition-number guard (max_condition) runs "
                         "from Python")
    if not compiled:
        return Execution("compiled-rhs", "compiled integration switched off by the caller")
    return Execution("compiled")


def _integrate_compiled(system, law, y0, t0, tf, t_out, trajectory, integrator, guard,
                        last_good) -> IntegrationOutcome:
    """`integrate` with the elbow guard, in compiled code (`dop853.dop853_closed_loop`)."""
    edges = np.array(segment_edges(t0, tf, trajectory.breakpoints))
    opt = ode.DOP853Settings(
        max(integrator.rtol, 100 * np.finfo(float).eps),  # as solve_ivp clamps it
        float(integrator.atol), float(integrator.max_step), elbow_joints(system),
        float(guard.min_sin_elbow))
    ts, ys, t_end, y_end, reason, nfev, good = ode.dop853_closed_loop(
        system.arrays, law, trajectory.tables, y0, edges, t_out, opt)
    last_good[0] = max(last_good[0], good)
    word = ODE_OUTCOME[reason]
    message = "Required step size is less than spacing between numbers." \
        if reason == ode.FAILED else ""
    return IntegrationOutcome(ts, ys, float(t_end), y_end, word, message, int(nfev))


def _assemble(system, controller, trajectory, out, ny, status, execution
              ) -> ClosedLoopResult:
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
    if S > 1:
        q = np.unwrap(q, axis=0)
    return ClosedLoopResult(
        t=out.t.copy(), x=arr["x"], xd=arr["xd"], xdd=arr["xdd"], x_ref=arr["xr"],
        xd_ref=arr["xdr"], xdd_ref=arr["xddr"], error=arr["x"] - arr["xr"], s=arr["s"],
        q=q, qd=qd, tau=tau, wrenches=wr, internal=internal, f_ec=arr["f"], estimates=est,
        rho=rho, status=status, t_end=out.t_end, y_end=out.y_end,
        arm_names=tuple(a.name for a in system.arms), n_joints=system.n_joints,
        estimate_names=tuple(controller.state_names), nfev=out.nfev,
        geometry=geometry(system), execution=execution,
    )


def geometry(system: CooperativeSystem) -> dict:
    """Arm bases, link lengths and grasp frames of a system (for drawing)."""
    return {
        "arms": [{"name": a.name, "base": list(a.base), "lengths": a.lengths.tolist()}
                 for a in system.arms],
        "grasps": [g.as_array().tolist() for g in system.payload.grasps],
    }

