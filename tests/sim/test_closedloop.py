"""Closed-loop simulation: result object, CSV round trip, stops, both code paths."""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest
from conftest import InPython, paper

import dualarm as da
from dualarm.control.adaptive import FullOrderAdaptive, ReducedOrderAdaptive
from dualarm.control.trajectory import BangBang
from dualarm.sim.closedloop import ClosedLoopResult, simulate_closed_loop, simulate_tracking
from dualarm.sim.guard import DEFAULT_GUARD
from dualarm.sim.integrate import StopFlag

TRAJ = BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


@pytest.fixture(scope="module")
def run():
    system = paper("distal")
    return system, simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ)


def test_result_signals(run):
    system, res = run
    assert res.status.ok and res.t_end == 5.0
    np.testing.assert_allclose(res.t, np.arange(501) / 100.0)
    np.testing.assert_allclose(res.error, res.x - res.x_ref)
    np.testing.assert_allclose(res.x_ref, TRAJ.sample(res.t)[0])
    assert res.q.shape == (501, 6) and res.wrenches.shape == (501, 2, 3)
    # rho (paper notes item 13) from the system mass matrix of eq. (9)
    i = 250
    st = system.from_minimal(np.concatenate([res.x[i], res.xd[i]]))
    M = system.mass_matrix(st)
    p = res.estimates[i]
    np.testing.assert_allclose(res.rho[i], [p[0] / M[0, 0], p[0] / M[1, 1], p[1] / M[2, 2]])
    # s = xd - xd_r = (xd - xd_ref) + lam (x - x_ref)
    np.testing.assert_allclose(res.s, res.xd - res.xd_ref + 5.0 * res.error, atol=1e-14)


def test_csv_round_trip(run, tmp_path):
    _, res = run
    path = res.to_csv(tmp_path / "run.csv")
    back = ClosedLoopResult.from_csv(path)
    for name, col in res.columns().items():
        np.testing.assert_array_equal(back.columns()[name], col, err_msg=name)
    assert back.status == res.status and back.arm_names == ("A", "B")
    np.testing.assert_array_equal(back.y_end, res.y_end)
    header = path.read_text().splitlines()
    cols = next(ln for ln in header if not ln.startswith("#")).split(",")
    for required in ["t", "x", "y", "theta", "x_ref", "y_ref", "theta_ref", "vx", "vy", "omega",
                     "q_a1", "q_a2", "q_a3", "q_b1", "q_b2", "q_b3", "tau_a1", "tau_a2",
                     "tau_a3", "tau_b1", "tau_b2", "tau_b3", "p_hat1", "p_hat2", "p_hat3",
                     "p_hat4", "rho1", "rho2", "rho3"]:
        assert required in cols, required
    assert not list(tmp_path.glob(".*.part"))  # no temporary file left behind


def _generic(name: str) -> str:
    """Column name with arm tags and indices replaced by the docs' placeholders."""
    name = re.sub(r"_(a|b)_", "_<arm>_", name)
    name = re.sub(r"_(a|b)(\d)$", "_<arm><i>", name)
    return re.sub(r"(p_hat|p_arm|rho)\d$", r"\1<j>", name)


def test_csv_columns_are_documented(run):
    _, res = run
    full = simulate_closed_loop(run[0], FullOrderAdaptive(run[0], gamma=(0.01,) * 9), TRAJ,
                                t_final=0.05)
    doc = (pathlib.Path(__file__).parents[2] / "docs" / "signals.md").read_text()
    for name in [*res.columns(), *full.columns()]:
        assert f"`{_generic(name)}`" in doc, f"column {name} is not in docs/signals.md"


def test_full_order_estimate_columns(tmp_path):
    system = paper("com")
    ctrl = FullOrderAdaptive(system, gamma=(0.01,) * 9)
    res = simulate_closed_loop(system, ctrl, TRAJ, t_final=0.5)
    cols = list(res.columns())
    assert cols.index("p_hat1") < cols.index("p_arm1")  # payload estimates first
    back = ClosedLoopResult.from_csv(res.to_csv(tmp_path / "full.csv"))
    np.testing.assert_array_equal(back.estimates, res.estimates)


@pytest.mark.parametrize("kind", ["reduced", "full"])
def test_fused_and_generic_paths_agree(kind):
    system = paper("distal")
    ctrl = (ReducedOrderAdaptive(system) if kind == "reduced"
            else FullOrderAdaptive(system, gamma=(0.01,) * 9, p_hat0=tuple(
                np.r_[np.array([0.5, 0.12, 0.012, 0.3, 0.025]), system.payload.parameters])))
    integ = da.Adaptive(rtol=1e-10, atol=1e-12)
    a = simulate_closed_loop(system, ctrl, TRAJ, t_final=1.5, integrator=integ)
    b = simulate_closed_loop(system, InPython(ctrl), TRAJ, t_final=1.5, integrator=integ)
    np.testing.assert_allclose(a.x, b.x, atol=1e-10)
    np.testing.assert_allclose(a.estimates, b.estimates, atol=1e-9)


def test_closed_loop_singular_stop_keeps_samples(tmp_path):
    """A goal beyond the elbows' reach: the run stops at the guard, keeps its samples,
    and the CSV records why."""
    system = paper("distal")
    far = BangBang(da.PAPER_START, (1.4, 0.0, 0.0), 3.0)
    res = simulate_closed_loop(system, ReducedOrderAdaptive(system), far)
    assert res.status.code == "singular" and res.status.time < 3.0
    assert res.t[-1] <= res.status.time and res.t.size > 10
    back = ClosedLoopResult.from_csv(res.to_csv(tmp_path / "stop.csv"))
    assert back.status.code == "singular" and back.status.arm == res.status.arm


def test_rk4_closed_loop_agrees_with_adaptive():
    system = paper("distal")
    ctrl = ReducedOrderAdaptive(system)
    a = simulate_closed_loop(system, ctrl, TRAJ, integrator=da.Adaptive(rtol=1e-10, atol=1e-12))
    b = simulate_closed_loop(system, ctrl, TRAJ, integrator=da.FixedStep(2e-3))
    np.testing.assert_allclose(a.x, b.x, atol=1e-8)


def test_bad_csv_is_rejected(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t,x\n0,1\n")
    with pytest.raises(ValueError, match="not a dualarm run CSV"):
        ClosedLoopResult.from_csv(p)


@pytest.mark.parametrize("kind", ["reduced", "full"])
def test_tracking_only_run_equals_the_full_run_bit_for_bit(kind):
    """simulate_tracking (the sweeps' fast path) is the same integration as
    simulate_closed_loop, without the per-sample reconstruction."""
    system = paper("distal")
    ctrl = ReducedOrderAdaptive(system) if kind == "reduced" else FullOrderAdaptive(
        system, gamma=(0.01,) * 9, p_hat0=tuple(
            np.r_[np.array([0.5, 0.12, 0.012, 0.3, 0.025]), system.payload.parameters]))
    far = BangBang(da.PAPER_START, (1.4, 0.0, 0.0), 3.0)  # also a stop at the guard
    for traj in (TRAJ, far):
        a = simulate_closed_loop(system, ctrl, traj, t_final=2.0)
        b = simulate_tracking(system, ctrl, traj, t_final=2.0)
        assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x)
        assert np.array_equal(a.x_ref, b.x_ref) and np.array_equal(a.error, b.error)
        assert a.status == b.status and a.t_end == b.t_end and a.nfev == b.nfev


def _both_paths(system, ctrl, traj, integ, guard=DEFAULT_GUARD):
    from dualarm.sim import closedloop

    args = (system, ctrl, traj, None, None, integ, 100.0, guard)
    a, _, sa, ea = closedloop._run(*args, compiled=False)  # scipy's solve_ivp
    b, _, sb, eb = closedloop._run(*args, compiled=True)  # the compiled DOP853
    assert (ea.path, eb.path) == ("compiled-rhs", "compiled")
    return a, sa, b, sb


FAR = BangBang(da.PAPER_START, (1.4, 0.0, 0.0), 3.0)  # drives arm B's elbow straight


@pytest.mark.parametrize("kind, ratio, traj, integ", [
    ("adaptive", 1.0, TRAJ, da.Adaptive()),
    ("fixed", 0.2, TRAJ, da.Adaptive()),
    ("full", 5.0, TRAJ, da.Adaptive()),
    ("adaptive", 20.0, TRAJ, da.Adaptive(rtol=1e-6, atol=1e-8, max_step=0.01)),
    ("adaptive", 1.0, FAR, da.Adaptive()),  # stops at the guard
    ("adaptive", 1.0, FAR, da.Adaptive(rtol=1e-6, atol=1e-8)),
], ids=["adaptive-1", "fixed-0.2", "full-5", "adaptive-20-maxstep", "guard", "guard-rtol6"])
def test_compiled_integrator_is_scipys_dop853_step_for_step(kind, ratio, traj, integ):
    """The compiled closed-loop integrator takes the very steps scipy's DOP853 takes
    (same evaluations, same accepted and rejected steps, same dense output, same
    event location): the runs agree to rounding, their step counts exactly."""
    system = paper("distal", ratio)
    if kind == "full":
        ctrl = FullOrderAdaptive(system, gamma=(0.01,) * 9, p_hat0=tuple(
            np.r_[np.array([0.5, 0.12, 0.012, 0.3, 0.025]), system.payload.parameters]))
    else:
        ctrl = ReducedOrderAdaptive(system, adapt=kind == "adaptive")
    a, sa, b, sb = _both_paths(system, ctrl, traj, integ)
    assert a.nfev == b.nfev and a.reason == b.reason and sa.code == sb.code
    assert np.array_equal(a.t, b.t)
    scale = np.max(np.abs(a.y), axis=0) + 1.0
    assert np.max(np.abs(a.y - b.y) / scale) < 1e-10
    assert abs(a.t_end - b.t_end) < 1e-12 and np.allclose(a.y_end, b.y_end, atol=1e-10)
    if traj is FAR:
        assert sa.code == "singular" and sa.message == sb.message


def test_compiled_integrator_fails_where_scipy_fails():
    """With the guard off the elbow straightens: both integrators shrink the step to
    nothing at the same time and report it the same way."""
    system = paper("distal")
    a, sa, b, sb = _both_paths(system, ReducedOrderAdaptive(system), FAR,
                               da.Adaptive(rtol=1e-6, atol=1e-8), da.SingularityGuard(0.0))
    assert a.reason == b.reason == "failed" and sa.code == sb.code
    assert sa.message == sb.message and a.message == b.message
    assert np.array_equal(a.t, b.t) and abs(a.t_end - b.t_end) < 1e-12
    np.testing.assert_allclose(a.y, b.y, atol=1e-9)


@pytest.mark.parametrize("integ", [da.Adaptive(max_evaluations=1000),
                                   da.Adaptive(method="RK45", max_evaluations=1000),
                                   da.FixedStep(1e-3, max_evaluations=1000)],
                         ids=["compiled", "scipy", "rk4"])
def test_a_run_stops_at_its_evaluation_budget_and_keeps_its_samples(integ):
    system = paper("distal")
    res = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ, integrator=integ)
    assert res.status.code == da.RunStatus.TIMED_OUT and not res.status.code.measured
    assert "budget of 1,000 right-hand-side evaluations" in res.status.message
    assert 0.2 < res.t_end < 5.0 and res.t.size > 10 and res.t[-1] <= res.t_end
    assert 1000 <= res.nfev < 1500


def test_a_truncated_run_csv_gets_one_clear_error(tmp_path):
    system = paper("distal")
    res = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ, t_final=0.1)
    text = res.csv_text()
    p = tmp_path / "cut.csv"
    p.write_text(text[: len(text) - 40])  # cut in the middle of the last row
    with pytest.raises(da.DualarmError, match="values, the header .* truncated"):
        ClosedLoopResult.from_csv(p)
    p.write_text("\n".join(text.splitlines()[:5]) + "\n")
    with pytest.raises(da.DualarmError, match="header of a dualarm run CSV is incomplete"):
        ClosedLoopResult.from_csv(p)


# a run of hours: the error control would take 0.01 s steps, max_step forces 1e-7 s
SLOW = {"compiled": da.Adaptive(max_step=1e-7), "scipy": da.Adaptive(method="RK45",
        max_step=1e-7), "rk4": da.FixedStep(1e-7)}


@pytest.mark.parametrize("path", SLOW)
def test_a_run_stops_at_its_wall_clock_limit_and_keeps_its_samples(path):
    import time

    system = paper("distal")
    t0 = time.perf_counter()
    res = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ,
                               integrator=SLOW[path], time_limit=0.5)
    took = time.perf_counter() - t0
    assert res.status.code == da.RunStatus.TIMED_OUT, res.status.message
    assert "wall-clock limit of 0.5 s" in res.status.message
    assert 0.5 < took < 3.0  # the check comes every 64 evaluations
    assert res.t.size >= 1 and res.t_end < 5.0
    assert res.execution.path == ("compiled" if path == "compiled" else "compiled-rhs")


@pytest.mark.parametrize("path", ["compiled", "rk4"])
def test_a_stop_flag_set_from_another_thread_ends_a_compiled_run(path):
    """The compiled integration runs without the GIL: another thread sets the flag
    and the run ends with status interrupted, its samples kept."""
    import threading
    import time

    system = paper("distal")
    flag = StopFlag()
    box = {}

    def run():
        box["res"] = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ,
                                          integrator=SLOW[path], stop=flag)

    worker = threading.Thread(target=run)
    worker.start()
    time.sleep(0.5)
    t_set = time.perf_counter()
    flag.set()  # this thread runs while the kernel does: it holds no GIL
    worker.join(timeout=30)
    assert not worker.is_alive() and time.perf_counter() - t_set < 2.0
    res = box["res"]
    assert res.status.code == da.RunStatus.INTERRUPTED and not res.status.code.measured
    assert "stop flag was set" in res.status.message and res.t_end < 5.0


@pytest.mark.parametrize("kind", ["reduced", "full", "computed_torque"])
def test_compiled_signals_equal_the_public_api_reconstruction(kind):
    """The per-sample signals computed in compiled code (`sim.signals`) are the ones
    the public API gives at every sample (inverse kinematics, the law, eq. (9),
    internal wrenches, rho), to rounding: the compiled ones take the links' sines and
    cosines from the inverse kinematics' algebra, the public API from the angles."""
    from dualarm.control.computed_torque import ComputedTorque
    from dualarm.sim import closedloop

    system = paper("distal")
    ctrl = {"reduced": lambda: ReducedOrderAdaptive(system),
            "full": lambda: FullOrderAdaptive(system, gamma=(0.1,) * 9),
            "computed_torque": lambda: ComputedTorque(system)}[kind]()
    out, ny, status, execution = closedloop._run(system, ctrl, TRAJ, None, 2.0,
                                                 da.Adaptive(), 100.0, DEFAULT_GUARD)
    fast = closedloop._assemble(system, ctrl, TRAJ, out, ny, status, execution)
    slow = closedloop._assemble_python(system, ctrl, TRAJ, out, ny, status, execution)
    a, b = fast.columns(), slow.columns()
    assert list(a) == list(b)
    for name in b:
        scale = float(np.nanmax(np.abs(b[name]), initial=0.0))
        np.testing.assert_allclose(a[name], b[name], rtol=1e-12, atol=1e-13 * scale,
                                   err_msg=name)


def test_the_written_out_dop853_tableau_is_scipys_bit_for_bit():
    from scipy.integrate import DOP853

    from dualarm.sim import dop853_tableau as tableau

    for name in ("A", "B", "C", "E3", "E5", "D", "A_EXTRA", "C_EXTRA"):
        np.testing.assert_array_equal(getattr(tableau, name),
                                      np.asarray(getattr(DOP853, name), dtype=float), name)


NRT_PROBE = """
import os, warnings
os.environ["NUMBA_NRT_STATS"] = "1"
import numba
import numpy as np
from numba.core.runtime import rtsys
import dualarm as da
from dualarm.control.trajectory import BangBang
from dualarm.sim import dop853 as ode
warnings.simplefilter("ignore")

@numba.njit
def loop(S, P, ref, work, y, ydot, n):
    for i in range(n):
        ode.closed_loop_rhs_into(S, P, ref, work, y, 2.5 + 1e-3 * i, ydot)

system = da.paper_system(1.0)
traj = BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
ref = traj(2.5)
state = system.state(ref.x + np.array([1e-3, -2e-3, 3e-3]), ref.xd)
for ctrl in (da.ReducedOrderAdaptive(system), da.ComputedTorque(system),
             da.ReducedOrderAdaptive(system, distribution=da.WeightedLeastSquares(
                 (1.0, 2.0, 3.0, 1.0, 2.0, 3.0))),
             da.ReducedOrderAdaptive(system, distribution=da.InternalForce()),
             da.FullOrderAdaptive(system, gamma=(0.01,) * 9)):
    P = ctrl.compiled_law()
    y = np.concatenate([system.minimal(state), ctrl.initial_state()])
    work = ode.loop_work(system.arrays, P)
    ydot = np.full(y.size, np.nan)
    counts = []
    for n in (10, 1010):  # the difference removes the call's own boxing of arguments
        a0 = rtsys.get_allocation_stats().alloc
        loop(system.arrays, P, traj.tables, work, y, ydot, n)
        counts.append(rtsys.get_allocation_stats().alloc - a0)
    expected, _, _ = ode.closed_loop_rhs(system.arrays, P, traj.tables, y, 2.5 + 1e-3 * 1009)
    print(type(ctrl).__name__, counts[1] - counts[0], bool(np.array_equal(ydot, expected)),
          bool(np.all(np.isfinite(ydot))))
"""


def test_the_closed_loop_right_hand_side_allocates_nothing():
    """Under NUMBA_NRT_STATS, 1000 more evaluations of the compiled right-hand side make
    no more runtime allocations, for every law (the paper case's reduced-order law with
    least squares, computed torque, the full-order law) and every distribution rule, and
    give what the allocating form gives."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", NRT_PROBE], capture_output=True, text=True,
                         check=True).stdout.split("\n")
    rows = [line.split() for line in out if line.strip()]
    assert [r[0] for r in rows] == ["ReducedOrderAdaptive", "ComputedTorque",
                                    "ReducedOrderAdaptive", "ReducedOrderAdaptive",
                                    "FullOrderAdaptive"]
    for name, extra, equal, finite in rows:
        assert (int(extra), equal, finite) == (0, "True", "True"), name
