"""The spatial closed chain as one Pinocchio model with rigid 6-D constraints: an
independent formulation for cross-checks, a cost reference, and the spatial
simulator's default plant (Pinocchio's ``constraintDynamics``, Carpentier et al.
2019; its proximal solver of the KKT system).

Every arm's joints (renamed ``<arm>/<joint>``) and a free-flyer joint carrying the
payload's inertia sit in one model; each grasp is a ``CONTACT_6D``
``RigidConstraintModel`` between the tool frame and the payload's grasp frame.
Pinocchio's free-flyer velocity is the body twist in the payload's own axes at its
reference point; `pinocchio_state` and `pinocchio_constrained_dynamics` convert
to and from dualarm's world-axes twist (docs/conventions.md, "The spatial closed
chain").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .jit import kernel
from .so3 import cross
from .spatial_arm import _pin
from .spatial_chain import SpatialDynamics, SpatialState, SpatialSystem

__all__ = ["PinocchioChain", "pinocchio_chain", "weld_constraints", "pinocchio_state",
           "pinocchio_rate", "warm_up"]


@dataclass(frozen=True, eq=False)
class PinocchioChain:
    """One Pinocchio model of a `SpatialSystem` (`pinocchio_chain`)."""

    system: SpatialSystem
    model: Any
    data: Any
    constraints: Any
    constraint_data: Any
    payload_joint: int
    _slices: tuple = field(init=False, repr=False)  # every arm's joints in q, v and a

    def __post_init__(self) -> None:
        out, o = [], 0
        for arm in self.system.arms:
            out.append(slice(o, o + arm.n))
            o += arm.n
        object.__setattr__(self, "_slices", tuple(out))

    def configuration(self, s: SpatialState) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's ``(q, v)`` of state ``s``: the joints, then the payload's
        position and quaternion ``(x, y, z, w)``, its body twist."""
        return pinocchio_state(self.system.pack(s), self._slices[-1].stop)

    def dynamics(self, s: SpatialState, tau) -> SpatialDynamics:
        """``constraintDynamics`` at ``s`` under the arms' torques ``tau`` (one array per
        arm), as dualarm's `SpatialDynamics` (world axes; ``wrenches`` are not
        converted and left empty)."""
        pin = _pin()
        q, v = self.configuration(s)
        u = np.concatenate([*tau, np.zeros(6)]).astype(float, copy=False)
        a = pin.constraintDynamics(self.model, self.data, q, v, u, self.constraints,
                                   self.constraint_data)
        N = self._slices[-1].stop
        # the body's spatial acceleration -> the reference point's classical one:
        # [R (a_l + w_l x v_l); R alpha]
        acc = np.reshape(a[N:], (2, 3)).copy()
        acc[0] += cross(v[N + 3:], v[N:N + 3])
        Vdot = (acc @ s.R.T).ravel()
        return SpatialDynamics(Vdot, tuple(a[sl] for sl in self._slices), np.zeros((0, 6)))

    def derivative(self, y: np.ndarray, tau) -> np.ndarray:
        """``dy/dt`` of `SpatialSystem.pack`'s vector under ``tau`` (one array per arm):
        the same layout as `SpatialSystem.derivative`, the accelerations from
        ``constraintDynamics`` (its Baumgarte gains from `pinocchio_chain`). The
        same numbers as `SpatialSystem.rate` of `dynamics`, with the conversions
        to and from Pinocchio's state compiled (`pinocchio_state`, `pinocchio_rate`)."""
        pin = _pin()
        y = np.ascontiguousarray(y, dtype=float)
        N = self._slices[-1].stop
        q, v = pinocchio_state(y, N)
        u = np.concatenate([*tau, np.zeros(6)]).astype(float, copy=False)
        a = pin.constraintDynamics(self.model, self.data, q, v, u, self.constraints,
                                   self.constraint_data)
        return pinocchio_rate(y, v, np.asarray(a, dtype=float), N)


@kernel
def _quaternion(R):
    """The unit quaternion ``(x, y, z, w)`` of rotation ``R`` (Eigen's conversion,
    as ``pinocchio.Quaternion(R)``, normalised)."""
    qv = np.zeros(4)
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0:
        t = np.sqrt(t + 1.0)
        qv[3] = 0.5 * t
        t = 0.5 / t
        qv[0] = (R[2, 1] - R[1, 2]) * t
        qv[1] = (R[0, 2] - R[2, 0]) * t
        qv[2] = (R[1, 0] - R[0, 1]) * t
    else:
        i = 0
        if R[1, 1] > R[0, 0]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        j = (i + 1) % 3
        k = (j + 1) % 3
        t = np.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
        qv[i] = 0.5 * t
        t = 0.5 / t
        qv[3] = (R[k, j] - R[j, k]) * t
        qv[j] = (R[j, i] + R[i, j]) * t
        qv[k] = (R[k, i] + R[i, k]) * t
    return qv / np.sqrt(np.sum(qv * qv))


@kernel
def pinocchio_state(y, N):
    """Pinocchio's ``(q, v)`` of `SpatialSystem.pack`'s vector ``y`` with ``N`` joints
    (`PinocchioChain.configuration`): the joints, the payload's position and
    quaternion ``(x, y, z, w)``; the joint rates and its body twist ``R^T V``."""
    R = y[2 * N + 3:2 * N + 12].reshape(3, 3)
    q = np.empty(N + 7)
    q[:N] = y[:N]
    q[N:N + 3] = y[2 * N:2 * N + 3]
    q[N + 3:] = _quaternion(R)
    v = np.empty(N + 6)
    v[:N] = y[N:2 * N]
    V = y[2 * N + 12:2 * N + 18]
    for i in range(3):
        v[N + i] = R[0, i] * V[0] + R[1, i] * V[1] + R[2, i] * V[2]
        v[N + 3 + i] = R[0, i] * V[3] + R[1, i] * V[4] + R[2, i] * V[5]
    return q, v


@kernel
def pinocchio_rate(y, v, a, N):
    """``dy/dt = [qd, qdd, v, [w]x R, Vdot]`` (`SpatialSystem.rate`) from Pinocchio's
    accelerations ``a`` (N + 6,) at ``(y, v)`` (`pinocchio_state`): the free flyer's
    spatial acceleration ``(a_l, alpha)`` in body axes is the reference point's
    classical one ``[R (a_l + w_l x v_l); R alpha]``."""
    R = y[2 * N + 3:2 * N + 12].reshape(3, 3)
    V = y[2 * N + 12:2 * N + 18]
    out = np.empty(y.size)
    out[:N] = y[N:2 * N]
    out[N:2 * N] = a[:N]
    out[2 * N:2 * N + 3] = V[:3]
    w = V[3:]
    for r in range(3):  # [w]x R, row by row
        for c in range(3):
            out[2 * N + 3 + 3 * r + c] = (w[(r + 1) % 3] * R[(r + 2) % 3, c]
                                           - w[(r + 2) % 3] * R[(r + 1) % 3, c])
    vl, wl = v[N:N + 3], v[N + 3:N + 6]
    al = np.empty(3)
    al[0] = a[N] + wl[1] * vl[2] - wl[2] * vl[1]
    al[1] = a[N + 1] + wl[2] * vl[0] - wl[0] * vl[2]
    al[2] = a[N + 2] + wl[0] * vl[1] - wl[1] * vl[0]
    for i in range(3):
        out[2 * N + 12 + i] = R[i, 0] * al[0] + R[i, 1] * al[1] + R[i, 2] * al[2]
        out[2 * N + 15 + i] = R[i, 0] * a[N + 3] + R[i, 1] * a[N + 4] + R[i, 2] * a[N + 5]
    return out


def pinocchio_chain(system: SpatialSystem, baumgarte=(0.0, 0.0)) -> PinocchioChain:
    """The chain as one Pinocchio model with a 6-D constraint per grasp;
    ``baumgarte = (k_v, k_p)``: Pinocchio's correction of each grasp's velocity and
    pose error (for integrating `PinocchioChain.derivative`)."""
    pin = _pin()
    model = pin.Model()
    tools = []
    for arm in system.arms:
        src = arm.model
        ids = {0: 0}
        for j in range(1, src.njoints):
            jid = model.addJoint(ids[src.parents[j]], src.joints[j], src.jointPlacements[j],
                                 f"{arm.name}/{src.names[j]}", src.effortLimit[[j - 1]],
                                 src.velocityLimit[[j - 1]], src.lowerPositionLimit[[j - 1]],
                                 src.upperPositionLimit[[j - 1]])
            model.appendBodyToJoint(jid, src.inertias[j], pin.SE3.Identity())
            ids[j] = jid
        f = src.frames[src.getFrameId(arm.tool)]
        tools.append((ids[f.parentJoint], f.placement))
    P = system.payload
    free = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "payload")
    model.appendBodyToJoint(free, pin.Inertia(P.mass, np.asarray(P.com), np.asarray(P.inertia)),
                            pin.SE3.Identity())
    model.gravity = pin.Motion(np.asarray(system.gravity, dtype=float), np.zeros(3))
    welds = [(jid, place, free, pin.SE3(Rg, r))
             for (jid, place), (r, Rg) in zip(tools, P.grasps, strict=True)]
    data, constraints, cdata = weld_constraints(model, welds, baumgarte)
    return PinocchioChain(system, model, data, constraints, cdata, free)


def weld_constraints(model, welds, baumgarte=(0.0, 0.0)) -> tuple[Any, Any, Any]:
    """``(data, constraints, constraint_data)`` of ``model`` with a ``CONTACT_6D``
    constraint (local frames) per ``(joint1, placement1, joint2, placement2)`` of
    ``welds``, Baumgarte gains ``(k_v, k_p)``, ready for ``constraintDynamics``."""
    pin = _pin()
    constraints = pin.StdVec_RigidConstraintModel()
    for j1, place1, j2, place2 in welds:
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, model, j1, place1, j2,
                                      place2, pin.ReferenceFrame.LOCAL)
        bp = cm.m_baumgarte_parameters
        bp.Kd, bp.Kp = float(baumgarte[0]), float(baumgarte[1])
        cm.setBaumgarteCorrectorParameters(bp)
        constraints.append(cm)
    data = model.createData()
    cdata = pin.StdVec_RigidConstraintData()
    for c in constraints:
        cdata.append(c.createData())
    pin.initConstraintDynamics(model, data, constraints, cdata)
    return data, constraints, cdata


def warm_up() -> None:
    """Compile (or load) `pinocchio_state` and `pinocchio_rate` for the argument types
    the plant passes (no Pinocchio needed: the package's build calls this,
    `dualarm.study.kernel_cache`)."""
    N = 14
    y = np.zeros(2 * N + 18)
    y[2 * N + 3:2 * N + 12] = np.eye(3).ravel()
    q, v = pinocchio_state(y, N)
    pinocchio_rate(y, v, np.zeros(N + 6), N)
