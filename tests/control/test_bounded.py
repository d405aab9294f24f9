"""Actuator torque limits: the bounded least-squares distribution and the plant's
saturation."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import paper
from scipy.optimize import linprog, minimize

import dualarm as da
from dualarm.control.bounded import bounded_distribution_into, largest_scale
from dualarm.sim.sampled import Sampling

TRAJ = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


def problem(rng):
    """A random distribution problem: K arms of 3 or 4 joints, eq. (15)'s solution."""
    K = int(rng.choice([1, 2, 3]))
    n = np.array([3 if rng.random() < 0.7 else 4 for _ in range(K)], dtype=np.int64)
    N = int(n.sum())
    AT = np.zeros((K, 3, n.max()))
    for k in range(K):
        AT[k, :, :n[k]] = rng.normal(size=(3, n[k]))
    E = np.concatenate([AT[k, :, :n[k]] for k in range(K)], axis=1)
    wls = bool(rng.random() < 0.3)
    weights = rng.uniform(0.5, 2, N) if wls else np.ones(N)
    f = rng.normal(size=3) * rng.uniform(0.5, 4)
    lam = np.linalg.solve(E @ np.diag(1 / weights) @ E.T, f)
    tau = E.T @ lam / weights
    return AT, n, E, wls, weights, f, lam, tau


def solve(AT, n, weights, wls, limits, f, lam, tau):
    N = tau.size
    scratch = [np.empty((3, N)), np.empty(N), np.empty(N), np.empty(N), np.empty((3, 3)),
               np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)]
    tau = tau.copy()
    st, alpha = bounded_distribution_into(AT, n, weights, wls, limits, f, lam.copy(), tau,
                                          *scratch)
    return st, alpha, tau


def least_norm_reference(E, weights, limits, target, start):
    """scipy's SLSQP on min tau^T W tau subject to E tau = target and the limits."""
    return minimize(lambda t: 0.5 * t @ (weights * t), start, jac=lambda t: weights * t,
                    bounds=[(-u, u) for u in limits],
                    constraints=[{"type": "eq", "fun": lambda t: E @ t - target,
                                  "jac": lambda t: E}],
                    method="SLSQP", options={"ftol": 1e-15, "maxiter": 500})


def test_bounded_least_squares_against_reference_solvers(rng):
    """Within the limits: eq. (15) unchanged. A limit binding, the wrench feasible: the
    torques of least weighted norm (scipy's SLSQP on the same problem). Beyond the
    limits: the largest feasible multiple of the wrench (scipy's linprog: max alpha
    subject to E tau = alpha f and the limits) and the torques that produce it."""
    counts = {"inside": 0, "feasible": 0, "scaled": 0}
    for _ in range(150):
        AT, n, E, wls, weights, f, lam, tau0 = problem(rng)
        N = tau0.size
        limits = np.abs(tau0).max() * rng.uniform(0.2, 1.2) * rng.uniform(0.7, 1.3, N)
        st, alpha, tau = solve(AT, n, weights, wls, limits, f, lam, tau0)
        assert st == 0
        assert np.all(np.abs(tau) <= limits * (1 + 1e-12))
        np.testing.assert_allclose(E @ tau, alpha * f, atol=1e-12 * (1 + np.abs(f).max()))
        if np.all(np.abs(tau0) <= limits):
            counts["inside"] += 1
            assert alpha == 1.0 and np.array_equal(tau, tau0)
            continue
        c = np.zeros(N + 1)
        c[-1] = -1.0
        lp = linprog(c, A_eq=np.hstack([E, -f[:, None]]), b_eq=np.zeros(3),
                     bounds=[(-u, u) for u in limits] + [(0, None)], method="highs")
        a_ref = min(1.0, lp.x[-1])
        assert alpha == pytest.approx(a_ref, rel=1e-9, abs=1e-12)
        counts["feasible" if a_ref >= 1 else "scaled"] += 1
        target = a_ref * f
        ref = least_norm_reference(E, weights, limits, target, np.clip(tau0, -limits, limits))
        np.testing.assert_allclose(tau, ref.x, rtol=0, atol=1e-6 * np.abs(ref.x).max())
        # least (weighted) norm: never more than the reference's
        assert tau @ (weights * tau) <= ref.x @ (weights * ref.x) * (1 + 1e-9)
    assert min(counts.values()) > 10, counts


def test_largest_scale_of_a_zero_wrench_and_an_unreachable_direction():
    E = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    u = np.ones(4)
    assert largest_scale(E, u, np.zeros(3))[0] == np.inf
    assert largest_scale(E, u, np.array([0.0, 0.0, 1.0]))[0] == 0.0  # no joint moves it


def test_the_arms_torque_limits_are_checked():
    links = da.paper_links("com")
    with pytest.raises(da.ParameterError, match="torque_limit must be one positive number"):
        da.Arm(links, name="A", torque_limit=(1.0, -1.0, 1.0))
    with pytest.raises(da.ParameterError, match="one per joint \\(3\\)"):
        da.Arm(links, name="A", torque_limit=(1.0, 1.0))
    arm = da.Arm(links, name="A", torque_limit=2.0)
    np.testing.assert_array_equal(arm.torque_limits, [2.0, 2.0, 2.0])
    assert da.Arm(links, name="A", torque_limit=np.inf).torque_limit is None


def limited(system, limits):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)
        arms = tuple(dataclasses.replace(a, torque_limit=tuple(limits[3 * k:3 * k + 3]))
                     for k, a in enumerate(system.arms))
    return da.CooperativeSystem(arms, system.payload, system.elbows)


@pytest.mark.parametrize("ratio", [1.0, 5.0])
def test_runs_within_torque_limits(ratio, tmp_path):
    """No applied torque exceeds its limit in any output; limits that never bind leave
    the run identical to the unlimited one; the saturated joints are flagged and
    read back from the CSV."""
    system = paper(ratio=ratio)
    ctrl = da.ReducedOrderAdaptive(system)
    free = da.simulate_closed_loop(system, ctrl, TRAJ)
    assert free.saturated is None
    peak = np.abs(free.tau).max(axis=0)
    loose = limited(system, 10 * peak)
    same = da.simulate_closed_loop(loose, da.ReducedOrderAdaptive(loose), TRAJ)
    np.testing.assert_array_equal(same.x, free.x)
    np.testing.assert_array_equal(same.tau, free.tau)
    assert not same.saturated.any()
    tight = limited(system, 0.8 * peak)
    for kw in ({}, {"sampling": Sampling(1e-3)}):
        run = da.simulate_closed_loop(tight, da.ReducedOrderAdaptive(tight), TRAJ, **kw)
        assert run.status.code.measured
        assert np.all(np.abs(run.tau) <= 0.8 * peak * (1 + 1e-12))
        assert run.saturated.any()
        np.testing.assert_array_equal(run.saturated, np.abs(run.tau) >= 0.8 * peak * (1 - 1e-9))
    back = da.SimulationResult.from_csv(run.to_csv(tmp_path / "run.csv"))
    np.testing.assert_array_equal(back.saturated, run.saturated)


def test_the_plant_saturates_commands_beyond_its_limits():
    """A controller that ignores the limits (computed in Python): the plant applies the
    saturated torques, the result records them, the CSV says which saturated."""
    system = paper()
    u = np.full(6, 0.02)
    tight = limited(system, u)
    st = tight.state(da.PAPER_START)
    big = np.array([0.1, -0.1, 0.0, 0.05, 0.0, -0.03])
    d_sat = tight.forward_dynamics(st, big)
    d_ref = system.forward_dynamics(system.state(da.PAPER_START), np.clip(big, -u, u))
    np.testing.assert_allclose(d_sat.xdd, d_ref.xdd, rtol=1e-14, atol=1e-15)
    res = da.simulate(tight, lambda t, s: big, st, 0.1)
    assert np.all(np.abs(res.tau) <= u) and res.saturated[:, [0, 1, 3, 5]].all()
    assert not res.saturated[:, [2, 4]].any()
