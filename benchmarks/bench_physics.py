"""Physics-core performance figures (issue: the physics core).

Prints, for the paper's system (Table 1 arms, 1 kg payload):

* microseconds per cooperative forward-dynamics evaluation (payload
  acceleration from joint torques) at a mid-trajectory state, through the
  public API, through the simulator's hot path, and inside compiled code, and
  MuJoCo's ``mj_forward`` from Python on the same system (with the mujoco extra);
* wall time of a 5-s open-loop simulation to a final-pose accuracy of 1e-7;
* numba compile time of the kernels on a cold cache, and load time warm.

Run:  python benchmarks/bench_physics.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import timeit
import warnings

import numba
import numpy as np
from _common import per_call_us

import dualarm as da
from dualarm.model import chain

warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)

#: Mid-trajectory payload state of the paper's bang-bang profile (t = 2.5 s).
X_MID = np.array([0.70, 0.00, 0.00])
XD_MID = np.array([0.08, -0.16, -0.28])
TAU = np.array([0.3, -0.2, 0.1, 0.25, 0.15, -0.05])


def open_loop_torque(t, state):
    return 0.05 * np.sin(np.arange(1, 7) * t + 0.3)


def bench_forward_dynamics() -> None:
    system = da.paper_system(1.0)
    state = system.state(X_MID, XD_MID)
    y = system.minimal(state)
    print("cooperative forward dynamics (paper system, mid-trajectory state)")
    print(f"  public API  system.forward_dynamics(state, tau): "
          f"{per_call_us(lambda: system.forward_dynamics(state, TAU), 20000):7.2f} us")
    print(f"  hot path    system.derivative(y, tau) (IK + eq. 9):  "
          f"{per_call_us(lambda: system.derivative(y, TAU), 20000):7.2f} us")
    mj_forward_from_python(system, state)
    print(f"  compiled    inside a numba loop (IK + eq. 9, no call overhead): "
          f"{compiled_forward_dynamics_us(system, y):7.2f} us")


@numba.njit(_nrt=False, error_model="numpy")
def _fd_loop(S, W, y, tau, ydot, n):
    """IK + eq. (9) as a compiled simulation evaluates them: on a workspace, without
    numba's runtime (as the hot path's kernels run)."""
    acc = 0.0
    for i in range(n):
        y[0] += 1e-12 if i % 2 == 0 else -1e-12  # a new input each time (no hoisting)
        chain.joint_state_into(S, W, y[0:3], y[3:3], y[3:6], y[6:6], True)
        chain.plant_terms_into(S, W, y[3:6])
        chain.reduced_dynamics_into(S, W, y[3:6], tau)
        chain.minimal_derivative_into(S, W, y, 6, ydot)
        acc += ydot[3]
    return acc


def compiled_forward_dynamics_us(system, y, n: int = 20000) -> float:
    """Microseconds per IK + eq. (9) evaluation of a planar `system` at minimal state
    ``y`` (6,) in a compiled loop (best of 5 loops of ``n``), torques `TAU`."""
    y = np.array(y, dtype=float)
    W = chain.plant_work(system.arrays)
    ydot = np.empty(6)
    _fd_loop(system.arrays, W, y, TAU, ydot, 10)
    t = min(timeit.repeat(lambda: _fd_loop(system.arrays, W, y, TAU, ydot, n), number=1,
                          repeat=5))
    return t / n * 1e6


def mj_forward_from_python(system, state) -> None:
    """MuJoCo's ``mj_forward`` from Python on the same system (its physically equivalent
    arms, welds for the grasps), the yardstick of the public call: skipped without the
    ``mujoco`` package (``pip install 'dualarm[mujoco]'``)."""
    try:
        import mujoco
    except ImportError:
        print("  MuJoCo      mj_forward: skipped (no mujoco package)")
        return
    same = da.CooperativeSystem(tuple(da.physically_equivalent_arm(a) for a in system.arms),
                                system.payload, system.elbows)
    model = mujoco.MjModel.from_xml_string(da.to_mjcf(same, timestep=1e-4))
    data = mujoco.MjData(model)
    data.qpos[:] = np.concatenate([state.q_all, state.x])
    data.qvel[:] = np.concatenate([state.qd_all, state.xd])
    data.qfrc_applied[:TAU.size] = TAU
    print(f"  MuJoCo      mj_forward(model, data), same system:  "
          f"{per_call_us(lambda: mujoco.mj_forward(model, data), 20000):7.2f} us")


def bench_open_loop() -> None:
    system = da.paper_system(1.0)
    state = system.state(da.PAPER_START)
    ref = da.simulate(system, open_loop_torque, state, 5.0,
                      integrator=da.Adaptive(rtol=1e-13, atol=1e-15))
    assert ref.status.ok, ref.status
    print("5-s open-loop simulation, final-pose accuracy target 1e-7 (m, rad)")
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9):
        integ = da.Adaptive(rtol=rtol, atol=rtol * 1e-2)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            res = da.simulate(system, open_loop_torque, state, 5.0, integrator=integ)
            times.append(time.perf_counter() - t0)
        err = float(np.abs(res.x[-1] - ref.x[-1]).max())
        mark = "meets" if err <= 1e-7 else "misses"
        print(f"  DOP853 rtol={rtol:.0e}: {min(times) * 1e3:7.1f} ms, nfev={res.nfev:5d}, "
              f"final-pose error {err:.1e} ({mark} 1e-7)")
        if err <= 1e-7:
            break


COLD_SNIPPET = """
import time, warnings
t0 = time.perf_counter()
import numpy as np, dualarm as da
warnings.simplefilter("ignore")
t1 = time.perf_counter()
s = da.paper_system(1.0)
st = s.state(da.PAPER_START)
s.forward_dynamics(st, np.zeros(6))
da.simulate(s, None, st, 0.05)
t2 = time.perf_counter()
print(f"{t1 - t0:.2f} {t2 - t1:.2f}")
"""


def bench_compile() -> None:
    print("numba kernels: first use in a fresh process")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold cache (compiles)", "warm cache (loads)"):
            out = subprocess.run([sys.executable, "-c", COLD_SNIPPET], env=env, check=True,
                                 capture_output=True, text=True).stdout.split()
            print(f"  {label:22s}: import {out[0]} s, first system + simulate {out[1]} s")


if __name__ == "__main__":
    print(f"dualarm {da.__version__}, python {sys.version.split()[0]}, {os.cpu_count()} cores")
    bench_forward_dynamics()
    bench_open_loop()
    bench_compile()
