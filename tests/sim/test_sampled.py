"""Sampled-data closed loops: a digital controller (period, delay, sensors) on the
continuous plant, compiled and from Python."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import InPython, paper

import dualarm as da
from dualarm.control.adaptive import ReducedOrderAdaptive
from dualarm.sim.closedloop import simulate_closed_loop
from dualarm.sim.sampled import Sampling

TRAJ = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
TIGHT = da.Adaptive(rtol=1e-10, atol=1e-12)


def test_sampling_checks_its_options():
    with pytest.raises(ValueError, match="period must be a positive number"):
        Sampling(-1e-3)
    with pytest.raises(ValueError, match="delay must be a whole number"):
        Sampling(1e-3, delay=1.5)
    with pytest.raises(ValueError, match="q_noise must be a finite number >= 0"):
        Sampling(1e-3, q_noise=-1.0)
    with pytest.raises(ValueError, match="velocity must be one of measured, difference"):
        Sampling(1e-3, velocity="kalman")
    with pytest.raises(ValueError, match="update must be one of euler, bounded"):
        Sampling(1e-3, update="rk4")
    system = paper()
    with pytest.raises(ValueError, match="not a whole number of periods"):
        simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ, t_final=1.0,
                             sampling=Sampling(0.3))


def test_sampled_run_converges_to_the_continuous_one_at_first_order():
    """Zero-order hold: the deviation from the continuous closed loop shrinks in
    proportion to the period."""
    system = paper(ratio=5.0)
    c = ReducedOrderAdaptive(system, p_hat0=(1.0, 0.2, 0.0, 0.0))
    ref = simulate_closed_loop(system, c, TRAJ, t_final=1.0, integrator=TIGHT,
                               output_rate=100.0)
    errs = []
    for period in (1e-2, 1e-3, 1e-4):
        r = simulate_closed_loop(system, c, TRAJ, t_final=1.0, integrator=TIGHT,
                                 output_rate=100.0, sampling=Sampling(period))
        assert r.execution.path == "compiled" and r.status.code == da.RunStatus.COMPLETED
        np.testing.assert_allclose(r.t, ref.t, atol=1e-12)
        errs.append(np.abs(r.x - ref.x).max())
    assert 7 < errs[0] / errs[1] < 14 and 7 < errs[1] / errs[2] < 14, errs
    assert errs[2] < 1e-5


def test_compiled_and_python_loops_agree():
    """The compiled loop and the Python loop (the runtime from Python, scipy's DOP853
    between samples) give the same run: noise, quantisation, differenced rates and
    delay included."""
    system = paper()
    c = ReducedOrderAdaptive(system)
    samp = Sampling(1e-2, delay=2, q_noise=1e-4, seed=3, encoder_resolution=2e-4,
                    velocity="difference", velocity_filter=0.02)
    kw = {"t_final": 1.0, "output_rate": 100.0, "sampling": samp}
    a = simulate_closed_loop(system, c, TRAJ, **kw)
    b = simulate_closed_loop(system, InPython(c), TRAJ, **kw)
    assert a.execution.path == "compiled" and b.execution.path == "python"
    assert a.status.code == b.status.code == da.RunStatus.COMPLETED
    for name in ("x", "xd", "q", "qd", "q_meas", "qd_meas", "tau", "tau_cmd", "xdd",
                 "wrenches", "internal", "f_ec", "s", "estimates", "rho"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    np.testing.assert_allclose(a.y_end, b.y_end, rtol=1e-12, atol=1e-12)


def test_delay_sensors_and_their_records():
    system = paper()
    c = ReducedOrderAdaptive(system)
    T = 2e-3
    r = simulate_closed_loop(system, c, TRAJ, t_final=0.2, output_rate=1 / T,
                             sampling=Sampling(T, delay=3, encoder_resolution=1e-3,
                                               velocity="difference"))
    # every sample recorded; the applied torques are the commands of 3 periods before
    assert r.t.size == 101
    assert np.all(r.tau[:3] == 0.0)
    np.testing.assert_array_equal(r.tau[3:], r.tau_cmd[:-3])
    # the encoders read whole multiples of their resolution, the rates their difference
    ticks = r.q_meas / 1e-3
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)
    np.testing.assert_allclose(r.qd_meas[1:], np.diff(r.q_meas, axis=0) / T, atol=1e-9)
    # noise: reproducible by its seed, Gaussian of the given size
    kw = {"t_final": 0.5, "output_rate": 1000.0}
    n1 = simulate_closed_loop(system, c, TRAJ, sampling=Sampling(1e-3, q_noise=1e-3, seed=1),
                              **kw)
    n2 = simulate_closed_loop(system, c, TRAJ, sampling=Sampling(1e-3, q_noise=1e-3, seed=1),
                              **kw)
    n3 = simulate_closed_loop(system, c, TRAJ, sampling=Sampling(1e-3, q_noise=1e-3, seed=2),
                              **kw)
    np.testing.assert_array_equal(n1.q_meas, n2.q_meas)
    assert not np.array_equal(n1.q_meas, n3.q_meas)
    noise = (n1.q_meas - n1.q + np.pi) % (2 * np.pi) - np.pi
    assert 0.9e-3 < noise.std() < 1.1e-3 and abs(noise.mean()) < 1e-4
    np.testing.assert_array_equal(n1.qd_meas, n1.qd)  # rates measured without noise


def test_sampled_run_writes_and_reads_its_measured_signals(tmp_path):
    system = paper()
    r = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ, t_final=0.1,
                             sampling=Sampling(1e-3, qd_noise=1e-3, seed=5))
    path = r.to_csv(tmp_path / "run.csv")
    header = next(ln for ln in path.read_text().splitlines() if ln.startswith("t,"))
    for col in ("qm_a1", "qdm_b3", "taucmd_a2"):
        assert col in header.split(",")
    back = da.SimulationResult.from_csv(path)
    np.testing.assert_array_equal(back.q_meas, r.q_meas)
    np.testing.assert_array_equal(back.qd_meas, r.qd_meas)
    np.testing.assert_array_equal(back.tau_cmd, r.tau_cmd)


def test_continuous_runs_record_no_measured_signals():
    system = paper()
    r = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ, t_final=0.1)
    assert r.q_meas is None and r.qd_meas is None and r.tau_cmd is None
    assert not any(k.startswith(("qm_", "qdm_", "taucmd_")) for k in r.columns())


def test_rk45_tableau_is_scipys():
    """The compiled Dormand-Prince 5(4) holds scipy's RK45 coefficients, bit for bit."""
    from scipy.integrate import RK45

    from dualarm.sim import rk45

    for name in ("A", "B", "C", "E"):
        assert np.array_equal(getattr(rk45, name), getattr(RK45, name)), name
    assert (rk45.N_STAGES, rk45.ERROR_ORDER) == (RK45.n_stages, RK45.error_estimator_order)


@pytest.mark.parametrize("period", [1e-3, 5e-2])
def test_compiled_rk45_between_samples_is_scipys_step_for_step(period):
    """integrator.method = "RK45" in a sampled run: the compiled loop integrates the
    plant between samples with the steps scipy's RK45 takes there (the Python loop:
    solve_ivp on each period), the evaluation count included; and the run agrees
    with the DOP853 one to the tolerance."""
    system = paper(ratio=5.0)
    c = ReducedOrderAdaptive(system)
    kw = {"t_final": 1.0, "output_rate": 100.0, "sampling": Sampling(period)}
    rk = da.Adaptive(method="RK45")
    a = simulate_closed_loop(system, c, TRAJ, integrator=rk, **kw)
    b = simulate_closed_loop(system, InPython(c), TRAJ, integrator=rk, **kw)
    d = simulate_closed_loop(system, c, TRAJ, **kw)
    assert a.execution.path == "compiled" and b.execution.path == "python"
    assert a.status.code == b.status.code == d.status.code == da.RunStatus.COMPLETED
    assert a.nfev == b.nfev
    for name in ("x", "xd", "q", "qd", "tau", "estimates"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)
        np.testing.assert_allclose(getattr(a, name), getattr(d, name), rtol=1e-7, atol=1e-8,
                                   err_msg=name)
    # one step of 6 evaluations per 1-ms period, against DOP853's 12 (and the probe)
    if period == 1e-3:
        assert a.nfev < 0.6 * d.nfev


def test_rk45_sampled_run_stops_at_the_guard_where_dop853_does():
    """A period whose steps take the elbow margin through zero is integrated again by
    DOP853, which locates the event: the stop is DOP853's, to rounding."""
    far = da.BangBang(da.PAPER_START, (1.4, 0.0, 0.0), 3.0)
    system = paper()
    c = ReducedOrderAdaptive(system)
    kw = {"output_rate": 100.0, "sampling": Sampling(1e-2)}
    a = simulate_closed_loop(system, c, far, integrator=da.Adaptive(method="RK45"), **kw)
    d = simulate_closed_loop(system, c, far, **kw)
    p = simulate_closed_loop(system, InPython(c), far, integrator=da.Adaptive(method="RK45"),
                             **kw)
    assert a.status.code == d.status.code == p.status.code == "singular"
    assert a.status.arm == d.status.arm
    assert abs(a.status.time - d.status.time) < 1e-8
    assert abs(a.status.time - p.status.time) < 1e-6  # scipy: RK45's own dense output
    np.testing.assert_allclose(a.y_end, d.y_end, atol=1e-7)
