"""The payload as a rigid body in 6-D: its Coriolis matrix and its 10-parameter
regressor, linear in the parameters, for the spatial adaptive controllers.

The spatial form of eq. (10): the payload about its reference point, in world axes
(docs/conventions.md, "Spatial adaptive control"), obeys
``M_e(R) Vdot + C_e(R, V) V + g_e(R) = sum_k G_k^T F_k`` with the parameters
``p = [m, m c, I_O]`` of `SpatialPayload.parameters` (body axes, Pinocchio's
order; ``I_O`` the inertia about the reference point). Writing ``h = m R c`` and
``I = R I_O R^T`` (world axes), ``M_e = [[m I3, -[h]x], [[h]x, I]]`` and the
Coriolis matrix chosen here is

    C_e = [[0,                       -([w x h]x + [w]x [h]x) / 2],
           [([w x h]x + [h]x [w]x) / 2, ([w]x I - I [w]x - [I w]x - [v x h]x) / 2]]

It gives ``C_e V = [w x (w x h); w x I w]`` (Newton-Euler's velocity terms) and
``dM_e/dt - 2 C_e`` skew-symmetric (``C_e = dM_e/dt / 2 + S`` with ``S`` skew),
the property Slotine-Li's proof needs (eq. 13). Gravity: ``g_e = [-m g; -h x g]``.
The regressor ``Y(R, V, V_r, a)`` (6, 10) has
``Y p = M_e a + C_e(R, V) V_r + g_e`` (`payload_regressor`).
"""

from __future__ import annotations

import numpy as np

from .so3 import cross
from .so3 import skew as _skew

__all__ = ["payload_regressor", "payload_mass_matrix", "payload_coriolis", "payload_gravity",
           "inertia_matrix", "pseudo_inertia", "PSEUDO_INERTIA_BASIS"]


def _inertia_columns(x) -> np.ndarray:
    """``L(x)`` (3, 6) with ``I x = L(x) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``."""
    return np.array([[x[0], x[1], 0.0, x[2], 0.0, 0.0],
                     [0.0, x[0], x[1], 0.0, x[2], 0.0],
                     [0.0, 0.0, 0.0, x[0], x[1], x[2]]])


def inertia_matrix(p) -> np.ndarray:
    """The 3 x 3 inertia tensor of the parameters ``p`` (10,) (body axes)."""
    return np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])


def _world(p, R) -> tuple[float, np.ndarray, np.ndarray]:
    p = np.asarray(p, dtype=float)
    return float(p[0]), R @ p[1:4], R @ inertia_matrix(p) @ R.T


def payload_mass_matrix(p, R) -> np.ndarray:
    """``M_e`` (6, 6) of the parameters ``p`` (10,) at orientation ``R``."""
    m, h, I = _world(p, R)
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[:3, 3:] = -_skew(h)
    M[3:, :3] = _skew(h)
    M[3:, 3:] = I
    return M


def payload_coriolis(p, R, V) -> np.ndarray:
    """``C_e(R, V)`` (6, 6) (module docstring): ``dM_e/dt - 2 C_e`` skew."""
    m, h, I = _world(p, R)
    v, w = V[:3], V[3:]
    Sw, Sh, Swh = _skew(w), _skew(h), _skew(cross(w, h))
    C = np.zeros((6, 6))
    C[:3, 3:] = -0.5 * (Swh + Sw @ Sh)
    C[3:, :3] = 0.5 * (Swh + Sh @ Sw)
    C[3:, 3:] = 0.5 * (Sw @ I - I @ Sw - _skew(I @ w) - _skew(cross(v, h)))
    return C


def payload_gravity(p, R, gravity) -> np.ndarray:
    """``g_e = [-m g; -h x g]`` (6,): the wrench that holds the payload against gravity."""
    m, h, _ = _world(p, R)
    g = np.asarray(gravity, dtype=float)
    return np.concatenate([-m * g, -cross(h, g)])


def payload_regressor(R, V, V_r, a, gravity) -> np.ndarray:
    """``Y (6, 10)`` with ``Y p = M_e a + C_e(R, V) V_r + g_e`` (module docstring).

    Parameters
    ----------
    R : (3, 3) array
        The payload's orientation.
    V, V_r, a : (6,) arrays
        Its twist, a reference twist and an acceleration ``[a_v; a_w]`` (world axes).
    gravity : (3,) array
    """
    Rt = R.T
    v, w = Rt @ V[:3], Rt @ V[3:]
    vr, wr = Rt @ V_r[:3], Rt @ V_r[3:]
    av, aw = Rt @ a[:3], Rt @ a[3:]
    g = Rt @ np.asarray(gravity, dtype=float)
    Sw, Swr, Sv = _skew(w), _skew(wr), _skew(v)
    Y = np.zeros((6, 10))  # body axes first
    Y[:3, 0] = av - g
    Y[:3, 1:4] = _skew(aw) + 0.5 * (Swr @ Sw + Sw @ Swr)
    Y[3:, 1:4] = (-_skew(av) - 0.5 * (_skew(vr) @ Sw + _skew(cross(w, vr)))
                  + 0.5 * Swr @ Sv + _skew(g))
    Y[3:, 4:] = (_inertia_columns(aw) + 0.5 * (Sw @ _inertia_columns(wr)
                 - _inertia_columns(cross(w, wr)) + Swr @ _inertia_columns(w)))
    Y[:3] = R @ Y[:3]
    Y[3:] = R @ Y[3:]
    return Y


def pseudo_inertia(p) -> np.ndarray:
    """The pseudo-inertia matrix (4, 4) of the parameters ``p`` (10,):
    ``[[tr(I) / 2 * 1 - I, h], [h^T, m]]`` with ``h = m c`` and ``I`` the inertia about
    the body frame's origin (Wensing, Kim and Slotine, IEEE RA-L 2017). ``p`` is a
    rigid body's (a positive mass with a positive-definite inertia about its c.m.
    that meets the triangle inequalities) exactly when this matrix is positive
    definite; it is linear in ``p``: ``sum_i p_i PSEUDO_INERTIA_BASIS[i]``."""
    p = np.asarray(p, dtype=float)
    I = inertia_matrix(p)
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = p[1:4]
    J[3, 3] = p[0]
    return J


#: ``d pseudo_inertia(p) / d p_i`` (10, 4, 4): the pseudo-inertia is linear in ``p``.
PSEUDO_INERTIA_BASIS = np.array([pseudo_inertia(e) for e in np.eye(10)])
