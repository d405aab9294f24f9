"""Spatial serial arms: a URDF file, a named robot, or a small arm built in code.

The rigid-body algorithms are Pinocchio's (a dependency of dualarm;
Carpentier et al., "The Pinocchio C++ library", 2019): URDF parsing, the
recursive Newton-Euler algorithm (RNEA), the composite-rigid-body algorithm
(CRBA), the articulated-body algorithm (ABA), frame Jacobians and the joint-torque
regressor. `SpatialArm` puts them behind dualarm's vocabulary: ``q, qd, qdd, tau``
(n,), ``M`` (n, n), ``J`` (6, n), ``Y`` (n, 10 n).

Conventions (docs/conventions.md, "Spatial arms"):

* the world frame has z up; gravity is ``(0, 0, -9.81)`` m/s^2 by default;
* the arm's base pose is a position (3,) and a rotation matrix (3, 3) of the
  base frame in the world; it is folded into the model (its first joint's
  placement), so every pose, Jacobian and gravity torque is in world axes;
* the tool (grasp) frame's twist is ``[v; w]`` (linear velocity of the frame's
  origin, then angular velocity), both in world axes: ``[v; w] = J(q) qd``
  (Pinocchio's ``LOCAL_WORLD_ALIGNED``), and ``Jdot qd`` is the classical
  acceleration of the tool frame at ``qdd = 0``;
* the 10 inertial parameters of a link are Pinocchio's
  ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (inertia
  about the joint frame's origin, in the joint frame), so that
  ``tau = Y(q, qd, qdd) p``.

Only revolute joints are supported (one degree of freedom each, ``nq = nv``):
a prismatic joint (a gripper's fingers) can be locked at a position
(``lock=``); a floating or planar base is refused.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DualarmError, ParameterError

__all__ = ["SpatialArm", "ROBOTS", "READY", "GRAVITY", "NO_PINOCCHIO", "NO_ROBOTS"]

#: Gravity in the world frame (m/s^2), along -z.
GRAVITY = (0.0, 0.0, -9.81)
NO_PINOCCHIO = ("spatial arms need Pinocchio, which is not installed: pip install pin "
                "(or reinstall dualarm)")
NO_ROBOTS = ("named robots come from the example-robot-data package, which is not installed: "
             "pip install 'dualarm[robots]' (in a source checkout: pip install '.[robots]')")

#: Pinocchio's revolute joint models (one angle each, bounded).
REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
#: Named robots (`SpatialArm.named`): the URDF in example-robot-data, the tool frame,
#: and the joints locked at their reference position (a gripper's fingers).
ROBOTS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp",
              ("panda_finger_joint1", "panda_finger_joint2")),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0", ()),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link7", ()),
}
#: The named robots' usual "ready" postures (rad): the first start of the closed-chain
#: inverse kinematics (`SpatialSystem.state`), so that it finds the elbow-up branch.
READY: dict[str, tuple[float, ...]] = {
    "panda": (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    "ur5": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    "ur10": (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    "xarm7": (0.0, -0.3, 0.0, 0.6, 0.0, 0.9, 0.0),
}


@functools.cache
def _pin():
    """The pinocchio module (imported once; `DualarmError` without it)."""
    pinocchio = sys.modules.get("pinocchio")
    if pinocchio is not None:  # the common case: every arm call asks (1 us saved)
        return pinocchio
    if importlib.util.find_spec("pinocchio") is None:
        raise DualarmError(NO_PINOCCHIO)
    import pinocchio

    return pinocchio


def _rotation(R) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ParameterError(f"base rotation must be a finite 3 x 3 matrix, got shape {R.shape}")
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0):
        raise ParameterError("base rotation must be a rotation matrix (R^T R = I, det R = +1)")
    return R


@dataclass(frozen=True, eq=False)
class SpatialArm:
    """A spatial serial arm of revolute joints (Pinocchio model).

    Build one with `from_urdf`, `named` or `generic`; the constructor takes a
    Pinocchio ``Model`` whose first joint's placement already holds the base pose.

    Parameters
    ----------
    model : pinocchio.Model
        Revolute joints only; its gravity is the world's.
    tool : str
        The tool (grasp) frame's name in the model.
    name : str
        Used in messages.
    ready : (n,) array_like, optional
        A usual posture (rad), the first start of the closed-chain inverse
        kinematics (default: every joint at 0.5 rad, within the limits).
    """

    model: Any = field(repr=False)
    tool: str
    name: str = "arm"
    ready: tuple | None = None
    _data: Any = field(init=False, repr=False, compare=False)
    _tool_id: int = field(init=False, repr=False, compare=False)
    _low: tuple = field(init=False, repr=False, compare=False)
    _zeros: np.ndarray = field(init=False, repr=False, compare=False)
    _n: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m = self.model
        for j in range(1, m.njoints):
            joint = m.joints[j]
            if joint.shortname() not in REVOLUTE:
                raise ParameterError(
                    f"arm '{self.name}': joint '{m.names[j]}' is a {joint.shortname()}: only "
                    "revolute joints are supported (lock a prismatic one with lock=[...])")
        if not m.existFrame(self.tool):
            known = [f.name for f in m.frames][-8:]
            raise ParameterError(f"arm '{self.name}': no frame '{self.tool}' in the model "
                                 f"(its last frames: {', '.join(known)})")
        object.__setattr__(self, "_tool_id", m.getFrameId(self.tool))
        ready = np.full(m.nv, 0.5) if self.ready is None else np.asarray(self.ready, float)
        if ready.shape != (m.nv,):
            raise ParameterError(f"arm '{self.name}': ready needs {m.nv} joint angles, got "
                                 f"{ready.size}")
        object.__setattr__(self, "ready", np.clip(ready, m.lowerPositionLimit,
                                                  m.upperPositionLimit))
        object.__setattr__(self, "_data", m.createData())
        object.__setattr__(self, "_low", np.tril_indices(m.nv, -1))
        object.__setattr__(self, "_zeros", np.zeros(m.nv))  # qdd = 0 (read only)
        self._zeros.flags.writeable = False
        object.__setattr__(self, "_n", int(m.nv))  # asked on every call (0.6 us from pin)

    # ------------------------------------------------------------------
    # construction

    @classmethod
    def from_urdf(cls, path: str | os.PathLike, *, tool: str | None = None, name: str = "arm",
                  base_position=(0.0, 0.0, 0.0), base_rotation=None, gravity=GRAVITY,
                  lock: tuple[str, ...] = (), package_dirs: tuple[str, ...] = (),
                  ready=None) -> SpatialArm:
        """An arm from a URDF file.

        Parameters
        ----------
        path : path-like
        tool : str, optional
            The grasp frame (default: the model's last frame).
        base_position : (3,) array_like
            The base frame's origin in the world (m).
        base_rotation : (3, 3) array_like, optional
            The base frame's axes in the world (default: the world's).
        gravity : (3,) array_like
            In the world frame (m/s^2).
        lock : sequence of str
            Joints held at their reference position (0), e.g. a gripper's fingers.
        package_dirs : sequence of str
            Where ``package://`` paths of the URDF resolve (meshes; not needed here).
        ready : (n,) array_like, optional
            A usual posture (the class docstring).
        """
        pin = _pin()
        p = Path(path)
        if not p.is_file():
            raise DualarmError(f"arm '{name}': cannot read URDF {p}: no such file")
        try:
            model = pin.buildModelFromUrdf(str(p))
        except (RuntimeError, ValueError) as exc:
            raise DualarmError(f"arm '{name}': {p} is not a URDF Pinocchio can read: "
                               f"{str(exc).strip().splitlines()[0]}") from None
        if model.nq != model.nv:
            raise ParameterError(f"arm '{name}': {p} has a floating, planar or continuous "
                                 f"joint (nq = {model.nq}, nv = {model.nv}): only revolute "
                                 "joints are supported")
        if lock:
            missing = [j for j in lock if not model.existJointName(j)]
            if missing:
                raise ParameterError(f"arm '{name}': no joint '{missing[0]}' to lock in {p}")
            ids = [model.getJointId(j) for j in lock]
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
        return cls._placed(model, tool or model.frames[len(model.frames) - 1].name, name,
                           base_position, base_rotation, gravity, ready)

    @classmethod
    def named(cls, robot: str, **kw) -> SpatialArm:
        """A robot of example-robot-data by name (`ROBOTS`: ``panda``, ``ur5``,
        ``ur10``, ``xarm7``), its gripper locked; keywords as `from_urdf`."""
        if robot not in ROBOTS:
            raise DualarmError(f"no robot '{robot}' (known: {', '.join(ROBOTS)}; or give a URDF "
                               "file)")
        rel, tool, lock = ROBOTS[robot]
        path = _robot_data() / rel
        return cls.from_urdf(path, tool=kw.pop("tool", tool), lock=kw.pop("lock", lock),
                             name=kw.pop("name", robot), ready=kw.pop("ready", READY[robot]),
                             **kw)

    @classmethod
    def generic(cls, n_joints: int = 7, *, name: str = "arm", base_position=(0.0, 0.0, 0.0),
                base_rotation=None, gravity=GRAVITY, payload_mass: float = 0.0) -> SpatialArm:
        """A small anthropomorphic arm built in code (no URDF): 6 or 7 revolute joints
        (axes z y y z y z, or z y z y z y z), links of 0.3-0.4 m as solid cylinders of
        radius 0.04 m, torque limits 80 / 40 / 10 N m (shoulder / elbow / wrist).

        ``payload_mass`` (kg) adds a point mass at the tool frame (a carried load)."""
        pin = _pin()
        if n_joints not in (6, 7):
            raise ParameterError(f"generic arm: n_joints must be 6 or 7, got {n_joints!r}")
        axes = "zyyzyz" if n_joints == 6 else "zyzyzyz"
        # (length along z to the next joint, mass) of each link
        links = ([(0.30, 4.0), (0.40, 3.0), (0.35, 2.0), (0.10, 1.0), (0.10, 0.8), (0.08, 0.5)]
                 if n_joints == 6 else
                 [(0.30, 4.0), (0.0, 3.0), (0.40, 2.5), (0.0, 2.0), (0.35, 1.5), (0.0, 1.0),
                  (0.10, 0.5)])
        model = pin.Model()
        parent, offset = 0, 0.0
        r = 0.04
        for i, (ax, (length, mass)) in enumerate(zip(axes, links, strict=True)):
            joint = {"y": pin.JointModelRY, "z": pin.JointModelRZ}[ax]()
            place = pin.SE3(np.eye(3), np.array([0.0, 0.0, offset]))
            limit = 80.0 if i < 2 else 40.0 if i < 4 else 10.0
            jid = model.addJoint(parent, joint, place, f"joint{i + 1}",
                                 np.array([limit]), np.array([2.0]), np.array([-2.9]),
                                 np.array([2.9]))
            L = max(length, 0.05)
            inertia = np.diag([mass * (3 * r * r + L * L) / 12] * 2 + [mass * r * r / 2])
            model.appendBodyToJoint(jid, pin.Inertia(mass, np.array([0.0, 0.0, L / 2]),
                                                     inertia), pin.SE3.Identity())
            parent, offset = jid, length
        tool_place = pin.SE3(np.eye(3), np.array([0.0, 0.0, offset]))
        model.addFrame(pin.Frame("tool", parent, 0, tool_place, pin.FrameType.OP_FRAME))
        if payload_mass > 0:
            model.appendBodyToJoint(parent, pin.Inertia(float(payload_mass), tool_place.translation,
                                                        np.zeros((3, 3))), pin.SE3.Identity())
        return cls._placed(model, "tool", name, base_position, base_rotation, gravity)

    @classmethod
    def _placed(cls, model, tool: str, name: str, base_position, base_rotation, gravity,
                ready=None):
        pin = _pin()
        pos = np.asarray(base_position, dtype=float).reshape(-1)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ParameterError(f"arm '{name}': base_position must be 3 finite numbers (m)")
        R = np.eye(3) if base_rotation is None else _rotation(base_rotation)
        base = pin.SE3(R, pos)
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = base * model.jointPlacements[j]
        for f in model.frames:
            if f.parentJoint == 0:
                f.placement = base * f.placement
        g = np.asarray(gravity, dtype=float).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ParameterError(f"arm '{name}': gravity must be 3 finite numbers (m/s^2)")
        model.gravity = pin.Motion(g, np.zeros(3))
        return cls(model, tool, name, ready)

    # ------------------------------------------------------------------
    # sizes and limits

    @property
    def n(self) -> int:
        """Number of joints."""
        return self._n

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.model.names[j] for j in range(1, self.model.njoints))

    @property
    def q_min(self) -> np.ndarray:
        """Lower joint-angle limits (rad), from the URDF (shape (n,))."""
        return np.array(self.model.lowerPositionLimit)

    @property
    def q_max(self) -> np.ndarray:
        return np.array(self.model.upperPositionLimit)

    @property
    def qd_max(self) -> np.ndarray:
        """Joint-rate limits (rad/s)."""
        return np.array(self.model.velocityLimit)

    @property
    def tau_max(self) -> np.ndarray:
        """Joint-torque limits (N m)."""
        return np.array(self.model.effortLimit)

    @property
    def gravity(self) -> np.ndarray:
        return np.array(self.model.gravity.linear)

    # ------------------------------------------------------------------
    # kinematics

    def _q(self, q, what: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.n,):
            raise ValueError(f"arm '{self.name}': {what} must have {self.n} entries, got "
                             f"{q.size}")
        return q

    def tool_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's rotation (3, 3) and origin (3,) in the world."""
        pin = _pin()
        pin.framesForwardKinematics(self.model, self._data, self._q(q))
        M = self._data.oMf[self._tool_id]
        return np.array(M.rotation), np.array(M.translation)

    def joint_points(self, q) -> np.ndarray:
        """The base's origin, every joint's origin and the tool's, in the world
        (n + 2, 3): the arm as a stick figure (for drawing)."""
        pin = _pin()
        pin.framesForwardKinematics(self.model, self._data, self._q(q))
        base = self.model.frames[0].placement.translation  # the base pose (`_placed`)
        joints = [self._data.oMi[j].translation for j in range(1, self.model.njoints)]
        return np.array([base, *joints, self._data.oMf[self._tool_id].translation])

    def jacobian(self, q) -> np.ndarray:
        """``J (6, n)``: the tool frame's twist ``[v; w] = J qd`` in world axes."""
        pin = _pin()
        return np.array(pin.computeFrameJacobian(self.model, self._data, self._q(q),
                                                 self._tool_id, pin.LOCAL_WORLD_ALIGNED))

    def jacobian_dot_qd(self, q, qd) -> np.ndarray:
        """``Jdot qd`` (6,): the tool frame's classical acceleration ``[a; alpha]`` at
        ``qdd = 0``, in world axes (``[a; alpha] = J qdd + Jdot qd``)."""
        pin = _pin()
        pin.forwardKinematics(self.model, self._data, self._q(q), self._q(qd, "qd"),
                              np.zeros(self.n))
        a = pin.getFrameClassicalAcceleration(self.model, self._data, self._tool_id,
                                              pin.LOCAL_WORLD_ALIGNED)
        return np.concatenate([a.linear, a.angular])

    def jacobian_dot(self, q, qd) -> np.ndarray:
        """``Jdot (6, n)``, the time derivative of `jacobian` along ``qd``
        (``Jdot qd`` = `jacobian_dot_qd`)."""
        pin = _pin()
        pin.computeJointJacobiansTimeVariation(self.model, self._data, self._q(q),
                                               self._q(qd, "qd"))
        pin.updateFramePlacements(self.model, self._data)
        return np.array(pin.getFrameJacobianTimeVariation(self.model, self._data,
                                                          self._tool_id,
                                                          pin.LOCAL_WORLD_ALIGNED))

    # ------------------------------------------------------------------
    # dynamics: M(q) qdd + C(q, qd) qd + g(q) = tau

    def mass_matrix(self, q) -> np.ndarray:
        """``M(q)`` (n, n), symmetric positive definite (CRBA)."""
        pin = _pin()
        M = np.array(pin.crba(self.model, self._data, self._q(q)))
        low = self._low  # CRBA fills the upper triangle only
        M[low] = M.T[low]
        return M

    def control_terms(self, q, qd, out=None) -> tuple[np.ndarray, ...]:
        """``(M, h, g, J, jdq)`` at ``(q, qd)`` in one Pinocchio pass: `mass_matrix`
        ``(n, n)``, ``h = C qd + g`` (n,), `gravity_torque` ``g`` (n,), `jacobian`
        ``J`` (6, n) and `jacobian_dot_qd` (6,); the same numbers (to rounding) as
        those five calls, in about a third of their time (what a spatial control
        step asks of each arm).

        ``out``: five arrays of those shapes to fill (and return) instead of new
        ones, for a compiled step (`dualarm.control.spatial_kernels.arm_arrays`):
        ``q`` and ``qd`` are then taken as they are (float arrays of ``n``
        entries), and ``M``'s upper triangle is filled, as CRBA fills it (the rest
        is left as it was). Seven arrays: also the tool's origin (3,) and axes
        (3, 3), `tool_pose`'s (for the compiled plant,
        `dualarm.model.spatial_kernels.chain_rate`)."""
        pin = _pin()
        m, d = self.model, self._data
        full = out is None
        if full:
            q, qd = self._q(q), self._q(qd, "qd")
            out = (np.empty((self.n, self.n)), np.empty(self.n), np.empty(self.n),
                   np.empty((6, self.n)), np.empty(6))
        M, h, g, J, jdq = out[:5]
        pin.computeAllTerms(m, d, q, qd)  # CRBA, non-linear effects, gravity, J's
        M[...] = d.M
        if full:
            low = self._low  # CRBA fills the upper triangle only
            M[low] = M.T[low]
        h[...] = d.nle
        g[...] = d.g
        J[...] = pin.getFrameJacobian(m, d, self._tool_id, pin.LOCAL_WORLD_ALIGNED)
        if len(out) == 7:  # getFrameJacobian placed the tool frame (data.oMf)
            pose = d.oMf[self._tool_id]
            out[5][...] = pose.translation
            out[6][...] = pose.rotation
        # computeAllTerms's velocity pass leaves the accelerations at qdd = 0 in data.a:
        # the tool's classical acceleration there is Jdot qd
        jdq[...] = pin.getFrameClassicalAcceleration(m, d, self._tool_id,
                                                     pin.LOCAL_WORLD_ALIGNED).vector
        return out

    def jacobians(self, q, qd, out=None) -> tuple[np.ndarray, np.ndarray]:
        """`jacobian` and `jacobian_dot` (6, n) each, from one Pinocchio pass
        (``computeJointJacobiansTimeVariation``). ``out``: two arrays to fill and
        return, ``q`` and ``qd`` then taken as they are (`control_terms`)."""
        pin = _pin()
        m, d = self.model, self._data
        if out is None:
            q, qd = self._q(q), self._q(qd, "qd")
            out = (np.empty((6, self.n)), np.empty((6, self.n)))
        J, Jd = out
        pin.computeJointJacobiansTimeVariation(m, d, q, qd)
        pin.updateFramePlacements(m, d)
        J[...] = pin.getFrameJacobian(m, d, self._tool_id, pin.LOCAL_WORLD_ALIGNED)
        Jd[...] = pin.getFrameJacobianTimeVariation(m, d, self._tool_id,
                                                    pin.LOCAL_WORLD_ALIGNED)
        return out

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """``C(q, qd)`` (n, n) with ``dM/dt - 2 C`` skew-symmetric (Pinocchio's
        Christoffel-consistent factorisation)."""
        pin = _pin()
        return np.array(pin.computeCoriolisMatrix(self.model, self._data, self._q(q),
                                                  self._q(qd, "qd")))

    def gravity_torque(self, q) -> np.ndarray:
        """``g(q)`` (n,): the torques that hold the arm still against gravity."""
        pin = _pin()
        return np.array(pin.computeGeneralizedGravity(self.model, self._data, self._q(q)))

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """``tau = M qdd + C qd + g`` (n,) (RNEA)."""
        pin = _pin()
        return np.array(pin.rnea(self.model, self._data, self._q(q), self._q(qd, "qd"),
                                 self._q(qdd, "qdd")))

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """``qdd`` (n,) under joint torques ``tau`` (ABA)."""
        pin = _pin()
        return np.array(pin.aba(self.model, self._data, self._q(q), self._q(qd, "qd"),
                                self._q(tau, "tau")))

    def parameters(self) -> np.ndarray:
        """The links' inertial parameters (10 n,), 10 per link (module docstring)."""
        return np.concatenate([np.array(self.model.inertias[j].toDynamicParameters())
                               for j in range(1, self.model.njoints)])

    def regressor(self, q, qd, qdd) -> np.ndarray:
        """``Y (n, 10 n)`` with ``Y p = M qdd + C qd + g`` (`parameters`)."""
        pin = _pin()
        return np.array(pin.computeJointTorqueRegressor(
            self.model, self._data, self._q(q), self._q(qd, "qd"), self._q(qdd, "qdd")))

    def slotine_li_regressor(self, q, qd, qd_r, qdd_r) -> np.ndarray:
        """``Y (n, 10 n)`` with ``Y p = M qdd_r + C(q, qd) qd_r + g`` for the
        Christoffel ``C``, the one with ``C(q, x) y = C(q, y) x``: by polarisation of
        the velocity terms ``c(x) = C(q, x) x`` of RNEA,
        ``C(q, qd) qd_r = (c(qd + qd_r) - c(qd - qd_r)) / 4`` (so ``dM/dt - 2 C``
        is skew-symmetric, as Slotine-Li's proof needs): three regressor calls, the
        gravity terms cancelling in the difference."""
        pin = _pin()
        q, zero = self._q(q), self._zeros
        qd, qd_r, qdd_r = self._q(qd, "qd"), self._q(qd_r, "qd_r"), self._q(qdd_r, "qdd_r")
        m, d = self.model, self._data
        # Pinocchio returns its data's array: copy all but the last
        out = pin.computeJointTorqueRegressor(m, d, q, zero, qdd_r).copy()  # M qdd_r + g
        plus = pin.computeJointTorqueRegressor(m, d, q, qd + qd_r, zero).copy()
        plus -= pin.computeJointTorqueRegressor(m, d, q, qd - qd_r, zero)
        plus *= 0.25
        out += plus
        return out

    def kinetic_energy(self, q, qd) -> float:
        """``qd^T M qd / 2`` (J)."""
        qd = self._q(qd, "qd")
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def potential_energy(self, q) -> float:
        """Gravitational potential energy (J), zero at the world origin's height."""
        pin = _pin()
        return float(pin.computePotentialEnergy(self.model, self._data, self._q(q)))

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.1) -> np.ndarray:
        """Joint angles drawn uniformly within the limits, ``margin`` (rad) inside them
        (unlimited joints within +-pi)."""
        lo = np.where(np.isfinite(self.q_min), self.q_min, -math.pi) + margin
        hi = np.where(np.isfinite(self.q_max), self.q_max, math.pi) - margin
        return rng.uniform(lo, hi)


def _robot_data() -> Path:
    """example-robot-data's ``robots`` folder."""
    if importlib.util.find_spec("pinocchio") is None:
        raise DualarmError(NO_PINOCCHIO)
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise DualarmError(NO_ROBOTS) from None
    for f in dist.files or ():
        parts = Path(f).parts
        if "example-robot-data" in parts and "robots" in parts:
            i = parts.index("robots")
            return Path(dist.locate_file(Path(*parts[:i + 1])))
    raise DualarmError(f"example-robot-data {dist.version} holds no robots folder: "
                       "reinstall it (pip install 'dualarm[robots]')")
