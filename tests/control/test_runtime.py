"""The controller runtime: measured joints in, torques out, at a fixed period."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import (
    InPython,
    initial_redundant_state,
    paper,
    random_reachable_state,
    random_system,
)

import dualarm as da
from dualarm.control.adaptive import FullOrderAdaptive, ReducedOrderAdaptive
from dualarm.control.base import Controller, ControlOutput
from dualarm.control.computed_torque import ComputedTorque
from dualarm.control.law import pack_law
from dualarm.control.runtime import BOUND, ControllerRuntime
from dualarm.model.payload import coriolis_matrix_e, mass_matrix_e
from dualarm.sim.closedloop import simulate_closed_loop

TRAJ = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


def controllers(system):
    return {"reduced": ReducedOrderAdaptive(system),
            "fixed": ReducedOrderAdaptive(system, adapt=False),
            "full": FullOrderAdaptive(system, gamma=(0.01,) * 9),
            "computed-torque": ComputedTorque(system)}


def test_pack_law_round_trip():
    """The packed law record holds every field (a kernel unpacks it by offsets)."""
    import numba

    from dualarm.control.law import unpack_law

    @numba.njit
    def unpack(Pi, Pf):
        return unpack_law(Pi, Pf)

    system = paper()
    for c in controllers(system).values():
        P = c.compiled_law()
        Q = unpack(*pack_law(P))
        for name in P._fields:
            a, b = getattr(P, name), getattr(Q, name)
            if name == "model":
                for f in a._fields:
                    np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
            else:
                np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["reduced", "fixed", "full", "computed-torque"])
def test_step_is_the_controller_at_the_measured_state(name, rng):
    """One compiled step: the payload state from the joints, the law's torques at it
    (`Controller.compute`, the same kernel by another route) and the Euler update;
    the Python path of a controller without a compiled law gives the same."""
    system = paper()
    c = controllers(system)[name]
    period = 2e-3
    rt = ControllerRuntime(c, TRAJ, period)
    py = ControllerRuntime(InPython(c), TRAJ, period)
    c0 = c.initial_state() * (1 + 0.1 * rng.normal(size=len(c.state_names)))
    for _ in range(3):
        st = random_reachable_state(system, rng, da.PAPER_START)
        t = float(rng.uniform(0, 5))
        rt.reset(c0)
        py.reset(c0)
        tau = rt.step(t, st.q_all, st.qd_all)
        out = c.compute(t, st, c0, TRAJ(t))
        np.testing.assert_allclose(tau, out.tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rt.estimate, c0 + period * out.c_dot, rtol=1e-13, atol=1e-15)
        x, xd = rt.payload_state
        np.testing.assert_allclose(x, st.x, atol=1e-12)
        np.testing.assert_allclose(xd, st.xd, atol=1e-12)
        assert np.abs(rt.closure_residual).max() < 1e-12
        np.testing.assert_allclose(py.step(t, st.q, st.qd), tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(py.estimate, rt.estimate, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("sizes", [(3, 3, 3), (5, 3, 4)])
def test_step_on_other_systems(sizes, rng):
    """Three arms, redundant arms: the step is still the controller at the measured
    state, the payload state the one the joints came from."""
    system, _ = random_system(rng, sizes)
    st0 = initial_redundant_state(system, rng) if system.n_self_motion else system.state(
        np.zeros(3))
    traj = da.Quintic(st0.x, st0.x + np.array([0.01, -0.01, 0.02]), 2.0)
    y = system.minimal(st0)
    y[3 + system.n_self_motion:] = rng.normal(0, 0.1, 3 + system.n_self_motion)
    st = system.from_minimal(y)
    for c in (ReducedOrderAdaptive(system), ComputedTorque(system)):
        rt = ControllerRuntime(c, traj, 1e-3)
        tau = rt.step(0.7, st.q_all, st.qd_all)
        out = c.compute(0.7, st, c.initial_state(), traj(0.7))
        np.testing.assert_allclose(tau, out.tau, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(rt.payload_state[0], st.x, atol=1e-12)
        np.testing.assert_allclose(rt.payload_state[1], st.xd, atol=1e-12)


def test_bounded_rule_divides_the_step_by_the_loop_gain(rng):
    """``m^2 = max(1, 2 T tr(Gamma^-1 Y^T M^-1 Y) / lam)``, checked against an
    independent computation: Y from the definition Y p = M_e(p) a + C_e(p) v (eq. 13,
    Appendix B), M = the system mass matrix of eq. (9) (`CooperativeSystem.mass_matrix`,
    the model payload being the estimate)."""
    system = paper(ratio=2.0)
    c = ReducedOrderAdaptive(system)
    for period in (1e-3, 0.05, 0.2):
        rt = ControllerRuntime(c, TRAJ, period, update="bounded")
        st = random_reachable_state(system, rng, da.PAPER_START, vel=0.5)
        t = 1.3
        rt.step(t, st.q_all, st.qd_all)
        ref = TRAJ(t)
        lam = c.lam
        e, ed = st.x - ref.x, st.xd - ref.xd
        v = ref.xd - lam * e
        a = ref.xdd - lam * ed - lam * (st.xd - v)
        Y = np.column_stack([mass_matrix_e(ej, st.x[2]) @ a
                             + coriolis_matrix_e(ej, st.x[2], st.xd[2]) @ v
                             for ej in np.eye(4)])
        M = system.mass_matrix(st)
        k = np.trace(np.diag(1 / np.array(c.gamma)) @ Y.T @ np.linalg.solve(M, Y))
        m2 = max(1.0, BOUND * period * k / lam)
        assert rt.normaliser == pytest.approx(m2, rel=1e-10)
        out = c.compute(t, st, c.initial_state(), ref)
        np.testing.assert_allclose(rt.estimate, c.initial_state() + period * out.c_dot / m2,
                                   rtol=1e-12)


def sampled_run(system, rt, t_final, period, substeps):
    """The plant between samples with the torques held (RK4 on eq. 9), the runtime
    at every sample; returns the payload poses at the samples and the estimates."""
    y = system.minimal(system.state(TRAJ(0.0).x))
    h = period / substeps
    xs, cs = [], []
    for k in range(int(round(t_final / period))):
        st = system.from_minimal(y)
        xs.append(st.x)
        tau = rt.step(k * period, st.q_all, st.qd_all)
        cs.append(rt.estimate)

        def f(y, tau=tau):
            return system.derivative(y, tau)[0]

        for _ in range(substeps):
            k1 = f(y)
            k2 = f(y + h / 2 * k1)
            k3 = f(y + h / 2 * k2)
            k4 = f(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(y)) or np.abs(y).max() > 1e3:
            return None, None
    return np.array(xs), np.array(cs)


def test_sampled_loop_converges_to_the_continuous_run_at_first_order():
    """The runtime in a sampled loop (zero-order hold) approaches the continuous-time
    closed loop as the period shrinks, with error proportional to the period."""
    system = paper(ratio=5.0)
    c = ReducedOrderAdaptive(system, p_hat0=(1.0, 0.2, 0.0, 0.0))
    t_final = 1.0
    ref = simulate_closed_loop(system, c, TRAJ, t_final=t_final,
                               integrator=da.Adaptive(rtol=1e-10, atol=1e-12), output_rate=1000.0)
    errs = []
    for period in (1e-2, 1e-3):
        xs, cs = sampled_run(system, ControllerRuntime(c, TRAJ, period), t_final, period,
                             max(1, round(period / 2.5e-4)))
        stride = round(period / 1e-3)
        n = xs.shape[0]
        e = np.abs(xs - ref.x[: n * stride : stride][:n]).max()
        errs.append(e)
    ratio = errs[0] / errs[1]
    assert 5 < ratio < 20, (errs, ratio)  # first order: 10x the period, ~10x the error
    assert errs[1] < 1e-4


def test_bounded_rule_keeps_a_10_hz_loop_stable_where_euler_diverges():
    system = paper(ratio=1.0)
    c = ReducedOrderAdaptive(system)
    period = 0.1
    xs, _ = sampled_run(system, ControllerRuntime(c, TRAJ, period), 5.0, period, 100)
    assert xs is None  # forward Euler: the estimates and the payload run away
    xs, cs = sampled_run(system, ControllerRuntime(c, TRAJ, period, update="bounded"), 5.0,
                         period, 100)
    assert xs is not None
    err = xs - np.array([TRAJ(k * period).x for k in range(xs.shape[0])])
    assert np.abs(err).max() < 0.02
    assert np.all(np.abs(cs - c.initial_state()) < 5.0)


def test_runtime_errors_say_what_is_wrong():
    system = paper()
    c = ReducedOrderAdaptive(system)
    with pytest.raises(ValueError, match="period must be a positive number"):
        ControllerRuntime(c, TRAJ, -1e-3)
    with pytest.raises(ValueError, match="update must be one of euler, bounded"):
        ControllerRuntime(c, TRAJ, 1e-3, update="rk4")
    with pytest.raises(ValueError, match="needs a compiled controller"):
        ControllerRuntime(InPython(c), TRAJ, 1e-3, update="bounded")
    with pytest.raises(ValueError, match="weights must be 2 positive numbers"):
        ControllerRuntime(c, TRAJ, 1e-3, weights=[1.0])
    rt = ControllerRuntime(c, TRAJ, 1e-3)
    st = system.state(da.PAPER_START)
    with pytest.raises(ValueError, match="q must hold 6 joint angles"):
        rt.step(0.0, st.q_all[:5], st.qd_all)
    q = st.q_all.copy()
    q[2] = np.nan
    with pytest.raises(ValueError, match="t = 0 s: the joint readings are not all finite"):
        rt.step(0.0, q, st.qd_all)
    # a straight elbow: singular, and the estimate is left as it was
    q = st.q_all.copy()
    q[1] = 0.0
    before = rt.estimate
    with pytest.raises(da.SingularityError, match="t = 0.5 s: ReducedOrderAdaptive"):
        rt.step(0.5, q, st.qd_all)
    np.testing.assert_array_equal(rt.estimate, before)


def test_warm_up_leaves_the_state_alone():
    system = paper()
    c = ReducedOrderAdaptive(system)
    rt = ControllerRuntime(c, TRAJ, 1e-3)
    st = system.state(da.PAPER_START)
    rt.step(0.0, st.q_all, st.qd_all)
    before = (rt.estimate, rt.payload_state, rt.closure_residual)
    assert rt.warm_up() >= 0.0
    after = (rt.estimate, rt.payload_state, rt.closure_residual)
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_array_equal(before[1][0], after[1][0])
    np.testing.assert_array_equal(before[2], after[2])
    rt.reset()
    np.testing.assert_array_equal(rt.estimate, c.initial_state())


def test_a_python_controller_runs_through_the_runtime():
    """Any Controller: here one written in Python (a PD on the payload pose)."""
    system = paper()

    class PD(Controller):
        model = system

        def compute(self, t, state, c, ref):
            f = 40 * (ref.x - state.x) + 10 * (ref.xd - state.xd)
            J = [a.jacobian(q) for a, q in zip(system.arms, state.q, strict=True)]
            Je = [system.payload.grasp_jacobian(k, state.x[2]) for k in range(2)]
            tau = np.concatenate([0.5 * j.T @ np.linalg.solve(je.T, f)
                                  for j, je in zip(J, Je, strict=True)])
            return ControlOutput(tau, np.zeros(0))

    rt = ControllerRuntime(PD(), TRAJ, 1e-3)
    st = system.state(da.PAPER_START)
    tau = rt.step(0.0, st.q_all, st.qd_all)
    assert tau.shape == (6,) and np.all(np.isfinite(tau))
    assert np.isnan(rt.sliding_variable).all()
