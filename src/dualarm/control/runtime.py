"""A controller at a fixed rate: measured joints in, joint torques out.

`ControllerRuntime` wraps any `Controller` for a digital control loop, a robot's
1 kHz loop or a ROS 2 node: every period ``T`` the loop calls
``tau = runtime.step(t, q, qd)`` with the measured joint angles and rates. The
runtime

1. rebuilds the payload state from the joints (closed-chain forward
   kinematics, `dualarm.model.measure`: the inverse of `CooperativeSystem.state`);
2. evaluates the controller at the reference ``trajectory(t)`` with its current
   estimate ``c_k`` (eqs. 10-15 for the paper's controllers);
3. advances the estimate over one period by the update rule (`UPDATES`);

and holds ``c`` as its state (`reset` sets it back). For a compiled controller
(`Controller.compiled_law`) the whole step is one compiled call; `warm_up` makes
(or loads) that code before the loop starts, so that a real-time loop never
waits for it.

Update rules of the estimate, from ``dc/dt = -Gamma^-1 Y^T s`` (eq. 13) at the
sample (``docs/runtime.md`` derives the second):

``"euler"``
    ``c_{k+1} = c_k + T dc/dt``: forward Euler, what a hand-written loop does.
    It is the continuous law's limit, and unstable once ``T kappa > lam``
    (``kappa`` the largest eigenvalue of ``Gamma^-1 Y^T M^-1 Y``): on the paper's
    cases at 10 Hz the estimates run away.
``"bounded"``
    ``c_{k+1} = c_k + T dc/dt / m_k^2`` with
    ``m_k^2 = max(1, 2 T tr(Gamma^-1 Y^T M^-1 Y) / lam)``: Euler whenever its
    step keeps the sampled adaptation loop's gain ``T kappa / lam`` at most 1/2,
    the step scaled down to that bound otherwise (a gradient step with a step
    bound; dividing the update by a signal of the regressor is the normalised
    adaptive law of Ioannou & Sun, *Robust Adaptive Control*, 1996, and the
    projection algorithm of Goodwin & Sin, *Adaptive Filtering, Prediction and
    Control*, 1984; the bound is derived in ``docs/runtime.md``). ``M``: the
    closed-chain mass matrix of the controller's model (eq. 9's coefficient of
    ``xdd``) with its payload at the current estimate, or its arms' part alone
    where the estimate would make it indefinite (a lower bound of the true one,
    so a larger ``m^2``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import SingularityError
from ..model.chain import positive_definite3
from ..model.jit import hot_kernel, kernel
from ..model.kernels import STATUS_OK, STATUS_SINGULAR, payload_mass_matrix_into
from ..model.linalg import inv3_into, matmul_into, matmul_tn_into
from ..model.measure import payload_from_joints_into
from ..model.system import CooperativeSystem
from .base import Controller
from .dispatch import _control_law_on, model_law_work, n_estimates, wrench_maps_into
from .kernels import LAW_FULL_ORDER
from .law import pack_law, unpack_law
from .trajectory import Reference, Trajectory, trajectory_eval_into

__all__ = ["ControllerRuntime", "UPDATES", "runtime_step", "step_into"]

#: The update rules of the estimate (see the module docstring).
UPDATES = ("euler", "bounded")
_UPDATE_CODE = {"euler": 0, "bounded": 1}
#: The bounded rule keeps the per-period loop gain of the estimate at most 1 / BOUND.
BOUND = 2.0
#: Status of a step whose joint readings are not all finite.
STATUS_BAD_READING = 90
#: Layout of a compiled step's ``info`` (22,): payload pose and velocity, reference
#: pose, velocity and acceleration, sliding variable, commanded wrench, ``m^2``.
_INFO = 22


@hot_kernel
def _trace_gain(Y, m, Minv, ginv):
    """``tr(Gamma^-1 Y^T M^-1 Y)`` for the first ``m`` columns of ``Y`` (3, >= m)."""
    acc = 0.0
    for j in range(m):
        for i in range(3):
            z = Minv[i, 0] * Y[0, j] + Minv[i, 1] * Y[1, j] + Minv[i, 2] * Y[2, j]
            acc += ginv[j] * Y[i, j] * z
    return acc


@hot_kernel
def _loop_gain(P, Lw, Xw, W):
    """``tr(Gamma^-1 Y^T M^-1 Y)`` of the ``"bounded"`` rule after the law ran (NaN where
    the model's arms are singular). ``M``: the model's eq. (9) coefficient
    ``M_e(p^) + sum_k J_ek^T Q_k J_ek``, or its arms' part where the estimate's
    ``M_e`` would make it indefinite."""
    Sm = P.model
    T = W if Lw.shared[0] == 1 else Xw.model
    if not wrench_maps_into(Sm.n, T, Lw, True):  # Q_k (eq. 5) into Lw.Q
        return math.nan
    A = Lw.H
    for i in range(3):
        for j in range(3):
            A[i, j] = 0.0
    for k in range(Sm.n.shape[0]):
        matmul_tn_into(T.Je[k], Lw.Q[k], Lw.A3)
        matmul_into(Lw.A3, T.Je[k], Lw.B3)
        for i in range(3):
            for j in range(3):
                A[i, j] += Lw.B3[i, j]
    payload_mass_matrix_into(Lw.pe, T.trig[0], T.trig[1], Lw.Me)
    for i in range(3):
        for j in range(3):
            Lw.B3[i, j] = A[i, j] + Lw.Me[i, j]
    M = Lw.B3 if positive_definite3(Lw.B3) else A
    if not inv3_into(M, Lw.Hinv) > 0.0:
        return math.nan
    m = n_estimates(P)
    if P.law == LAW_FULL_ORDER:
        return _trace_gain(Xw.full.Y, m, Lw.Hinv, P.ginv)
    return _trace_gain(Lw.Y, m, Lw.Hinv, P.ginv)


@hot_kernel
def step_into(P, Lw, Xw, W, breaks, coeffs, t, q, qd, w, near, c, period, update, tau,
              c_next, info, res):
    """One step of the runtime (`runtime_step`, whose parameters these are) on the
    workspaces of `dispatch.model_law_work`; returns a status code."""
    for i in range(q.shape[0]):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            return STATUS_BAD_READING
    x = info[0:3]
    xd = info[3:6]
    xr = info[6:9]
    xdr = info[9:12]
    xddr = info[12:15]
    payload_from_joints_into(P.model, q, qd, w, near, x, xd, res)
    trajectory_eval_into(breaks, coeffs, t, xr, xdr, xddr)
    st = _control_law_on(P, Lw, Xw, W, x, xd, q, qd, xr, xdr, xddr, c)
    for i in range(tau.shape[0]):
        tau[i] = Lw.tau[i]
    for i in range(3):
        info[15 + i] = Lw.s[i]
        info[18 + i] = Lw.f[i]
    m2 = 1.0
    if st == STATUS_OK and update == 1 and P.adapt and P.n_state > 0:
        m2 = max(1.0, BOUND * period * _loop_gain(P, Lw, Xw, W) / P.lam)
        if not math.isfinite(m2):
            st = STATUS_SINGULAR
    info[21] = m2
    n_est = n_estimates(P)
    for j in range(c.shape[0]):
        if st != STATUS_OK:
            v = c[j]
        elif j < n_est:
            v = c[j] + period * Lw.cdot[j] / m2
        else:  # a compensated anti-windup's filter state: Euler (the bound is the estimates')
            v = c[j] + period * Lw.cdot[j]
        # projection (`dualarm.control.adaptive.Adaptation`): the box's nearest point
        if v < P.p_lo[j]:
            v = P.p_lo[j]
        elif v > P.p_hi[j]:
            v = P.p_hi[j]
        c_next[j] = v
    return st


@kernel
def runtime_step(Pi, Pf, breaks, coeffs, t, q, qd, w, near, c, period, update, tau, c_next,
                 info, res):
    """One step of a compiled controller at a fixed rate.

    Parameters
    ----------
    Pi, Pf : ndarray
        The law record, packed (`dualarm.control.law.pack_law`).
    breaks, coeffs : ndarray
        The reference trajectory's tables (`Trajectory.tables`).
    t : float
        Time of the sample (s).
    q, qd : ndarray, shape (N,)
        Measured joint angles (rad) and rates (rad/s).
    w : ndarray, shape (K,)
        Weights of the arms in the payload state (`dualarm.model.measure`).
    near : float
        The payload angle is taken within pi of it (rad).
    c : ndarray, shape (m,)
        The controller state ``c_k``.
    period : float
        Control period T (s).
    update : int
        0 forward Euler, 1 bounded (see the module docstring).
    tau, c_next, info, res : ndarray
        Outputs: torques (N,), ``c_{k+1}`` (m,), ``info`` (22,) (`_INFO`) and the
        closure residual (K, 6).

    Returns
    -------
    int
        A status code (``STATUS_OK``; ``STATUS_SINGULAR``; `STATUS_BAD_READING`).
    """
    P = unpack_law(Pi, Pf)
    W, Lw, Xw = model_law_work(P)
    return step_into(P, Lw, Xw, W, breaks, coeffs, t, q, qd, w, near, c, period, update,
                      tau, c_next, info, res)


class ControllerRuntime:
    """A controller at a fixed control period: measured joints in, torques out.

    Parameters
    ----------
    controller : Controller
        Any controller; a compiled one (`Controller.compiled_law`) runs the whole
        step in compiled code.
    trajectory : Trajectory
        The payload reference.
    period : float
        Control period T (s), the step of the estimate's update.
    update : {"euler", "bounded"}
        How the estimate advances over a period (module docstring). The
        bounded rule needs a compiled controller.
    model : CooperativeSystem, optional
        Whose kinematics rebuild the payload state; default ``controller.model``.
    weights : array_like, shape (K,), optional
        Per arm, how much its joints count in the payload state (default 1).

    Notes
    -----
    The runtime holds the estimate ``c`` and the last payload angle (the turn
    of the next one, `CooperativeSystem.state_from_joints`); it does not hold
    the time: ``step`` takes the sample's time from the caller's clock and
    advances the estimate by ``period``.
    """

    def __init__(self, controller: Controller, trajectory: Trajectory, period: float, *,
                 update: str = "euler", model: CooperativeSystem | None = None,
                 weights=None) -> None:
        if not isinstance(controller, Controller):
            raise TypeError(f"controller must be a dualarm Controller, got "
                            f"{type(controller).__name__}")
        if not isinstance(trajectory, Trajectory):
            raise TypeError(f"trajectory must be a dualarm Trajectory, got "
                            f"{type(trajectory).__name__}")
        period = float(period)
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period must be a positive number of seconds, got {period}")
        if update not in UPDATES:
            raise ValueError(f"update must be one of {', '.join(UPDATES)}, got {update!r}")
        model = getattr(controller, "model", None) if model is None else model
        if not isinstance(model, CooperativeSystem):
            raise TypeError("the runtime needs the controller's model (a CooperativeSystem) "
                            "for the payload state: pass model=")
        self.controller = controller
        self.trajectory = trajectory
        self.period = period
        self.update = update
        self.model = model
        K, N = model.n_arms, int(model.arrays.L.shape[0])
        w = np.ones(K) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
        if w.shape != (K,) or not np.all(np.isfinite(w)) or not np.all(w > 0):
            raise ValueError(f"weights must be {K} positive numbers (one per arm "
                             f"{list(model.arm_names)}), got {np.asarray(weights).tolist()}")
        self._w = np.ascontiguousarray(w)
        self._N = N
        law = controller.compiled_law()
        if law is None and update != "euler":
            raise ValueError(f"update {update!r} needs a compiled controller; "
                             f"{type(controller).__name__} computes in Python: use 'euler'")
        self._packed = None if law is None else pack_law(law)
        self._breaks, self._coeffs = trajectory.tables
        self._code = _UPDATE_CODE[update]
        self._tau = np.empty(N)
        self._info = np.zeros(_INFO)
        self._res = np.zeros((K, 6))
        self.reset()

    # ------------------------------------------------------------------
    def reset(self, c0=None) -> None:
        """Back to the controller's initial state (or ``c0``) and the reference's start."""
        c = self.controller.initial_state() if c0 is None else c0
        c = np.array(c, dtype=float).reshape(-1)
        m = len(self.controller.state_names)
        if c.shape != (m,) or not np.all(np.isfinite(c)):
            raise ValueError(f"the controller state needs {m} finite numbers, got {c.tolist()}")
        self._c = c
        self._c_next = np.empty_like(c)
        self._near = float(self.trajectory(self.trajectory.t_start).x[2])
        self._info[:] = 0.0
        self._info[21] = 1.0
        self._res[:] = 0.0

    def warm_up(self) -> float:
        """Make (or load) the compiled step before a real-time loop: one step at the
        reference's start, undone. Returns the seconds it took (the first time after
        installing, numba compiles; afterwards it loads the cached code)."""
        t0 = time.perf_counter()
        ref = self.trajectory(self.trajectory.t_start)
        st = self.model.state(ref.x, ref.xd)
        saved = (self._c.copy(), self._near, self._info.copy(), self._res.copy())
        try:
            self.step(self.trajectory.t_start, st.q_all, st.qd_all)
        finally:
            self._c, self._near = saved[0], saved[1]
            self._info[:] = saved[2]
            self._res[:] = saved[3]
        return time.perf_counter() - t0

    def step(self, t: float, q, qd) -> np.ndarray:
        """The torques for this sample, and the estimate advanced by one period.

        Parameters
        ----------
        t : float
            The sample's time on the reference's clock (s).
        q, qd : array_like, shape (N,), or one array per arm
            Measured joint angles (rad) and rates (rad/s).

        Returns
        -------
        ndarray, shape (N,)
            Joint torques of every arm, arm by arm (N m), a fresh array.

        Raises
        ------
        SingularityError
            The controller's model is singular at the measured state (the
            estimate is left as it was).
        ValueError
            A reading of the wrong size or not finite.
        """
        if not (type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (self._N,)):
            q = self.model._joint_vector(q, "q", "joint angles")
        if not (type(qd) is np.ndarray and qd.dtype == np.float64 and qd.shape == (self._N,)):
            qd = self.model._joint_vector(qd, "qd", "joint rates")
        if self._packed is None:
            return self._step_python(float(t), q, qd)
        st = runtime_step(self._packed[0], self._packed[1], self._breaks, self._coeffs,
                          float(t), q, qd, self._w, self._near, self._c, self.period,
                          self._code, self._tau, self._c_next, self._info, self._res)
        if st != STATUS_OK:
            self._raise(st, t, q, qd)
        self._c, self._c_next = self._c_next, self._c
        self._near = float(self._info[2])
        return self._tau.copy()

    def _step_python(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            self._raise(STATUS_BAD_READING, t, q, qd)
        r = self.model.state_from_joints(q, qd, weights=self._w, near=self._near)
        ref: Reference = self.trajectory(t)
        out = self.controller.compute(t, r.state, self._c.copy(), ref)
        tau = np.asarray(out.tau, dtype=float).reshape(-1)
        c_dot = np.asarray(out.c_dot, dtype=float).reshape(-1)
        info = self._info
        info[0:3], info[3:6] = r.state.x, r.state.xd
        info[6:9], info[9:12], info[12:15] = ref.x, ref.xd, ref.xdd
        info[15:18] = np.nan if out.s is None else out.s
        info[18:21] = np.nan if out.f_ec is None else out.f_ec
        info[21] = 1.0
        self._res[:, :3], self._res[:, 3:] = r.pose_residual, r.rate_residual
        self._c = self._c + self.period * c_dot
        self._near = float(r.state.x[2])
        return tau.copy()

    def _raise(self, status: int, t, q, qd) -> None:
        if status == STATUS_BAD_READING:
            raise ValueError(f"t = {float(t):.6g} s: the joint readings are not all finite "
                             f"(q = {np.asarray(q).tolist()}, qd = {np.asarray(qd).tolist()})")
        raise SingularityError(
            f"t = {float(t):.6g} s: {type(self.controller).__name__}: the controller's model "
            f"is singular at the measured payload pose {np.round(self._info[:3], 6).tolist()} "
            "(an arm's Jacobian or mobility tensor cannot be inverted); keep the arms away "
            "from straight elbows")

    # ------------------------------------------------------------------
    @property
    def estimate(self) -> np.ndarray:
        """The controller state ``c`` the next step uses, shape (m,) (a copy)."""
        return self._c.copy()

    @property
    def payload_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The payload pose and velocity the last step rebuilt from the joints."""
        return self._info[0:3].copy(), self._info[3:6].copy()

    @property
    def sliding_variable(self) -> np.ndarray:
        """The last step's ``s = dx_e - dx_r`` (3,) (NaN if the controller gave none)."""
        return self._info[15:18].copy()

    @property
    def commanded_wrench(self) -> np.ndarray:
        """The last step's commanded payload wrench ``f_ec`` (3,) (NaN if none)."""
        return self._info[18:21].copy()

    @property
    def normaliser(self) -> float:
        """The last step's ``m^2`` of the bounded rule (1 for Euler)."""
        return float(self._info[21])

    @property
    def closure_residual(self) -> np.ndarray:
        """The last step's closure residual (K, 6): per arm, the tip pose and twist the
        payload estimate demands minus the measured ones (`JointReading`)."""
        return self._res.copy()
