"""Robust adaptation options: projection, leakage, dead zone, anti-windup."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import paper, random_reachable_state

import dualarm as da
from dualarm.model.payload import coriolis_matrix_e, mass_matrix_e
from dualarm.sim.sampled import Sampling
from dualarm.study import build
from dualarm.study.scenario import ScenarioError, apply_set, paper_scenario

TRAJ = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


def errors_and_regressor(c, st, ref):
    """``s`` and ``Y`` (from its defining identity ``Y p = M_e(p) a + C_e(p) v``)."""
    lam = c.lam
    v = ref.xd - lam * (st.x - ref.x)
    s = st.xd - v
    a = ref.xdd - lam * (st.xd - ref.xd) - lam * s
    Y = np.column_stack([mass_matrix_e(e, st.x[2]) @ a
                         + coriolis_matrix_e(e, st.x[2], st.xd[2]) @ v for e in np.eye(4)])
    return s, Y


def saturating_case(rng):
    """The paper's system, a random state, the reference at 1.2 s, the unlimited
    controller's output there, and the system with every joint limited to 0.3 of that
    output's largest torque (so that the limits bind)."""
    system = paper()
    st = random_reachable_state(system, rng, da.PAPER_START, vel=0.5)
    ref = TRAJ(1.2)
    free = da.ReducedOrderAdaptive(system)
    out = free.compute(1.2, st, free.initial_state(), ref)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)
        arms = tuple(dataclasses.replace(a, torque_limit=0.3 * np.abs(out.tau).max())
                     for a in system.arms)
    return system, st, ref, out, da.CooperativeSystem(arms, system.payload, system.elbows)


def wrench_map(system, st):
    """E (3, N): the payload wrench ``E tau`` that joint torques produce (eq. 11, square
    arms: J_ek^T J_k^-T)."""
    return np.column_stack([
        system.payload.grasp_jacobian(k, st.x[2]).T @ np.linalg.solve(
            arm.jacobian(st.q[k]).T, np.eye(3)) for k, arm in enumerate(system.arms)])


def test_each_option_changes_the_rate_as_documented(rng):
    system = paper()
    st = random_reachable_state(system, rng, da.PAPER_START, vel=0.5)
    ref = TRAJ(1.2)
    base = da.ReducedOrderAdaptive(system)
    p0 = base.initial_state()
    ginv = 1 / np.array(base.gamma)
    s, Y = errors_and_regressor(base, st, ref)
    c = p0 * 1.3
    plain = base.compute(1.2, st, c, ref).c_dot
    np.testing.assert_allclose(plain, -ginv * (Y.T @ s), rtol=1e-10)
    # leakage: towards the initial estimates
    leak = dataclasses.replace(base, adaptation=da.Adaptation(leakage=0.7))
    np.testing.assert_allclose(leak.compute(1.2, st, c, ref).c_dot,
                               -ginv * (Y.T @ s + 0.7 * (c - p0)), rtol=1e-10)
    # dead zone: each component of s moves towards 0 by its width
    d = np.abs(s) * np.array([0.5, 2.0, 0.0])
    dz = dataclasses.replace(base, adaptation=da.Adaptation(dead_zone=tuple(d)))
    s_dz = np.sign(s) * np.maximum(np.abs(s) - d, 0.0)
    np.testing.assert_allclose(dz.compute(1.2, st, c, ref).c_dot, -ginv * (Y.T @ s_dz),
                               rtol=1e-10)
    # projection: a rate that would take an estimate out of the box is zero there
    lo = c.copy()
    lo[plain > 0] = -np.inf  # only the components moving down sit on their bound
    proj = dataclasses.replace(base, adaptation=da.Adaptation(
        projection=True, p_min=tuple(np.minimum(lo, c)), p_max=(np.inf,) * 4))
    got = proj.compute(1.2, st, c, ref).c_dot
    np.testing.assert_array_equal(got[plain < 0], 0.0)
    np.testing.assert_allclose(got[plain > 0], plain[plain > 0], rtol=1e-12)


def test_anti_windup_scales_the_rate_by_the_wrench_scale(rng):
    system, st, ref, out, tight = saturating_case(rng)
    plain = da.ReducedOrderAdaptive(tight)
    aw = da.ReducedOrderAdaptive(tight, adaptation=da.Adaptation(anti_windup="scale"))
    o1 = plain.compute(1.2, st, plain.initial_state(), ref)
    o2 = aw.compute(1.2, st, aw.initial_state(), ref)
    np.testing.assert_array_equal(o1.tau, o2.tau)
    np.testing.assert_array_equal(o1.c_dot, out.c_dot)  # the plain rate ignores the limits
    alpha = o2.c_dot / o1.c_dot
    assert 0 < alpha[0] < 1 and np.allclose(alpha, alpha[0], rtol=1e-12)
    # the torques produce alpha times the commanded wrench
    E = wrench_map(system, st)
    np.testing.assert_allclose(E @ o2.tau, alpha[0] * o2.f_ec, rtol=1e-9, atol=1e-12)


def test_compensated_anti_windup_adapts_on_what_the_torques_applied(rng):
    """chi' = M_e^-1 (Delta - C_e chi) - lam chi with Delta the wrench the limited
    torques fall short by, and the estimates adapt on s - chi (Karason & Annaswamy)."""
    system, st, ref, out, tight = saturating_case(rng)
    comp = da.ReducedOrderAdaptive(tight, adaptation=da.Adaptation(anti_windup="compensated"))
    assert comp.state_names[4:] == ("chi_x", "chi_y", "chi_theta")
    np.testing.assert_array_equal(comp.initial_state(), [*system.payload.parameters, 0, 0, 0])
    chi = np.array([0.02, -0.01, 0.03])
    c = np.concatenate([system.payload.parameters * 1.2, chi])
    o = comp.compute(1.2, st, c, ref)
    E = wrench_map(system, st)
    delta = E @ o.tau - o.f_ec  # what the limits took off the commanded wrench
    assert np.linalg.norm(delta) > 0.1 * np.linalg.norm(o.f_ec)
    pe = system.payload.parameters  # the filter is on the model's nominal payload
    th, thd = st.x[2], st.xd[2]
    chid = (np.linalg.solve(mass_matrix_e(pe, th), delta - coriolis_matrix_e(pe, th, thd) @ chi)
            - comp.lam * chi)
    np.testing.assert_allclose(o.c_dot[4:], chid, rtol=1e-9, atol=1e-12)
    s, Y = errors_and_regressor(comp, st, ref)
    np.testing.assert_allclose(o.c_dot[:4], -(1 / np.array(comp.gamma)) * (Y.T @ (s - chi)),
                               rtol=1e-9)
    assert comp.payload_estimate(c).tolist() == c[:4].tolist()


@pytest.mark.parametrize("sampled", [False, True])
def test_compensated_anti_windup_is_the_plain_law_when_no_limit_binds(sampled):
    system = paper(ratio=5.0)
    kw = {"sampling": Sampling(1e-2, update="bounded")} if sampled else {}
    plain = da.simulate_closed_loop(system, da.ReducedOrderAdaptive(system), TRAJ, **kw)
    comp = da.simulate_closed_loop(system, da.ReducedOrderAdaptive(
        system, adaptation=da.Adaptation(anti_windup="compensated")), TRAJ, **kw)
    np.testing.assert_array_equal(comp.estimates[:, 4:], 0.0)
    if sampled:  # the same updates to the bit
        np.testing.assert_array_equal(comp.estimates[:, :4], plain.estimates)
        np.testing.assert_array_equal(comp.error, plain.error)
    else:  # chi's three zeros enter DOP853's RMS error norm: other steps, same solution
        np.testing.assert_allclose(comp.estimates[:, :4], plain.estimates, rtol=1e-6)
        np.testing.assert_allclose(comp.error, plain.error, rtol=1e-5, atol=1e-9)


def test_compensated_anti_windup_is_for_the_reduced_order_law():
    with pytest.raises(ValueError, match="'compensated' is built on the reduced-order"):
        da.FullOrderAdaptive(paper(), gamma=(1.0,) * 9,
                             adaptation=da.Adaptation(anti_windup="compensated"))


@pytest.mark.parametrize("sampled", [False, True])
def test_projection_keeps_the_estimates_in_their_box(sampled):
    system = paper(ratio=5.0)
    p0 = system.payload.parameters
    box = da.Adaptation(projection=True, p_min=(4.0, 0.8, -0.05, -0.05),
                        p_max=(5.5, 1.2, 0.05, 0.05))
    c = da.ReducedOrderAdaptive(system, gamma=tuple(np.array(da.PAPER_GAMMA) / 10),
                                p_hat0=(4.5, 0.9, 0.0, 0.0), adaptation=box)
    kw = {"sampling": Sampling(1e-2)} if sampled else {}
    run = da.simulate_closed_loop(system, c, TRAJ, **kw)
    est = run.estimates
    lo, hi = np.array(box.p_min), np.array(box.p_max)
    # sampled: the update is the box's nearest point; continuous: the rate is zero at a
    # bound, and the integrator can step past it by its own error (rtol 1e-9 here)
    tol = 0.0 if sampled else 1e-6 * np.maximum(np.abs(lo), np.abs(hi))
    assert np.all(est >= lo - tol) and np.all(est <= hi + tol)
    assert np.any(np.isclose(est, lo) | np.isclose(est, hi))  # it did reach a bound
    free = da.simulate_closed_loop(system, dataclasses.replace(c, adaptation=da.Adaptation()),
                                   TRAJ, **kw)
    assert np.any(free.estimates < lo) or np.any(free.estimates > hi)
    assert p0[0] == 5.0


def test_adaptation_options_check_their_values():
    system = paper()
    with pytest.raises(ValueError, match="leakage must be a finite number >= 0"):
        da.Adaptation(leakage=-1)
    with pytest.raises(ValueError, match="dead_zone must be 3 finite numbers"):
        da.Adaptation(dead_zone=(0.1, 0.1))
    with pytest.raises(ValueError, match="anti_windup must be one of none, scale, compensated"):
        da.Adaptation(anti_windup="clamp")
    with pytest.raises(ValueError, match="must lie in the box"):
        da.ReducedOrderAdaptive(system, adaptation=da.Adaptation(
            projection=True, p_min=(2.0, 0.0, -1, -1), p_max=(3.0, 1.0, 1, 1)))
    # the default box: payload mass and inertia kept positive
    c = da.ReducedOrderAdaptive(system, adaptation=da.Adaptation(projection=True))
    law = c.compiled_law()
    np.testing.assert_allclose(law.p_lo, [1e-3, 0.2e-3, -np.inf, -np.inf])
    assert np.all(np.isinf(law.p_hi))


def test_adaptation_options_in_a_scenario():
    scn = paper_scenario()
    for s in ("controller.adaptation.projection=true", "controller.adaptation.leakage=0.5",
              "controller.adaptation.dead_zone=[0.001, 0.001, 0.002]",
              "controller.adaptation.anti_windup=scale",
              "controller.adaptation.p_min=[0.1, 0.01, -inf, -inf]"):
        scn = apply_set(scn, s)
    sys1 = build.build_system(scn, 1.0)
    ad = build.build_controller(scn, build.Case(1.0, "adaptive"), sys1).adaptation
    assert ad == da.Adaptation(True, (0.1, 0.01, -np.inf, -np.inf), None, 0.5,
                               (0.001, 0.001, 0.002), "scale")
    full = build.build_controller(scn, build.Case(1.0, "full"), sys1).compiled_law()
    np.testing.assert_array_equal(full.p_lo[:5], -np.inf)  # the arm parameters: no bound
    np.testing.assert_array_equal(full.p_lo[5:], [0.1, 0.01, -np.inf, -np.inf])
    with pytest.raises(ScenarioError, match="one of 'none', 'scale', 'compensated'"):
        apply_set(paper_scenario(), "controller.adaptation.anti_windup=freeze")
    bad = apply_set(paper_scenario(), "controller.adaptation.projection=true")
    bad = apply_set(bad, "controller.adaptation.p_min=[9, 9, 9, 9]")
    with pytest.raises(ScenarioError, match="controller.adaptation: .*must lie in the box"):
        build.check_scenario(bad)
