"""The spatial adaptive controllers: the paper's reduced-order tracker in SE(3) and
its full-order rival (docs/conventions.md, "Spatial adaptive control").

Both use Slotine-Li's errors in SE(3) (`slotine_li_se3`: ``e``, ``s = V - V_r``,
``V_r``, ``Vdot_r``) and the paper's form of eqs. (12)-(13): the damping is
``lam`` times the estimated inertia, so the wrench and the adaptation both use
the regressor at the acceleration ``a = Vdot_r - lam s``, and the Lyapunov
function ``V = s^T M s / 2 + p~^T Gamma p~ / 2`` falls as ``-lam s^T M s``.

* `SpatialReducedAdaptive` (eqs. 10-13 in 6-D): the whole chain modelled as one
  rigid body with the payload's 10 parameters ``p^ = [m, m c, I_O]``
  (`dualarm.model.spatial_regressor`), its gravity in the regressor; the arms'
  own gravity compensated from their model, the commanded wrench turned into
  torques by least squares (eqs. 11, 15 in 6-D) and a redundant arm's posture
  held in the null space.
* `SpatialFullAdaptive`: every arm link's 10 parameters (Pinocchio's) and the
  payload's: joint-space Slotine-Li for each arm with the joint reference rates
  that move its tool with the grasp, the payload's wrench shared between the
  grasps by least squares.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.so3 import cross
from ..model.spatial_chain import SpatialState, SpatialSystem, log3_and_jacobian, skew
from ..model.spatial_regressor import PSEUDO_INERTIA_BASIS, payload_regressor, pseudo_inertia
from .adaptive import check_lambda, positive_vector
from .base import ControlOutput
from .spatial import (
    SE3Reference,
    SpatialController,
    posture_acceleration,
    redundant_least_squares,
    slotine_li_se3,
    spatial_least_squares,
)
from .spatial_full_kernels import full_adaptive_step
from .spatial_internal import (
    grasp_transpose,
    internal_target,
    motion_wrenches,
    squeeze_wrench,
)
from .spatial_kernels import (
    LAW_FULL,
    LAW_REDUCED,
    MODE_ARMS,
    MODE_GRAVITY,
    SpatialLaw,
    StepConstants,
    compiled_arrays,
    contiguous,
    factored,
    internal_rule,
    joint_arrays,
    reduced_adaptive_step,
    step_constants,
)

__all__ = ["SpatialReducedAdaptive", "SpatialFullAdaptive", "SPATIAL_GAMMA", "PARAMETER_NAMES",
           "link_gamma", "LINK_GAMMA_SCALE", "PROJECTION_FLOOR"]

#: The 10 rigid-body parameters' names (body axes; `SpatialPayload.parameters`).
PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
#: The payload's adaptation gain (diagonal of Gamma; the law uses its inverse). The
#: mass and the inertia take ten times the paper's 1:1 values (section 5: 0.001 and
#: 0.005); the first moments ``m c`` a thousand times (1.0). In space gravity enters
#: the regressor (eq. 10 in 6-D): ``g`` in the mass column's force rows and ``[g]x``
#: in the first moments' moment rows, absent in the paper's horizontal plane. Each
#: adds an oscillation of the estimate against the error at about
#: ``|g| sqrt(Gamma_i^-1 / inertia)``; through the payload's small rotational inertia
#: (~0.03 kg m^2) the first moments' mode ran at ~850 rad/s with 0.01, so fast that
#: an explicit integrator's steps (and a 1 kHz control loop) had to resolve it. At 1.0
#: it is ~85 rad/s, near the mass's mode (docs/conventions.md, "Spatial adaptive
#: control").
SPATIAL_GAMMA = (0.01, 1.0, 1.0, 1.0, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05)
#: The arm links' gain in `SpatialFullAdaptive`: `SPATIAL_GAMMA` times this. A wrist
#: link's joint inertia is ~1e-3 of the payload's, and at the payload's gain its
#: estimates and error oscillate ~30 times as fast.
LINK_GAMMA_SCALE = 10.0


#: The estimates `SpatialReducedAdaptive`'s projection keeps positive (m, Ixx, Iyy,
#: Izz), and the fraction of their initial values they stay above.
POSITIVE = np.array([0, 4, 6, 9])
PROJECTION_FLOOR = 0.1


def link_gamma(n_links: int, gamma=SPATIAL_GAMMA) -> np.ndarray:
    """``gamma`` (10,) repeated for ``n_links`` links (10 n_links,)."""
    return np.tile(np.asarray(gamma, dtype=float), n_links)


def _estimate(value, default: np.ndarray, what: str) -> np.ndarray:
    if value is None:
        return default.copy()
    p = np.array(value, dtype=float).reshape(-1)
    if p.shape != default.shape or not np.all(np.isfinite(p)):
        raise ValueError(f"{what} must be {default.size} finite numbers, got {p.size}")
    return p


def _check_posture(model: SpatialSystem, q_ref) -> tuple | None:
    if q_ref is None:
        return None
    q_ref = tuple(np.asarray(q, dtype=float).reshape(-1) for q in q_ref)
    if [q.size for q in q_ref] != [a.n for a in model.arms]:
        raise ValueError(f"q_ref needs one posture per arm with {[a.n for a in model.arms]} "
                         "joints")
    return q_ref


@dataclass(frozen=True)
class SpatialReducedAdaptive(SpatialController):
    """The reduced-order adaptive tracker in SE(3) (module docstring).

    ``f = Y_e(R, V, V_r, Vdot_r - lam s) p^`` (eq. 12 in 6-D: ``M^_e (Vdot_r - lam s)
    + C^_e V_r + g^_e``), ``dp^/dt = -Gamma^-1 Y_e^T s`` (eq. 13), and the torques
    ``tau = g(q) + E^+ f`` plus the null-space posture term, with ``E = [A_1 ...
    A_K]`` of the model's arms (eq. 11 in 6-D, `SpatialSystem.torque_map`) and
    ``E^+ f`` its least-norm solution (eq. 15). The arms' gravity ``g(q)`` cancels
    the gravity part of eq. (9)'s drift, so the payload sees ``f`` less the arms'
    reflected inertia and velocity terms, which the rigid-body model leaves out
    (the paper's approximation).

    Parameters
    ----------
    model : SpatialSystem
        What the controller knows: the arms (exactly, as in the paper) and the
        grasps. Its payload gives the default ``p_hat0``.
    lam : float
        Bandwidth (rad/s).
    gamma : (10,) array_like
        Diagonal of Gamma (default `SPATIAL_GAMMA`).
    p_hat0 : (10,) array_like, optional
        Initial estimate (default: the model payload's parameters).
    adapt : bool
        False holds ``p^`` at ``p_hat0``: the fixed-parameter baseline.
    q_ref : sequence of (n_k,) arrays, optional
        Posture of each arm held in the null space (`SpatialComputedTorque`).
    wq : float
        The posture term's bandwidth (rad/s).
    compensate : {"gravity", "arms"}
        What of the arms the torques compensate from their model: ``"gravity"``
        (the paper's reduced model, the default) or ``"arms"``, all of eq. (9)'s
        arm terms, ``sum_k G_k^T Q_k (G_k a - drift_k)`` at the intended
        acceleration ``a = Vdot_r - lam s`` (their reflected inertia, velocity
        terms and gravity; beyond the paper), so that the 10 parameters are the
        payload's alone.
    projection : {False, True, "floor", "consistent"}
        ``True`` or ``"floor"``: keep the estimated mass and principal inertia
        entries ``Ixx, Iyy, Izz`` at least `PROJECTION_FLOOR` of their initial
        values: at that floor a rate that would lower one further is set to zero
        (continuous-time projection, as the planar `Adaptation`'s), so the model's
        inertia stays positive. ``"consistent"``: keep the estimate a rigid body,
        the smallest eigenvalue of its pseudo-inertia matrix
        (`dualarm.model.spatial_regressor.pseudo_inertia`) at least
        `PROJECTION_FLOOR` of its initial one: at that bound the part of the rate
        that would lower it is removed in Gamma's metric (the projection onto a
        convex set that keeps the Lyapunov function's decrease).
    squeeze : float, optional
        None: the least-norm torques (eq. 15); a number: the internal-wrench rule,
        the model's grasp wrenches' internal part regulated to this squeeze (N;
        `SpatialComputedTorque`).
    compiled : bool
        True (the default): the step runs compiled on the arms' compiled terms
        (`dualarm.control.spatial_kernels`, `dualarm.model.spatial_rnea`: the arms'
        Pinocchio models read into tables when the controller is built), the
        internal-wrench rule included; False: numpy over Pinocchio's calls, the
        reference form. The same numbers to rounding.
    """

    model: SpatialSystem
    lam: float = 5.0
    gamma: tuple = SPATIAL_GAMMA
    p_hat0: tuple | None = None
    adapt: bool = True
    q_ref: tuple | None = None
    wq: float = 2.0
    compensate: str = "gravity"
    projection: bool | str = False
    squeeze: float | None = None
    compiled: bool = True
    state_names: tuple[str, ...] = field(default=tuple(f"p_hat_{n}" for n in PARAMETER_NAMES),
                                         init=False)
    _bound: float = field(init=False, repr=False, compare=False)
    _k: StepConstants = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lam", check_lambda(self.lam))
        if self.compensate not in ("gravity", "arms"):
            raise ValueError(f"compensate must be 'gravity' or 'arms', got {self.compensate!r}")
        object.__setattr__(self, "gamma", positive_vector(self.gamma, 10, "gamma"))
        object.__setattr__(self, "p_hat0", _estimate(self.p_hat0,
                                                     self.model.payload.parameters(), "p_hat0"))
        object.__setattr__(self, "q_ref", _check_posture(self.model, self.q_ref))
        kind = {False: None, True: "floor", "floor": "floor", "consistent": "consistent"}.get(
            self.projection, "bad")
        if kind == "bad":
            raise ValueError(f"projection must be False, True, 'floor' or 'consistent', got "
                             f"{self.projection!r}")
        object.__setattr__(self, "projection", kind or False)
        lam0 = float(np.linalg.eigvalsh(pseudo_inertia(self.p_hat0))[0])
        if kind == "consistent" and not lam0 > 0:
            raise ValueError(f"projection='consistent' needs a rigid body's p_hat0 (its "
                             f"pseudo-inertia's smallest eigenvalue is {lam0:.3g})")
        object.__setattr__(self, "_bound", PROJECTION_FLOOR * lam0)
        object.__setattr__(self, "_k", step_constants(self.model, self.q_ref))

    def initial_state(self) -> np.ndarray:
        return self.p_hat0.copy()

    def payload_estimate(self, c: np.ndarray) -> np.ndarray:
        return np.asarray(c)[:10]

    def _consistent(self, c: np.ndarray, c_dot: np.ndarray) -> np.ndarray:
        """The rate with the part that would take ``c`` out of the rigid bodies
        removed near the bound (class docstring): with ``g(p)`` the pseudo-inertia's
        smallest eigenvalue and ``n = dg/dp`` (``v^T B_i v``, ``v`` its eigenvector),
        where ``n . c_dot < 0``:
        ``c_dot - beta (n . c_dot) / (n^T Gamma^-1 n) Gamma^-1 n``, ``beta`` rising
        from 0 at ``g = 2 bound`` to 1 at ``g = bound`` (a smooth projection, Pomet
        and Praly 1992: continuous in ``c``, which the integrator needs)."""
        w, V = np.linalg.eigh(pseudo_inertia(c))
        beta = min(max((2 * self._bound - w[0]) / self._bound, 0.0), 1.0)
        if beta == 0:
            return c_dot
        v = V[:, 0]
        n = np.einsum("i,kij,j->k", v, PSEUDO_INERTIA_BASIS, v)
        rate = n @ c_dot
        if rate >= 0:
            return c_dot
        gn = n / self.gamma  # Gamma^-1 n
        return c_dot - beta * rate / (n @ gn) * gn

    def compute(self, t: float, s: SpatialState, c: np.ndarray, ref: SE3Reference
                ) -> ControlOutput:
        c = np.asarray(c, dtype=float)
        rule = internal_rule(self.model, self.squeeze) if self.compiled else None
        if rule is not None:
            out = self._compiled_step(s, c, ref, rule)
        else:
            out = self._numpy_step(s, c, ref)
        c_dot = out.c_dot
        if self.projection == "consistent":
            c_dot = self._consistent(c, c_dot)
        elif self.projection:
            floor = PROJECTION_FLOOR * np.abs(self.p_hat0[POSITIVE])
            held = (c[POSITIVE] <= floor) & (c_dot[POSITIVE] < 0)
            c_dot[POSITIVE[held]] = 0.0
        return ControlOutput(out.tau, c_dot, out.f_ec, out.s)

    def spatial_law(self) -> SpatialLaw | None:
        """`SpatialLaw` of `compute` (None with ``compiled=False`` or the
        ``"consistent"`` projection)."""
        rule = internal_rule(self.model, self.squeeze) if self.compiled else None
        if rule is None or self.projection == "consistent":
            return None
        floor = np.full(10, -np.inf)
        if self.projection:
            floor[POSITIVE] = PROJECTION_FLOOR * np.abs(self.p_hat0[POSITIVE])
        return SpatialLaw(LAW_REDUCED, self._k, float(self.lam), float(self.wq),
                          np.asarray(self.gamma, dtype=float), bool(self.adapt),
                          MODE_ARMS if self.compensate == "arms" else MODE_GRAVITY, floor,
                          *rule)

    def _compiled_step(self, s: SpatialState, c: np.ndarray, ref: SE3Reference, rule
                       ) -> ControlOutput:
        """`compute`'s law (before any projection) in compiled calls on the arms'
        compiled terms (`dualarm.control.spatial_kernels`)."""
        k = self._k
        R, cont = contiguous(s.R), contiguous
        E = R @ ref.R.T
        eR, Jlog = log3_and_jacobian(E)
        tau, c_dot, f, sv = reduced_adaptive_step(
            *factored(compiled_arrays(k, self.model, s), k.ns), k.ns, k.grasp_r, k.q_ref,
            k.has_ref,
            float(self.wq), k.mass, k.com, k.inertia, k.gravity, cont(s.p), R, cont(s.V),
            cont(ref.p), cont(ref.V), cont(ref.Vdot), E, eR, Jlog, float(self.lam), cont(c),
            self.gamma, bool(self.adapt),
            MODE_ARMS if self.compensate == "arms" else MODE_GRAVITY, *rule)
        return ControlOutput(tau, c_dot, f, sv)

    def _numpy_step(self, s: SpatialState, c: np.ndarray, ref: SE3Reference) -> ControlOutput:
        """`compute`'s law (before any projection) in numpy: the reference form."""
        err = slotine_li_se3(s, ref, self.lam)
        Y = payload_regressor(s.R, s.V, err.V_r, err.Vdot_r - self.lam * err.s,
                              self.model.gravity)
        f = Y @ c
        terms = self.model.arm_terms(s)
        E, _, _ = self.model.torque_map(s, terms)
        a = err.Vdot_r - self.lam * err.s  # where the payload is meant to accelerate
        posture = posture_acceleration(s, self.q_ref, self.wq)
        internal = internal_target(self.model, s, self.squeeze)
        if self.compensate == "arms":
            # eq. (9)'s arm terms from the model: sum G^T Q (G a - drift)
            w = f + sum(t.G.T @ t.Q @ (t.G @ a - t.drift) for t in terms)
            tau = redundant_least_squares(terms, E, w, a, posture, internal=internal)
        else:
            g_arms = np.concatenate([arm.gravity_torque(q)
                                     for arm, q in zip(self.model.arms, s.q, strict=True)])
            tau = g_arms + redundant_least_squares(terms, E, f, a, posture, g_arms,
                                                   internal=internal)
        c_dot = -(Y.T @ err.s) / self.gamma if self.adapt else np.zeros(10)
        return ControlOutput(tau, c_dot, f, err.s)


@dataclass(frozen=True)
class SpatialFullAdaptive(SpatialController):
    """The full-order adaptive tracker: every link's parameters and the payload's.

    Arm k's joint reference rates move its tool with the grasp's reference twist
    and pull its self-motion to the posture ``q_ref``:
    ``qd_r = J^+ G V_r + N z`` with ``J^+ = J^T (J J^T)^-1``, ``N = I - J^+ J`` and
    ``z = -wq (q - q_ref)`` (0 without ``q_ref``); ``qdd_r`` is their exact time
    derivative (with ``Jdot`` and ``d(J^+)/dt``), and ``s_k = qd - qd_r``, so that
    ``J_k s_k = G_k s_e`` on the closed chain. The torques are
    ``tau_k = Y_k(q, qd, qd_r, qdd_r - lam s_k) p^_k + J_k^T W_k`` (Pinocchio's links'
    regressor, `SpatialArm.slotine_li_regressor`) with the wrenches ``W_k`` of least
    norm that make ``sum_k G_k^T W_k = Y_e(R, V, V_r, Vdot_r - lam s) p^_e``; the
    grasp wrenches' work cancels between arms and payload, and
    ``dp^_k/dt = -Gamma_k^-1 Y_k^T s_k``, ``dp^_e/dt = -Gamma_e^-1 Y_e^T s`` make the
    Lyapunov function fall as ``-lam (s^T M_e s + sum_k s_k^T M_k s_k)``.

    Parameters
    ----------
    model : SpatialSystem
        Its arms' and payload's parameters give the default ``p_hat0``.
    lam, q_ref, wq : as `SpatialReducedAdaptive`.
    gamma : (10,) array_like
        The payload's Gamma (default `SPATIAL_GAMMA`).
    gamma_links : (10,) array_like, optional
        Every link's Gamma (default `SPATIAL_GAMMA` times `LINK_GAMMA_SCALE`).
    p_hat0 : array_like, optional
        ``[p_1, ..., p_K, p_e]``: 10 per link of every arm, then the payload's 10.
    adapt : bool
    squeeze : float, optional
        None: the wrenches ``W_k`` of least norm; a number: ``W`` with no internal
        part but this squeeze (N; `dualarm.control.spatial_internal`).
    compiled : bool
        True (the default): without ``squeeze``, the whole step is one compiled call
        (`dualarm.control.spatial_full_kernels.full_adaptive_step`: the Jacobians and the
        links' regressor computed from the arms' Pinocchio models read into tables
        when the controller is built, `dualarm.model.spatial_rnea`), and the
        simulator runs it fused with the plant (`spatial_law`); False, or with
        ``squeeze``: numpy over Pinocchio's calls, the reference form.
    """

    model: SpatialSystem
    lam: float = 5.0
    gamma: tuple = SPATIAL_GAMMA
    p_hat0: tuple | None = None
    adapt: bool = True
    q_ref: tuple | None = None
    wq: float = 2.0
    gamma_links: tuple | None = None
    squeeze: float | None = None
    compiled: bool = True
    state_names: tuple[str, ...] = field(default=(), init=False)
    _gamma: np.ndarray = field(init=False, repr=False, compare=False)
    _k: StepConstants = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lam", check_lambda(self.lam))
        g = positive_vector(self.gamma, 10, "gamma")
        gl = positive_vector(np.asarray(SPATIAL_GAMMA) * LINK_GAMMA_SCALE
                             if self.gamma_links is None else self.gamma_links, 10,
                             "gamma_links")
        object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "gamma_links", gl)
        n_links = sum(a.n for a in self.model.arms)
        object.__setattr__(self, "_gamma", np.concatenate([link_gamma(n_links, gl), g]))
        default = np.concatenate([*(a.parameters() for a in self.model.arms),
                                  self.model.payload.parameters()])
        object.__setattr__(self, "p_hat0", _estimate(self.p_hat0, default, "p_hat0"))
        object.__setattr__(self, "q_ref", _check_posture(self.model, self.q_ref))
        names = [f"{a.name}.link{j + 1}.{n}" for a in self.model.arms for j in range(a.n)
                 for n in PARAMETER_NAMES] + [f"p_hat_{n}" for n in PARAMETER_NAMES]
        object.__setattr__(self, "state_names", tuple(names))
        object.__setattr__(self, "_k", step_constants(self.model, self.q_ref))

    def spatial_law(self) -> SpatialLaw | None:
        """`SpatialLaw` of `compute` (None with ``compiled=False`` or a ``squeeze``)."""
        if not self.compiled or self.squeeze is not None:
            return None
        m = self._gamma.size
        return SpatialLaw(LAW_FULL, self._k, float(self.lam), float(self.wq),
                          self._gamma.copy(), bool(self.adapt), 0, np.full(m, -np.inf),
                          False, 0.0)

    def initial_state(self) -> np.ndarray:
        return self.p_hat0.copy()

    def payload_estimate(self, c: np.ndarray) -> np.ndarray:
        return np.asarray(c)[-10:]

    def joint_references(self, s: SpatialState, err) -> tuple:
        """Per arm ``(qd_r, qdd_r, s_k)`` (n_k,) each, for the Slotine-Li errors ``err``
        (`slotine_li_se3`) at state ``s`` (class docstring)."""
        w = s.V[3:]
        out = []
        for k, arm in enumerate(self.model.arms):
            n = arm.n
            q, qd = s.q[k], s.qd[k]
            J, Jd = arm.jacobian(q), arm.jacobian_dot(q, qd)
            G = self.model.grasp_jacobian(k, s.R)
            rho = s.R @ self.model.payload.grasps[k][0]
            Gd = np.zeros((6, 6))
            Gd[:3, 3:] = -skew(cross(w, rho))
            b = G @ err.V_r  # the grasp's reference twist, and its rate
            b_dot = Gd @ err.V_r + G @ err.Vdot_r
            S = np.linalg.inv(J @ J.T)
            Jp = J.T @ S
            N = np.eye(n) - Jp @ J
            if self.q_ref is None:
                z = z_dot = np.zeros(n)
            else:
                z, z_dot = -self.wq * (q - self.q_ref[k]), -self.wq * qd
            Jp_dot = Jd.T @ S - Jp @ (Jd @ J.T + J @ Jd.T) @ S  # d(J^+)/dt
            qd_r = Jp @ b + N @ z
            qdd_r = Jp_dot @ (b - J @ z) + Jp @ (b_dot - Jd @ z) + N @ z_dot
            out.append((qd_r, qdd_r, qd - qd_r))
        return tuple(out)

    def compute(self, t: float, s: SpatialState, c: np.ndarray, ref: SE3Reference
                ) -> ControlOutput:
        if self.compiled and self.squeeze is None:
            return self._compiled_step(s, np.asarray(c, dtype=float), ref)
        lam = self.lam
        err = slotine_li_se3(s, ref, lam)
        Ye = payload_regressor(s.R, s.V, err.V_r, err.Vdot_r - lam * err.s, self.model.gravity)
        c = np.asarray(c)
        f = Ye @ c[-10:]
        K = len(self.model.arms)
        Gt = grasp_transpose(self.model, s)
        if self.squeeze is None:
            W = spatial_least_squares(Gt, f).reshape(K, 6)  # sum_k G_k^T W_k = f
        else:
            W = motion_wrenches(self.model, s, f) + squeeze_wrench(self.model, s, self.squeeze)
        taus, rates, o = [], [], 0
        refs = self.joint_references(s, err)
        for k, (arm, (qd_r, qdd_r, sk)) in enumerate(zip(self.model.arms, refs, strict=True)):
            n = arm.n
            Yk = arm.slotine_li_regressor(s.q[k], s.qd[k], qd_r, qdd_r - lam * sk)
            taus.append(Yk @ c[o:o + 10 * n] + arm.jacobian(s.q[k]).T @ W[k])
            rates.append(-(Yk.T @ sk))
            o += 10 * n
        rates.append(-(Ye.T @ err.s))
        c_dot = np.concatenate(rates) / self._gamma if self.adapt else np.zeros(c.size)
        return ControlOutput(np.concatenate(taus), c_dot, f, err.s)

    def _compiled_step(self, s: SpatialState, c: np.ndarray, ref: SE3Reference
                       ) -> ControlOutput:
        """`compute` in one compiled call from the arms' tables
        (`dualarm.control.spatial_full_kernels.full_adaptive_step`)."""
        k, cont = self._k, contiguous
        qs, qds = joint_arrays(self.model, s, k.ns)
        R = cont(s.R)
        E = R @ ref.R.T
        eR, Jlog = log3_and_jacobian(E)
        tau, c_dot, f, sv = full_adaptive_step(
            *k.tables, qs, qds, k.ns, k.grasp_r, k.q_ref, k.has_ref, float(self.wq),
            cont(s.p), R, cont(s.V), cont(ref.p), cont(ref.V), cont(ref.Vdot), E, eR, Jlog,
            float(self.lam), k.gravity, cont(c), self._gamma, bool(self.adapt))
        return ControlOutput(tau, c_dot, f, sv)

    @property
    def gains(self) -> np.ndarray:
        """The diagonal of Gamma over the whole estimate (links, then the payload)."""
        return self._gamma.copy()
