"""Controller performance figures (issue: controllers, force distribution, closed loop).

Prints, for the paper's system (Table 1 arms, 1 kg payload, mid-trajectory
state of the bang-bang reference):

* microseconds per controller step (control law + adaptation + least-squares
  force distribution) for the reduced-order and the full-order controller,
  called from Python and inside compiled code, and their ratio;
* wall time of one 5-s closed-loop run of the paper's 1:1 adaptive case to a
  final-pose accuracy of 1e-7 m (against a run at rtol 1e-13), and of one with the
  full-order law at the default tolerance.

Run:  python benchmarks/bench_control.py
"""

from __future__ import annotations

import os
import sys
import time
import timeit
import warnings

import numba
import numpy as np
from _common import per_call_us

import dualarm as da
from dualarm.control import dispatch as ck
from dualarm.control.adaptive import FullOrderAdaptive, ReducedOrderAdaptive
from dualarm.control.trajectory import BangBang
from dualarm.model.chain import joint_state_into, plant_terms_into
from dualarm.sim import dop853
from dualarm.sim.closedloop import simulate_closed_loop

warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)

TRAJ = BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


@numba.njit(_nrt=False, error_model="numpy")  # as the hot path runs: no numba runtime
def _loop(P, work, x, xd, xr, xdr, xddr, c, n):
    """The law as the right-hand side evaluates it: on the run's workspace, after the
    joint state and the plant's arm terms (which the law shares when its model arms
    are the plant's)."""
    acc = 0.0
    for i in range(n):
        # a new input each time: the inlined law cannot be hoisted out of the loop
        xr[0] += 1e-12 if i % 2 == 0 else -1e-12
        ck.control_law_into(P, work.law, work.extra, work.plant, x, xd, xr, xdr, xddr, c)
        acc += work.law.tau[0]
    return acc


@numba.njit(_nrt=False, error_model="numpy")
def _plant_state(S, work, x, xd, z):
    joint_state_into(S, work.plant, x, z, xd, z, True)
    plant_terms_into(S, work.plant, xd)


@numba.njit(_nrt=False, error_model="numpy")
def _rhs_loop(S, P, ref, work, y, ydot, n):
    acc = 0.0
    for i in range(n):
        y[0] += 1e-12 if i % 2 == 0 else -1e-12  # a new input each time (no hoisting)
        dop853.closed_loop_rhs_into(S, P, ref, work, y, 2.5, ydot)
        acc += ydot[3]
    return acc


def bench_state(system):
    """The state the step and right-hand-side figures are taken at: `TRAJ`'s reference
    at t = 2.5 s, its pose off by (1, -2, 3) mm / mrad."""
    ref = TRAJ(2.5)
    return system.state(ref.x + np.array([1e-3, -2e-3, 3e-3]), ref.xd)


def rhs_us(system, ctrl, state, n: int = 20000) -> float:
    """Microseconds per closed-loop right-hand side (`closed_loop_rhs_into`: joint state,
    arm terms, the compiled law of ``ctrl``, eq. 9) at ``state`` and t = 2.5 s of `TRAJ`,
    in a compiled loop (best of 5 loops of ``n``)."""
    law = ctrl.compiled_law()
    work = dop853.loop_work(system.arrays, law)
    y = np.concatenate([system.minimal(state), ctrl.initial_state()])
    rargs = (system.arrays, law, TRAJ.tables, work, y, np.empty(y.size))
    _rhs_loop(*rargs, 10)
    return min(timeit.repeat(lambda: _rhs_loop(*rargs, n), number=1, repeat=5)) / n * 1e6


def bench_steps() -> None:
    system = da.paper_system(1.0)
    ref = TRAJ(2.5)
    state = bench_state(system)
    red = ReducedOrderAdaptive(system)
    full = FullOrderAdaptive(system, gamma=(0.01,) * 9)
    ct = da.ComputedTorque(system)
    print("controller step: control law + adaptation + least-squares distribution "
          "(control_law_into on the run's workspace), and the whole closed-loop right-hand "
          "side (closed_loop_rhs_into: joint state, arm terms, law, eq. 9)")
    results = {}
    for name, ctrl in (("reduced-order (4 parameters)", red), ("full-order (9 parameters)", full),
                       ("computed torque (exact model)", ct)):
        c = ctrl.initial_state()
        py = per_call_us(lambda ctrl=ctrl, c=c: ctrl.compute(2.5, state, c, ref), 20000)
        law = ctrl.compiled_law()
        work = dop853.loop_work(system.arrays, law)
        _plant_state(system.arrays, work, state.x, state.xd, np.zeros(0))
        args = (law, work, state.x, state.xd, ref.x, ref.xd, ref.xdd, c)
        _loop(*args, 10)
        n = 20000
        inner = min(timeit.repeat(lambda args=args, n=n: _loop(*args, n), number=1,
                                  repeat=5)) / n * 1e6
        rhs = rhs_us(system, ctrl, state, n)
        results[name] = inner
        print(f"  {name:30s}: {inner:6.2f} us compiled, {py:6.2f} us via Controller.compute; "
              f"whole right-hand side {rhs:5.2f} us")
    r, f, _ = results.values()
    print(f"  full-order / reduced-order step cost: {f / r:.2f}")


def bench_closed_loop() -> None:
    system = da.paper_system(1.0)
    ctrl = ReducedOrderAdaptive(system)
    ref = simulate_closed_loop(system, ctrl, TRAJ, integrator=da.Adaptive(rtol=1e-13, atol=1e-15))
    print("one 5-s closed-loop run, paper 1:1 adaptive, final-pose accuracy target 1e-7 m")
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9):
        integ = da.Adaptive(rtol=rtol, atol=rtol * 1e-2)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            res = simulate_closed_loop(system, ctrl, TRAJ, integrator=integ)
            times.append(time.perf_counter() - t0)
        err = float(np.abs(res.x[-1, :2] - ref.x[-1, :2]).max())
        mark = "meets" if err <= 1e-7 else "misses"
        print(f"  DOP853 rtol={rtol:.0e}: {min(times) * 1e3:6.1f} ms (incl. 501 logged samples), "
              f"nfev={res.nfev}, final-pose error {err:.1e} m ({mark} 1e-7)")
        if err <= 1e-7:
            break
    full = FullOrderAdaptive(system, gamma=(0.01,) * 9)
    times = []
    for _ in range(6):  # best of the last five (the first warms the memory caches)
        t0 = time.perf_counter()
        res = simulate_closed_loop(system, full, TRAJ)
        times.append(time.perf_counter() - t0)
    print(f"one 5-s closed-loop run, paper 1:1, full-order law (9 estimates), the default "
          f"DOP853 rtol=1e-9: {min(times[1:]) * 1e3:6.1f} ms (incl. 501 logged samples), "
          f"nfev={res.nfev}")


if __name__ == "__main__":
    print(f"dualarm {da.__version__}, python {sys.version.split()[0]}, {os.cpu_count()} cores")
    bench_steps()
    bench_closed_loop()
