"""Appendix A closed forms for 3-link arms, and the regressor form.

The paper writes the dynamics of a planar 3-link arm with five parameters
``p_arm = [p1, ..., p5]`` (Appendix A, "arm equations of motion"):

* ``M(q)`` with erratum 1 (the last term of M11 is ``2 l1 p5 cos(q2+q3)``);
* ``g = C_A(q) w2`` with the squared *absolute* link rates
  ``w2 = [w1^2, (w1+w2)^2, (w1+w2+w3)^2]`` (``C_A`` is the paper's matrix; it
  is not a Coriolis matrix in the sense of ``dM/dt - 2C`` skew);
* a Coriolis matrix ``C(q, qd)`` from Christoffel symbols of the closed-form
  M, which is what adaptive control needs.

Every function here is linear in ``p``; `regressor` uses that to return ``Y``
with ``Y(q, qd, v, a) p = M(q) a + C(q, qd) v``.

The paper references the c.m. and inertia of links 1-2 to their distal joint
(``x_cm`` negative) and those of link 3 to the wrist; `arm_parameters`
converts any `Arm` to those references and evaluates the printed formulas.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .arm import Arm

__all__ = [
    "arm_parameters",
    "mass_matrix",
    "mass_matrix_derivative",
    "paper_coriolis_matrix",
    "coriolis_force",
    "coriolis_matrix",
    "regressor",
]

N_PARAMS = 5


def _require_3link(arm: Arm) -> None:
    if arm.n != 3:
        raise ValueError(f"arm '{arm.name}': Appendix A closed forms need 3 links, it has {arm.n}")


def arm_parameters(arm: Arm) -> np.ndarray:
    """The five Appendix A parameters ``p_arm = [p1, ..., p5]``, shape (5,).

    Evaluates the printed formulas in the paper's own variables: ``i1, i2``
    about the distal joints, ``i3`` about the wrist, ``x_cm1, x_cm2`` from the
    distal joints and ``x_cm3`` from the wrist::

        p1 = i1 + i2 + i3 + l1^2 (m1 + m2 + m3) + 2 l1 m1 x_cm1
             + l2^2 (m2 + m3) + 2 l2 m2 x_cm2
        p2 = i2 + i3 + l2^2 (m2 + m3) + 2 l2 m2 x_cm2
        p3 = i3
        p4 = m2 x_cm2 + l2 (m2 + m3)
        p5 = m3 x_cm3
    """
    _require_3link(arm)
    l1, l2, _ = (lk.length for lk in arm.links)
    m1, m2, m3 = (lk.mass for lk in arm.links)
    lk1, lk2, lk3 = arm.links
    # distal-referenced c.m. and inertia of links 1-2
    x1 = lk1.com_proximal - lk1.length
    x2 = lk2.com_proximal - lk2.length
    i1 = lk1.inertia_com + m1 * x1 * x1
    i2 = lk2.inertia_com + m2 * x2 * x2
    # wrist-referenced link 3
    x3 = lk3.com_proximal
    i3 = lk3.inertia_com + m3 * x3 * x3
    p1 = (i1 + i2 + i3 + l1**2 * (m1 + m2 + m3) + 2 * l1 * m1 * x1
          + l2**2 * (m2 + m3) + 2 * l2 * m2 * x2)
    p2 = i2 + i3 + l2**2 * (m2 + m3) + 2 * l2 * m2 * x2
    p3 = i3
    p4 = m2 * x2 + l2 * (m2 + m3)
    p5 = m3 * x3
    return np.array([p1, p2, p3, p4, p5])


def _l12(lengths: ArrayLike) -> tuple[float, float]:
    L = np.asarray(lengths, dtype=float).reshape(-1)
    return float(L[0]), float(L[1])


def _trig(q):
    q = np.asarray(q, dtype=float)
    return (math.sin(q[1]), math.cos(q[1]), math.sin(q[2]), math.cos(q[2]),
            math.sin(q[1] + q[2]), math.cos(q[1] + q[2]))


def mass_matrix(p: ArrayLike, lengths: ArrayLike, q: ArrayLike) -> np.ndarray:
    """Appendix A mass matrix ``M(q)`` (3, 3), with erratum 1 in M11.

    Parameters
    ----------
    p : array_like, shape (5,)
        ``p_arm``.
    lengths : array_like, shape (2,) or (3,)
        ``l1, l2`` (a third entry is ignored).
    q : array_like, shape (3,)
    """
    p1, p2, p3, p4, p5 = np.asarray(p, dtype=float)
    l1, l2 = _l12(lengths)
    s2, c2, s3, c3, s23, c23 = _trig(q)
    m11 = p1 + 2 * l1 * p4 * c2 + 2 * l2 * p5 * c3 + 2 * l1 * p5 * c23  # erratum 1
    m12 = p2 + l1 * p4 * c2 + 2 * l2 * p5 * c3 + l1 * p5 * c23
    m13 = p3 + l2 * p5 * c3 + l1 * p5 * c23
    m22 = p2 + 2 * l2 * p5 * c3
    m23 = p3 + l2 * p5 * c3
    m33 = p3
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])


def mass_matrix_derivative(p: ArrayLike, lengths: ArrayLike, q: ArrayLike) -> np.ndarray:
    """``D[l] = dM/dq_l`` of the closed-form M, shape (3, 3, 3)."""
    _, _, _, p4, p5 = np.asarray(p, dtype=float)
    l1, l2 = _l12(lengths)
    s2, c2, s3, c3, s23, c23 = _trig(q)
    D = np.zeros((3, 3, 3))
    # d/dq2
    D[1, 0, 0] = -2 * l1 * p4 * s2 - 2 * l1 * p5 * s23
    D[1, 0, 1] = -l1 * p4 * s2 - l1 * p5 * s23
    D[1, 0, 2] = -l1 * p5 * s23
    # d/dq3
    D[2, 0, 0] = -2 * l2 * p5 * s3 - 2 * l1 * p5 * s23
    D[2, 0, 1] = -2 * l2 * p5 * s3 - l1 * p5 * s23
    D[2, 0, 2] = -l2 * p5 * s3 - l1 * p5 * s23
    D[2, 1, 1] = -2 * l2 * p5 * s3
    D[2, 1, 2] = -l2 * p5 * s3
    for l in range(3):
        D[l] = np.triu(D[l]) + np.triu(D[l], 1).T
    return D


def paper_coriolis_matrix(p: ArrayLike, lengths: ArrayLike, q: ArrayLike) -> np.ndarray:
    """The paper's Appendix A matrix ``C_A(q)`` (3, 3): ``g = C_A w2``.

    ``w2`` holds the squared absolute link rates (see `coriolis_force`).
    """
    _, _, _, p4, p5 = np.asarray(p, dtype=float)
    l1, l2 = _l12(lengths)
    s2, c2, s3, c3, s23, c23 = _trig(q)
    return np.array([
        [l1 * (p4 * s2 + p5 * s23), l2 * p5 * s3 - l1 * p4 * s2, -p5 * (l2 * s3 + l1 * s23)],
        [l1 * (p4 * s2 + p5 * s23), l2 * p5 * s3, -l2 * p5 * s3],
        [l1 * p5 * s23, l2 * p5 * s3, 0.0],
    ])


def coriolis_force(p: ArrayLike, lengths: ArrayLike, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
    """Appendix A ``g = C_A(q) [w1^2, (w1+w2)^2, (w1+w2+w3)^2]``, shape (3,)."""
    qd = np.asarray(qd, dtype=float)
    w = np.cumsum(qd)
    return paper_coriolis_matrix(p, lengths, q) @ (w * w)


def coriolis_matrix(p: ArrayLike, lengths: ArrayLike, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
    """Christoffel Coriolis matrix of the closed-form M, shape (3, 3).

    ``C_ij = sum_l 1/2 (dM_ij/dq_l + dM_il/dq_j - dM_jl/dq_i) qd_l``; then
    ``C qd`` equals `coriolis_force` and ``dM/dt - 2C`` is skew-symmetric.
    """
    D = mass_matrix_derivative(p, lengths, q)
    qd = np.asarray(qd, dtype=float)
    dMdt = np.einsum("lij,l->ij", D, qd)
    # sum_l D[j, i, l] qd_l  and  sum_l D[i, j, l] qd_l
    A = np.einsum("jil,l->ij", D, qd)
    return 0.5 * (dMdt + A - A.T)


def regressor(
    lengths: ArrayLike, q: ArrayLike, qd: ArrayLike, v: ArrayLike, a: ArrayLike
) -> np.ndarray:
    """Regressor ``Y`` (3, 5) with ``Y p = M(q) a + C(q, qd) v`` for any ``p``.

    With ``v = qd`` and ``a = qdd`` this is the inverse dynamics
    ``Y p_arm = M qdd + g`` (eq. 1 without external wrench); with the
    reference rates of a Slotine-Li controller it is that controller's
    regressor. M and C are linear in p, so column j is M a + C v evaluated at
    the j-th unit parameter vector.
    """
    Y = np.empty((3, N_PARAMS))
    a = np.asarray(a, dtype=float)
    v = np.asarray(v, dtype=float)
    for j in range(N_PARAMS):
        e = np.zeros(N_PARAMS)
        e[j] = 1.0
        Y[:, j] = mass_matrix(e, lengths, q) @ a + coriolis_matrix(e, lengths, q, qd) @ v
    return Y
