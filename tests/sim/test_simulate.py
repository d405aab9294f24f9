"""Open-loop simulation: conservation laws, convergence order, stops and errors."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper
from scipy.integrate import simpson

import dualarm as da
from dualarm.sim.integrate import integrate, sample_times

TIGHT = da.Adaptive(rtol=1e-11, atol=1e-13)


def smooth_tau(t, state):
    return 0.05 * np.sin(np.arange(1, 7) * t + 0.3)


@pytest.fixture
def system():
    return paper("distal")


def _energy(system, res):
    return np.array([system.kinetic_energy(system.from_minimal(np.concatenate([x, xd])))
                     for x, xd in zip(res.x, res.xd, strict=False)])


def test_zero_torque_conserves_kinetic_energy(system):
    st = system.state(da.PAPER_START, (0.03, -0.02, 0.05))
    res = da.simulate(system, None, st, 3.0, integrator=TIGHT)
    assert res.status.ok
    E = _energy(system, res)
    assert E[0] > 1e-3
    assert np.ptp(E) / E[0] < 1e-9


def test_work_energy_theorem(system):
    """T(t) - T(0) = integral of sum_k tau_k . qd_k."""
    st = system.state(da.PAPER_START, (0.03, -0.02, 0.05))
    res = da.simulate(system, smooth_tau, st, 2.0, integrator=TIGHT, output_rate=1000)
    assert res.status.ok
    power = np.einsum("ij,ij->i", res.tau, res.qd)
    work = simpson(power, x=res.t)
    E = _energy(system, res)
    assert abs(work) > 1e-3
    assert E[-1] - E[0] == pytest.approx(work, rel=1e-8)


def test_loop_stays_closed_along_the_motion(system):
    st = system.state(da.PAPER_START, (0.03, -0.02, 0.05))
    res = da.simulate(system, smooth_tau, st, 1.0, integrator=da.Adaptive(rtol=1e-6, atol=1e-8))
    for i in range(0, res.t.size, 10):
        s = da.CoopState(res.x[i], res.xd[i], tuple(res.q[i, res.arm_slice(k)] for k in range(2)),
                         tuple(res.qd[i, res.arm_slice(k)] for k in range(2)))
        pos, vel = da.constraint_residual(system, s)
        assert np.abs(pos).max() < 1e-12 and np.abs(vel).max() < 1e-12


def test_rk4_converges_with_fourth_order(system):
    st = system.state(da.PAPER_START, (0.03, -0.02, 0.05))
    ref = da.simulate(system, smooth_tau, st, 1.0, integrator=TIGHT).x[-1]
    errs = []
    dts = [0.05, 0.025, 0.0125]  # divide the 0.1 s output interval: no shortened steps
    for dt in dts:
        res = da.simulate(system, smooth_tau, st, 1.0, integrator=da.FixedStep(dt),
                          output_rate=10.0)
        errs.append(np.abs(res.x[-1] - ref).max())
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 3.6 < slope < 4.4


def test_adaptive_and_rk4_agree(system):
    st = system.state(da.PAPER_START, (0.03, -0.02, 0.05))
    a = da.simulate(system, smooth_tau, st, 1.0, integrator=TIGHT)
    b = da.simulate(system, smooth_tau, st, 1.0, integrator=da.FixedStep(1e-3))
    np.testing.assert_allclose(a.t, b.t)
    np.testing.assert_allclose(a.x, b.x, atol=1e-10)


def test_breakpoints_keep_accuracy_at_a_torque_jump(system):
    st = system.state(da.PAPER_START)

    def step_tau(t, s):
        return np.full(6, 0.2 if t < 0.5 else -0.2)

    split = da.simulate(system, step_tau, st, 1.0, integrator=da.Adaptive(rtol=1e-8, atol=1e-10),
                        breakpoints=[0.5])
    # reference: two separate runs glued at t = 0.5
    first = da.simulate(system, lambda t, s: np.full(6, 0.2), st, 0.5, integrator=TIGHT)
    mid = system.from_minimal(first.y_end)
    second = da.simulate(system, lambda t, s: np.full(6, -0.2), mid, 1.0, t0=0.5, integrator=TIGHT)
    np.testing.assert_allclose(split.x[-1], second.x[-1], atol=1e-8)
    rk4 = da.simulate(system, step_tau, st, 1.0, integrator=da.FixedStep(0.01), breakpoints=[0.5])
    np.testing.assert_allclose(rk4.x[-1], second.x[-1], atol=1e-8)


@pytest.mark.parametrize("integrator", [da.Adaptive(rtol=1e-8, atol=1e-10), da.FixedStep(0.1)])
def test_breakpoint_segments_see_the_left_limit(integrator):
    """y' = +1 before t = 0.5 and -1 after (right-continuous): split at 0.5 every Runge-Kutta
    stage of a segment sees that segment's value, so the piecewise-linear solution is exact."""
    def f(t, y):
        return np.array([1.0 if t < 0.5 else -1.0])

    t_out = sample_times(0.0, 1.0, 10.0)
    out = integrate(f, np.zeros(1), 0.0, 1.0, t_out, integrator=integrator, breakpoints=[0.5])
    np.testing.assert_allclose(out.y[:, 0], 0.5 - np.abs(t_out - 0.5), atol=1e-14)


def test_singular_approach_stops_cleanly_and_keeps_samples(system):
    st = system.state(da.PAPER_START, (0.05, -0.05, 0.1))  # drifts until arm B's elbow straightens
    guard = da.SingularityGuard(min_sin_elbow=0.05)
    res = da.simulate(system, None, st, 10.0, integrator=TIGHT, guard=guard)
    assert res.status.code == "singular"
    assert res.status.arm in ("A", "B")
    assert res.status.time == res.t_end < 10.0
    assert f"t = {res.t_end:.6g} s" in res.status.message and "|sin q2|" in res.status.message
    # every 100 Hz sample before the stop is kept
    np.testing.assert_allclose(res.t, sample_times(0.0, res.t_end, 100.0))
    # the stop is located where the margin reaches the threshold
    end = system.from_minimal(res.y_end)
    k = res.arm_names.index(res.status.arm)
    assert system.elbow_margins(end)[k] == pytest.approx(0.05, abs=1e-7)
    assert np.all([np.min(system.elbow_margins(system.from_minimal(np.r_[x, xd]))) > 0.05
                   for x, xd in zip(res.x, res.xd, strict=False)])


def test_start_inside_the_guard_is_an_error(system):
    st = system.state(da.PAPER_START)
    with pytest.raises(da.SingularityError, match="initial state: arm 'A'"):
        da.simulate(system, None, st, 1.0, guard=da.SingularityGuard(min_sin_elbow=0.99))


def test_condition_number_guard(system):
    st = system.state(da.PAPER_START, (0.05, -0.05, 0.1))
    res = da.simulate(system, None, st, 10.0, guard=da.SingularityGuard(0.0, max_condition=50.0))
    assert res.status.code == "singular"
    assert "condition number" in res.status.message


def test_rk4_reports_leaving_the_workspace(system):
    st = system.state(da.PAPER_START, (0.05, -0.05, 0.1))
    res = da.simulate(system, None, st, 10.0, integrator=da.FixedStep(0.05),
                      guard=da.SingularityGuard(0.0))
    assert res.status.code in ("failed", "workspace")
    assert res.t.size > 0 and res.t[-1] <= res.status.time


def test_user_tau_shapes_and_errors(system):
    st = system.state(da.PAPER_START)
    per_arm = da.simulate(system, lambda t, s: [np.zeros(3), np.zeros(3)], st, 0.1)
    assert per_arm.status.ok and per_arm.tau.shape == (11, 6)
    with pytest.raises(ValueError, match="6 joint torques"):
        da.simulate(system, lambda t, s: np.zeros(4), st, 0.1)
    with pytest.raises(TypeError, match="callable"):
        da.simulate(system, 3.0, st, 0.1)


# ---------------------------------------------------------------------------
# the integration driver on a toy problem


def test_adaptive_retries_trial_stages_that_leave_the_domain():
    """y' = k (1 - y) relaxes to 1; f is NaN for y > 1 (outside the 'workspace'). Large
    late steps make trial stages overshoot, the NaN error estimate rejects them, and the
    step is retried smaller instead of the run crashing."""
    k = 50.0
    nan_calls = [0]

    def f(t, y):
        if y[0] > 1.0:
            nan_calls[0] += 1
            return np.array([np.nan])
        return np.array([k * (1.0 - y[0])])

    t_out = sample_times(0.0, 2.0, 10.0)
    out = integrate(f, np.array([0.0]), 0.0, 2.0, t_out,
                    integrator=da.Adaptive(rtol=1e-6, atol=1e-9))
    assert out.reason == "completed"
    assert nan_calls[0] > 0
    np.testing.assert_allclose(out.y[:, 0], 1 - np.exp(-k * t_out), atol=1e-6)


def test_open_and_closed_loop_share_one_result_type(tmp_path):
    """One `SimulationResult`: the open loop's CSV round-trips, closed-loop fields are
    None there, and both export to pandas and draw themselves."""
    system = paper("com")
    st0 = system.state(da.PAPER_START)
    res = da.simulate(system, lambda t, s: np.full(6, 0.02), st0, 0.3)
    assert isinstance(res, da.SimulationResult) and res.kind == "open-loop"
    assert res.x_ref is None and res.error is None and res.estimates is None
    assert res.execution.path == "python" and res.qdd.shape == res.q.shape
    back = da.SimulationResult.from_csv(res.to_csv(tmp_path / "open.csv"))
    for name, col in res.columns().items():
        np.testing.assert_array_equal(back.columns()[name], col, err_msg=name)
    assert back.kind == "open-loop" and back.status == res.status and back.x_ref is None
    assert "qdd_a1" in back.columns() and "e_x" not in back.columns()
    traj = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
    closed = da.simulate_closed_loop(system, da.ReducedOrderAdaptive(system), traj, t_final=0.2)
    assert type(closed) is type(res) and closed.kind == "closed-loop"
    for r in (res, closed):
        fig = r.plot()
        assert len(fig.axes) == (6 if r.kind == "closed-loop" else 3)
    pd = pytest.importorskip("pandas")
    df = closed.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == list(closed.columns())[1:]
    np.testing.assert_array_equal(df.index.to_numpy(), closed.t)
