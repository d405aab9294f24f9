"""Force distribution (section 4): eq. (11) reproduced, optimality, internal wrenches."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import initial_redundant_state, paper, random_reachable_state, random_system

import dualarm as da
from dualarm.control.distribution import (
    InternalForce,
    LeastSquares,
    WeightedLeastSquares,
    distribute,
    internal_wrench,
    squeeze,
)


def A_transpose(system, state):
    """[A_1^T ... A_K^T] (3, N), A_k^T = J_ek^T Q_k J_k M_k^-1 (eq. 11), by plain numpy."""
    blocks = []
    for k, arm in enumerate(system.arms):
        J = arm.jacobian(state.q[k])
        Minv = np.linalg.inv(arm.mass_matrix(state.q[k]))
        Q = np.linalg.inv(J @ Minv @ J.T)
        blocks.append(system.payload.grasp_jacobian(k, state.x[2]).T @ Q @ J @ Minv)
    return np.hstack(blocks)


@pytest.fixture(params=["paper", "redundant"])
def case(request, rng):
    if request.param == "paper":
        system = paper("com")
        return system, random_reachable_state(system, rng, da.PAPER_START)
    system, _ = random_system(rng, (5, 3))
    st0 = initial_redundant_state(system, rng)
    return system, system.state(st0.x, (0.05, -0.02, 0.1), z=system.minimal(st0)[3:5])


def test_least_squares_reproduces_f_and_is_minimum_norm(case, rng):
    system, state = case
    f = rng.normal(size=3)
    tau = distribute(system, state, f, LeastSquares())
    At = A_transpose(system, state)
    np.testing.assert_allclose(At @ tau, f, atol=1e-10)
    np.testing.assert_allclose(tau, np.linalg.lstsq(At, f, rcond=None)[0], atol=1e-10)
    null = np.linalg.svd(At)[2][3:].T  # null-space basis of A^T
    for _ in range(5):
        assert np.linalg.norm(tau + null @ rng.normal(size=null.shape[1])) > np.linalg.norm(tau)


def test_weighted_least_squares_is_weighted_minimum(case, rng):
    system, state = case
    N = sum(system.n_joints)
    w = rng.uniform(0.2, 5.0, N)
    f = rng.normal(size=3)
    tau = distribute(system, state, f, WeightedLeastSquares(tuple(w)))
    At = A_transpose(system, state)
    np.testing.assert_allclose(At @ tau, f, atol=1e-10)
    Wh = np.diag(1 / np.sqrt(w))
    expected = Wh @ np.linalg.lstsq(At @ Wh, f, rcond=None)[0]
    np.testing.assert_allclose(tau, expected, atol=1e-10)


def test_internal_force_rule_achieves_commanded_internal_wrench(case, rng):
    """With an exact model the plant's actual internal wrench equals the command, and the
    payload still receives f_ec (eq. 11)."""
    system, state = case
    f = rng.normal(size=3)
    target = rng.normal(size=(system.n_arms, 3))
    for rule in (InternalForce(), InternalForce(tuple(map(tuple, target)))):
        tau = distribute(system, state, f, rule)
        np.testing.assert_allclose(A_transpose(system, state) @ tau, f, atol=1e-9)
        dyn = system.forward_dynamics(state, tau)
        achieved = internal_wrench(system, state, dyn.wrenches)
        wanted = np.zeros_like(target) if rule.target is None else internal_wrench(
            system, state, -target)
        np.testing.assert_allclose(achieved, wanted, atol=1e-9)


def test_internal_wrench_is_the_null_space_part(case, rng):
    system, state = case
    w = rng.normal(size=(system.n_arms, 3))  # payload-on-arm wrenches
    wi = internal_wrench(system, state, w)
    G = np.hstack([system.payload.grasp_jacobian(k, state.x[2]).T for k in range(system.n_arms)])
    np.testing.assert_allclose(G @ wi.reshape(-1), 0, atol=1e-12)  # it moves nothing
    np.testing.assert_allclose(internal_wrench(system, state, -wi), wi, atol=1e-12)  # projector


def test_squeeze_of_a_bar():
    """Two arms pushing the grasp points towards each other with 5 N squeeze the bar by 5 N;
    the motion part of any net wrench never squeezes."""
    system = paper("com")
    state = system.state(da.PAPER_START)
    u = system.payload.grasp_pose(1, state.x)[:2] - system.payload.grasp_pose(0, state.x)[:2]
    u /= np.linalg.norm(u)
    push = np.array([[*(5 * u), 0.0], [*(-5 * u), 0.0]])  # arm-on-payload forces
    wi = internal_wrench(system, state, -push)
    assert squeeze(system, state, wi) == pytest.approx(5.0)
    tau = distribute(system, state, np.array([3.0, -1.0, 0.4]), InternalForce())
    wi0 = internal_wrench(system, state, system.forward_dynamics(state, tau).wrenches)
    assert abs(squeeze(system, state, wi0)) < 1e-9


def test_least_squares_is_geometric_for_square_arms(rng):
    """Section 4: with invertible arm Jacobians the inertia tensors cancel."""
    a, b = paper("distal"), paper("com")
    st = random_reachable_state(a, rng, da.PAPER_START)
    f = rng.normal(size=3)
    np.testing.assert_allclose(distribute(a, st, f), distribute(b, st, f), atol=1e-12)


def test_rule_validation():
    system = paper("com")
    with pytest.raises(ValueError, match="needs 6 weights"):
        WeightedLeastSquares((1.0, 2.0)).pack(system)
    with pytest.raises(ValueError, match="must all be > 0"):
        WeightedLeastSquares((1.0, -2.0))
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        InternalForce(((0, 0, 0),)).pack(system)


def test_unweighted_square_arms_in_scalars_are_the_general_sums(case, rng):
    """Least squares writes a square arm's A_k^T and normal-matrix share out in scalars
    (`_square_normal_into`); weighted least squares with unit weights takes the general
    loops, whose products by 1.0 change no bit: the two give the same torques bit for
    bit (a redundant arm takes the general loops in both)."""
    system, state = case
    N = sum(system.n_joints)
    for _ in range(10):
        f = rng.normal(size=3)
        np.testing.assert_array_equal(
            distribute(system, state, f, LeastSquares()),
            distribute(system, state, f, WeightedLeastSquares((1.0,) * N)))
