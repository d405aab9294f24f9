"""The arms' terms in compiled code (`dualarm.model.spatial_rnea`) against Pinocchio's
(`SpatialArm.control_terms`, `tool_pose`, `slotine_li_regressor`, `jacobians`): mass
matrix with armature, non-linear effects, gravity, the tool's Jacobian, its rate,
``Jdot qd`` and pose, and the links' Slotine-Li regressor, for the built-in arms, the
named robots, an arm with joint axes off the frames' axes and a branched model."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import robots_installed  # noqa: E402

from dualarm.model.spatial_arm import SpatialArm  # noqa: E402
from dualarm.model.spatial_chain import rotation  # noqa: E402
from dualarm.model.spatial_rnea import (  # noqa: E402
    arm_tables,
    arm_terms,
    jacobian_and_rate,
    slotine_li_link_regressor,
    stack_tables,
)

RNG = np.random.default_rng(11)


def _odd_arm(branch: bool) -> SpatialArm:
    """Four revolute joints, two about axes off their frames' axes (Pinocchio's
    ``JointModelRevoluteUnaligned``), links with full inertia tensors off their joint
    origins; ``branch``: a fifth joint on the first link that the tool is not on (a
    tree, joint order depth-first as Pinocchio's)."""
    import pinocchio as pin

    m = pin.Model()
    parent = 0
    axes = [None, np.array([0.3, 0.4, 0.866]), None, np.array([-0.6, 0.0, 0.8])]
    kinds = [pin.JointModelRZ, None, pin.JointModelRY, None]
    for i in range(4):
        joint = kinds[i]() if kinds[i] else pin.JointModelRevoluteUnaligned(
            axes[i] / np.linalg.norm(axes[i]))
        place = pin.SE3(rotation(0.2 * i, -0.1, 0.3), np.array([0.02, -0.01, 0.25 if i else 0.1]))
        jid = m.addJoint(parent, joint, place, f"j{i}")
        m.lowerPositionLimit[jid - 1], m.upperPositionLimit[jid - 1] = -3.0, 3.0
        A = RNG.standard_normal((3, 3))
        m.appendBodyToJoint(jid, pin.Inertia(1.0 + i, np.array([0.01, 0.02, 0.1]),
                                             0.01 * (A @ A.T + np.eye(3))), pin.SE3.Identity())
        if branch and i == 0:
            bid = m.addJoint(jid, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0.1, 0, 0])),
                             "side")
            m.appendBodyToJoint(bid, pin.Inertia(0.7, np.array([0.0, 0.05, 0.0]),
                                                 0.002 * np.eye(3)), pin.SE3.Identity())
        parent = jid
    m.addFrame(pin.Frame("tool", parent, 0, pin.SE3(rotation(0.1, 0.2, 0.3),
                                                     np.array([0.0, 0.03, 0.12])),
                         pin.FrameType.OP_FRAME))
    m.gravity = pin.Motion(np.array([0.3, -0.2, -9.81]), np.zeros(3))
    return SpatialArm(m, "tool", "odd")


ARMS = [pytest.param(lambda: SpatialArm.generic(6), id="generic6"),
        pytest.param(lambda: SpatialArm.generic(7, base_position=(0.1, 0.6, 0.2),
                                                base_rotation=rotation(0.3, 0.2, 0.1)),
                     id="generic7-placed"),
        pytest.param(lambda: _odd_arm(False), id="unaligned-axes"),
        pytest.param(lambda: _odd_arm(True), id="branched")]
if robots_installed():
    ARMS += [pytest.param(lambda: SpatialArm.named("panda"), id="panda"),
             pytest.param(lambda: SpatialArm.named("ur5"), id="ur5"),
             pytest.param(lambda: SpatialArm.named("xarm7", gravity=(0.5, 1.0, -9.0)),
                          id="xarm7-tilted-gravity")]


@pytest.mark.parametrize("make", ARMS)
def test_compiled_arm_terms_are_pinocchios(make):
    arm = make()
    n = arm.n
    arm.model.armature[:] = RNG.uniform(0.0, 0.2, n)  # crba adds it to M's diagonal
    tables = arm_tables(arm)
    for _ in range(4):
        q = np.clip(RNG.uniform(-1.5, 1.5, n), arm.q_min, arm.q_max)
        qd = RNG.uniform(-2.0, 2.0, n)
        M, h, g, J, jdq = arm.control_terms(q, qd)
        R_t, p_t = arm.tool_pose(q)
        out = (np.full((n, n), np.nan), np.full(n, np.nan), np.full(n, np.nan),
               np.full((6, n), np.nan), np.full(6, np.nan), np.full(3, np.nan),
               np.full((3, 3), np.nan))
        arm_terms(q, qd, n, *tables, *out)
        for got, want, what in zip(out, (M, h, g, J, jdq, p_t, R_t),
                                   ("M", "h", "g", "J", "Jdot qd", "tool origin", "tool axes"),
                                   strict=True):
            scale = max(1.0, float(np.abs(want).max()))
            assert np.abs(got - want).max() <= 1e-12 * scale, what


def test_stacked_tables_pad_the_shorter_arm():
    a, b = SpatialArm.generic(6), SpatialArm.generic(7)
    parent, *_, tool_joint, _, _, gravity = stack_tables((a, b))
    assert parent.shape == (2, 7) and parent[0, 6] == -1  # padding: no joint
    assert parent[0, :6].tolist() == list(range(-1, 5))
    assert tool_joint.tolist() == [5, 6]
    assert np.allclose(gravity, [[0, 0, -9.81]] * 2)


@pytest.mark.parametrize("make", ARMS)
def test_compiled_link_regressor_and_jacobian_rate_are_pinocchios(make):
    arm = make()
    n = arm.n
    tables = arm_tables(arm)
    for _ in range(3):
        q = np.clip(RNG.uniform(-1.5, 1.5, n), arm.q_min, arm.q_max)
        qd, qd_r, qdd_r = (RNG.uniform(-2.0, 2.0, n) for _ in range(3))
        Y = np.full((n, 10 * n), np.nan)
        slotine_li_link_regressor(q, qd, qd_r, qdd_r, n, *tables, Y)
        want = arm.slotine_li_regressor(q, qd, qd_r, qdd_r)
        assert np.abs(Y - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
        J, Jd = np.full((6, n), np.nan), np.full((6, n), np.nan)
        jacobian_and_rate(q, qd, n, tables.parent, tables.place_R, tables.place_p,
                          tables.axis, tables.tool_joint, tables.tool_R, tables.tool_p, J, Jd)
        J0, Jd0 = arm.jacobians(q, qd)
        assert np.abs(J - J0).max() <= 1e-12 and np.abs(Jd - Jd0).max() <= 1e-12 * max(
            1.0, np.abs(Jd0).max())
