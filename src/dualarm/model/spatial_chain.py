"""The spatial closed chain: K arms (`SpatialArm`, six or more joints each) rigidly
holding one payload in space, in two formulations that must agree.

Notation (docs/conventions.md, "Spatial arms" and "The spatial closed chain"): the
payload's pose is ``(p_e, R_e)`` (its reference point and axes in the world), its
twist ``V_e = [v_e; w_e]`` (world axes), grasp k at ``rho_k = R_e r_k`` from the
reference point with axes ``R_e R_gk``. Arm k's tool frame coincides with grasp k,
so its twist is ``G_k V_e`` with the grasp Jacobian ``G_k = [[I, -[rho_k]x], [0, I]]``
(the spatial form of the paper's ``J_ek``, eq. 3) and its classical acceleration
``G_k Vdot_e + [w x (w x rho_k); 0]``. ``F_k`` is the wrench (force, moment about
the grasp point, world axes) arm k exerts on the payload; the arm's tool feels
``-F_k`` (eq. 2), and the payload the sum ``sum_k G_k^T F_k`` (eq. 11 in 6-D).

* `reduced_dynamics` (eq. 9 in 6-D): with ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5,
  6 x 6) the payload obeys
  ``(M_e + sum_k G_k^T Q_k G_k) Vdot_e = -b_e + sum_k G_k^T Q_k (J_k M_k^-1 (tau_k - h_k)
  + Jdot_k qd_k - Gdot_k V_e)``, the wrenches follow from eq. (7),
  ``F_k = Q_k (J_k M_k^-1 (tau_k - h_k) + Jdot_k qd_k - Gdot_k V_e - G_k Vdot_e)``, and
  the joints from eq. (1), ``qdd_k = M_k^-1 (tau_k - h_k - J_k^T F_k)``, self-motion
  of redundant arms included.
* `constrained_dynamics`: the same chain as rigid bodies with the grasp constraints
  as Lagrange multipliers (one KKT system in every joint acceleration, the payload's
  acceleration and the wrenches), with Baumgarte stabilisation of the constraint
  drift (``gains``).

Here ``h_k = C_k qd_k + g_k`` and the payload's ``b_e`` holds its gyroscopic and
gravity terms. Both are written with numpy over Pinocchio's arm terms; nothing is
compiled yet.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, WorkspaceError
from .so3 import cross, skew
from .spatial_arm import GRAVITY, SpatialArm, _pin

__all__ = ["SpatialPayload", "SpatialSystem", "SpatialState", "SpatialDynamics", "ArmTerms",
           "skew", "rotation", "exp3", "log3", "log3_rate", "log3_and_jacobian"]


#: Iterations of the closed-chain inverse kinematics from one start, and the starts
#: it tries without seeds (`SpatialSystem.state`).
IK_ITERATIONS = 300
IK_STARTS = 20


def exp3(w: np.ndarray) -> np.ndarray:
    """The rotation ``exp([w]x)`` (Pinocchio's ``exp3``)."""
    return np.array(_pin().exp3(np.asarray(w, dtype=float)))


def log3(R: np.ndarray) -> np.ndarray:
    """The rotation vector of ``R``, its angle in [0, pi] (Pinocchio's ``log3``)."""
    return np.array(_pin().log3(np.asarray(R, dtype=float)))


def log3_rate(R: np.ndarray) -> np.ndarray:
    """``J_l^-1`` (3, 3) at ``R``: ``d log3(R)/dt = J_l^-1 w`` when ``dR/dt = [w]x R``
    (SO(3)'s inverse left Jacobian, Pinocchio's ``Jlog3(R) R^T``)."""
    R = np.asarray(R, dtype=float)
    return np.array(_pin().Jlog3(R)) @ R.T


def log3_and_jacobian(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`log3` of ``R`` (3,) and Pinocchio's ``Jlog3(R)`` (3, 3) (so that `log3_rate`
    is ``Jlog3(R) R^T``)."""
    pin = _pin()
    R = np.asarray(R, dtype=float)
    return np.array(pin.log3(R)), np.array(pin.Jlog3(R))


def _solve_tool_pose(arm: SpatialArm, pt, Rt, seed, tol: float) -> tuple[np.ndarray, float]:
    """Joint angles putting the tool at (pt, Rt) from ``seed``, and the pose error left."""
    q = seed.copy()
    err = np.inf
    for _ in range(IK_ITERATIONS):
        Rq, pq = arm.tool_pose(q)
        e = np.concatenate([pt - pq, log3(Rt @ Rq.T)])
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = arm.jacobian(q)
        far = err > 1e-4
        Jp = J.T @ np.linalg.inv(J @ J.T + (1e-6 if far else 1e-14) * np.eye(6))
        step = Jp @ e
        if far:  # redundancy: self-motion towards the seed; steps of 0.5 rad at most
            step += 0.2 * (np.eye(arm.n) - Jp @ J) @ (seed - q)
            step *= min(1.0, 0.5 / max(float(np.linalg.norm(step)), 1e-300))
        q = np.clip(q + step, arm.q_min, arm.q_max)
    return q, err


@dataclass(frozen=True)
class SpatialPayload:
    """A rigid payload in space.

    Parameters
    ----------
    mass : float
        kg, > 0.
    com : (3,) array_like
        Centre of mass in the body frame (m).
    inertia : (3, 3) array_like
        Inertia tensor about the centre of mass, body axes (kg m^2): symmetric,
        positive definite, its principal moments satisfying the triangle inequality.
    grasps : sequence of ((3,), (3, 3))
        One grasp frame per arm: its origin ``r_k`` and axes ``R_gk`` in the body frame.
    """

    mass: float
    com: tuple
    inertia: tuple
    grasps: tuple

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ParameterError(f"payload mass must be > 0 (kg), got {self.mass!r}")
        I = np.asarray(self.inertia, dtype=float)
        if I.shape != (3, 3) or not np.allclose(I, I.T):
            raise ParameterError("payload inertia must be a symmetric 3 x 3 tensor (kg m^2)")
        ev = np.linalg.eigvalsh(I)
        if ev.min() <= 0 or ev[0] + ev[1] < ev[2] * (1 - 1e-12):
            raise ParameterError(f"payload inertia has principal moments {ev.tolist()}: no "
                                 "rigid body has them (each > 0, any two sum to at least the "
                                 "third)")
        grasps = []
        for k, (r, Rg) in enumerate(self.grasps):
            r = np.asarray(r, dtype=float).reshape(3)
            Rg = np.asarray(Rg, dtype=float)
            if Rg.shape != (3, 3) or not np.allclose(Rg.T @ Rg, np.eye(3), atol=1e-9):
                raise ParameterError(f"payload grasp {k}: axes must be a rotation matrix")
            grasps.append((r, Rg))
        object.__setattr__(self, "grasps", tuple(grasps))
        object.__setattr__(self, "com", np.asarray(self.com, dtype=float).reshape(3))
        object.__setattr__(self, "inertia", I)

    def parameters(self) -> np.ndarray:
        """The 10 inertial parameters ``[m, m c, I_O]`` about the reference point
        (Pinocchio's order, docs/conventions.md), body axes."""
        m, c = self.mass, self.com
        IO = self.inertia + m * (c @ c * np.eye(3) - np.outer(c, c))
        return np.array([m, *(m * c), IO[0, 0], IO[0, 1], IO[1, 1], IO[0, 2], IO[1, 2],
                         IO[2, 2]])


@dataclass(frozen=True)
class SpatialState:
    """The chain's state: every arm's joints and the payload's pose and twist."""

    q: tuple
    qd: tuple
    p: np.ndarray  # (3,) payload reference point (m)
    R: np.ndarray  # (3, 3) payload axes in the world
    V: np.ndarray  # (6,) payload twist [v; w] (world axes)


class ArmTerms(NamedTuple):
    """One arm's terms at a state (`SpatialSystem.arm_terms`): ``M`` (n, n), ``h = C qd
    + g`` (n,), ``J`` (6, n), ``jdot_qd`` (6,), the grasp's ``gdot_v = Gdot V`` (6,),
    ``G`` (6, 6), ``Q = (J M^-1 J^T)^-1`` (6, 6), ``MiJT = M^-1 J^T`` (n, 6) and
    ``drift = Jdot qd - Gdot V - J M^-1 h`` (6,): the tool's acceleration mismatch
    under zero torque; and ``Minv = M^-1`` (n, n)."""

    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    jdot_qd: np.ndarray
    gdot_v: np.ndarray
    G: np.ndarray
    Q: np.ndarray
    MiJT: np.ndarray
    drift: np.ndarray
    Minv: np.ndarray


@dataclass(frozen=True)
class SpatialDynamics:
    """Accelerations and grasp wrenches at one state: ``Vdot`` (6,), ``qdd`` (per arm),
    ``wrenches`` (K, 6): ``F_k``, arm k's wrench on the payload (force, moment about
    the grasp point; world axes)."""

    Vdot: np.ndarray
    qdd: tuple
    wrenches: np.ndarray


@dataclass(frozen=True)
class SpatialSystem:
    """K spatial arms holding one payload (module docstring)."""

    arms: tuple
    payload: SpatialPayload
    gravity: tuple = GRAVITY

    def __post_init__(self) -> None:
        arms = tuple(self.arms)
        if not arms or not all(isinstance(a, SpatialArm) for a in arms):
            raise ParameterError("arms must be one or more SpatialArm")
        if len(self.payload.grasps) != len(arms):
            raise ParameterError(f"the payload has {len(self.payload.grasps)} grasps for "
                                 f"{len(arms)} arms: give one grasp per arm")
        for a in arms:
            if a.n < 6:
                raise ParameterError(f"arm '{a.name}' has {a.n} joints: holding a payload "
                                     "rigidly in space takes at least 6")
        g = np.asarray(self.gravity, dtype=float)
        for a in arms:
            if not np.allclose(a.gravity, g):
                raise ParameterError(f"arm '{a.name}' has gravity {a.gravity.tolist()}, the "
                                     f"system {g.tolist()}: build the arms with the same")
        object.__setattr__(self, "arms", arms)

    # ------------------------------------------------------------------
    def grasp_pose(self, k: int, p, R) -> tuple[np.ndarray, np.ndarray]:
        """Grasp k's origin (3,) and axes (3, 3) in the world at payload pose (p, R)."""
        r, Rg = self.payload.grasps[k]
        return p + R @ r, R @ Rg

    def grasp_jacobian(self, k: int, R) -> np.ndarray:
        """``G_k`` (6, 6): grasp k's twist is ``G_k V_e``."""
        G = np.eye(6)
        G[:3, 3:] = -skew(R @ self.payload.grasps[k][0])
        return G

    def payload_terms(self, R, V) -> tuple[np.ndarray, np.ndarray]:
        """``M_e`` (6, 6) and ``b_e`` (6,) of the payload about its reference point
        (Newton-Euler, world axes): ``M_e Vdot_e + b_e = sum of applied wrenches``."""
        m = self.payload.mass
        c = R @ self.payload.com
        Ic = R @ self.payload.inertia @ R.T
        IO = Ic - m * skew(c) @ skew(c)
        M = np.zeros((6, 6))
        M[:3, :3] = m * np.eye(3)
        M[:3, 3:] = -m * skew(c)
        M[3:, :3] = m * skew(c)
        M[3:, 3:] = IO
        w = V[3:]
        g = np.asarray(self.gravity, dtype=float)
        b = np.concatenate([m * cross(w, cross(w, c)) - m * g,
                            cross(w, IO @ w) - cross(c, m * g)])
        return M, b

    # ------------------------------------------------------------------
    def state(self, p, R, V=None, *, seeds=None, tol: float = 1e-12) -> SpatialState:
        """A consistent state from the payload's pose and twist (default: at rest).

        Every arm's joints solve its tool pose = grasp pose by damped Gauss-Newton
        steps on the pose error (position, rotation vector), within the joint limits;
        a redundant arm's self-motion is pulled towards its seed. From ``seeds[k]``,
        or, without seeds, from the arm's ``ready`` posture and then up to
        `IK_STARTS` - 1 starts drawn within the limits (a fixed random sequence, so
        the same pose gives the same branch). The rates are ``qd_k = J_k^+ G_k V``
        (the least-norm ones for a redundant arm).
        """
        p = np.asarray(p, dtype=float)
        R = np.asarray(R, dtype=float)
        V = np.zeros(6) if V is None else np.asarray(V, dtype=float).reshape(6)
        qs, qds = [], []
        for k, arm in enumerate(self.arms):
            pt, Rt = self.grasp_pose(k, p, R)
            if seeds is not None:
                starts = [np.asarray(seeds[k], dtype=float)]
            else:
                rng = np.random.default_rng(0)
                starts = [arm.ready] + [
                    arm.random_configuration(rng) for _ in range(IK_STARTS - 1)]
            best = (np.inf, starts[0])
            for seed in starts:
                q, err = _solve_tool_pose(arm, pt, Rt, seed, tol)
                if err < best[0]:
                    best = (err, q)
                if err < tol:
                    break
            err, q = best
            if not err < tol:
                raise WorkspaceError(f"arm '{arm.name}' does not reach grasp {k} at payload "
                                     f"pose p = {np.round(p, 4).tolist()} within its joint "
                                     f"limits (smallest tool pose error {err:.3g} from "
                                     f"{len(starts)} starts); move the payload or the base")
            J = arm.jacobian(q)
            qds.append(np.linalg.pinv(J) @ (self.grasp_jacobian(k, R) @ V))
            qs.append(q)
        return SpatialState(tuple(qs), tuple(qds), p.copy(), R.copy(), V.copy())

    def closure_residual(self, s: SpatialState) -> np.ndarray:
        """Per arm (K, 12): tool position and rotation-vector errors against its
        grasp, and tool twist minus the grasp's."""
        out = []
        for k, arm in enumerate(self.arms):
            pt, Rt = self.grasp_pose(k, s.p, s.R)
            Rq, pq = arm.tool_pose(s.q[k])
            out.append(np.concatenate([pq - pt, log3(Rq @ Rt.T),
                                       arm.jacobian(s.q[k]) @ s.qd[k]
                                       - self.grasp_jacobian(k, s.R) @ s.V]))
        return np.array(out)

    def arm_terms(self, s: SpatialState) -> tuple[ArmTerms, ...]:
        """Every arm's terms at state ``s`` (`ArmTerms`), in arm order."""
        out = []
        for k, arm in enumerate(self.arms):
            q, qd = s.q[k], s.qd[k]
            M = arm.mass_matrix(q)
            h = arm.inverse_dynamics(q, qd, np.zeros(arm.n))  # C qd + g
            J = arm.jacobian(q)
            Minv = np.linalg.inv(M)
            MiJT = Minv @ J.T
            rho = s.R @ self.payload.grasps[k][0]
            w = s.V[3:]
            gdot_v = np.concatenate([cross(w, cross(w, rho)), np.zeros(3)])
            jdot_qd = arm.jacobian_dot_qd(q, qd)
            out.append(ArmTerms(M, h, J, jdot_qd, gdot_v, self.grasp_jacobian(k, s.R),
                                np.linalg.inv(J @ MiJT), MiJT,
                                jdot_qd - gdot_v - MiJT.T @ h, Minv))
        return tuple(out)

    def torque_map(self, s: SpatialState, terms: tuple[ArmTerms, ...] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(E (6, N), A (6, 6), w0 (6,))`` with eq. (9) in 6-D written as
        ``A Vdot_e + w0 = E tau``: ``A = M_e + sum_k G_k^T Q_k G_k``,
        ``E = [A_1 ... A_K]`` with ``A_k = G_k^T Q_k J_k M_k^-1`` (how arm k's torques
        reach the payload) and ``w0 = b_e - sum_k G_k^T Q_k drift_k``. ``terms``: this
        state's `arm_terms`, if already computed."""
        terms = self.arm_terms(s) if terms is None else terms
        Me, be = self.payload_terms(s.R, s.V)
        A = Me.copy()
        w0 = be.copy()
        cols = []
        for t in terms:
            GQ = t.G.T @ t.Q
            A += GQ @ t.G
            w0 -= GQ @ t.drift
            cols.append(GQ @ t.MiJT.T)
        return np.hstack(cols), A, w0

    def reduced_dynamics(self, s: SpatialState, tau) -> SpatialDynamics:
        """Eq. (9) in 6-D (module docstring, `torque_map`); ``tau`` one array per arm."""
        terms = self.arm_terms(s)
        E, A, w0 = self.torque_map(s, terms)
        tau_all = np.concatenate([np.asarray(t, dtype=float) for t in tau])
        Vdot = np.linalg.solve(A, E @ tau_all - w0)
        qdd, F, o = [], [], 0
        for t in terms:
            n = t.M.shape[0]
            tk = tau_all[o:o + n]
            o += n
            # eq. (7): F_k = Q_k (J_k M_k^-1 tau_k + drift_k - G_k Vdot); eq. (1) for qdd_k
            Fk = t.Q @ (t.MiJT.T @ tk + t.drift - t.G @ Vdot)
            F.append(Fk)
            qdd.append(t.Minv @ (tk - t.h - t.J.T @ Fk))
        return SpatialDynamics(Vdot, tuple(qdd), np.array(F))

    def compiled(self, gains=(0.0, 0.0)):
        """This system's dynamics in one compiled call each
        (`dualarm.model.spatial_compiled.CompiledChain`): ``compiled().dynamics(s, tau)``
        is `reduced_dynamics` (to rounding) at a small fraction of its cost, and
        ``compiled().derivative(y, tau)`` is `derivative`. ``gains``: Baumgarte gains
        ``(k_v, k_p)`` on the grasps, as `constrained_dynamics`'s. Build it once and
        keep it: building reads the arms' tables."""
        from .spatial_compiled import CompiledChain

        return CompiledChain(self, tuple(float(g) for g in gains))

    def constrained_dynamics(self, s: SpatialState, tau, gains=(0.0, 0.0)) -> SpatialDynamics:
        """The arms and the payload as separate bodies, the grasps as constraints
        (Lagrange multipliers ``F_k``): one KKT system. ``gains = (k_v, k_p)`` add
        Baumgarte stabilisation ``- k_v e' - k_p e`` of each grasp's pose error ``e``."""
        K = len(self.arms)
        n = [a.n for a in self.arms]
        N = sum(n)
        size = N + 6 + 6 * K
        A = np.zeros((size, size))
        b = np.zeros(size)
        Me, be = self.payload_terms(s.R, s.V)
        A[N:N + 6, N:N + 6] = Me
        b[N:N + 6] = -be
        res = self.closure_residual(s) if any(gains) else None
        o = 0
        for k, at in enumerate(self.arm_terms(s)):
            M, h, J, G = at.M, at.h, at.J, at.G
            t = np.asarray(tau[k], dtype=float)
            r = N + 6 + 6 * k
            A[o:o + n[k], o:o + n[k]] = M
            A[o:o + n[k], r:r + 6] = J.T  # the payload's wrench on the arm, -F_k
            b[o:o + n[k]] = t - h
            A[N:N + 6, r:r + 6] = -G.T  # and the arm's on the payload, F_k
            # J_k qdd_k - G_k Vdot = Gdot_k V - Jdot_k qd_k (- stabilisation)
            A[r:r + 6, o:o + n[k]] = J
            A[r:r + 6, N:N + 6] = -G
            b[r:r + 6] = at.gdot_v - at.jdot_qd
            if res is not None:
                b[r:r + 6] -= gains[0] * res[k, 6:] + gains[1] * res[k, :6]
            o += n[k]
        x = np.linalg.solve(A, b)
        qdd, o = [], 0
        for nk in n:
            qdd.append(x[o:o + nk])
            o += nk
        return SpatialDynamics(x[N:N + 6], tuple(qdd), x[N + 6:].reshape(K, 6))

    def energy(self, s: SpatialState) -> float:
        """Kinetic plus gravitational potential energy of arms and payload (J)."""
        Me, _ = self.payload_terms(s.R, s.V)
        g = np.asarray(self.gravity, dtype=float)
        E = 0.5 * s.V @ Me @ s.V - self.payload.mass * g @ (s.p + s.R @ self.payload.com)
        for k, arm in enumerate(self.arms):
            E += arm.kinetic_energy(s.q[k], s.qd[k]) + arm.potential_energy(s.q[k])
        return float(E)

    # ------------------------------------------------------------------
    def pack(self, s: SpatialState) -> np.ndarray:
        """``[q..., qd..., p, R (row by row), V]`` as one vector (for integrators)."""
        return np.concatenate([*s.q, *s.qd, s.p, s.R.ravel(), s.V])

    def unpack(self, y: np.ndarray) -> SpatialState:
        n = [a.n for a in self.arms]
        N = sum(n)
        q, qd, o = [], [], 0
        for nk in n:
            q.append(y[o:o + nk])
            qd.append(y[N + o:N + o + nk])
            o += nk
        return SpatialState(tuple(q), tuple(qd), y[2 * N:2 * N + 3],
                            y[2 * N + 3:2 * N + 12].reshape(3, 3), y[2 * N + 12:2 * N + 18])

    def derivative(self, y: np.ndarray, tau, gains=(0.0, 0.0)) -> np.ndarray:
        """``dy/dt`` of `pack`'s vector under ``tau`` (the constrained formulation)."""
        s = self.unpack(y)
        return self.rate(s, self.constrained_dynamics(s, tau, gains))

    def rate(self, s: SpatialState, d: SpatialDynamics) -> np.ndarray:
        """``dy/dt`` of `pack`'s vector at state ``s`` with accelerations ``d``:
        ``[qd, qdd, v, dR/dt = [w]x R, Vdot]``."""
        return np.concatenate([*s.qd, *d.qdd, s.V[:3], (skew(s.V[3:]) @ s.R).ravel(), d.Vdot])


def rotation(rx: float = 0.0, ry: float = 0.0, rz: float = 0.0) -> np.ndarray:
    """``exp([r]x)`` for a rotation vector ``r`` (rad)."""
    return exp3(np.array([rx, ry, rz], dtype=float))
