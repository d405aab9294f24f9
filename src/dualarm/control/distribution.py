"""Force distribution: from a commanded payload wrench to joint torques (section 4).

The arms' torques act on the payload through eq. (11),
``f_e = sum_k A_k^T tau_k`` with ``A_k^T = J_ek^T Q_k J_k M_k^-1`` built from
the *model's* arm parameters. With more torques than payload coordinates the
split is a choice; three rules are offered:

* `LeastSquares`: eq. (15) for K arms, the minimum of ``1/2 sum |tau_k|^2``
  (eq. 14): ``tau_k = A_k (sum_j A_j^T A_j)^-1 f_ec``.
* `WeightedLeastSquares`: the minimum of ``1/2 sum tau^T W tau`` for a
  positive weight per joint: ``tau_k = W_k^-1 A_k (sum_j A_j^T W_j^-1 A_j)^-1 f_ec``.
* `InternalForce`: the torques that, in the model, give the payload the
  wrench ``f_ec`` *and* a commanded internal wrench (zero by default: a
  non-squeezing distribution in the spirit of Walker, Freeman and Marcus,
  IJRR 1991).

Internal wrench. The arms exert wrenches ``w_k = -f_k`` (``(fx, fy, moment)``,
world frame, at the grasp points) on the payload; their net effect is
``G w = sum_k J_ek^T w_k``. The internal wrench is the part of ``w`` in the
null space of ``G``: it loads the payload without moving it. The complement
used here (the motion-inducing part) is ``G_W^+ G w`` with the metric
``W = blockdiag(diag(1, 1, 1/l^2))``, ``l^2`` the mean squared distance of the
grasp points from their centroid. Its grasp forces form a rigid field
``a + b R90 r_k``, which has no component along any line joining two grasp
points, and its grasp moments are equal: all squeeze and all opposed twisting
is in the internal part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..model.system import CooperativeSystem, CoopState
from . import dispatch
from . import kernels as ck

__all__ = [
    "LeastSquares",
    "WeightedLeastSquares",
    "InternalForce",
    "internal_wrench",
    "squeeze",
    "distribute",
]


@dataclass(frozen=True)
class LeastSquares:
    """Minimum-norm joint torques, eq. (15) generalised to K arms."""

    def pack(self, system: CooperativeSystem) -> tuple:
        """``(rule code, weights (N,), target (K, 3))``: the rule as `LawRecord` fields."""
        N = sum(system.n_joints)
        return ck.DIST_LS, np.ones(N), np.zeros((system.n_arms, 3))


@dataclass(frozen=True)
class WeightedLeastSquares:
    """Minimum of ``1/2 sum_i w_i tau_i^2`` over the joints of all arms.

    Parameters
    ----------
    weights : array_like, shape (N,)
        One positive weight per joint, arm by arm (larger: that joint works less).
    """

    weights: tuple[float, ...]

    def __post_init__(self) -> None:
        w = np.array(self.weights, dtype=float).reshape(-1)
        if not (np.all(np.isfinite(w)) and np.all(w > 0)):
            raise ValueError(f"WeightedLeastSquares weights must all be > 0, got {w.tolist()}")
        object.__setattr__(self, "weights", tuple(float(v) for v in w))

    def pack(self, system: CooperativeSystem) -> tuple:
        """``(rule code, weights (N,), target (K, 3))``: the rule as `LawRecord` fields."""
        N = sum(system.n_joints)
        if len(self.weights) != N:
            raise ValueError(
                f"WeightedLeastSquares needs {N} weights (one per joint, "
                f"{list(system.n_joints)} per arm), got {len(self.weights)}"
            )
        return ck.DIST_WLS, np.array(self.weights), np.zeros((system.n_arms, 3))


@dataclass(frozen=True)
class InternalForce:
    """Torques giving the payload ``f_ec`` and a commanded internal wrench.

    Parameters
    ----------
    target : array_like, shape (K, 3), optional
        Desired arm-on-payload wrenches whose internal part is to be produced
        (only that part matters); default zero (non-squeezing). For two arms
        holding a bar, ``target = [[0, -s, 0], [0, s, 0]]`` with grasps at
        ``(0, +l)`` and ``(0, -l)`` squeezes it with force ``s``.

    Notes
    -----
    The rule predicts the payload acceleration from the controller's model
    (its arms and its payload parameters); the commanded internal wrench is
    met exactly when that model is exact.
    """

    target: tuple[tuple[float, float, float], ...] | None = None

    def pack(self, system: CooperativeSystem) -> tuple:
        """``(rule code, weights (N,), target (K, 3))``: the rule as `LawRecord` fields."""
        K = system.n_arms
        N = sum(system.n_joints)
        if self.target is None:
            return ck.DIST_INTERNAL, np.ones(N), np.zeros((K, 3))
        t = np.array(self.target, dtype=float)
        if t.shape != (K, 3):
            raise ValueError(f"InternalForce target must have shape ({K}, 3), got {t.shape}")
        return ck.DIST_INTERNAL, np.ones(N), t


Rule = LeastSquares | WeightedLeastSquares | InternalForce


def _grasp_jacobians(system: CooperativeSystem, theta: float) -> np.ndarray:
    return np.array([system.payload.grasp_jacobian(k, theta) for k in range(system.n_arms)])


def internal_wrench(system: CooperativeSystem, state: CoopState, wrenches: ArrayLike) -> np.ndarray:
    """Internal part of the wrenches the arms exert on the payload, (K, 3).

    Parameters
    ----------
    system, state
        The payload angle sets the grasp geometry.
    wrenches : array_like, shape (K, 3)
        ``f_k``, the wrenches the payload exerts on the arms (as returned by
        `CooperativeSystem.forward_dynamics`); the arms exert ``-f_k``.
    """
    f = np.asarray(wrenches, dtype=float).reshape(system.n_arms, 3)
    Je = _grasp_jacobians(system, state.x[2])
    l2 = ck.grasp_metric_length2(system.arrays.grasp, state.x[2])
    return ck.internal_part(Je, l2, -f)


def squeeze(system: CooperativeSystem, state: CoopState, internal: ArrayLike) -> float:
    """Squeeze force of a two-arm grasp (N): positive when the internal forces
    push the grasp points towards each other (compression of the payload).

    ``(F_1 - F_2) . u / 2`` with ``u`` the unit vector from grasp 1 to grasp 2
    and ``F_k`` the internal forces (first two columns of ``internal``).
    """
    if system.n_arms != 2:
        raise ValueError("squeeze is defined for two arms; use internal_wrench for K arms")
    w = np.asarray(internal, dtype=float).reshape(2, 3)
    p0 = system.payload.grasp_pose(0, state.x)[:2]
    p1 = system.payload.grasp_pose(1, state.x)[:2]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    return float(0.5 * (w[0, :2] - w[1, :2]) @ u)


def distribute(
    model: CooperativeSystem,
    state: CoopState,
    f_ec: ArrayLike,
    rule: Rule = LeastSquares(),
    *,
    payload_parameters: ArrayLike | None = None,
) -> np.ndarray:
    """Joint torques (N,) that realise the payload wrench ``f_ec`` in the model.

    Parameters
    ----------
    model : CooperativeSystem
        The controller's knowledge of the arms (and of the payload, for the
        internal-force rule); may differ from the plant.
    state : CoopState
        Measured joint and payload state.
    f_ec : array_like, shape (3,)
        Commanded payload wrench (eq. 12).
    rule : LeastSquares, WeightedLeastSquares or InternalForce
    payload_parameters : array_like, shape (4,), optional
        Payload model ``p_e`` for the internal-force rule (default: the
        model's payload).
    """
    kind, weights, target = rule.pack(model)
    S = model.arrays
    pe = model.payload.parameters if payload_parameters is None else np.asarray(
        payload_parameters, dtype=float)
    terms = dispatch.model_terms_links(S, state.x, state.xd, state.q_all, state.qd_all)
    tau, status = dispatch.distribute(S, terms, np.ascontiguousarray(pe, dtype=float),
                                      float(state.x[2]), float(state.xd[2]),
                                      np.asarray(f_ec, dtype=float).copy(), kind, weights,
                                      target)
    if status != 0:
        raise np.linalg.LinAlgError(
            "force distribution failed: an arm's Jacobian or mobility tensor is singular")
    return tau
