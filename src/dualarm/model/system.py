"""The cooperative system: K arms rigidly grasping one payload.

State
-----
The closed chain is described in minimal coordinates: the payload pose
``x = (x, y, theta)`` and velocity ``xd``, plus, for every redundant arm
(n > 3 links), its first ``n - 3`` joint angles ``z`` and rates ``zd`` (its
self-motion). The last three joints of each arm follow exactly from the
analytic inverse kinematics of its terminal 3-link chain with the arm's elbow
branch, so the loop closes exactly (coordinate partitioning). The packed
minimal vector is ``y = [x, z, xd, zd]``.

Dynamics
--------
Eq. (9) generalised to K arms (see `dualarm.model.chain.reduced_dynamics`):
``(M_e + sum_k J_ek^T Q_k J_ek) xdd = sum_k J_ek^T Q_k J_k M_k^-1 (tau_k - g_k)
- g_e - sum_k J_ek^T Q_k (Jdot_ek xd - Jdot_k qd_k)``, with the end-point
mobility tensors ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5); the interaction
wrenches of eqs. (7)-(8) (erratum 4) and the joint accelerations of eq. (1).
`lagrange.full_coordinate_dynamics` solves the same system independently.
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError, SingularityError, WorkspaceError
from . import chain, measure
from . import kernels as kern
from .arm import Arm
from .checks import finite_float, vector
from .payload import Payload

__all__ = ["CooperativeSystem", "CoopState", "CoopDynamics", "JointReading"]

_F64 = np.dtype(np.float64)  # numpy's one float64 dtype (native byte order)
_UNIT = (8,)  # the strides of a contiguous float64 vector


@dataclass(frozen=True)
class CoopState:
    """A consistent state of the closed chain.

    Attributes
    ----------
    x, xd : ndarray, shape (3,)
        Payload pose (m, m, rad) and velocity (m/s, m/s, rad/s).
    q, qd : tuple of ndarray, shapes (n_k,)
        Joint angles (rad) and rates (rad/s) of every arm.
    """

    x: np.ndarray
    xd: np.ndarray
    q: tuple[np.ndarray, ...]
    qd: tuple[np.ndarray, ...]

    def __getstate__(self) -> dict:
        """The fields only, for pickling and copying: a state made by
        `CooperativeSystem` also keeps the one vector its arrays view (`_packed_state`),
        and copies of the arrays would no longer view it."""
        d = dict(self.__dict__)
        d.pop("_packed", None)
        return d

    @property
    def q_all(self) -> np.ndarray:
        """All joint angles, concatenated arm by arm, shape (N,)."""
        return np.concatenate(self.q)

    @property
    def qd_all(self) -> np.ndarray:
        """All joint rates, concatenated arm by arm, shape (N,)."""
        return np.concatenate(self.qd)


@dataclass(frozen=True)
class CoopDynamics:
    """The solution of the closed-chain dynamics at one state.

    Attributes
    ----------
    xdd : ndarray, shape (3,)
        Payload acceleration (eq. 9).
    qdd : tuple of ndarray, shapes (n_k,)
        Joint accelerations of every arm (eq. 1).
    wrenches : ndarray, shape (K, 3)
        ``f_k``: wrench (fx, fy, moment) the payload exerts on arm k's tip, in
        the world frame (eqs. 7-8); the payload feels ``-f_k`` (eq. 2).
    """

    xdd: np.ndarray
    qdd: tuple[np.ndarray, ...]
    wrenches: np.ndarray


@dataclass(frozen=True)
class JointReading:
    """The closed-chain state from measured joints (`CooperativeSystem.state_from_joints`).

    Attributes
    ----------
    state : CoopState
        The payload pose and velocity (weighted least squares over the arms,
        `dualarm.model.measure`) with the measured joint angles and rates.
    pose_residual : ndarray, shape (K, 3)
        Per arm, the tip pose the payload estimate demands (eq. 3) minus the one
        its joints give (m, m, rad; the angle wrapped to (-pi, pi]).
    rate_residual : ndarray, shape (K, 3)
        The same for the tip twist ``J_ek xd_e - J_k qd_k`` (m/s, m/s, rad/s).
    """

    state: CoopState
    pose_residual: np.ndarray
    rate_residual: np.ndarray

    @property
    def position_error(self) -> float:
        """The largest tip position residual over the arms (m): the closure error."""
        return float(np.max(np.hypot(self.pose_residual[:, 0], self.pose_residual[:, 1])))

    @property
    def angle_error(self) -> float:
        """The largest tip angle residual over the arms (rad)."""
        return float(np.max(np.abs(self.pose_residual[:, 2])))


def _packed_state(s: np.ndarray, sizes) -> CoopState:
    """The `CoopState` whose arrays are views of ``s = [x (3), xd (3), q (N), qd (N)]``,
    which it keeps: `CooperativeSystem.forward_dynamics` passes ``s`` to its kernel as
    it is instead of concatenating the arrays again (0.75 us of a 3 us call). The
    views keep ``s`` up to date when a caller writes into them."""
    N = (s.shape[0] - 6) // 2
    state = CoopState(s[0:3], s[3:6], split_by_arm(s[6:6 + N], sizes),
                      split_by_arm(s[6 + N:], sizes))
    object.__setattr__(state, "_packed", s)
    return state


def _one_view(s: slice, out: np.ndarray) -> tuple[np.ndarray]:
    """``(out[s],)``: the per-arm getter of a one-arm system (`operator.itemgetter` of
    one item returns it bare; a partial of this function pickles, as a system must)."""
    return (out[s],)


def split_by_arm(v: np.ndarray, sizes) -> tuple[np.ndarray, ...]:
    """Views of a joint vector ``v (N,)``, one per arm of ``sizes`` (links per arm)."""
    out, s = [], 0
    for n in sizes:
        out.append(v[s : s + n])
        s += n
    return tuple(out)


@dataclass(frozen=True)
class CooperativeSystem:
    """K planar arms rigidly holding one payload.

    Parameters
    ----------
    arms : sequence of Arm
        Each with at least 3 links (a rigid planar grasp fixes 3 coordinates
        of the tip); names must be distinct.
    payload : Payload
        With exactly one grasp per arm, in the same order.
    elbows : sequence of int
        Per arm, +1 or -1: the branch of the terminal 3-link chain, the sign
        of ``sin`` of the arm's second-to-last joint angle (for 3-link arms,
        of ``sin q2``). The paper: arm A ``-1``, arm B ``+1`` (paper notes item 10).

    Attributes
    ----------
    arrays : SystemArrays
        The compiled plant record (`dualarm.model.kernels.SystemArrays`): every
        parameter as flat float64/int64 arrays, what the compiled kernels take.
    packed : tuple of ndarray
        ``(Si, Sf)``: the same record in two flat arrays
        (`dualarm.model.kernels.pack_system`), what the kernels called from
        Python take.

    Raises
    ------
    ParameterError
        Wrong counts, duplicate names, or grasp points that no payload pose
        can bring within reach of their arms.
    """

    arms: tuple[Arm, ...]
    payload: Payload
    elbows: tuple[int, ...]
    arrays: kern.SystemArrays = field(init=False, repr=False, compare=False)
    packed: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arms = tuple(self.arms)
        object.__setattr__(self, "arms", arms)
        K = len(arms)
        if K < 1:
            raise ParameterError("a cooperative system needs at least one arm")
        names = [a.name for a in arms]
        if len(set(names)) != K:
            raise ParameterError(f"arm names must be distinct, got {names}")
        for a in arms:
            if a.n < 3:
                raise ParameterError(
                    f"arm '{a.name}' has {a.n} link(s): a rigid planar grasp fixes the tip's "
                    "x, y and angle, so every arm of a cooperative system needs >= 3 links"
                )
        if len(self.payload.grasps) != K:
            raise ParameterError(
                f"the payload has {len(self.payload.grasps)} grasp(s) for {K} arm(s) {names}: "
                "give exactly one grasp per arm"
            )
        elbows = tuple(self.elbows)
        if len(elbows) != K or any(e not in (1, -1) for e in elbows):
            raise ParameterError(
                f"elbows must be one +1 or -1 per arm ({K} arms {names}), got {list(self.elbows)}"
            )
        object.__setattr__(self, "elbows", tuple(int(e) for e in elbows))
        self._check_grasp_reach()
        n = np.array([a.n for a in arms], dtype=np.int64)
        start = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
        nz = n - 3
        zstart = np.concatenate([[0], np.cumsum(nz)[:-1]]).astype(np.int64)
        L = np.concatenate([a._arrays[0] for a in arms])
        m = np.concatenate([a._arrays[1] for a in arms])
        c = np.concatenate([a._arrays[2] for a in arms])
        Ic = np.concatenate([a._arrays[3] for a in arms])
        base = np.array([a._arrays[4] for a in arms])
        grasp = np.array([g.as_array() for g in self.payload.grasps])
        tau_max = np.concatenate([a.torque_limits for a in arms])
        S = kern.SystemArrays(
            n, start, zstart, L, m, c, Ic, tau_max, base, grasp,
            np.array(self.elbows, dtype=float), self.payload._pe.copy(),
            np.column_stack([np.cos(base[:, 2]), np.sin(base[:, 2]),
                             np.cos(grasp[:, 2]), np.sin(grasp[:, 2])]),
        )
        object.__setattr__(self, "arrays", S)
        object.__setattr__(self, "packed", kern.pack_system(S))
        object.__setattr__(self, "_n_joints", tuple(a.n for a in arms))
        # for `forward_dynamics`: the shapes of tau (N,) and of the state vector
        # [x, xd, q, qd] (6 + 2N,), the length of its kernel's output
        # [xdd (3), qdd (N), f (3K), Ms (9)], and where each arm's qdd (one getter for
        # all of them) and the wrenches (K, 3) are in it
        K, N = len(arms), sum(self._n_joints)
        ends = np.cumsum((3, *self._n_joints))
        qdd = [slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True)]
        object.__setattr__(self, "_dynamics_views", (
            (N,), (6 + 2 * N,), 3 + N + 3 * K + 9,
            operator.itemgetter(*qdd) if K > 1 else functools.partial(_one_view, qdd[0]),
            slice(3 + N, 3 + N + 3 * K), (K, 3)))

    def _check_grasp_reach(self) -> None:
        """Necessary condition: two grasp points at distance d can both be
        reached only if d <= reach_i + reach_j + |base_i - base_j|."""
        arms, grasps = self.arms, self.payload.grasps
        for i in range(len(arms)):
            for j in range(i + 1, len(arms)):
                d = float(np.hypot(grasps[i].x - grasps[j].x, grasps[i].y - grasps[j].y))
                bi, bj = np.array(arms[i].base[:2]), np.array(arms[j].base[:2])
                limit = arms[i].reach + arms[j].reach + float(np.linalg.norm(bi - bj))
                if d > limit:
                    raise ParameterError(
                        f"grasps of arms '{arms[i].name}' and '{arms[j].name}' are {d:.4g} m "
                        f"apart on the payload, but no payload pose brings both within reach "
                        f"(at most {limit:.4g} m apart: the arms' reaches plus the base distance)"
                    )

    # ------------------------------------------------------------------
    @property
    def n_arms(self) -> int:
        """Number of arms K."""
        return len(self.arms)

    @property
    def arm_names(self) -> tuple[str, ...]:
        """Names of the arms, in grasp order."""
        return tuple(a.name for a in self.arms)

    @property
    def n_joints(self) -> tuple[int, ...]:
        """Links per arm."""
        return self._n_joints

    @property
    def n_self_motion(self) -> int:
        """Total number of self-motion coordinates ``sum_k (n_k - 3)``."""
        return sum(a.n - 3 for a in self.arms)

    @property
    def state_size(self) -> int:
        """Length of the minimal state vector ``y = [x, z, xd, zd]``."""
        return 6 + 2 * self.n_self_motion

    # ------------------------------------------------------------------
    # states
    def state(
        self,
        x: ArrayLike,
        xd: ArrayLike = (0.0, 0.0, 0.0),
        *,
        seeds: dict[str, ArrayLike] | None = None,
        z: ArrayLike | None = None,
        zd: ArrayLike | None = None,
    ) -> CoopState:
        """The consistent closed-chain state at payload pose and velocity.

        Parameters
        ----------
        x, xd : array_like, shape (3,)
            Payload pose and velocity.
        seeds : dict, optional
            Redundant arms only: ``{arm name: q_seed (n,)}``; the numerical
            inverse kinematics starts there (default: all zeros).
        z, zd : array_like, optional
            Redundant arms only: the self-motion coordinates (first n-3 joint
            angles of each redundant arm, concatenated) and rates. By default
            z comes from the numerical IK near the seed and zd from the
            minimum-norm joint rates ``qd = J^+ J_e xd`` (no self-motion).

        Raises
        ------
        WorkspaceError
            An arm cannot reach its grasp (names the arm, pose and distance).
        SingularityError
            An arm's terminal 3-link chain is exactly singular there.
        """
        x = vector(x, 3, "payload pose x")
        xd = vector(xd, 3, "payload velocity xd")
        nzt = self.n_self_motion
        if nzt == 0:
            zv = np.zeros(0)
            zdv = np.zeros(0)
        else:
            zv, zdv = self._self_motion(x, xd, seeds or {}, z, zd)
        return self.from_minimal(np.concatenate([x, zv, xd, zdv]))

    def _self_motion(self, x, xd, seeds, z, zd):
        S = self.arrays
        zl, zdl = [], []
        for k, arm in enumerate(self.arms):
            if arm.n == 3:
                continue
            tip = self.payload.grasp_pose(k, x)
            if z is None:
                seed = seeds.get(arm.name, np.zeros(arm.n))
                qk = arm.inverse_kinematics(tip, seed=seed)
                s = np.sin(qk[-2])
                if s * self.elbows[k] < 0:
                    raise WorkspaceError(
                        f"arm '{arm.name}': the inverse kinematics near the seed lands on elbow "
                        f"branch {int(np.sign(s)):+d} (sign of sin q{arm.n - 1}), but the "
                        f"system's elbow for this arm is {self.elbows[k]:+d}; give a seed on "
                        "that branch or change elbows",
                        arm=arm.name, pose=tip,
                    )
                zl.append(qk[: arm.n - 3])
            if zd is None:
                zk = (np.asarray(z, float)[S.zstart[k] : S.zstart[k] + arm.n - 3]
                      if z is not None else zl[-1])
                qk_full = self._arm_q_from(k, x, zk)
                J = arm.jacobian(qk_full)
                vt = self.payload.grasp_jacobian(k, x[2]) @ xd
                qdk = J.T @ np.linalg.solve(J @ J.T, vt)  # minimum-norm joint rates
                zdl.append(qdk[: arm.n - 3])
        zv = vector(z, self.n_self_motion, "z") if z is not None else np.concatenate(zl)
        zdv = vector(zd, self.n_self_motion, "zd") if zd is not None else np.concatenate(zdl)
        return zv, zdv

    def _arm_q_from(self, k: int, x: np.ndarray, zk: np.ndarray) -> np.ndarray:
        """Joint angles of redundant arm k from payload pose and its own z."""
        arm = self.arms[k]
        nz = arm.n - 3
        y = np.zeros(self.state_size)
        y[:3] = x
        y[3 + self.arrays.zstart[k] : 3 + self.arrays.zstart[k] + nz] = zk
        q, _, status, bad, _ = self._joint_state(y)
        if status != kern.STATUS_OK and bad == k:
            self._raise_state_error(status, bad, x)
        s0 = self.arrays.start[k]
        return q[s0 : s0 + arm.n]

    def _joint_state(self, y: np.ndarray):
        nzt = self.n_self_motion
        return chain.joint_state(
            *self.packed, y[0:3], y[3 : 3 + nzt], y[3 + nzt : 6 + nzt], y[6 + nzt :]
        )

    def _raise_state_error(self, status: int, k: int, x: np.ndarray) -> None:
        arm = self.arms[k]
        tip = self.payload.grasp_pose(k, x)
        if status in (kern.STATUS_OUT_OF_REACH, kern.STATUS_TOO_CLOSE):
            # re-run the arm-level IK (3-link chains) for its detailed message
            nz = arm.n - 3
            if nz == 0:
                arm.inverse_kinematics(tip, elbow=self.elbows[k])
            raise WorkspaceError(
                f"arm '{arm.name}' cannot reach its grasp at payload pose "
                f"({x[0]:.6g} m, {x[1]:.6g} m, {x[2]:.6g} rad): tip pose "
                f"({tip[0]:.6g}, {tip[1]:.6g}, {tip[2]:.6g}) is outside the reach of its "
                "terminal 3-link chain for these self-motion coordinates",
                arm=arm.name, pose=tip,
            )
        raise SingularityError(
            f"arm '{arm.name}' is singular at payload pose ({x[0]:.6g} m, {x[1]:.6g} m, "
            f"{x[2]:.6g} rad): its elbow is straight (sin of the elbow angle is 0); "
            "move the payload so that the elbow is bent",
            arm=arm.name,
        )

    def from_minimal(self, y: ArrayLike) -> CoopState:
        """The `CoopState` of a minimal state vector ``y = [x, z, xd, zd]``.

        Raises WorkspaceError / SingularityError like `state`.
        """
        y = vector(y, self.state_size, "minimal state y")
        q, qd, status, bad, _ = self._joint_state(y)
        if status != kern.STATUS_OK:
            self._raise_state_error(status, bad, y[:3])
        nzt = self.n_self_motion
        return _packed_state(np.concatenate((y[0:3], y[3 + nzt:6 + nzt], q, qd)),
                             self._n_joints)

    def state_from_joints(self, q, qd, *, weights: ArrayLike | None = None,
                          near: float = 0.0) -> JointReading:
        """The closed-chain state from measured joint angles and rates.

        The inverse of `state` on consistent readings: every arm's forward
        kinematics gives a payload pose and velocity (eq. 3 and Appendix A); they
        are combined by weighted least squares (`dualarm.model.measure`), and the
        closure residual says how far the readings are from one rigid grasp.

        Parameters
        ----------
        q, qd : array_like, shape (N,), or sequence of (n_k,) arrays
            Joint angles (rad) and rates (rad/s) of every arm, arm by arm.
        weights : array_like, shape (K,), optional
            Per arm, how much its reading counts (> 0; default all 1).
        near : float
            Joint angles fix the payload angle up to whole turns: the one within
            pi of ``near`` is returned (rad; default 0; a loop passes its last
            estimate).

        Returns
        -------
        JointReading
            The state (with the measured ``q``, ``qd``) and the residuals.
        """
        qv = self._joint_vector(q, "q", "joint angles")
        qdv = self._joint_vector(qd, "qd", "joint rates")
        K = self.n_arms
        if weights is None:
            w = np.ones(K)
        else:
            w = np.asarray(weights, dtype=float).reshape(-1)
            if w.shape != (K,) or not np.all(np.isfinite(w)) or not np.all(w > 0):
                raise ValueError(f"weights must be {K} positive numbers (one per arm "
                                 f"{list(self.arm_names)}), got {np.asarray(weights).tolist()}")
        x, xd, res = measure.payload_from_joints(*self.packed, qv, qdv, w,
                                                 finite_float(near, "near"))
        state = _packed_state(np.concatenate((x, xd, qv, qdv)), self._n_joints)
        return JointReading(state, res[:, :3], res[:, 3:])

    def _joint_vector(self, v, name: str, what: str) -> np.ndarray:
        """A joint quantity as a fresh finite float array (N,), from a flat array or
        one array per arm; ValueError naming the expected count otherwise."""
        N = self.arrays.L.shape[0]
        try:
            if isinstance(v, np.ndarray) and v.ndim == 1:
                out = v.astype(float, copy=True)
            else:
                out = np.concatenate([np.asarray(vk, dtype=float).reshape(-1) for vk in v])
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a flat array of {N} {what} or one array per "
                             "arm") from None
        if out.shape != (N,):
            raise ValueError(f"{name} must hold {N} {what} ({list(self.n_joints)} per arm), "
                             f"got {out.size}")
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{name} has a non-finite entry: {out.tolist()}")
        return out

    def minimal(self, state: CoopState) -> np.ndarray:
        """The minimal state vector ``y = [x, z, xd, zd]`` of a state."""
        z = [qk[: qk.size - 3] for qk in state.q]
        zd = [qk[: qk.size - 3] for qk in state.qd]
        return np.concatenate([state.x, *z, state.xd, *zd])

    def elbow_margins(self, state: CoopState) -> np.ndarray:
        """Per arm, ``|sin|`` of the elbow angle of its terminal 3-link chain, (K,).

        Zero at a singularity (elbow straight or fully folded).
        """
        return np.array([abs(np.sin(qk[-2])) for qk in state.q])

    # ------------------------------------------------------------------
    # dynamics
    def tau_vector(self, tau) -> np.ndarray:
        """Joint torques as one flat float array (N,), from a flat array or one per arm.

        Raises ValueError naming the expected count when the sizes do not match.
        """
        N = self.arrays.L.shape[0]
        if type(tau) is np.ndarray and tau.dtype == np.float64 and tau.shape == (N,):
            return tau.copy()  # the common case, checked first
        if isinstance(tau, np.ndarray) and tau.ndim == 1:
            t = tau.astype(float, copy=True)
        else:
            try:
                t = np.concatenate([np.asarray(tk, dtype=float).reshape(-1) for tk in tau])
            except (TypeError, ValueError):
                raise ValueError(
                    f"tau must be a flat array of {N} joint torques or one array per arm"
                ) from None
        if t.shape != (N,):
            raise ValueError(
                f"tau must hold {N} joint torques ({list(self.n_joints)} per arm), got {t.size}"
            )
        return t

    def forward_dynamics(self, state: CoopState, tau) -> CoopDynamics:
        """Payload and joint accelerations and interaction wrenches (eqs. 7-9, 1).

        Parameters
        ----------
        state : CoopState
        tau : array_like, shape (N,), or sequence of (n_k,) arrays
            Joint torques of every arm (N m).
        """
        tau_shape, s_shape, n_out, qdd_of, f, f_shape = self._dynamics_views
        if not (type(tau) is np.ndarray and tau.dtype is _F64 and tau.shape == tau_shape
                and tau.strides == _UNIT):
            tau = self.tau_vector(tau)  # (else tau as it is: the kernel does not change it)
        s = getattr(state, "_packed", None)  # a state this class made (`_packed_state`)
        if s is None:
            s = np.concatenate((state.x, state.xd, *state.q, *state.qd), dtype=np.float64)
        if s.shape != s_shape:
            raise ValueError(
                f"the state has {(s.shape[0] - 6) // 2} joint angles in all, but the "
                f"system's arms {list(self.arm_names)} have {tau_shape[0]} joints: is it "
                "a state of another system?")
        out = np.empty(n_out)
        status, bad = chain.reduced_dynamics_to(*self.packed, s, tau, out)
        if status != kern.STATUS_OK:
            self._check_status(status, bad, state)
        return CoopDynamics(out[:3], qdd_of(out), out[f].reshape(f_shape))

    def _check_status(self, status: int, k: int, state: CoopState) -> None:
        if status == kern.STATUS_OK:
            return
        if status == kern.STATUS_NOT_PD:
            arm = self.arms[k]
            raise ParameterError(
                f"arm '{arm.name}': mass matrix is not positive definite at "
                f"q = {np.round(state.q[k], 6).tolist()} rad"
            )
        who = f"arm '{self.arms[k].name}'" if k >= 0 else "the system"
        raise SingularityError(
            f"{who}: the closed-chain mass matrix is singular at payload pose "
            f"{np.round(state.x, 6).tolist()}",
            arm=self.arms[k].name if k >= 0 else "",
        )

    def mobility_tensors(self, state: CoopState) -> np.ndarray:
        """End-point mobility tensors ``Q_k = (J_k M_k^-1 J_k^T)^-1`` (eq. 5), (K, 3, 3)."""
        out = np.empty((self.n_arms, 3, 3))
        for k, arm in enumerate(self.arms):
            J = arm.jacobian(state.q[k])
            out[k] = np.linalg.inv(J @ np.linalg.solve(arm.mass_matrix(state.q[k]), J.T))
        return out

    def mass_matrix(self, state: CoopState) -> np.ndarray:
        """System mass matrix: the coefficient of ``xdd_e`` in eq. (9), (3, 3).

        ``M_e + sum_k J_ek^T Q_k J_ek``; Fig. 4 normalises by its diagonal.
        """
        M, status, bad = chain.system_mass_matrix(*self.packed, state.x, state.q_all)
        self._check_status(status, bad, state)
        return M

    def kinetic_energy(self, state: CoopState) -> float:
        """Total kinetic energy of arms and payload (J)."""
        T = 0.5 * float(state.xd @ self.payload.mass_matrix(state.x[2]) @ state.xd)
        for k, arm in enumerate(self.arms):
            T += arm.kinetic_energy(state.q[k], state.qd[k])
        return T

    def joint_power(self, state: CoopState, tau) -> float:
        """Power delivered by the joint torques, ``sum_k tau_k . qd_k`` (W)."""
        return float(self.tau_vector(tau) @ state.qd_all)

    def derivative(self, y: np.ndarray, tau: np.ndarray):
        """Time derivative of the minimal state (no checks; hot path).

        Returns ``(ydot, status, arm)``; ``ydot`` is all-NaN when the state is
        outside the workspace or singular.
        """
        return chain.minimal_derivative(*self.packed, y, tau)
