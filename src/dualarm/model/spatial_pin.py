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

from .so3 import cross
from .spatial_arm import _pin
from .spatial_chain import SpatialDynamics, SpatialState, SpatialSystem

__all__ = ["PinocchioChain", "pinocchio_chain", "weld_constraints"]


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
        pin = _pin()
        quat = pin.Quaternion(s.R)
        quat.normalize()
        q = np.concatenate([*s.q, s.p, quat.coeffs()])
        # [R^T v; R^T w] as the rows of V (2, 3) times R
        v = np.concatenate([*s.qd, (np.reshape(s.V, (2, 3)) @ s.R).ravel()])
        return q, v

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
        ``constraintDynamics`` (its Baumgarte gains from `pinocchio_chain`)."""
        s = self.system.unpack(y)
        return self.system.rate(s, self.dynamics(s, tau))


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
