"""The compiled spatial control steps against their numpy reference form: computed
torque, the reduced-order law (both compensations, with and without a posture,
adaptation on and off, least norm and the internal-wrench rule) and the full-order
law, on two 7-joint arms, a 6- and a
7-joint arm (padded arrays) and two 6-joint arms; the arm's batched Pinocchio terms
against the single calls; the null-space basis; the internal-wrench rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms as two_arms  # noqa: E402

from dualarm.control.spatial import SE3BangBang, SpatialComputedTorque  # noqa: E402
from dualarm.control.spatial_adaptive import (  # noqa: E402
    SpatialFullAdaptive,
    SpatialReducedAdaptive,
)
from dualarm.control.spatial_kernels import _null_basis  # noqa: E402
from dualarm.model.spatial_chain import rotation  # noqa: E402

TRAJ = SE3BangBang((0.5, 0.0, 0.5), rotation(0, 0, 0.2), (0.6, 0.1, 0.6),
                   rotation(0.2, -0.1, -0.1), 1.0)


def _states(system, n=3):
    """Consistent states along the reference, then with the joint rates and the
    payload's pose disturbed (the laws are functions of any state)."""
    rng = np.random.default_rng(7)
    s0 = system.state(TRAJ(0.0).p, TRAJ(0.0).R)
    out = []
    for i in range(n):
        t = 0.1 + 0.2 * i
        s = system.state(TRAJ(t).p, TRAJ(t).R, TRAJ(t).V + 0.05 * rng.standard_normal(6),
                         seeds=s0.q)
        out.append((t, dataclasses.replace(
            s, qd=tuple(qd + 0.1 * rng.standard_normal(qd.size) for qd in s.qd),
            p=s.p + 0.01 * rng.standard_normal(3))))
    return s0, out


def _close(a, b, what):
    scale = max(float(np.abs(b).max()), 1e-12)
    assert np.abs(np.asarray(a) - b).max() <= 1e-11 * scale, what


@pytest.mark.parametrize("joints", [(7, 7), (6, 7), (6, 6)])
def test_compiled_steps_equal_the_numpy_reference(joints):
    system = two_arms(*joints)
    s0, states = _states(system)
    p_hat = system.payload.parameters() * 1.3 + 0.01
    ctls = [SpatialComputedTorque(system, q_ref=s0.q), SpatialComputedTorque(system, lam=3),
            SpatialReducedAdaptive(system, q_ref=s0.q),
            SpatialReducedAdaptive(system, q_ref=s0.q, compensate="arms"),
            SpatialReducedAdaptive(system, wq=3, adapt=False),
            # the internal-wrench rule: a squeeze, none, and with the arms compensated
            SpatialComputedTorque(system, q_ref=s0.q, squeeze=5.0),
            SpatialReducedAdaptive(system, q_ref=s0.q, squeeze=0.0),
            SpatialReducedAdaptive(system, compensate="arms", squeeze=-3.0),
            SpatialFullAdaptive(system, q_ref=s0.q), SpatialFullAdaptive(system, lam=4)]
    for ctl in ctls:
        ref_ctl = dataclasses.replace(ctl, compiled=False)
        assert ctl.compiled and not ref_ctl.compiled
        c = np.zeros(0)
        if isinstance(ctl, SpatialFullAdaptive):
            c = ctl.initial_state() * 1.2 + 0.001
        elif ctl.state_names:
            c = p_hat
        for t, s in states:
            got, want = ctl.compute(t, s, c, TRAJ(t)), ref_ctl.compute(t, s, c, TRAJ(t))
            what = f"{type(ctl).__name__} {joints} t={t}"
            _close(got.tau, want.tau, what + " tau")
            _close(got.f_ec, want.f_ec, what + " f")
            _close(got.s, want.s, what + " s")
            if c.size:
                _close(got.c_dot, want.c_dot, what + " c_dot")
            else:
                assert got.c_dot.shape == (0,)


def test_the_internal_wrench_rule_and_the_projection_match_their_numpy_form():
    system = two_arms()
    s0, states = _states(system, 1)
    t, s = states[0]
    for ctl in (SpatialComputedTorque(system, q_ref=s0.q, squeeze=5.0),
                SpatialReducedAdaptive(system, q_ref=s0.q, squeeze=0.0),
                SpatialReducedAdaptive(system, q_ref=s0.q, projection="floor")):
        c = ctl.initial_state() * 0.2 if ctl.state_names else np.zeros(0)
        got = ctl.compute(t, s, c, TRAJ(t))
        want = dataclasses.replace(ctl, compiled=False).compute(t, s, c, TRAJ(t))
        _close(got.tau, want.tau, f"{ctl!r:.40} tau")
        if c.size:
            _close(got.c_dot, want.c_dot, "c_dot")


def test_arm_control_terms_are_the_single_pinocchio_calls():
    system = two_arms()
    arm = system.arms[0]
    rng = np.random.default_rng(3)
    q, qd = arm.random_configuration(rng), rng.standard_normal(arm.n)
    M, h, g, J, jdq = arm.control_terms(q, qd)
    assert np.allclose(M, arm.mass_matrix(q), atol=1e-13, rtol=0)
    assert np.allclose(h, arm.inverse_dynamics(q, qd, np.zeros(arm.n)), atol=1e-12, rtol=0)
    assert np.allclose(g, arm.gravity_torque(q), atol=1e-12, rtol=0)
    assert np.allclose(J, arm.jacobian(q), atol=1e-14, rtol=0)
    assert np.allclose(jdq, arm.jacobian_dot_qd(q, qd), atol=1e-12, rtol=0)
    with pytest.raises(ValueError, match="arm 'A': qd must have 7 entries"):
        arm.control_terms(q, qd[:3])
    J2, Jd = arm.jacobians(q, qd)
    assert np.allclose(J2, arm.jacobian(q), atol=1e-14, rtol=0)
    assert np.allclose(Jd, arm.jacobian_dot(q, qd), atol=1e-14, rtol=0)


@pytest.mark.parametrize("n", [7, 8, 9])
def test_null_basis_is_orthonormal_and_spans_the_jacobians_null_space(n):
    J = np.random.default_rng(n).standard_normal((6, n))
    Z = _null_basis(J)
    assert Z.shape == (n - 6, n)
    assert np.allclose(Z @ Z.T, np.eye(n - 6), atol=1e-13)
    assert np.abs(J @ Z.T).max() < 1e-13


def test_a_posture_of_the_wrong_size_is_refused_at_construction():
    system = two_arms()
    with pytest.raises(ValueError, match=r"q_ref must give one posture per arm of \[7, 7\] "
                                         r"joints, got \[7, 3\]"):
        SpatialComputedTorque(system, q_ref=(np.zeros(7), np.zeros(3)))


@pytest.mark.parametrize("K", [2, 3])
def test_compiled_internal_rows_are_the_svd_rows_recombined(K):
    # the written-out null-space basis of G^T and numpy's SVD one give rows B with the
    # same row space: the same constraints B F = B F_I on the grasp wrenches
    from types import SimpleNamespace

    from dualarm.control import spatial_internal
    from dualarm.control.spatial_kernels import internal_rows
    from dualarm.model.spatial_arm import SpatialArm
    from dualarm.model.spatial_chain import SpatialPayload, SpatialSystem

    rng = np.random.default_rng(K)
    grasps = tuple((0.2 * rng.standard_normal(3), rotation(*rng.standard_normal(3)))
                   for _ in range(K))
    system = SpatialSystem(
        tuple(SpatialArm.generic(6, name=f"a{k}", base_position=(0, 0.6 * k, 0))
              for k in range(K)),
        SpatialPayload(1.0, (0, 0, 0.01), 0.01 * np.eye(3), grasps))
    R = rotation(*rng.standard_normal(3))
    B_np = spatial_internal.internal_rows(system, SimpleNamespace(R=R))
    B = internal_rows(R, np.array([r for r, _ in grasps]))
    assert B.shape == B_np.shape == (6 * K - 6, 6 * K)
    assert np.linalg.matrix_rank(B) == 6 * K - 6
    outside = np.eye(6 * K) - np.linalg.pinv(B_np) @ B_np  # the complement of B_np's rows
    assert np.abs(B @ outside).max() < 1e-12 * np.abs(B).max()
