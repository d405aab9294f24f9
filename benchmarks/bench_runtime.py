"""The controller runtime: what one step of a fixed-rate control loop costs.

Prints, for the paper's system (Table 1 arms, 1 kg payload, a mid-trajectory
measured state):

* microseconds per `ControllerRuntime.step` (the payload state from the joints,
  the law, the distribution and the estimate's update; called from Python, as a
  robot's loop calls it) for each built-in controller and update rule, and for
  a controller computed in Python;
* the seconds `warm_up` takes in this process (numba loads the cached step; the
  first time after installing it compiles it) and, in a fresh process with an
  empty numba cache, how long compiling it takes;
* a 5-s loop at 1 kHz against dualarm's own plant stepped in Python (RK4, two
  substeps a period), as `examples/robot_loop.py` runs it: the share of the
  runtime in it;
* a 5-s paper run simulated with the controller sampled at 1 kHz and 100 Hz
  (`dualarm.sim.sampled`, one compiled loop; the plant between samples by DOP853
  and by RK45) against the continuous run.

Target (issue: controllers on a real robot): a step at the paper's size at most
20 us, warm, on 2 cores.

Run:  python benchmarks/bench_runtime.py  [--no-compile]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np
from _common import per_call_us

import dualarm as da
from dualarm.control.base import Controller
from dualarm.sim.sampled import Sampling

warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)

TRAJ = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


class InPython(Controller):
    """The reduced-order controller through `Controller.compute` (no compiled law)."""

    def __init__(self, inner):
        self.inner, self.model, self.state_names = inner, inner.model, inner.state_names

    def initial_state(self):
        return self.inner.initial_state()

    def compute(self, t, state, c, ref):
        return self.inner.compute(t, state, c, ref)


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    system = da.paper_system(1.0)
    st = system.state(np.array([0.70, 0.02, 0.05]), np.array([0.08, -0.16, -0.28]))
    q, qd = st.q_all, st.qd_all
    reduced = da.ReducedOrderAdaptive(system)
    cases = {
        "reduced-order adaptive, euler": (reduced, "euler"),
        "reduced-order adaptive, bounded": (reduced, "bounded"),
        "fixed parameters": (da.ReducedOrderAdaptive(system, adapt=False), "euler"),
        "full-order adaptive, bounded": (da.FullOrderAdaptive(system, gamma=(0.01,) * 9),
                                         "bounded"),
        "computed torque": (da.ComputedTorque(system), "euler"),
        "reduced-order, computed in Python": (InPython(reduced), "euler"),
    }
    print(f"dualarm {da.__version__}, {os.cpu_count()} cores; ControllerRuntime.step at the "
          "paper's size (2 arms x 3 joints), warm, from Python")
    for label, (ctrl, update) in cases.items():
        rt = da.ControllerRuntime(ctrl, TRAJ, 1e-3, update=update)
        warm = rt.warm_up()
        t = [1.0]

        def step(rt=rt, t=t):
            t[0] += 1e-9  # a new sample each call
            rt.step(t[0], q, qd)

        us = per_call_us(step, 2000 if "Python" in label else 20000)
        rt.reset()
        print(f"  {label:36s} {us:7.2f} us/step   (warm_up {warm:.3f} s)")

    rt = da.ControllerRuntime(reduced, TRAJ, 1e-3, update="bounded")
    rt.warm_up()
    y = system.minimal(system.state(TRAJ(0.0).x))
    h = 0.5e-3
    t_step = 0.0
    t0 = time.perf_counter()
    for k in range(5000):
        enc = system.from_minimal(y)
        ts = time.perf_counter()
        tau = rt.step(k * 1e-3, enc.q_all, enc.qd_all)
        t_step += time.perf_counter() - ts
        for _ in range(2):
            k1 = system.derivative(y, tau)[0]
            k2 = system.derivative(y + h / 2 * k1, tau)[0]
            k3 = system.derivative(y + h / 2 * k2, tau)[0]
            k4 = system.derivative(y + h * k3, tau)[0]
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    total = time.perf_counter() - t0
    print(f"  5-s loop at 1 kHz with a Python-stepped plant: {total * 1e3:.0f} ms, of which "
          f"the 5000 runtime steps {t_step * 1e3:.0f} ms ({t_step / 5000 * 1e6:.1f} us each)")

    ts = {}
    rk45 = da.Adaptive(method="RK45")
    for label, kw in (("continuous", {}), ("sampled 1 kHz", {"sampling": Sampling(1e-3)}),
                      ("1 kHz, RK45", {"sampling": Sampling(1e-3), "integrator": rk45}),
                      ("sampled 100 Hz", {"sampling": Sampling(1e-2)}),
                      ("100 Hz, RK45", {"sampling": Sampling(1e-2), "integrator": rk45})):
        da.simulate_closed_loop(system, reduced, TRAJ, **kw)
        best = min(_timed(lambda kw=kw: da.simulate_closed_loop(system, reduced, TRAJ, **kw))
                   for _ in range(5))
        r = da.simulate_closed_loop(system, reduced, TRAJ, **kw)
        ts[label] = best
        print(f"  5-s paper run, {label:15s} {best * 1e3:7.1f} ms  ({r.nfev} plant evaluations, "
              f"{r.t.size} samples recorded)")
    print(f"  sampled at 1 kHz / continuous: {ts['sampled 1 kHz'] / ts['continuous']:.1f}x "
          f"(DOP853 between samples), {ts['1 kHz, RK45'] / ts['continuous']:.1f}x (RK45)")

    if "--no-compile" not in sys.argv:
        code = ("import time, warnings; warnings.simplefilter('ignore'); import dualarm as da; "
                "s = da.paper_system(1.0); "
                "rt = da.ControllerRuntime(da.ReducedOrderAdaptive(s), da.BangBang(da.PAPER_START,"
                " da.PAPER_GOAL, 5.0), 1e-3); print(rt.warm_up())")
        with tempfile.TemporaryDirectory() as cache:
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 env={**os.environ, "NUMBA_CACHE_DIR": cache}, check=True)
        print(f"  warm_up with an empty numba cache (compiles the step): "
              f"{float(out.stdout.split()[-1]):.1f} s")


if __name__ == "__main__":
    main()
