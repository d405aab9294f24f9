"""Closed-loop simulation of the spatial chain (docs/conventions.md, "Spatial
simulation").

The plant is the chain's constrained dynamics with Baumgarte stabilisation of the
grasps: by default dualarm's KKT formulation compiled, the arm terms included
(`dualarm.sim.spatial_loop`), and, when the controller has a compiled law and knows
the plant's arms, fused with the law in one call (the arm terms computed once per
evaluation for both); on request Pinocchio's ``constraintDynamics`` on the chain as
one model (`dualarm.model.spatial_pin`) or `SpatialSystem.constrained_dynamics` in
numpy, integrated with the controller's state by
scipy's DOP853, piece by piece between the reference's breakpoints (where its
acceleration jumps). The run stops at a guard, keeping every sample computed so
far and saying why in `SpatialResult.status`: an arm's tool Jacobian nearly
singular (smallest singular value below `SINGULAR_SIGMA`), a joint past its limit,
or a non-finite state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..control.spatial import split_torques
from ..control.spatial_kernels import internal_part
from ..errors import DualarmError
from ..model.spatial_chain import SpatialState, SpatialSystem, log3
from ..model.spatial_compiled import CompiledChain
from .spatial_dop853 import integrate_piece
from .spatial_loop import SpatialLoop, shares_arms

__all__ = ["SpatialResult", "simulate_spatial", "SINGULAR_SIGMA", "BAUMGARTE", "ENGINES",
           "INTEGRATORS"]

#: The guard's threshold on each arm's smallest singular value of ``J`` (m or rad
#: per rad of joint motion).
SINGULAR_SIGMA = 1e-3
#: Baumgarte gains ``(k_v, k_p)`` on each grasp's twist and pose error.
BAUMGARTE = (20.0, 100.0)
#: `simulate_spatial`'s plants.
ENGINES = ("auto", "compiled", "kkt", "pinocchio", "dualarm")
#: Who runs DOP853 (`simulate_spatial`'s ``integrator``).
INTEGRATORS = ("auto", "compiled", "scipy")


@dataclass(frozen=True)
class SpatialResult:
    """A spatial run's samples (S of them) and how it ended.

    Attributes
    ----------
    t : (S,)
    p : (S, 3), R : (S, 3, 3), V : (S, 6)
        The payload's pose and twist.
    p_d : (S, 3), R_d : (S, 3, 3)
        The reference pose.
    q, qd : tuple of (S, n_k)
    tau : (S, N)
        Every arm's torques, arm by arm (N m), as applied; ``tau_cmd`` (S, N) as the
        controller commanded them (they differ where `simulate_spatial` saturates).
    c : (S, m)
        The controller's state (estimates).
    wrench : (S, 6)
        The controller's commanded payload wrench.
    closure : (S,)
        The largest grasp pose error (m or rad) at each sample.
    wrenches : (S, K, 6)
        Each arm's grasp wrench on the payload in the plant (force, moment; world
        axes), and ``internal`` (S, K, 6) its internal part
        (`dualarm.control.spatial_internal.internal_wrench`).
    status : str
        ``"completed"`` or why the run stopped (arm, joint, time).
    """

    t: np.ndarray
    p: np.ndarray
    R: np.ndarray
    V: np.ndarray
    p_d: np.ndarray
    R_d: np.ndarray
    q: tuple
    qd: tuple
    tau: np.ndarray
    c: np.ndarray
    wrench: np.ndarray
    closure: np.ndarray
    status: str
    wrenches: np.ndarray | None = None
    internal: np.ndarray | None = None
    tau_cmd: np.ndarray | None = None

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def position_error(self) -> np.ndarray:
        """``|p - p_d|`` (S,) (m)."""
        return np.linalg.norm(self.p - self.p_d, axis=1)

    def angle_error(self) -> np.ndarray:
        """The angle of ``R R_d^T`` (S,) (rad)."""
        return np.array([np.linalg.norm(log3(R @ Rd.T))
                         for R, Rd in zip(self.R, self.R_d, strict=True)])

    def rms_errors(self) -> tuple[float, float]:
        """RMS position error (mm) and orientation error (mrad) over the samples."""
        return (1e3 * float(np.sqrt(np.mean(self.position_error() ** 2))),
                1e3 * float(np.sqrt(np.mean(self.angle_error() ** 2))))


def _guard(system: SpatialSystem, s: SpatialState, t: float, sigma) -> str | None:
    """Why the run stops at state ``s`` (a non-finite state, a joint past its limits,
    a singular arm: ``sigma`` (K,) each arm's smallest singular value of ``J``,
    `CompiledChain.closure`, None for a non-finite state), or None."""
    for arm, q, qd in zip(system.arms, s.q, s.qd, strict=True):
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            return f"stopped at t = {t:.4g} s: arm '{arm.name}' has a non-finite state"
    if sigma is None:
        return f"stopped at t = {t:.4g} s: the payload has a non-finite state"
    for k, arm in enumerate(system.arms):
        q = s.q[k]
        bad = np.flatnonzero((q < arm.q_min) | (q > arm.q_max))
        if bad.size:
            j = int(bad[0])
            return (f"stopped at t = {t:.4g} s: arm '{arm.name}' joint "
                    f"'{arm.joint_names[j]}' at {q[j]:.4g} rad is past its limits "
                    f"[{arm.q_min[j]:.4g}, {arm.q_max[j]:.4g}]")
        if sigma[k] < SINGULAR_SIGMA:
            return (f"stopped at t = {t:.4g} s: arm '{arm.name}' is singular (smallest "
                    f"singular value of its Jacobian {sigma[k]:.2g})")
    return None


def simulate_spatial(plant: SpatialSystem, controller, reference, t_final: float, *,
                     s0: SpatialState | None = None, samples: int = 201, rtol: float = 1e-7,
                     atol: float = 1e-9, gains=BAUMGARTE, saturate: bool = False,
                     engine: str = "auto", integrator: str = "auto") -> SpatialResult:
    """Run ``controller`` on ``plant`` along ``reference`` from 0 to ``t_final`` s.

    Parameters
    ----------
    plant : SpatialSystem
    controller : SpatialController
    reference : callable
        ``t -> SE3Reference`` (`dualarm.control.spatial_trajectory`); its
        ``breakpoints`` (if any: times where its acceleration jumps) end pieces
        of the integration.
    t_final : float
    s0 : SpatialState, optional
        Default: at rest on the reference's start (`SpatialSystem.state`).
    samples : int
        Samples at equal spacing, both ends included.
    rtol, atol : float
        DOP853's tolerances.
    gains : (k_v, k_p)
        Baumgarte gains (`BAUMGARTE`).
    saturate : bool
        Clip every joint's torque to its limit (``SpatialArm.tau_max``) before the
        plant, as the robot's drives would; `SpatialResult.tau` holds the torques
        applied, ``tau_cmd`` the controller's.
    engine : {"auto", "compiled", "kkt", "pinocchio", "dualarm"}
        The plant's accelerations, each with Baumgarte terms ``gains`` on the
        grasps' errors: ``"compiled"``, dualarm's KKT formulation solved through
        eq. (9) in one compiled call with the controller's law and the reference
        (`dualarm.sim.spatial_loop.SpatialLoop`: the arm terms computed once for
        both; it needs a controller with a ``spatial_law`` whose model has the
        plant's arms); ``"kkt"``, that formulation compiled for the plant alone,
        under any controller's ``compute`` (`dualarm.model.spatial_compiled.CompiledChain`);
        ``"pinocchio"``, Pinocchio's ``constraintDynamics`` on the chain as one
        model (`dualarm.model.spatial_pin`); ``"dualarm"``, the KKT formulation in
        numpy (`SpatialSystem.constrained_dynamics`); ``"auto"`` (the default),
        ``"compiled"`` where it applies, else ``"kkt"``. They agree to 1e-9 over a
        run.
    integrator : {"auto", "compiled", "scipy"}
        Who runs DOP853: ``"compiled"``, the same algorithm in compiled code around
        the compiled right-hand side (`dualarm.sim.spatial_dop853`; it needs
        ``engine="compiled"`` and a move or waypoints); ``"scipy"``, scipy's
        ``solve_ivp`` calling the right-hand side from Python; ``"auto"`` (the
        default), ``"compiled"`` where it applies. They agree to rounding.
    """
    if not (t_final > 0 and np.isfinite(t_final)):
        raise DualarmError(f"t_final must be > 0 s, got {t_final!r}")
    if s0 is None:
        r0 = reference(0.0)
        s0 = plant.state(r0.p, r0.R)
    n_plant = plant.pack(s0).size
    y0 = np.concatenate([plant.pack(s0), controller.initial_state()])
    times = np.linspace(0.0, t_final, samples)
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    law = getattr(controller, "spatial_law", lambda: None)()
    fused = (law is not None and hasattr(controller, "model")
             and shares_arms(plant, controller.model))
    if engine == "compiled" and not fused:
        raise ValueError("engine='compiled' needs a controller with a compiled law "
                         "(spatial_law) whose model has the plant's arms; use 'auto'")
    if engine == "auto":
        engine = "compiled" if fused else "kkt"
    terms = CompiledChain(plant, tuple(gains))  # the guard's and the outputs' terms too
    if engine == "kkt":
        accelerations = terms.derivative
    elif engine == "pinocchio":
        from ..model.spatial_pin import pinocchio_chain

        chain = pinocchio_chain(plant, gains)

        def accelerations(y, taus):
            try:
                return chain.derivative(y, taus)
            except RuntimeError:  # Pinocchio's factorisation of a singular trial state
                return np.full(y.size, np.nan)
    elif engine == "dualarm":
        def accelerations(y, taus):
            return plant.derivative(y, taus, gains)
    limit = np.concatenate([a.tau_max for a in plant.arms]) if saturate else None
    cuts = sorted({0.0, t_final, *(float(b) for b in getattr(reference, "breakpoints", ())
                                   if 0 < b < t_final)})

    def python_rhs(t, y):
        s = plant.unpack(y[:n_plant])
        try:
            out = controller.compute(t, s, y[n_plant:], reference(t))
            tau = out.tau if limit is None else np.clip(out.tau, -limit, limit)
            taus = split_torques(plant, tau)
            return np.concatenate([accelerations(y[:n_plant], taus), out.c_dot])
        except np.linalg.LinAlgError:
            # a trial state the integrator will reject (a step too long): NaN makes it
            # shrink the step; a state that is singular indeed stops at the guard
            return np.full(y.size, np.nan)

    loop = SpatialLoop(plant, law, reference, tuple(gains), limit) if (
        engine == "compiled") else None
    rhs = python_rhs if loop is None else loop.rate
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    compiled = loop is not None and loop.compiled_rhs
    if integrator == "compiled" and not compiled:
        raise ValueError("integrator='compiled' needs the compiled right-hand side "
                         "(engine 'compiled', a move or waypoints); use 'auto'")
    compiled = compiled and integrator != "scipy"
    rows, status = [], "completed"
    y = y0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        inside = times[(times >= a) & (times <= b)]
        if rows and inside.size and inside[0] == rows[-1][0]:
            inside = inside[1:]
        t_eval = np.unique(np.concatenate([inside, [b]]))
        try:
            if compiled:
                sol = integrate_piece(loop, a, b, y, t_eval, rtol, atol)
            else:
                sol = solve_ivp(rhs, (a, b), y, method="DOP853", t_eval=t_eval, rtol=rtol,
                                atol=atol)
        except (np.linalg.LinAlgError, DualarmError) as exc:
            status = f"stopped in [{a:.4g}, {b:.4g}] s: {exc}"
            break
        for i, t in enumerate(sol.t):
            yi = sol.y[:, i]
            finite = bool(np.all(np.isfinite(yi[:n_plant])))
            res, sigma = terms.closure(yi[:n_plant]) if finite else (None, None)
            why = _guard(plant, plant.unpack(yi[:n_plant]), float(t), sigma)
            if why:
                status = why
                break
            if t in inside or (t == b and b == t_final):
                rows.append((float(t), yi, float(np.abs(res[:, :6]).max())))
        if status != "completed":
            break
        if not sol.success:
            t_fail = sol.t_end if compiled else (sol.t[-1] if sol.t.size else a)
            status = f"stopped at t = {t_fail:.4g} s: the integrator failed ({sol.message})"
            break
        y = sol.y[:, -1]
    return _result(plant, controller, reference, rows, n_plant, status, gains, limit, loop,
                   terms if engine == "kkt" else None)


def _result(plant, controller, reference, rows, n_plant, status, gains, limit, loop, terms
            ) -> SpatialResult:
    K = len(plant.arms)
    t = np.array([r[0] for r in rows])
    states = [plant.unpack(r[1][:n_plant]) for r in rows]
    cs = np.array([r[1][n_plant:] for r in rows]).reshape(len(rows), -1) if rows else (
        np.zeros((0, controller.initial_state().size)))
    refs = [reference(ti) for ti in t]
    outs = [controller.compute(ti, s, c, r)
            for ti, s, c, r in zip(t, states, cs, refs, strict=True)]
    N = sum(a.n for a in plant.arms)
    tau_cmd = np.array([o.tau for o in outs]).reshape(-1, N)
    tau = tau_cmd if limit is None else np.clip(tau_cmd, -limit, limit)
    if loop is None:  # the plant's own: compiled for "kkt", numpy's for the others
        dynamics = (terms.dynamics if terms is not None else
                    (lambda s, taus: plant.constrained_dynamics(s, taus, gains)))
        F = np.array([dynamics(s, split_torques(plant, t)).wrenches
                      for s, t in zip(states, tau, strict=True)]).reshape(-1, K, 6)
    else:  # the compiled plant's own, at the torques it applied
        F = np.array([loop.evaluate(ti, r[1])[2] for ti, r in zip(t, rows, strict=True)]
                     ).reshape(-1, K, 6)
    grasp_r = np.array([r for r, _ in plant.payload.grasps], dtype=float)
    internal = np.array([internal_part(np.ascontiguousarray(s.R), grasp_r, f)
                         for s, f in zip(states, F, strict=True)]).reshape(-1, K, 6)
    return SpatialResult(
        t=t,
        p=np.array([s.p for s in states]).reshape(-1, 3),
        R=np.array([s.R for s in states]).reshape(-1, 3, 3),
        V=np.array([s.V for s in states]).reshape(-1, 6),
        p_d=np.array([r.p for r in refs]).reshape(-1, 3),
        R_d=np.array([r.R for r in refs]).reshape(-1, 3, 3),
        q=tuple(np.array([s.q[k] for s in states]).reshape(len(rows), -1) for k in range(K)),
        qd=tuple(np.array([s.qd[k] for s in states]).reshape(len(rows), -1) for k in range(K)),
        tau=tau,
        c=cs,
        wrench=np.array([o.f_ec for o in outs]).reshape(-1, 6),
        closure=np.array([r[2] for r in rows]),
        status=status,
        wrenches=F,
        internal=internal,
        tau_cmd=tau_cmd,
    )
