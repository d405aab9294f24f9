"""Force distribution within actuator torque limits: bounded least squares.

The least-squares rule (eq. 15) gives the joint torques of least (weighted)
norm that produce the commanded payload wrench ``f``:
``min tau^T W tau  subject to  E tau = f``, with ``E = [A_1^T ... A_K^T]`` (3, N)
(eq. 11) and ``W`` the diagonal joint weights (1 for least squares). With
torque limits ``|tau_i| <= u_i`` it becomes

    min tau^T W tau   subject to   E tau = f,  |tau_i| <= u_i,

whose solution is eq. (15)'s whenever that one is within the limits
(`bounded_distribution_into` returns it unchanged then).

**Feasible wrenches.** In the scaled torques ``sigma = W^(1/2) tau`` the wrenches the
limits allow form the zonotope ``Z = {E' sigma : |sigma_i| <= u'_i}`` with
``E' = E W^(-1/2)``, ``u' = W^(1/2) u``. The largest multiple of ``f`` in it is
``alpha* f`` with ``alpha* = min over d with d.f = 1 of sum_i u'_i |e'_i . d|``
(the support function of Z; ``e'_i`` the columns of ``E'``): a convex
piecewise-linear function on a plane, smallest at a vertex of its lines
``e'_i . d = 0``, so ``alpha*`` is the least of its values at
``d_ij = (e'_i x e'_j) / ((e'_i x e'_j) . f)`` over the pairs of columns
(`largest_scale`).

**Feasible (alpha* >= 1).** The solution is ``sigma = clip(E'^T lam)`` for the ``lam``
(3,) that solves ``E' clip(E'^T lam) = f`` (the optimality conditions: the dual of
the problem is the concave, piecewise-quadratic
``g(lam) = lam.f - sum_i huber_i((E'^T lam)_i)``); a semismooth Newton method on it
with backtracking on ``g`` (`_dual_newton`), from eq. (15)'s multipliers.

**Infeasible (alpha* < 1): the fallback.** The wrench is scaled down to the
largest feasible multiple ``alpha* f`` (its direction kept): on the face of Z
that ``alpha* f`` lies on, every joint but the pair ``(i, j)`` of the minimising
``d_ij`` is at its limit with the sign of ``e'_l . d_ij``, and ``sigma_i``,
``sigma_j`` follow from ``E' sigma = alpha* f`` (`_face_point`). Never a clip of one
joint: the torques always produce a wrench along ``f``.
"""

from __future__ import annotations

import math

from ..model.jit import hot_kernel
from ..model.kernels import STATUS_OK, STATUS_SINGULAR

__all__ = ["bounded_distribution_into", "largest_scale"]

#: Most Newton iterations of `_dual_newton` (a handful suffice: the optimality
#: conditions are piecewise linear, exact once the saturated joints are found).
MAX_NEWTON = 60


@hot_kernel
def largest_scale(E, u, f):
    """``alpha*``: the largest multiple of ``f`` (3,) that ``|sigma_i| <= u_i`` allows through
    ``E sigma`` (``E`` (3, N), ``u`` (N,)); ``inf`` for ``f = 0``. Returns
    ``(alpha*, i, j)``, the pair of columns of the minimising vertex (-1 if none)."""
    N = E.shape[1]
    best = math.inf
    bi = -1
    bj = -1
    if f[0] == 0.0 and f[1] == 0.0 and f[2] == 0.0:
        return best, bi, bj
    for i in range(N):
        for j in range(i + 1, N):
            cx = E[1, i] * E[2, j] - E[2, i] * E[1, j]
            cy = E[2, i] * E[0, j] - E[0, i] * E[2, j]
            cz = E[0, i] * E[1, j] - E[1, i] * E[0, j]
            den = cx * f[0] + cy * f[1] + cz * f[2]
            if den == 0.0:
                continue
            acc = 0.0
            for m in range(N):
                acc += u[m] * abs(E[0, m] * cx + E[1, m] * cy + E[2, m] * cz)
            val = acc / abs(den)
            if val < best:
                best = val
                bi = i
                bj = j
    return best, bi, bj


@hot_kernel
def _face_point(E, u, f, alpha, i, j, sigma):
    """The torques at ``alpha f`` on the face of the zonotope at the vertex ``(i, j)``
    (module docstring), into ``sigma`` (N,)."""
    N = E.shape[1]
    cx = E[1, i] * E[2, j] - E[2, i] * E[1, j]
    cy = E[2, i] * E[0, j] - E[0, i] * E[2, j]
    cz = E[0, i] * E[1, j] - E[1, i] * E[0, j]
    den = cx * f[0] + cy * f[1] + cz * f[2]
    r0 = alpha * f[0]
    r1 = alpha * f[1]
    r2 = alpha * f[2]
    for m in range(N):
        if m == i or m == j:
            continue
        s = (E[0, m] * cx + E[1, m] * cy + E[2, m] * cz) * den
        sigma[m] = u[m] if s > 0.0 else (-u[m] if s < 0.0 else 0.0)
        r0 -= E[0, m] * sigma[m]
        r1 -= E[1, m] * sigma[m]
        r2 -= E[2, m] * sigma[m]
    # [e_i e_j] [s_i s_j]^T = r: the normal equations of the (consistent) 3x2 system
    a11 = E[0, i] * E[0, i] + E[1, i] * E[1, i] + E[2, i] * E[2, i]
    a12 = E[0, i] * E[0, j] + E[1, i] * E[1, j] + E[2, i] * E[2, j]
    a22 = E[0, j] * E[0, j] + E[1, j] * E[1, j] + E[2, j] * E[2, j]
    b1 = E[0, i] * r0 + E[1, i] * r1 + E[2, i] * r2
    b2 = E[0, j] * r0 + E[1, j] * r1 + E[2, j] * r2
    det = a11 * a22 - a12 * a12
    si = (a22 * b1 - a12 * b2) / det
    sj = (a11 * b2 - a12 * b1) / det
    sigma[i] = min(max(si, -u[i]), u[i])
    sigma[j] = min(max(sj, -u[j]), u[j])


@hot_kernel
def _dual_value(E, u, f, lam, z):
    """The dual function ``g(lam) = lam.f - sum_i huber_i((E^T lam)_i)``, with ``z = E^T lam``."""
    g = lam[0] * f[0] + lam[1] * f[1] + lam[2] * f[2]
    for m in range(E.shape[1]):
        v = E[0, m] * lam[0] + E[1, m] * lam[1] + E[2, m] * lam[2]
        z[m] = v
        a = abs(v)
        g -= 0.5 * v * v if a <= u[m] else u[m] * a - 0.5 * u[m] * u[m]
    return g


@hot_kernel
def _residual(E, u, f, z, sigma, r):
    """``sigma = clip(z)`` and ``r = f - E sigma``; returns ``|r|_1``."""
    for a in range(3):
        r[a] = f[a]
    for m in range(E.shape[1]):
        v = min(max(z[m], -u[m]), u[m])
        sigma[m] = v
        for a in range(3):
            r[a] -= E[a, m] * v
    return abs(r[0]) + abs(r[1]) + abs(r[2])


@hot_kernel
def _dual_newton(E, u, f, lam, z, sigma, J, Jinv, r, step, trial):
    """Solve ``E clip(E^T lam) = f`` for ``lam`` (3,), from its value in ``lam``; the torques
    ``clip(E^T lam)`` into ``sigma``. Returns ``|f - E sigma|_1`` relative to the
    problem's scale (``|f|_1 + sum_i u_i |e_i|_1``)."""
    N = E.shape[1]
    scale = abs(f[0]) + abs(f[1]) + abs(f[2])
    for m in range(N):
        scale += u[m] * (abs(E[0, m]) + abs(E[1, m]) + abs(E[2, m]))
    g = _dual_value(E, u, f, lam, z)
    res = _residual(E, u, f, z, sigma, r)
    for _ in range(MAX_NEWTON):
        if res <= 1e-15 * scale:
            break
        for a in range(3):
            for b in range(3):
                J[a, b] = 0.0
        for m in range(N):
            if abs(z[m]) < u[m]:  # a free joint
                for a in range(3):
                    for b in range(3):
                        J[a, b] += E[a, m] * E[b, m]
        tr = J[0, 0] + J[1, 1] + J[2, 2]
        mu = 1e-12 * tr if tr > 0.0 else 1e-12 * scale * scale
        for a in range(3):
            J[a, a] += mu
        det = (J[0, 0] * (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1])
               - J[0, 1] * (J[1, 0] * J[2, 2] - J[1, 2] * J[2, 0])
               + J[0, 2] * (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]))
        if not det > 0.0:
            break
        Jinv[0, 0] = (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1]) / det
        Jinv[0, 1] = (J[0, 2] * J[2, 1] - J[0, 1] * J[2, 2]) / det
        Jinv[0, 2] = (J[0, 1] * J[1, 2] - J[0, 2] * J[1, 1]) / det
        Jinv[1, 0] = (J[1, 2] * J[2, 0] - J[1, 0] * J[2, 2]) / det
        Jinv[1, 1] = (J[0, 0] * J[2, 2] - J[0, 2] * J[2, 0]) / det
        Jinv[1, 2] = (J[0, 2] * J[1, 0] - J[0, 0] * J[1, 2]) / det
        Jinv[2, 0] = (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]) / det
        Jinv[2, 1] = (J[0, 1] * J[2, 0] - J[0, 0] * J[2, 1]) / det
        Jinv[2, 2] = (J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]) / det
        slope = 0.0
        for a in range(3):
            step[a] = Jinv[a, 0] * r[0] + Jinv[a, 1] * r[1] + Jinv[a, 2] * r[2]
            slope += r[a] * step[a]
        # backtracking: the concave dual rises, or the residual halves (near the
        # solution g changes below its rounding while the residual still falls)
        t = 1.0
        moved = False
        for _ in range(60):
            for a in range(3):
                trial[a] = lam[a] + t * step[a]
            g_new = _dual_value(E, u, f, trial, z)
            res_new = _residual(E, u, f, z, sigma, r)
            if g_new >= g + 1e-4 * t * slope or res_new <= 0.5 * res:
                moved = True
                break
            t *= 0.5
        if not moved:
            break
        for a in range(3):
            lam[a] = trial[a]
        g = g_new
        res = res_new
    g = _dual_value(E, u, f, lam, z)
    return _residual(E, u, f, z, sigma, r) / scale


@hot_kernel
def bounded_distribution_into(AT, n, weights, wls, limits, f, lam, tau, Es, us, z, sigma,
                              J, Jinv, r, step, trial):
    """Torques within ``|tau_i| <= limits_i`` for the commanded wrench ``f`` (3,) (module
    docstring), into ``tau`` (N,), which holds eq. (15)'s on entry and ``lam`` (3,) its
    multipliers ``(sum_k A_k^T W_k^-1 A_k)^-1 f``. ``AT`` (K, 3, nmax): the ``A_k^T`` of
    eq. (11); ``weights`` (N,) with ``wls``, else 1. ``Es`` (3, N), ``us``, ``z``,
    ``sigma`` (N,), ``J``, ``Jinv`` (3, 3), ``r``, ``step``, ``trial`` (3,): scratch.
    Returns ``(status, alpha)``: ``alpha`` 1 where ``f`` is feasible, else the factor it
    was scaled by (0 where no torque within the limits moves the payload along it)."""
    N = tau.shape[0]
    inside = True
    for m in range(N):
        if abs(tau[m]) > limits[m]:
            inside = False
    if inside:  # (`dispatch.least_squares_into` checks before it calls)
        return STATUS_OK, 1.0
    # the scaled problem: sigma = W^(1/2) tau, E' = E W^(-1/2), u' = W^(1/2) u
    s0 = 0
    for k in range(n.shape[0]):
        for c in range(n[k]):
            sw = math.sqrt(weights[s0 + c]) if wls else 1.0
            for a in range(3):
                Es[a, s0 + c] = AT[k, a, c] / sw
            us[s0 + c] = limits[s0 + c] * sw
        s0 += n[k]
    alpha, i, j = largest_scale(Es, us, f)
    if alpha >= 1.0:
        # (the scaled problem's multipliers are eq. 15's: sigma = E'^T lam)
        if _dual_newton(Es, us, f, lam, z, sigma, J, Jinv, r, step, trial) > 1e-10:
            # not converged (f numerically on the boundary): the boundary point of
            # alpha* f scaled back to f, within the limits and exact in the wrench
            _face_point(Es, us, f, alpha, i, j, sigma)
            for m in range(N):
                sigma[m] /= alpha
    elif i < 0:
        return STATUS_SINGULAR, 0.0
    else:
        _face_point(Es, us, f, alpha, i, j, sigma)
    s0 = 0
    for k in range(n.shape[0]):
        for c in range(n[k]):
            sw = math.sqrt(weights[s0 + c]) if wls else 1.0
            v = sigma[s0 + c] / sw
            lim = limits[s0 + c]
            tau[s0 + c] = min(max(v, -lim), lim)  # rounding only
        s0 += n[k]
    return STATUS_OK, min(alpha, 1.0)
