"""Base (identifiable) parameters of planar arms and physically equivalent arms.

The dynamics of a planar revolute chain with a fixed base depend on its link
parameters only through ``2n - 1`` combinations, the base parameters. With
``I_i`` the inertia of link i about its proximal joint, ``h_i = m_i c_i`` its
first moment, and ``B_i = m_{i+1} + ... + m_n`` the mass beyond it:

    beta_I[i] = I_i + l_i^2 B_i          (every link)
    beta_h[i] = h_i + l_i B_i            (every link but the first)

(the first link turns about a fixed axis, so its mass and first moment do not
matter). Appendix A's five parameters are combinations of these for n = 3:
``p3 = beta_I[3]``, ``p5 = beta_h[3]``, ``p4 = beta_h[2]``,
``p2 = beta_I[2] + beta_I[3]``, ``p1 = beta_I[1] + p2`` (1-based).

Two arms with equal lengths and equal base parameters have identical
``M(q)``, ``C(q, qd)`` and tip Jacobians, so identical dynamics, also when
they hold a payload. This is how a non-physical parameter set (the paper's
Table 1 read literally, paper notes item 7) can still describe a real arm:
`physically_equivalent_arm` redistributes mass along the chain, keeping the
base parameters, until every inertia about a centre of mass is positive.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from ..errors import ParameterError
from .arm import Arm, Link

__all__ = ["base_parameters", "physically_equivalent_arm"]

#: Smallest accepted relative inertia margin of the equivalent arm's links.
MIN_RELATIVE_MARGIN = 1e-3


def base_parameters(arm: Arm) -> np.ndarray:
    """Base parameters ``[beta_I1, beta_I2, beta_h2, ..., beta_In, beta_hn]``, (2n-1,)."""
    L, m, c, Ic, _ = arm._arrays
    n = arm.n
    out = []
    for i in range(n):
        beyond = float(m[i + 1 :].sum())
        I_prox = Ic[i] + m[i] * c[i] ** 2
        out.append(I_prox + L[i] ** 2 * beyond)
        if i > 0:
            out.append(m[i] * c[i] + L[i] * beyond)
    return np.array(out)


def _links_for(arm: Arm, masses: np.ndarray):
    """Links 2..n with the given masses and arm's base parameters, plus link 1's
    inertia about its joint. Returns (I_com list for links 2..n, h list, I_prox1)."""
    L, m, c, Ic, _ = arm._arrays
    beta = base_parameters(arm)
    n = arm.n
    full = np.concatenate([[m[0]], masses])
    Icom, h = [], []
    for i in range(1, n):
        beyond = float(full[i + 1 :].sum())
        bI, bh = beta[2 * i - 1], beta[2 * i]
        hi = bh - L[i] * beyond
        Ii = bI - L[i] ** 2 * beyond
        Icom.append(Ii - hi * hi / full[i])
        h.append(hi)
    I1 = beta[0] - L[0] ** 2 * float(full[1:].sum())
    return np.array(Icom), np.array(h), I1


def physically_equivalent_arm(arm: Arm, *, seed: int = 0) -> Arm:
    """A physical arm with exactly the dynamics of ``arm``.

    Keeps the link lengths, the base pose, link 1's mass and the base
    parameters; chooses the masses of links 2..n, and every c.m. position and
    inertia, so that every link's inertia about its centre of mass is
    positive. Centres of mass may lie beyond a link's ends (a rigid body may
    extend past its joints).

    Parameters
    ----------
    arm : Arm
        Any arm with a positive-definite mass matrix.
    seed : int
        Seed of the random restarts of the search.

    Returns
    -------
    Arm
        Named like ``arm``, with inertias about the c.m. (``inertia_about="com"``).

    Raises
    ------
    ParameterError
        If no such arm is found.
    """
    L, m, c, Ic, _ = arm._arrays
    n = arm.n
    scale = np.abs(base_parameters(arm)).max()
    if n == 1:
        if base_parameters(arm)[0] > 0:
            return Arm((Link(L[0], m[0], 0.0, base_parameters(arm)[0]),), arm.base, arm.name)
        raise ParameterError(f"arm '{arm.name}': its inertia about joint 1 is not positive")

    def margin(logm):
        Icom, _, I1 = _links_for(arm, np.exp(logm))
        return min(Icom.min(), I1) / scale

    rng = np.random.default_rng(seed)
    starts = [np.log(m[1:])] + [np.log(m[1:]) + rng.normal(0, 1, n - 1) for _ in range(24)]
    best_margin, best_x = -np.inf, starts[0]
    for x0 in starts:
        res = minimize(lambda z: -margin(z), x0, method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000})
        if -res.fun > best_margin:
            best_margin, best_x = -res.fun, res.x
        if best_margin > 10 * MIN_RELATIVE_MARGIN:
            break
    if best_margin < MIN_RELATIVE_MARGIN:
        raise ParameterError(
            f"arm '{arm.name}': no physical arm with the same dynamics was found (best relative "
            f"inertia margin {best_margin:.3g}); its base parameters may not be realisable"
        )
    masses = np.exp(best_x)
    Icom, h, I1 = _links_for(arm, masses)
    c1 = c[0] if I1 - m[0] * c[0] ** 2 > 0 else 0.0
    links = [Link(L[0], m[0], c1, I1 - m[0] * c1 * c1)]
    for i in range(1, n):
        mi = masses[i - 1]
        links.append(Link(L[i], mi, h[i - 1] / mi, Icom[i - 1]))
    return Arm(tuple(links), arm.base, arm.name)
