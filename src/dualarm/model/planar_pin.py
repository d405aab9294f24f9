"""The planar closed chain embedded in 3-D: the paper's arms and payload as one
Pinocchio model in space, moving in the horizontal plane with gravity normal to
it, an independent formulation of eq. (9) (docs/conventions.md, "The planar case
in 3-D").

Arm k's links are bodies on revolute joints about the world's z axis (its base at
``(x_b, y_b, 0)`` turned by its base angle; each next joint a link length along
the link's x axis), each with its mass, its c.m. on the link's axis and its
inertia about the c.m. about z (the in-plane inertias are irrelevant and set to
that value plus 1e-3 kg m^2; an arm with a link's inertia about its c.m. not
positive, as the paper's literal reading of Table 1, is replaced by its
physically equivalent arm, `dualarm.physically_equivalent_arm`, which has the
same dynamics). The payload rides on x and y slides and a
revolute joint about z (``q = (x_e, y_e, theta_e)`` exactly), with its mass, its
c.m. and its inertia about the c.m. Each grasp is a 6-D rigid constraint between
the arm's tip frame and the payload's grasp frame (Pinocchio's
``constraintDynamics``, its proximal solver: the out-of-plane rows are zero on both
sides, so the constraint set is rank deficient in 3-D and the proximal iterations
find the consistent solution). Gravity along ``-z`` loads only the joints'
bearings, as in the paper's horizontal plane (paper notes item 12).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .spatial_arm import _pin
from .spatial_pin import weld_constraints
from .system import CooperativeSystem, CoopState

__all__ = ["PlanarPinocchioChain", "planar_pinocchio_chain"]


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class PlanarPinocchioChain:
    """One Pinocchio model of a planar `CooperativeSystem` in 3-D
    (`planar_pinocchio_chain`)."""

    system: CooperativeSystem
    model: Any
    data: Any
    constraints: Any
    constraint_data: Any
    settings: Any

    def configuration(self, state: CoopState) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's ``(q, v)``: every arm's joints, then ``(x_e, y_e, theta_e)``."""
        return (np.concatenate([*state.q, state.x]), np.concatenate([*state.qd, state.xd]))

    def accelerations(self, state: CoopState, tau) -> tuple[np.ndarray, tuple]:
        """``(xdd (3,), qdd)`` (one array per arm) under the joint torques ``tau`` (N,)."""
        pin = _pin()
        q, v = self.configuration(state)
        u = np.concatenate([np.asarray(tau, dtype=float).reshape(-1), np.zeros(3)])
        a = pin.constraintDynamics(self.model, self.data, q, v, u, self.constraints,
                                   self.constraint_data, self.settings)
        qdd, o = [], 0
        for n in self.system.n_joints:
            qdd.append(np.array(a[o:o + n]))
            o += n
        return np.array(a[o:o + 3]), tuple(qdd)

    def derivative(self, y: np.ndarray, tau) -> np.ndarray:
        """``dy/dt`` of ``y = [q (N), qd (N), x_e (3), xd_e (3)]`` under ``tau`` (N,)."""
        N = sum(self.system.n_joints)
        q, qd, x, xd = y[:N], y[N:2 * N], y[2 * N:2 * N + 3], y[2 * N + 3:]
        split = np.cumsum(self.system.n_joints)[:-1]
        state = CoopState(x, xd, tuple(np.split(q, split)), tuple(np.split(qd, split)))
        xdd, qdd = self.accelerations(state, tau)
        return np.concatenate([qd, *qdd, xd, xdd])


def planar_pinocchio_chain(system: CooperativeSystem, gravity=(0.0, 0.0, -9.81), *,
                           baumgarte=(0.0, 0.0), mu: float = 1e-8,
                           accuracy: float = 1e-12) -> PlanarPinocchioChain:
    """The planar chain as one Pinocchio model in 3-D (module docstring).

    Parameters
    ----------
    system : CooperativeSystem
    gravity : (3,)
        m/s^2; normal to the plane by default (it then does no work).
    baumgarte : (k_v, k_p)
        Pinocchio's constraint correction gains (for integrating ``derivative``).
    mu, accuracy : float
        The proximal solver's regularisation and its tolerance.
    """
    pin = _pin()
    model = pin.Model()
    tips = []
    for arm in system.arms:
        if any(link.inertia_com <= 0 for link in arm.links):
            # Pinocchio needs positive inertias: the arm with the same dynamics that
            # has them (the base parameters kept; the paper's literal Table 1 reading)
            from .equivalence import physically_equivalent_arm

            arm = physically_equivalent_arm(arm)
        base = arm.base
        parent = 0
        place = pin.SE3(_rz(base[2]), np.array([base[0], base[1], 0.0]))
        for i, link in enumerate(arm.links):
            jid = model.addJoint(parent, pin.JointModelRZ(), place, f"{arm.name}/q{i + 1}")
            izz = link.inertia_com
            model.appendBodyToJoint(
                jid, pin.Inertia(link.mass, np.array([link.com_proximal, 0.0, 0.0]),
                                 np.diag([abs(izz) + 1e-3, abs(izz) + 1e-3, izz])),
                pin.SE3.Identity())
            parent, place = jid, pin.SE3(np.eye(3), np.array([link.length, 0.0, 0.0]))
        tips.append((parent, place))
    P = system.payload
    px = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "payload/x")
    py = model.addJoint(px, pin.JointModelPY(), pin.SE3.Identity(), "payload/y")
    rz = model.addJoint(py, pin.JointModelRZ(), pin.SE3.Identity(), "payload/theta")
    izz = P.inertia_com
    model.appendBodyToJoint(rz, pin.Inertia(P.mass, np.array([*P.com, 0.0]),
                                            np.diag([abs(izz) + 1e-3, abs(izz) + 1e-3, izz])),
                            pin.SE3.Identity())
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    welds = []
    for (jid, tip), g in zip(tips, P.grasps, strict=True):
        gx, gy, alpha = g.as_array()
        welds.append((jid, tip, rz, pin.SE3(_rz(alpha), np.array([gx, gy, 0.0]))))
    data, constraints, cdata = weld_constraints(model, welds, baumgarte)
    settings = pin.ProximalSettings(accuracy, mu, 200)
    return PlanarPinocchioChain(system, model, data, constraints, cdata, settings)
