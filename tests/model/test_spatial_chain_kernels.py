"""The spatial chain's compiled pieces (`dualarm.model.spatial_kernels`) against their
numpy and Pinocchio forms: SO(3)'s logarithm and its Jacobian in every branch, the
payload's Newton-Euler terms, the constrained dynamics with Baumgarte terms at
states off the constraint, and `SpatialSystem.compiled` (`CompiledChain`)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms  # noqa: E402

from dualarm.model.spatial_chain import rotation  # noqa: E402
from dualarm.model.spatial_kernels import chain_rate, log3_and_jlog3, payload_terms  # noqa: E402

RNG = np.random.default_rng(5)
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 5e-5, 2e-4, 0.3, 1.7, 3.0,
                                   np.pi - 2e-2, np.pi - 5e-3, np.pi - 1e-6])
def test_log3_and_its_jacobian_are_pinocchios(angle):
    import pinocchio as pin

    R = np.ascontiguousarray(rotation(*(angle * AXIS)))
    r, Jl = log3_and_jlog3(R)
    # near pi the axis comes from square roots of the diagonal: ~sqrt(rounding)
    near_pi = angle > 3.1
    assert np.allclose(r, pin.log3(R), rtol=0, atol=1e-9 if near_pi else 1e-14)
    assert np.allclose(rotation(*r), R, rtol=0, atol=1e-8 if near_pi else 1e-14)  # exp(log R)
    if angle > np.pi - 1e-3:  # Jlog3 grows as 1 / (pi - angle) near pi
        return
    # Pinocchio's own coefficients lose digits near 1e-4 rad (1 - cos t): 2e-9 there
    assert np.allclose(Jl, pin.Jlog3(R), rtol=0,
                       atol=1e-12 / (np.pi - angle) if angle > 1e-2 else 5e-9)
    # the definition: d log(R exp([d]x)) / dd, by central differences
    h = 1e-6
    fd = np.column_stack([(log3_and_jlog3(np.ascontiguousarray(R @ rotation(*(h * e))))[0]
                           - log3_and_jlog3(np.ascontiguousarray(R @ rotation(*(-h * e))))[0])
                          / (2 * h) for e in np.eye(3)])
    assert np.allclose(Jl, fd, rtol=0, atol=1e-6 if near_pi else 1e-8)


def test_log3_of_random_rotations():
    import pinocchio as pin

    for _ in range(20):
        R = np.ascontiguousarray(rotation(*RNG.uniform(-1.8, 1.8, 3)))
        r, Jl = log3_and_jlog3(R)
        assert np.allclose(r, pin.log3(R), rtol=0, atol=1e-13)
        assert np.allclose(Jl, pin.Jlog3(R), rtol=0, atol=1e-12)


def test_payload_terms_are_the_numpy_ones():
    system = spatial_two_arms()
    pl = system.payload
    for _ in range(3):
        R = np.ascontiguousarray(rotation(*RNG.uniform(-1, 1, 3)))
        V = RNG.uniform(-1, 1, 6)
        Me, be = payload_terms(pl.mass, np.array(pl.com), np.array(pl.inertia),
                               np.array(system.gravity), R, V)
        want_M, want_b = system.payload_terms(R, V)
        assert np.allclose(Me, want_M, rtol=0, atol=1e-15)
        assert np.allclose(be, want_b, rtol=0, atol=1e-13)


def arm_arrays(system, y):
    """Every arm's terms at ``y``'s joints, padded (`chain_rate`'s arrays)."""
    K, n = len(system.arms), max(a.n for a in system.arms)
    N = sum(a.n for a in system.arms)
    out = (np.zeros((K, n, n)), np.zeros((K, n)), np.zeros((K, n)), np.zeros((K, 6, n)),
           np.zeros((K, 6)), np.zeros((K, 3)), np.zeros((K, 3, 3)))
    o = 0
    for k, a in enumerate(system.arms):
        m = a.n
        a.control_terms(y[o:o + m].copy(), y[N + o:N + o + m].copy(),
                        (out[0][k, :m, :m], out[1][k, :m], out[2][k, :m], out[3][k, :, :m],
                         out[4][k], out[5][k], out[6][k]))
        o += m
    return out


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7), (6, 6)])
def test_chain_rate_is_the_kkt_formulation_off_the_constraint(n_a, n_b):
    """`chain_rate` against `SpatialSystem.derivative` (the KKT system solved by LU)
    and its wrenches, at states whose grasps are open by up to a millimetre and a
    milliradian and whose tool twists miss the grasps' (so the Baumgarte terms act)."""
    system = spatial_two_arms(n_a, n_b)
    N = n_a + n_b
    pl = system.payload
    s = system.state((0.5, 0.0, 0.5), rotation(0.1, -0.05, 0.2), RNG.uniform(-0.2, 0.2, 6))
    gains = (20.0, 100.0)
    for _ in range(3):
        y = system.pack(s)
        y[:N] += RNG.normal(0, 1e-3, N)
        y[N:2 * N] += RNG.normal(0, 1e-2, N)
        tau = RNG.uniform(-5, 5, N)
        taus = (tau[:n_a], tau[n_a:])
        Ms, hs, _, Js, jdqs, tool_p, tool_R = arm_arrays(system, y)
        got, F = chain_rate(y, Ms, hs, Js, jdqs, tool_p, tool_R,
                            np.array([n_a, n_b], dtype=np.int64), tau,
                            np.array([r for r, _ in pl.grasps], dtype=float),
                            np.array([Rg for _, Rg in pl.grasps], dtype=float), pl.mass,
                            np.array(pl.com), np.array(pl.inertia), np.array(system.gravity),
                            *gains)
        want = system.derivative(y, taus, gains)
        assert np.abs(system.closure_residual(system.unpack(y))).max() > 1e-4
        assert np.allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max())
        wrenches = system.constrained_dynamics(system.unpack(y), taus, gains).wrenches
        assert np.allclose(F, wrenches, rtol=0, atol=1e-10 * np.abs(wrenches).max())


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7)])
def test_compiled_dynamics_are_the_reduced_dynamics(n_a, n_b):
    """`SpatialSystem.compiled`: its ``dynamics`` against `reduced_dynamics` (eq. 9 in
    numpy, the arm terms from Pinocchio) at consistent states, and with Baumgarte
    gains against `constrained_dynamics` off the constraint; its ``derivative``
    against `SpatialSystem.derivative`; a torque vector of the wrong size refused."""
    system = spatial_two_arms(n_a, n_b)
    N = n_a + n_b
    compiled = system.compiled()
    for _ in range(3):
        s = system.state((0.5, 0.0, 0.5), rotation(*RNG.uniform(-0.2, 0.2, 3)),
                         RNG.uniform(-0.2, 0.2, 6))
        tau = RNG.uniform(-5, 5, N)
        taus = (tau[:n_a], tau[n_a:])
        got, want = compiled.dynamics(s, taus), system.reduced_dynamics(s, taus)
        for a, b in [(got.Vdot, want.Vdot), (got.wrenches, want.wrenches),
                     *zip(got.qdd, want.qdd, strict=True)]:
            assert a.shape == b.shape
            assert np.allclose(a, b, rtol=0, atol=1e-10 * np.abs(b).max())
        gains = (20.0, 100.0)
        y = system.pack(s)
        y[:N] += RNG.normal(0, 1e-3, N)
        off = system.unpack(y)
        got = system.compiled(gains).dynamics(off, taus)
        want = system.constrained_dynamics(off, taus, gains)
        assert np.allclose(got.Vdot, want.Vdot, rtol=0, atol=1e-10 * np.abs(want.Vdot).max())
        d = system.compiled(gains).derivative(y, taus)
        assert np.allclose(d, system.derivative(y, taus, gains), rtol=0,
                           atol=1e-10 * np.abs(d).max())
    with pytest.raises(ValueError, match=rf"tau must give {N} torques in all, one array per arm"):
        compiled.dynamics(s, (tau[:n_a],))


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7)])
def test_compiled_closure_is_the_numpy_one_and_sigma_the_svds(n_a, n_b):
    """`CompiledChain.closure` against `SpatialSystem.closure_residual` (Pinocchio's
    tool poses and Jacobians) at states off the constraint, and its smallest singular
    values against numpy's SVD of each arm's Jacobian."""
    system = spatial_two_arms(n_a, n_b)
    N = n_a + n_b
    compiled = system.compiled()
    s = system.state((0.5, 0.0, 0.5), rotation(0.1, -0.05, 0.2), RNG.uniform(-0.2, 0.2, 6))
    for _ in range(3):
        y = system.pack(s)
        y[:N] += RNG.normal(0, 1e-3, N)
        y[N:2 * N] += RNG.normal(0, 1e-2, N)
        off = system.unpack(y)
        res, sigma = compiled.closure(y)
        want = system.closure_residual(off)
        assert np.abs(want).max() > 1e-4
        assert np.allclose(res, want, rtol=0, atol=1e-12)
        for k, arm in enumerate(system.arms):
            sv = np.linalg.svd(arm.jacobian(off.q[k]), compute_uv=False)[-1]
            assert sigma[k] == pytest.approx(sv, rel=1e-12)
