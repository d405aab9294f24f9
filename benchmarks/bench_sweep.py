"""Sweep throughput (issue: parameter sweeps at scale).

* The built-in mass-ratio study (123 closed-loop 5-s runs) on the local
  process pool, one worker per core: runs per minute, from the command's
  start to its last row (the check of every case and the kernels' load
  included, a warm numba cache, figure excluded). Target: >= 1000 per minute.
* Where a run's time goes: mean wall time per controller, and its parts
  (integration: scipy's solve_ivp stepping plus the compiled right-hand side;
  building the case; the tracking metrics).
* The Dask path: the same study on a `LocalCluster` with as many workers, and
  the overhead per case against the local pool, measured on cases that do
  almost no work (t_final = 0.01 s), plus the cluster's start-up time.

Run:  python benchmarks/bench_sweep.py
"""

from __future__ import annotations

import copy
import cProfile
import dataclasses
import os
import pstats
import sys
import tempfile
import time
import timeit

import numpy as np

from dualarm import sweep as swp
from dualarm.experiments import warm_up


def timed_sweep(sweep, out, **kw) -> tuple[float, swp.SweepOutcome]:
    t0 = time.perf_counter()
    res = swp.run_sweep(sweep, out, **kw)
    return time.perf_counter() - t0, res


def tiny(sweep: swp.Sweep) -> swp.Sweep:
    base = copy.deepcopy(sweep.base)
    base["cases"]["t_final"] = 0.01
    return dataclasses.replace(sweep, base=base)


def where_time_goes(sweep: swp.Sweep) -> None:
    """Per controller: wall time per run, right-hand-side evaluations per run, and the
    cost of one evaluation through numba's dispatcher (what solve_ivp pays per call)."""
    from dualarm import _control_kernels as ck
    from dualarm import experiments as ex
    from dualarm.closedloop import simulate_tracking

    cases = swp.expand_sweep(sweep, check=False)[::4]  # 31 cases: every controller, all ratios
    prof = cProfile.Profile()
    stats: dict[str, list] = {}
    for c in cases:
        scn = swp.case_scenario(sweep.point_scenario(c.values), c.ratio, c.controller)
        system = ex.build_system(scn, c.ratio)
        traj = ex.build_trajectory(scn)
        ctrl = ex.build_controller(scn, ex.Case(c.ratio, c.controller), system)
        kw = dict(state0=ex.initial_state(scn, system, traj), integrator=ex.build_integrator(scn),
                  guard=ex.build_guard(scn))
        t0 = time.perf_counter()
        res = simulate_tracking(system, ctrl, traj, **kw)
        wall = time.perf_counter() - t0
        prof.enable()
        simulate_tracking(system, ctrl, traj, **kw)
        prof.disable()
        Sm, *args = ctrl._fused()
        y = np.concatenate([system.minimal(kw["state0"]), np.asarray(ctrl.initial_state())])
        b, co = traj._tables

        def call(S=system._S, Sm=Sm, y=y, b=b, co=co, args=args):
            return ck.closed_loop_rhs(S, Sm, y, 1.0, b, co, *args)

        call()
        t_call = min(timeit.repeat(call, number=2000, repeat=3)) / 2000
        stats.setdefault(c.controller, []).append((wall, res.nfev, t_call))
    st = pstats.Stats(prof)
    ivp = max(v[3] for k, v in st.stats.items() if k[2] == "solve_ivp")
    print("where a run's time goes (31 of the cases; the shares from a profiled rerun):")
    for ctrl, rows in stats.items():
        w, n, tc = (np.mean([r[i] for r in rows]) for i in range(3))
        print(f"  {ctrl:9s} {w * 1e3:6.1f} ms per run: {n:6.0f} rhs evaluations x "
              f"{tc * 1e6:4.1f} us per dispatched call = {n * tc * 1e3:5.1f} ms; the rest is "
              "scipy's stepping, dense output and the guard event")
    print(f"  solve_ivp is {ivp / st.total_tt:.0%} of the profiled time")


if __name__ == "__main__":
    jobs = os.cpu_count() or 1
    print(f"python {sys.version.split()[0]}, {jobs} cores")
    sweep = swp.builtin_sweep("mass-ratio")
    warm_up(sweep.point_scenario(next(iter(sweep.points()))))
    t0 = time.perf_counter()
    cases = swp.expand_sweep(sweep)
    t_check = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        runs = []
        for i in range(3):
            t, res = timed_sweep(sweep, os.path.join(tmp, f"local{i}"), jobs=jobs)
            runs.append(t)
        n = res.n_run
        best = min(runs)
        print(f"mass-ratio study, local pool of {jobs}: {n} runs in {best:.2f} s (best of 3) "
              f"-> {n / best * 60:.0f} runs/min   (target >= 1000)")
        print(f"  of which checking every case up front: {t_check:.2f} s")
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("Dask: not installed (pip install 'dualarm[dask]'); skipped")
        else:
            t_dask, res = timed_sweep(sweep, os.path.join(tmp, "dask"), jobs=jobs, dask="local")
            print(f"mass-ratio study, Dask LocalCluster of {jobs}: {res.n_run} runs in "
                  f"{t_dask:.2f} s (cluster start-up included) -> "
                  f"{res.n_run / t_dask * 60:.0f} runs/min")
            small = tiny(sweep)
            t_local = min(timed_sweep(small, os.path.join(tmp, f"tl{i}"), jobs=jobs)[0]
                          for i in range(3))
            from distributed import LocalCluster

            t0 = time.perf_counter()
            with LocalCluster(n_workers=jobs, threads_per_worker=1, dashboard_address=None):
                pass
            t_start = time.perf_counter() - t0
            t_d = min(timed_sweep(small, os.path.join(tmp, f"td{i}"), jobs=jobs,
                                  dask="local")[0] for i in range(2))
            per = (t_d - t_start - t_local) / len(cases)
            print(f"tiny cases (t_final 0.01 s), {len(cases)} of them: local pool {t_local:.2f} s, "
                  f"Dask {t_d:.2f} s of which cluster start/stop ~{t_start:.2f} s")
            print(f"  Dask overhead per case against the local pool: {per * 1e3:.1f} ms")
        where_time_goes(sweep)
