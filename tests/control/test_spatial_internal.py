"""Internal wrenches of the spatial grasp (`dualarm.control.spatial_internal`): the
split into a motion part and an internal part, and the internal-wrench rule that
regulates the internal part in the plant while the payload moves as under least
squares."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms as two_arms  # noqa: E402

from dualarm.control.spatial import SE3BangBang, SpatialComputedTorque  # noqa: E402
from dualarm.control.spatial_internal import (  # noqa: E402
    grasp_transpose,
    internal_rows,
    internal_wrench,
    motion_wrenches,
    squeeze_wrench,
)
from dualarm.model.spatial_chain import rotation  # noqa: E402

TRAJ = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                   rotation(0.1, -0.05, 0.0), 1.0)


@pytest.fixture(scope="module")
def chain():
    system = two_arms(7, 6)
    r = TRAJ(0.0)
    s = system.state(r.p, rotation(0.2, -0.3, 0.4) @ r.R)
    return system, s


def test_the_motion_part_is_a_rigid_force_field_with_equal_moments(chain):
    system, s = chain
    f = np.array([3.0, -2.0, 19.6, 0.4, -0.7, 0.2])
    F = motion_wrenches(system, s, f)
    assert np.allclose(grasp_transpose(system, s) @ F.ravel(), f, atol=1e-12)
    assert np.allclose(F[0, 3:], F[1, 3:])  # equal moments
    r = [s.p + s.R @ g[0] for g in system.payload.grasps]
    # no force along the line joining the grasps (a rigid field a + b x r)
    assert (F[0, :3] - F[1, :3]) @ (r[1] - r[0]) == pytest.approx(0, abs=1e-12)
    assert np.allclose(internal_wrench(system, s, F), 0, atol=1e-12)


def test_the_internal_part_has_no_net_wrench_and_is_a_projection(chain):
    system, s = chain
    F = np.random.default_rng(3).normal(size=(2, 6)) * 10
    Fi = internal_wrench(system, s, F)
    assert np.allclose(grasp_transpose(system, s) @ Fi.ravel(), 0, atol=1e-11)
    assert np.allclose(internal_wrench(system, s, Fi), Fi, atol=1e-11)
    B = internal_rows(system, s)
    assert B.shape == (6, 12) and np.linalg.matrix_rank(B) == 6
    assert np.allclose(B @ (F - Fi).ravel(), 0, atol=1e-10)
    S = squeeze_wrench(system, s, 7.0)
    assert np.allclose(internal_wrench(system, s, S), S, atol=1e-12)
    assert np.linalg.norm(S[0, :3]) == pytest.approx(7.0)


@pytest.mark.parametrize("squeeze", [0.0, 15.0])
def test_the_rule_sets_the_plants_internal_wrench(chain, squeeze):
    system, s = chain
    ref = TRAJ(0.4)
    q_ref = tuple(q + 0.05 for q in s.q)
    ls = SpatialComputedTorque(system, q_ref=q_ref)
    rule = SpatialComputedTorque(system, q_ref=q_ref, squeeze=squeeze)
    d_ls = system.constrained_dynamics(s, ls.torques(0.4, s, ref))
    d = system.constrained_dynamics(s, rule.torques(0.4, s, ref))
    # least squares squeezes or twists the box: more than a newton or a newton metre
    assert np.abs(internal_wrench(system, s, d_ls.wrenches) - squeeze_wrench(
        system, s, squeeze)).max() > 1.0
    assert np.allclose(internal_wrench(system, s, d.wrenches),
                       squeeze_wrench(system, s, squeeze), atol=1e-9)
    # the same payload acceleration and self-motion as least squares
    assert np.allclose(d.Vdot, d_ls.Vdot, atol=1e-9)
    for qdd, qdd_ls in zip(d.qdd, d_ls.qdd, strict=True):
        assert np.allclose(qdd, qdd_ls, atol=1e-8)


def test_a_squeeze_needs_two_arms(chain):
    import dualarm as da

    system, s = chain
    one = da.SpatialSystem(system.arms[:1], da.SpatialPayload(
        2.0, (0, 0, 0), np.eye(3) * 0.01, system.payload.grasps[:1]), system.gravity)
    s1 = one.state(s.p, s.R)
    assert np.allclose(squeeze_wrench(one, s1, 0.0), 0)
    with pytest.raises(ValueError, match="a squeeze is defined for two arms"):
        squeeze_wrench(one, s1, 5.0)


def test_the_compiled_internal_part_is_the_numpy_one(chain):
    from dualarm.control.spatial_kernels import internal_part

    system, s = chain
    F = np.random.default_rng(4).normal(size=(2, 6)) * 10
    grasp_r = np.array([r for r, _ in system.payload.grasps])
    got = internal_part(np.ascontiguousarray(s.R), grasp_r, F)
    assert np.allclose(got, internal_wrench(system, s, F), rtol=0, atol=1e-12)
