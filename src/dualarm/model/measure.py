"""The payload state from measured joints: closed-chain forward kinematics.

A robot measures joint angles ``q`` and rates ``qd``; the controllers need the
payload pose ``x_e`` and velocity ``xd_e`` as well. Every arm's tip pose and
twist follow from its own joints (Appendix A: ``x_eff`` and ``J qd``), and every
grasp ties its tip to the payload (eq. 3: ``tip_k = x_e + R(theta) g_k``,
``phi_k = theta + alpha_k``, ``J_k qd_k = J_ek xd_e``). On consistent readings
each arm gives the same payload state; on real ones they disagree a little, and
`payload_from_joints_into` combines them by weighted least squares:

* the angle: ``theta = sum_k w_k (phi_k - alpha_k) / sum_k w_k`` and
  ``thetadot = sum_k w_k omega_k / sum_k w_k`` (the per-arm values unwrapped to
  within pi of the first arm's), the minimiser of
  ``sum_k w_k (phi_k - alpha_k - theta)^2``; joint angles fix it only up to whole
  turns, and of those the one within pi of ``near`` is taken (a running
  controller passes its last estimate, so the angle stays continuous);
* then the position and linear velocity at that angle:
  ``p_e = sum_k w_k (tip_k - R(theta) g_k) / sum_k w_k`` and
  ``v_e = sum_k w_k (v_k - thetadot x R(theta) g_k) / sum_k w_k``, the minimisers of
  ``sum_k w_k |tip_k - p_e - R(theta) g_k|^2`` and its rate form.

The closure residual is, per arm, the tip pose and twist the estimate demands
(eq. 3) minus the measured ones: zero on consistent data, large when a grasp
slipped or a sensor is off.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import hot_kernel, kernel
from .kernels import unpack_system

__all__ = ["payload_from_joints_into", "payload_from_joints"]

_TWO_PI = 2.0 * math.pi


@hot_kernel
def payload_from_joints_into(S, q, qd, w, near, x, xd, res):
    """Payload pose ``x`` (3,) and velocity ``xd`` (3,) from joint angles ``q`` (N,) and
    rates ``qd`` (N,) of every arm of ``S`` (`kernels.SystemArrays`), the arms weighted
    by ``w`` (K,) > 0, the payload angle the turn nearest ``near`` (rad) (see the module
    docstring); the closure residual into ``res``
    (K, 6): per arm, the demanded minus the measured tip pose (m, m, rad; the angle
    wrapped to (-pi, pi]) and twist (m/s, m/s, rad/s). Allocates nothing."""
    K = S.n.shape[0]
    # every arm's tip pose and twist (Appendix A), kept in res until the residual
    for k in range(K):
        s0 = S.start[k]
        px = S.base[k, 0]
        py = S.base[k, 1]
        phi = S.base[k, 2]
        om = 0.0
        vx = 0.0
        vy = 0.0
        for i in range(S.n[k]):
            phi += q[s0 + i]
            om += qd[s0 + i]
            c = math.cos(phi)
            s = math.sin(phi)
            Li = S.L[s0 + i]
            px += Li * c
            py += Li * s
            vx -= Li * s * om
            vy += Li * c * om
        res[k, 0] = px
        res[k, 1] = py
        res[k, 2] = phi
        res[k, 3] = vx
        res[k, 4] = vy
        res[k, 5] = om
    # the angle and its rate: weighted means of every arm's (eq. 3, phi_k = theta + alpha_k)
    th0 = res[0, 2] - S.grasp[0, 2]
    wsum = 0.0
    dth = 0.0
    om = 0.0
    for k in range(K):
        d = res[k, 2] - S.grasp[k, 2] - th0
        d -= _TWO_PI * math.floor(d / _TWO_PI + 0.5)
        dth += w[k] * d
        om += w[k] * res[k, 5]
        wsum += w[k]
    th = th0 + dth / wsum
    th += _TWO_PI * math.floor((near - th) / _TWO_PI + 0.5)
    om /= wsum
    c = math.cos(th)
    s = math.sin(th)
    # position and linear velocity at that angle (eq. 3, tip_k = x_e + R(theta) g_k)
    X = 0.0
    Y = 0.0
    VX = 0.0
    VY = 0.0
    for k in range(K):
        rx = c * S.grasp[k, 0] - s * S.grasp[k, 1]
        ry = s * S.grasp[k, 0] + c * S.grasp[k, 1]
        X += w[k] * (res[k, 0] - rx)
        Y += w[k] * (res[k, 1] - ry)
        VX += w[k] * (res[k, 3] + om * ry)
        VY += w[k] * (res[k, 4] - om * rx)
    x[0] = X / wsum
    x[1] = Y / wsum
    x[2] = th
    xd[0] = VX / wsum
    xd[1] = VY / wsum
    xd[2] = om
    # closure residual: demanded (eq. 3 at the estimate) minus measured
    for k in range(K):
        rx = c * S.grasp[k, 0] - s * S.grasp[k, 1]
        ry = s * S.grasp[k, 0] + c * S.grasp[k, 1]
        res[k, 0] = x[0] + rx - res[k, 0]
        res[k, 1] = x[1] + ry - res[k, 1]
        d = th + S.grasp[k, 2] - res[k, 2]
        res[k, 2] = d - _TWO_PI * math.floor(d / _TWO_PI + 0.5)
        res[k, 3] = xd[0] - om * ry - res[k, 3]
        res[k, 4] = xd[1] + om * rx - res[k, 4]
        res[k, 5] = om - res[k, 5]


@hot_kernel
def _payload_from_joints_body(Si, Sf, q, qd, w, near, x, xd, res):
    payload_from_joints_into(unpack_system(Si, Sf), q, qd, w, near, x, xd, res)


@kernel
def payload_from_joints(Si, Sf, q, qd, w, near):
    """`payload_from_joints_into` for the packed system ``Si``, ``Sf``
    (`kernels.pack_system`): returns ``(x (3,), xd (3,), residual (K, 6))``."""
    K = Si.shape[0] // 3
    x = np.empty(3)
    xd = np.empty(3)
    res = np.empty((K, 6))
    _payload_from_joints_body(Si, Sf, q, qd, w, near, x, xd, res)
    return x, xd, res
