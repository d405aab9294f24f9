"""Controlling the spatial closed chain: an SE(3) reference, the least-squares torque
distribution with 6-D wrenches (eq. 15) and computed torque on eq. (9) in 6-D.

Pose error (docs/conventions.md, "Spatial control"): ``e = [p - p_d; log(R R_d^T)]``,
the rotation part a rotation vector in world axes (the log map: no singularity
short of a half turn), rate error ``V - V_d``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.spatial_chain import SpatialState, SpatialSystem, exp3, log3

__all__ = ["SE3BangBang", "SE3Reference", "SpatialComputedTorque", "spatial_least_squares",
           "pose_error"]


@dataclass(frozen=True)
class SE3Reference:
    """The desired payload motion at one time: pose ``(p, R)``, twist ``V`` (6,) and
    its rate ``Vdot`` (6,), world axes."""

    p: np.ndarray
    R: np.ndarray
    V: np.ndarray
    Vdot: np.ndarray


@dataclass(frozen=True)
class SE3BangBang:
    """Rest to rest from pose ``(p0, R0)`` to ``(p1, R1)`` in ``duration`` s: the
    paper's profile (its acceleration constant for the first half, then its
    opposite, paper notes item 11) on the straight line between the positions and
    about the fixed axis of ``R0^T R1``: ``p = p0 + u (p1 - p0)``,
    ``R = R0 exp(u [a]x)`` with ``a = log(R0^T R1)`` and ``u(t)`` from 0 to 1."""

    p0: tuple
    R0: tuple
    p1: tuple
    R1: tuple
    duration: float
    _a: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for k in ("p0", "p1"):
            object.__setattr__(self, k, np.asarray(getattr(self, k), dtype=float).reshape(3))
        for k in ("R0", "R1"):
            object.__setattr__(self, k, np.asarray(getattr(self, k), dtype=float).reshape(3, 3))
        if not self.duration > 0:
            raise ValueError(f"duration must be > 0 (s), got {self.duration!r}")
        object.__setattr__(self, "_a", log3(self.R0.T @ self.R1))

    def _u(self, t: float) -> tuple[float, float, float]:
        T = self.duration
        s = min(max(t / T, 0.0), 1.0)
        if t <= 0 or t >= T:
            return (0.0 if t <= 0 else 1.0), 0.0, 0.0
        if s < 0.5:
            return 2 * s * s, 4 * s / T, 4 / T**2
        return 1 - 2 * (1 - s) ** 2, 4 * (1 - s) / T, -4 / T**2

    def __call__(self, t: float) -> SE3Reference:
        u, ud, udd = self._u(float(t))
        dp = self.p1 - self.p0
        axis = self.R0 @ self._a  # the rotation axis in world axes (fixed)
        return SE3Reference(self.p0 + u * dp, self.R0 @ exp3(u * self._a),
                            np.concatenate([ud * dp, ud * axis]),
                            np.concatenate([udd * dp, udd * axis]))


def pose_error(s: SpatialState, ref: SE3Reference) -> tuple[np.ndarray, np.ndarray]:
    """``(e, edot)``: ``[p - p_d; log(R R_d^T)]`` and ``V - V_d`` (6,) each."""
    return (np.concatenate([s.p - ref.p, log3(s.R @ ref.R.T)]), s.V - ref.V)


def spatial_least_squares(E: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The torques of least norm with ``E tau = w`` (eq. 15 with 6-D wrenches):
    ``tau = E^T (E E^T)^-1 w``; ``E`` (6, N), ``w`` (6,)."""
    return E.T @ np.linalg.solve(E @ E.T, w)


@dataclass(frozen=True)
class SpatialComputedTorque:
    """Computed torque on eq. (9) in 6-D with the model's dynamics.

    The commanded payload acceleration ``a = Vdot_d - K_d (V - V_d) - K_p e`` needs
    the torques with ``E tau = A a + w0`` (`SpatialSystem.torque_map`: eq. 9 in 6-D
    solved for the torques); `spatial_least_squares` picks the least-norm ones. Torques that
    produce no payload acceleration (the null space of ``[A_1 ... A_K]``) hold each
    arm near the posture ``q_ref``: ``M_k (-wq^2 (q_k - q_ref,k) - 2 wq qd_k)``, a
    critically damped pull at ``wq`` rad/s in every joint (scaled by the arm's own
    mass matrix, so the light wrist is not made stiff), so the self-motion of a
    redundant arm does not drift.

    Parameters
    ----------
    model : SpatialSystem
    lam : float
        Bandwidth (rad/s): ``K_p = lam^2``, ``K_d = 2 lam`` (critically damped).
    q_ref : sequence of (n_k,) arrays, optional
        Posture of each arm for the null-space term (default: no posture term).
    """

    model: SpatialSystem
    lam: float = 5.0
    q_ref: tuple | None = None
    wq: float = 2.0

    def torques(self, t: float, s: SpatialState, ref: SE3Reference) -> tuple[np.ndarray, ...]:
        """One arm's torques (n_k,) each, for the measured state ``s``."""
        e, ed = pose_error(s, ref)
        a = ref.Vdot - 2 * self.lam * ed - self.lam**2 * e
        terms = self.model.arm_terms(s)
        E, Ae, w0 = self.model.torque_map(s, terms)
        tau = spatial_least_squares(E, Ae @ a + w0)
        if self.q_ref is not None:
            w = self.wq
            posture = np.concatenate([
                t.M @ (-w * w * (q - qr) - 2 * w * qd)
                for t, q, qd, qr in zip(terms, s.q, s.qd, self.q_ref, strict=True)])
            tau = tau + posture - spatial_least_squares(E, E @ posture)  # its null-space part
        out, o = [], 0
        for arm in self.model.arms:
            out.append(tau[o:o + arm.n])
            o += arm.n
        return tuple(out)
