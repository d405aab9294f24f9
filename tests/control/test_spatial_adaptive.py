"""The spatial adaptive controllers: Slotine-Li's errors in SE(3) against finite
differences, the redundant arms' least-squares torques, the reduced-order law's
wrench, the full-order law's Lyapunov function along a run, and the simulator's
guard."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms  # noqa: E402

from dualarm.control.base import ControlOutput  # noqa: E402
from dualarm.control.spatial import (  # noqa: E402
    SE3BangBang,
    SpatialComputedTorque,
    SpatialController,
    redundant_least_squares,
    slotine_li_se3,
)
from dualarm.control.spatial_adaptive import (  # noqa: E402
    SpatialFullAdaptive,
    SpatialReducedAdaptive,
)
from dualarm.model.spatial_chain import SpatialState, log3, log3_rate, rotation  # noqa: E402
from dualarm.model.spatial_regressor import payload_mass_matrix, payload_regressor  # noqa: E402
from dualarm.sim.spatial import simulate_spatial  # noqa: E402

RNG = np.random.default_rng(3)
TRAJ = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                   rotation(0.1, -0.05, 0.0), 1.0)
#: Another motion, for the "measured" payload
ACTUAL = SE3BangBang((0.46, -0.01, 0.44), rotation(0.05, 0.1, 0.3), (0.52, 0.02, 0.5),
                     rotation(-0.2, 0.1, 0.4), 0.8)


def _payload_state(t):
    r = ACTUAL(t)
    return SpatialState((), (), r.p, r.R, r.V)


def test_se3_slotine_li_errors_against_finite_differences():
    lam, h = 5.0, 1e-6
    for t in (0.1, 0.25, 0.6):
        err = slotine_li_se3(_payload_state(t), TRAJ(t), lam)
        ep, em = (slotine_li_se3(_payload_state(t + d), TRAJ(t + d), lam) for d in (h, -h))
        # Vdot_r is V_r's rate (it needs the measured twist, not the acceleration)
        assert np.allclose(err.Vdot_r, (ep.V_r - em.V_r) / (2 * h), atol=1e-6)
        # de/dt = [s_p - lam e_p; J_l^-1 (s_R - lam e_R)], so s = 0 gives de/dt = -lam e
        E = _payload_state(t).R @ TRAJ(t).R.T
        e_dot = np.concatenate([err.s[:3] - lam * err.e[:3],
                                log3_rate(E) @ (err.s[3:] - lam * err.e[3:])])
        assert np.allclose(e_dot, (ep.e - em.e) / (2 * h), atol=1e-6)
        assert np.allclose(log3_rate(E) @ err.e[3:], err.e[3:], atol=1e-12)  # J_l^-1 e = e
        assert np.allclose(err.e[3:], log3(E)) and np.linalg.norm(err.e[3:]) > 0.05


def test_redundant_least_squares_sets_the_payload_and_the_self_motion():
    system = spatial_two_arms()
    s = system.state((0.45, 0.0, 0.45), rotation(0, 0, 0.1), RNG.uniform(-0.2, 0.2, 6))
    terms = system.arm_terms(s)
    E, A, w0 = system.torque_map(s, terms)
    a = RNG.normal(size=6)
    qdd_self = tuple(RNG.normal(size=arm.n) for arm in system.arms)
    tau = redundant_least_squares(terms, E, A @ a + w0, a, qdd_self)
    d = system.reduced_dynamics(s, (tau[:7], tau[7:]))
    assert np.allclose(d.Vdot, a, atol=1e-9)
    for t, qdd, want in zip(terms, d.qdd, qdd_self, strict=True):
        Z = np.linalg.svd(t.J)[2][6:]  # the self-motion
        assert np.allclose(Z @ qdd, Z @ want, atol=1e-8)
    # without the extra rows the least-norm torques leave the self-motion wherever
    # they happen to put it
    ls = np.linalg.pinv(E) @ (A @ a + w0)
    d0 = system.reduced_dynamics(s, (ls[:7], ls[7:]))
    Z = np.linalg.svd(terms[0].J)[2][6:]
    assert not np.allclose(Z @ d0.qdd[0], Z @ qdd_self[0], atol=1e-3)


def test_reduced_order_law_commands_its_wrench_over_the_arms_gravity():
    system = spatial_two_arms()
    s = system.state((0.45, 0.0, 0.45), rotation(0, 0, 0.1), RNG.uniform(-0.2, 0.2, 6))
    ctl = SpatialReducedAdaptive(system, q_ref=s.q)
    c = ctl.initial_state() * 1.3
    out = ctl.compute(0.3, s, c, TRAJ(0.3))
    E, _, _ = system.torque_map(s)
    g = np.concatenate([arm.gravity_torque(q) for arm, q in zip(system.arms, s.q, strict=True)])
    assert np.allclose(E @ (out.tau - g), out.f_ec, atol=1e-9)
    err = slotine_li_se3(s, TRAJ(0.3), ctl.lam)
    assert np.allclose(out.s, err.s)
    Y = payload_regressor(s.R, s.V, err.V_r, err.Vdot_r - ctl.lam * err.s, system.gravity)
    assert np.allclose(out.f_ec, Y @ c)  # eq. (12) in 6-D
    assert np.allclose(out.c_dot * ctl.gamma, -Y.T @ err.s)  # eq. (13)
    fixed = SpatialReducedAdaptive(system, adapt=False, q_ref=s.q).compute(0.3, s, c, TRAJ(0.3))
    assert np.allclose(fixed.c_dot, 0) and np.allclose(fixed.tau, out.tau)


def test_computed_torque_holds_the_redundant_arms_self_motion_over_a_whole_run():
    system = spatial_two_arms()
    s0 = system.state(TRAJ(0).p, TRAJ(0).R)
    r = simulate_spatial(system, SpatialComputedTorque(system, q_ref=s0.q), TRAJ, 2.0, s0=s0,
                         samples=21)
    assert r.completed, r.status
    assert max(r.rms_errors()) < 1e-4  # mm, mrad: the integrator's error
    assert r.closure.max() < 1e-8
    # the self-motion came back to the posture once the box stopped
    assert all(np.abs(q[-1] - q0).max() < 0.6 for q, q0 in zip(r.q, s0.q, strict=True))


@pytest.mark.slow
def test_full_order_lyapunov_function_never_rises():
    system = spatial_two_arms()
    s0 = system.state(TRAJ(0).p, TRAJ(0).R)
    ctl = SpatialFullAdaptive(system, q_ref=s0.q)
    p_true = ctl.initial_state()
    p0 = p_true.copy()
    p0[-10:] *= 0.5  # the payload's estimate starts at half
    p0[:10 * 7] *= 1.2  # arm A's links 20% heavy
    ctl = SpatialFullAdaptive(system, q_ref=s0.q, p_hat0=p0)
    r = simulate_spatial(system, ctl, TRAJ, 0.3, s0=s0, samples=16, rtol=1e-9, atol=1e-11)
    assert r.completed, r.status
    G = ctl.gains
    values = []
    for i, t in enumerate(r.t):
        s = SpatialState(tuple(q[i] for q in r.q), tuple(qd[i] for qd in r.qd), r.p[i], r.R[i],
                         r.V[i])
        err = slotine_li_se3(s, TRAJ(t), ctl.lam)
        L = 0.5 * err.s @ payload_mass_matrix(system.payload.parameters(), s.R) @ err.s
        refs = ctl.joint_references(s, err)
        for k, (arm, (_, _, sk)) in enumerate(zip(system.arms, refs, strict=True)):
            # the cross terms cancel because J_k s_k = G_k s on the closed chain
            assert np.allclose(arm.jacobian(s.q[k]) @ sk, system.grasp_jacobian(k, s.R) @ err.s,
                               atol=1e-7)
            L += 0.5 * sk @ arm.mass_matrix(s.q[k]) @ sk
        pt = r.c[i] - p_true
        values.append(L + 0.5 * pt @ (G * pt))
    values = np.array(values)
    assert np.all(np.diff(values) <= 1e-9 * values[0])
    assert values[-1] < values[0] - 1e-6 * values[0]  # and it fell


class _Limp(SpatialController):
    def compute(self, t, s, c, ref):
        return ControlOutput(np.zeros(14), np.zeros(0), np.zeros(6), np.zeros(6))


def test_a_run_that_must_stop_keeps_its_samples_and_says_why():
    system = spatial_two_arms()
    r = simulate_spatial(system, _Limp(), TRAJ, 3.0, samples=61)
    assert not r.completed
    assert "arm 'A'" in r.status or "arm 'B'" in r.status
    assert "joint" in r.status or "singular" in r.status
    assert 0 < len(r.t) < 61 and r.p.shape == (len(r.t), 3)
    assert r.p[-1, 2] < r.p[0, 2]  # it fell


def test_reduced_order_law_with_the_arms_compensated_leaves_the_payload_its_wrench():
    """``compensate="arms"``: the payload obeys ``M_e Vdot + b_e = f + A_arms (a - Vdot)``
    (eq. 9 with the arms' terms from the model), so at ``Vdot = a`` it feels ``f``."""
    system = spatial_two_arms()
    s = system.state((0.45, 0.0, 0.45), rotation(0, 0, 0.1), RNG.uniform(-0.2, 0.2, 6))
    ctl = SpatialReducedAdaptive(system, q_ref=s.q, compensate="arms")
    out = ctl.compute(0.3, s, ctl.initial_state(), TRAJ(0.3))
    err = slotine_li_se3(s, TRAJ(0.3), ctl.lam)
    a = err.Vdot_r - ctl.lam * err.s
    d = system.reduced_dynamics(s, (out.tau[:7], out.tau[7:]))
    Me, be = system.payload_terms(s.R, s.V)
    A_arms = sum(t.G.T @ t.Q @ t.G for t in system.arm_terms(s))
    assert np.allclose(Me @ d.Vdot + be, out.f_ec + A_arms @ (a - d.Vdot), atol=1e-8)
    with pytest.raises(ValueError, match="compensate"):
        SpatialReducedAdaptive(system, compensate="everything")


def test_projection_holds_the_mass_and_inertia_at_their_floor():
    system = spatial_two_arms()
    s = system.state((0.45, 0.0, 0.45), rotation(0, 0, 0.1), RNG.uniform(-0.2, 0.2, 6))
    free = SpatialReducedAdaptive(system)
    held = SpatialReducedAdaptive(system, projection=True)
    c = free.initial_state() * 0.1  # every estimate at the floor
    n_held = 0
    for t in np.linspace(0.05, 0.95, 10):
        rate, kept = (x.compute(t, s, c, TRAJ(t)).c_dot for x in (free, held))
        for i in (0, 4, 6, 9):  # m, Ixx, Iyy, Izz
            assert kept[i] == (0.0 if rate[i] < 0 else rate[i])
            n_held += rate[i] < 0
        others = [1, 2, 3, 5, 7, 8]
        assert np.array_equal(kept[others], rate[others])
    assert n_held > 0


def test_the_consistent_projection_keeps_a_rigid_body():
    """Near the bound on the pseudo-inertia's smallest eigenvalue g, the rate that
    would lower g loses that part, along Gamma^-1 n: all of it at or past the bound,
    half of it at 1.5 times the bound; from twice the bound in, the rate is the law's."""
    from dualarm.model.spatial_regressor import PSEUDO_INERTIA_BASIS, pseudo_inertia

    system = spatial_two_arms()
    rng = np.random.default_rng(11)
    free = SpatialReducedAdaptive(system)
    held = SpatialReducedAdaptive(system, projection="consistent")
    p0 = free.initial_state()
    bound = 0.1 * np.linalg.eigvalsh(pseudo_inertia(p0))[0]
    n_cut = 0
    for scale, V0 in itertools.product((1.0, 0.15, 0.08, 0.05),
                                       rng.uniform(-0.3, 0.3, (4, 6))):
        # g = 10, 1.5, 0.8, 0.5 times the bound (g is linear in the estimate)
        s = system.state((0.45, 0.0, 0.45), rotation(0, 0, 0.1), V0)
        c = p0 * scale
        beta = min(max(2 - np.linalg.eigvalsh(pseudo_inertia(c))[0] / bound, 0), 1)
        for t in np.linspace(0.05, 0.95, 4):
            rate, kept = (x.compute(t, s, c, TRAJ(t)).c_dot for x in (free, held))
            w, V = np.linalg.eigh(pseudo_inertia(c))
            n = np.einsum("i,kij,j->k", V[:, 0], PSEUDO_INERTIA_BASIS, V[:, 0])
            if beta == 0 or n @ rate >= 0:
                assert np.array_equal(kept, rate)
            else:
                n_cut += 1
                assert n @ kept == pytest.approx((1 - beta) * (n @ rate),
                                                 abs=1e-12 * np.abs(rate).max())
                step = rate - kept
                gn = n / held.gamma
                assert np.allclose(step, (step @ gn) / (gn @ gn) * gn)
    assert n_cut > 0
    with pytest.raises(ValueError, match="projection must be"):
        SpatialReducedAdaptive(system, projection="lmi")
