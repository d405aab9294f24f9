"""Controlling the spatial closed chain: the Slotine-Li errors in SE(3), the
least-squares torque distribution with 6-D wrenches (eq. 15, with the redundant
arms' self-motion and optionally the internal-wrench rule), computed torque on
eq. (9) in 6-D, and the interface of a spatial controller. The references are in
`dualarm.control.spatial_trajectory`.

Pose error (docs/conventions.md, "Spatial control"): ``e = [p - p_d; log(R R_d^T)]``,
the rotation part a rotation vector in world axes (the log map: no singularity
short of a half turn), rate error ``V - V_d``.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..model.spatial_chain import SpatialState, SpatialSystem, log3, log3_rate, skew
from .base import ControlOutput
from .spatial_internal import internal_target
from .spatial_kernels import (
    LAW_CT,
    MODE_CT,
    SpatialLaw,
    StepConstants,
    compiled_arrays,
    computed_torque_step,
    contiguous,
    factored,
    internal_rule,
    step_constants,
)
from .spatial_trajectory import SE3BangBang, SE3Reference

__all__ = ["SE3BangBang", "SE3Reference", "SE3Errors", "SpatialController",
           "SpatialComputedTorque", "spatial_least_squares", "redundant_least_squares",
           "posture_acceleration", "pose_error", "slotine_li_se3", "split_torques"]


def pose_error(s: SpatialState, ref: SE3Reference) -> tuple[np.ndarray, np.ndarray]:
    """``(e, edot)``: ``[p - p_d; log(R R_d^T)]`` and ``V - V_d`` (6,) each."""
    return (np.concatenate([s.p - ref.p, log3(s.R @ ref.R.T)]), s.V - ref.V)


class SE3Errors(NamedTuple):
    """Slotine-Li's errors in SE(3) (`slotine_li_se3`), all (6,), world axes."""

    e: np.ndarray  # pose error [p - p_d; log(R R_d^T)]
    s: np.ndarray  # sliding variable V - V_r
    V_r: np.ndarray  # reference twist
    Vdot_r: np.ndarray  # its time derivative


def slotine_li_se3(s: SpatialState, ref: SE3Reference, lam: float) -> SE3Errors:
    """The Slotine-Li errors of erratum 5 in SE(3).

    With ``E = R R_d^T``, ``e = [p - p_d; log E]`` and ``E``'s rate
    ``w_E = w - E w_d`` (``dE/dt = [w_E]x E``), the reference twist is
    ``V_r = [v_d - lam e_p; E w_d - lam e_R]`` and ``s = V - V_r``. The rotation
    vector's rate is ``de_R/dt = J_l^-1(e_R) w_E`` (``J_l`` SO(3)'s left Jacobian,
    `log3_rate`), and ``J_l^-1(e) e = e``,
    so ``s = 0`` gives ``de/dt = -lam e`` exactly, the rotation included. As in the
    plane, ``Vdot_r`` uses the measured twist:
    ``Vdot_r = [a_d - lam (v - v_d); [w_E]x E w_d + E wdot_d - lam de_R/dt]``.
    """
    E = s.R @ ref.R.T
    eR = log3(E)
    wd = E @ ref.V[3:]
    wE = s.V[3:] - wd
    eR_dot = log3_rate(E) @ wE
    ep = s.p - ref.p
    V_r = np.concatenate([ref.V[:3] - lam * ep, wd - lam * eR])
    Vdot_r = np.concatenate([ref.Vdot[:3] - lam * (s.V[:3] - ref.V[:3]),
                             skew(wE) @ wd + E @ ref.Vdot[3:] - lam * eR_dot])
    return SE3Errors(np.concatenate([ep, eR]), s.V - V_r, V_r, Vdot_r)


def split_torques(model: SpatialSystem, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """All arms' torques (N,) as one array per arm."""
    out, o = [], 0
    for arm in model.arms:
        out.append(tau[o:o + arm.n])
        o += arm.n
    return tuple(out)


class SpatialController(abc.ABC):
    """Interface of a spatial controller (the planar `Controller`'s, in SE(3)):
    its own state ``c`` (estimates; ``len(state_names)``, from `initial_state`) and
    `compute`, a pure function of the time, the plant's state, ``c`` and the
    reference, giving every arm's torques (N,), ``dc/dt``, the commanded payload
    wrench (6,) and ``s`` (6,) in a `ControlOutput`."""

    state_names: tuple[str, ...] = ()

    def initial_state(self) -> np.ndarray:
        return np.zeros(len(self.state_names))

    @abc.abstractmethod
    def compute(self, t: float, s: SpatialState, c: np.ndarray, ref: SE3Reference
                ) -> ControlOutput:
        """Torques and ``dc/dt`` at time ``t`` (do not modify ``c``)."""

    def payload_estimate(self, c: np.ndarray) -> np.ndarray | None:
        """The payload's 10 estimated parameters within ``c``, if the controller has them."""
        return None

    def spatial_law(self) -> SpatialLaw | None:
        """The law as compiled code runs it (`SpatialLaw`: the simulator then computes
        the plant's and the law's arm terms once per evaluation,
        `dualarm.sim.spatial_loop`), or None when it has no compiled form."""
        return None


def posture_acceleration(s: SpatialState, q_ref, wq: float) -> tuple[np.ndarray, ...]:
    """Each arm's commanded joint acceleration for its posture:
    ``-wq^2 (q_k - q_ref,k) - 2 wq qd_k`` (critically damped at ``wq`` rad/s), or the
    damping alone without ``q_ref``."""
    if q_ref is None:
        return tuple(-2 * wq * qd for qd in s.qd)
    return tuple(-wq * wq * (q - qr) - 2 * wq * qd for q, qd, qr in zip(s.q, s.qd, q_ref,
                                                                          strict=True))


def redundant_least_squares(terms, E: np.ndarray, w: np.ndarray, Vdot: np.ndarray,
                            qdd_self, tau0: np.ndarray | None = None, internal=None
                            ) -> np.ndarray:
    """Eq. (15) with 6-D wrenches for arms that may be redundant: the torques ``tau``
    (N,) of least norm with ``E tau = w`` and, for every arm with more than six
    joints, its self-motion acceleration equal to ``qdd_self[k]``'s; with
    ``internal = (B, F_I)`` (`dualarm.control.spatial_internal.internal_target`)
    also the grasp wrenches' internal part equal to ``F_I``'s (K, 6).

    With the payload at ``Vdot``, arm k's joints accelerate as
    ``qdd_k = P_k (tau_k + tau0_k) + r_k`` (eqs. 1 and 7), ``P_k = M^-1 - M^-1 J^T Q J
    M^-1`` (whose range is the self-motion, ``J P_k = 0``) and
    ``r_k = -M^-1 h_k - M^-1 J^T Q (drift_k - G_k Vdot)``; with ``Z_k`` an
    orthonormal basis of ``J_k``'s null space the extra rows are
    ``Z_k P_k tau_k = Z_k (qdd_self,k - r_k - P_k tau0_k)``. ``tau0`` (N,) is a part of
    the torques already fixed (the arms' gravity compensation, say); without a
    redundant arm this is `spatial_least_squares`. ``terms``: `SpatialSystem.arm_terms`.

    The internal rows: arm k's grasp wrench on the payload is
    ``F_k = Q_k (J_k M_k^-1 (tau_k + tau0_k) + drift_k - G_k Vdot)`` (eq. 7), so
    ``B F = B F_I`` is linear in ``tau``. With them and the self-motion rows the
    torques are unique (``6 + 6 (K - 1) + sum_k (n_k - 6) = N`` rows): the
    internal-wrench rule in 6-D, not a least-norm choice.
    """
    N = E.shape[1]
    rows, rhs, o = [E], [w], 0
    if internal is not None:
        B, F_I = internal
        row = np.zeros((B.shape[0], N))
        F0 = []
        for k, t in enumerate(terms):
            n = t.M.shape[0]
            row[:, o:o + n] = B[:, 6 * k:6 * k + 6] @ t.Q @ t.MiJT.T
            c = t.drift - t.G @ Vdot
            if tau0 is not None:
                c = c + t.MiJT.T @ tau0[o:o + n]
            F0.append(t.Q @ c)
            o += n
        rows.append(row)
        rhs.append(B @ (np.asarray(F_I, dtype=float).ravel() - np.concatenate(F0)))
        o = 0
    for k, t in enumerate(terms):
        n = t.M.shape[0]
        if n > 6:
            Minv = t.Minv
            P = Minv - t.MiJT @ t.Q @ t.MiJT.T
            r = -Minv @ t.h - t.MiJT @ (t.Q @ (t.drift - t.G @ Vdot))
            if tau0 is not None:
                r = r + P @ tau0[o:o + n]
            Z = np.linalg.svd(t.J)[2][6:]
            row = np.zeros((n - 6, N))
            row[:, o:o + n] = Z @ P
            rows.append(row)
            rhs.append(Z @ (qdd_self[k] - r))
        o += n
    return spatial_least_squares(np.vstack(rows), np.concatenate(rhs))


def spatial_least_squares(E: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The torques of least norm with ``E tau = w`` (eq. 15 with 6-D wrenches):
    ``tau = E^T (E E^T)^-1 w``; ``E`` (6, N), ``w`` (6,) (or any ``E`` (m, N) of full
    row rank, as `redundant_least_squares` stacks it)."""
    return E.T @ np.linalg.solve(E @ E.T, w)


@dataclass(frozen=True)
class SpatialComputedTorque(SpatialController):
    """Computed torque on eq. (9) in 6-D with the model's dynamics.

    The commanded payload acceleration ``a = Vdot_d - K_d (V - V_d) - K_p e`` needs
    the torques with ``E tau = A a + w0`` (`SpatialSystem.torque_map`: eq. 9 in 6-D
    solved for the torques); `spatial_least_squares` picks the least-norm ones. Torques that
    produce no payload acceleration set a redundant arm's self-motion acceleration to
    that of the posture ``q_ref``, ``-wq^2 (q_k - q_ref,k) - 2 wq qd_k`` (its
    projection on the self-motion; `redundant_least_squares`), so the self-motion does
    not drift.

    Parameters
    ----------
    model : SpatialSystem
    lam : float
        Bandwidth (rad/s): ``K_p = lam^2``, ``K_d = 2 lam`` (critically damped).
    q_ref : sequence of (n_k,) arrays, optional
        Posture of each arm for the self-motion (default: the self-motion damped).
    wq : float
        The posture's bandwidth (rad/s).
    squeeze : float, optional
        None (the default): the torques of least norm (eq. 15). A number: the
        internal-wrench rule instead, the grasp wrenches' internal part regulated to
        this squeeze (N, two arms; 0, any number of arms: no internal wrench;
        `dualarm.control.spatial_internal`).
    compiled : bool
        True (the default): the step runs compiled on the arms' compiled terms
        (`dualarm.control.spatial_kernels`, `dualarm.model.spatial_rnea`: the arms'
        Pinocchio models read into tables when the controller is built), the
        internal-wrench rule included; False: numpy over Pinocchio's calls, the
        reference form. The same numbers to rounding.
    """

    model: SpatialSystem
    lam: float = 5.0
    q_ref: tuple | None = None
    wq: float = 2.0
    squeeze: float | None = None
    compiled: bool = True
    _k: StepConstants = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_k", step_constants(self.model, self.q_ref))

    def compute(self, t: float, s: SpatialState, c: np.ndarray, ref: SE3Reference
                ) -> ControlOutput:
        e, ed = pose_error(s, ref)
        rule = internal_rule(self.model, self.squeeze) if self.compiled else None
        if rule is not None:
            k = self._k
            tau, f = computed_torque_step(
                *factored(compiled_arrays(k, self.model, s), k.ns), k.ns, k.grasp_r, k.q_ref,
                k.has_ref,
                float(self.wq), k.mass, k.com, k.inertia, k.gravity, contiguous(s.R),
                contiguous(s.V), e, ed, contiguous(ref.Vdot), float(self.lam), *rule)
            return ControlOutput(tau, np.zeros(0), f, ed + self.lam * e)
        a = ref.Vdot - 2 * self.lam * ed - self.lam**2 * e
        terms = self.model.arm_terms(s)
        E, Ae, w0 = self.model.torque_map(s, terms)
        f = Ae @ a + w0
        tau = redundant_least_squares(terms, E, f, a,
                                      posture_acceleration(s, self.q_ref, self.wq),
                                      internal=internal_target(self.model, s, self.squeeze))
        return ControlOutput(tau, np.zeros(0), f, ed + self.lam * e)

    def spatial_law(self) -> SpatialLaw | None:
        """`SpatialLaw` of `compute`'s compiled step (None with ``compiled=False``)."""
        rule = internal_rule(self.model, self.squeeze) if self.compiled else None
        if rule is None:
            return None
        return SpatialLaw(LAW_CT, self._k, float(self.lam), float(self.wq), np.ones(10),
                          False, MODE_CT, np.full(10, -np.inf), *rule)

    def torques(self, t: float, s: SpatialState, ref: SE3Reference) -> tuple[np.ndarray, ...]:
        """One arm's torques (n_k,) each, for the measured state ``s``."""
        return split_torques(self.model, self.compute(t, s, np.zeros(0), ref).tau)
