"""Internal wrenches of the spatial grasp: the part of the arms' grasp wrenches that
loads the payload without moving it, and its regulation (docs/conventions.md,
"Spatial control"), the 6-D counterpart of `dualarm.control.distribution`'s
`InternalForce` rule.

The arms exert wrenches ``F_k = [force; moment]`` on the payload at the grasp
points (world axes); their net effect about the payload's reference point is
``G^T F = sum_k G_k^T F_k`` (eq. 9's right side, ``G_k`` the grasp Jacobians).
The internal part of ``F`` (6K,) is its part in the null space of ``G^T``. The
complement, the part that moves the payload, is ``G_W^+ G^T F`` with
``G_W^+ = W^-1 G (G^T W^-1 G)^-1`` and the metric
``W = blockdiag(I_3, I_3 / l^2)`` per grasp, ``l^2`` the mean squared distance of
the grasp points from their centroid: its grasp forces form a rigid field
``a + b x r_k`` (no component along a line joining two grasp points) and its grasp
moments are equal, so all squeeze and all opposed twisting is internal. The two
parts are ``W``-orthogonal.
"""

from __future__ import annotations

import numpy as np

from ..model.spatial_chain import SpatialState, SpatialSystem

__all__ = ["grasp_transpose", "internal_wrench", "internal_rows", "motion_wrenches",
           "squeeze_wrench", "internal_target"]


def grasp_transpose(model: SpatialSystem, s: SpatialState) -> np.ndarray:
    """``G^T = [G_1^T ... G_K^T]`` (6, 6K): the grasp wrenches' net wrench on the
    payload about its reference point."""
    return np.hstack([model.grasp_jacobian(k, s.R).T for k in range(len(model.arms))])


def _metric_inverse(model: SpatialSystem, s: SpatialState) -> np.ndarray:
    """``W^-1`` (6K,) as a diagonal (module docstring)."""
    r = np.array([s.R @ g[0] for g in model.payload.grasps])
    l2 = float(np.mean(np.sum((r - r.mean(axis=0)) ** 2, axis=1)))
    l2 = l2 if l2 > 0 else 1.0  # one grasp (or all at one point): no internal part
    return np.tile(np.r_[np.ones(3), np.full(3, l2)], len(model.arms))


def motion_wrenches(model: SpatialSystem, s: SpatialState, f: np.ndarray) -> np.ndarray:
    """The grasp wrenches (K, 6) with net wrench ``f`` (6,) and no internal part:
    ``G_W^+ f`` (module docstring)."""
    Gt = grasp_transpose(model, s)
    Wi = _metric_inverse(model, s)
    F = Wi * (Gt.T @ np.linalg.solve((Gt * Wi) @ Gt.T, f))
    return F.reshape(len(model.arms), 6)


def internal_wrench(model: SpatialSystem, s: SpatialState, F) -> np.ndarray:
    """The internal part (K, 6) of the grasp wrenches ``F`` (K, 6) the arms exert on
    the payload: ``F - G_W^+ G^T F``."""
    F = np.asarray(F, dtype=float).reshape(len(model.arms), 6)
    return F - motion_wrenches(model, s, grasp_transpose(model, s) @ F.ravel())


def internal_rows(model: SpatialSystem, s: SpatialState) -> np.ndarray:
    """``B`` (6K - 6, 6K) of full row rank with ``B F = 0`` exactly when ``F`` has no
    internal part: ``B = N^T W``, ``N`` an orthonormal basis of the null space of
    ``G^T``. So ``B F = B F_I`` says that ``F``'s internal part is ``F_I``'s."""
    Gt = grasp_transpose(model, s)
    N = np.linalg.svd(Gt)[2][6:].T
    return N.T / _metric_inverse(model, s)


def squeeze_wrench(model: SpatialSystem, s: SpatialState, squeeze: float) -> np.ndarray:
    """Grasp wrenches (2, 6) that squeeze a two-arm grasp by ``squeeze`` N: the forces
    ``+squeeze u`` at grasp 1 and ``-squeeze u`` at grasp 2, ``u`` the unit vector
    from grasp 1 to grasp 2 (positive: the arms push the grasps towards each other);
    zero moments. They are internal (no net wrench)."""
    F = np.zeros((len(model.arms), 6))
    if squeeze == 0:
        return F
    if len(model.arms) != 2:
        raise ValueError(f"a squeeze is defined for two arms, the model has "
                         f"{len(model.arms)}; use squeeze = 0 (no internal wrench)")
    d = s.R @ (model.payload.grasps[1][0] - model.payload.grasps[0][0])
    u = d / np.linalg.norm(d)
    F[0, :3], F[1, :3] = squeeze * u, -squeeze * u
    return F


def internal_target(model: SpatialSystem, s: SpatialState, squeeze: float | None):
    """``(B, F_I)`` for `dualarm.control.spatial.redundant_least_squares`'s internal
    rows (`internal_rows`, `squeeze_wrench`), or None without regulation."""
    if squeeze is None or len(model.arms) < 2:
        return None
    return internal_rows(model, s), squeeze_wrench(model, s, squeeze)
