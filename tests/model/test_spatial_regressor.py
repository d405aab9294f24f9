"""The payload's rigid-body model in 6-D (`dualarm.model.spatial_regressor`) and the
arms' Slotine-Li regressor: ``Y p = M a + C V_r + g``, ``C V`` the Newton-Euler
velocity terms, ``dM/dt - 2C`` skew-symmetric, and ``Jdot`` against finite
differences."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms  # noqa: E402

from dualarm.model.spatial_arm import SpatialArm  # noqa: E402
from dualarm.model.spatial_chain import exp3, rotation  # noqa: E402
from dualarm.model.spatial_regressor import (  # noqa: E402
    payload_coriolis,
    payload_gravity,
    payload_mass_matrix,
    payload_regressor,
)

RNG = np.random.default_rng(5)


def cases(n=5):
    system = spatial_two_arms()
    for _ in range(n):
        yield (system, rotation(*RNG.normal(size=3)), RNG.normal(size=6), RNG.normal(size=6),
               RNG.normal(size=6))


def test_payload_model_is_newton_euler_and_its_regressor_is_linear_in_the_parameters():
    for system, R, V, Vr, a in cases():
        p = system.payload.parameters()
        g = np.asarray(system.gravity)
        M, b = system.payload_terms(R, V)  # Newton-Euler, written independently
        assert np.allclose(payload_mass_matrix(p, R), M, atol=1e-15)
        assert np.allclose(payload_coriolis(p, R, V) @ V + payload_gravity(p, R, g), b,
                           atol=1e-14)
        Y = payload_regressor(R, V, Vr, a, g)
        assert Y.shape == (6, 10)
        assert np.allclose(Y @ p, M @ a + payload_coriolis(p, R, V) @ Vr
                           + payload_gravity(p, R, g), atol=1e-13)
        # linear in p: any other body's parameters (not only this payload's)
        q = RNG.normal(size=10)
        assert np.allclose(Y @ q, payload_mass_matrix(q, R) @ a + payload_coriolis(q, R, V) @ Vr
                           + payload_gravity(q, R, g), atol=1e-13)


def test_payload_dM_minus_2C_is_skew_symmetric():
    h = 1e-6
    for system, R, V, _, _ in cases():
        p = system.payload.parameters()
        dM = (payload_mass_matrix(p, exp3(h * V[3:]) @ R)
              - payload_mass_matrix(p, exp3(-h * V[3:]) @ R)) / (2 * h)
        N = dM - 2 * payload_coriolis(p, R, V)
        assert np.abs(N + N.T).max() < 1e-9
        assert np.abs(N).max() > 1e-3  # not trivially zero


@pytest.mark.parametrize("n", [6, 7])
def test_arm_slotine_li_regressor_and_jacobian_derivative(n):
    arm = SpatialArm.generic(n)
    p = arm.parameters()
    h = 1e-6
    for _ in range(4):
        q = arm.random_configuration(RNG)
        qd, qd_r, qdd_r = (RNG.uniform(-1, 1, n) for _ in range(3))
        C = arm.coriolis_matrix(q, qd)  # Pinocchio's, skew-consistent
        Y = arm.slotine_li_regressor(q, qd, qd_r, qdd_r)
        expect = arm.mass_matrix(q) @ qdd_r + C @ qd_r + arm.gravity_torque(q)
        assert np.allclose(Y @ p, expect, rtol=0, atol=1e-10 * max(1, np.abs(expect).max()))
        # at qd_r = qd it is the inverse dynamics
        assert np.allclose(arm.slotine_li_regressor(q, qd, qd, qdd_r) @ p,
                           arm.inverse_dynamics(q, qd, qdd_r), atol=1e-10)
        Jd = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) / (2 * h)
        assert np.allclose(arm.jacobian_dot(q, qd), Jd, atol=1e-7)
        assert np.allclose(arm.jacobian_dot(q, qd) @ qd, arm.jacobian_dot_qd(q, qd), atol=1e-12)


def _body(rng, m=None):
    """A random rigid body's 10 parameters about a body-frame origin off its c.m."""
    from dualarm.model.so3 import skew

    m = rng.uniform(0.5, 3.0) if m is None else m
    c = rng.normal(size=3) * 0.1
    d = rng.uniform(0.01, 0.1, size=3)  # principal second moments: a real body's
    Rb = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    Ic = Rb @ np.diag([d[1] + d[2], d[0] + d[2], d[0] + d[1]]) @ Rb.T
    IO = Ic - m * skew(c) @ skew(c)
    return np.array([m, *(m * c), IO[0, 0], IO[0, 1], IO[1, 1], IO[0, 2], IO[1, 2], IO[2, 2]])


def test_the_pseudo_inertia_tells_rigid_bodies():
    from dualarm.model.spatial_regressor import PSEUDO_INERTIA_BASIS, pseudo_inertia

    rng = np.random.default_rng(5)
    for _ in range(20):
        p = _body(rng)
        J = pseudo_inertia(p)
        assert np.allclose(J, J.T) and np.linalg.eigvalsh(J)[0] > 0
        assert np.allclose(J, np.einsum("i,ijk->jk", p, PSEUDO_INERTIA_BASIS))
    p = _body(rng)
    assert np.linalg.eigvalsh(pseudo_inertia(p * [-1, 1, 1, 1, 1, 1, 1, 1, 1, 1]))[0] < 0
    # principal moments that break the triangle inequality (Ixx > Iyy + Izz): no body
    bad = np.array([1.0, 0, 0, 0, 0.5, 0, 0.2, 0, 0, 0.2])
    assert np.linalg.eigvalsh(pseudo_inertia(bad))[0] < 0
    assert np.linalg.eigvalsh(pseudo_inertia(bad * [1, 1, 1, 1, 0.3, 1, 1, 1, 1, 1]))[0] > 0
