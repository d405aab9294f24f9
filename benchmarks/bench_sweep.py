"""Sweep throughput (issue: parameter sweeps at scale).

* The built-in mass-ratio study (123 closed-loop 5-s runs) on the local
  process pool, one worker per core: runs per minute, from the command's
  start to its last row (the check of every case and the kernels' load
  included, a warm numba cache, figure excluded). Target: >= 1000 per minute.
* Where a run's time goes: per controller, the wall time of a run on the
  compiled integrator and on scipy's solve_ivp (which take the same steps), the
  right-hand-side evaluations per run and the cost of one evaluation.
* The built-in robustness study (432 sampled-data runs at 1 kHz to 5 Hz): runs
  per minute, the same way.
* The Dask path: the same study on a `LocalCluster` with as many workers
  (cluster start-up included); on a running cluster, in alternation with the
  local pool (target: within 1.2 times its time); and the overhead per case
  against the local pool: cases that do almost no work (t_final = 0.01 s)
  mapped on a warm pool and a warm cluster.

Run:  python benchmarks/bench_sweep.py
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import dataclasses
import multiprocessing
import os
import sys
import tempfile
import time
import timeit

import numpy as np

from dualarm.study import sweep as swp
from dualarm.study.runner import warm_up


def timed_sweep(sweep, out, **kw) -> tuple[float, swp.SweepOutcome]:
    t0 = time.perf_counter()
    res = swp.run_sweep(sweep, out, **kw)
    return time.perf_counter() - t0, res


def dask_against_local(sweep, tmp: str, jobs: int, n: int = 5) -> list[tuple[float, float]]:
    """``n`` pairs ``(local pool, running Dask LocalCluster)`` of `timed_sweep` seconds,
    run by run in alternation so that both see the same state of the machine; the
    cluster's workers are warmed by one sweep first (its start-up left out)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=jobs, threads_per_worker=1, dashboard_address=None) as lc:
        timed_sweep(sweep, os.path.join(tmp, "dask-warm"), jobs=jobs, dask=lc.scheduler_address)
        return [(timed_sweep(sweep, os.path.join(tmp, f"alt-local{i}"), jobs=jobs)[0],
                 timed_sweep(sweep, os.path.join(tmp, f"alt-dask{i}"), jobs=jobs,
                             dask=lc.scheduler_address)[0]) for i in range(n)]


def tiny(sweep: swp.Sweep) -> swp.Sweep:
    base = copy.deepcopy(sweep.base)
    base["cases"]["t_final"] = 0.01
    return dataclasses.replace(sweep, base=base)


def _timed_map(executor, scns) -> float:
    t0 = time.perf_counter()
    list(executor.map(swp.run_sweep_case, scns))
    return time.perf_counter() - t0


def where_time_goes(sweep: swp.Sweep) -> None:
    """Per controller: wall time of a run on the compiled integrator and on scipy's
    solve_ivp (the same steps), the right-hand-side evaluations per run, and the cost
    of one evaluation called from Python through numba's dispatcher."""
    from dualarm.sim import closedloop, dop853
    from dualarm.study import build as ex

    cases = swp.expand_sweep(sweep, check=False)[::4]  # 31 cases: every controller, all ratios
    # the scipy path's compiled right-hand side is compiled on its first use: not here
    c0 = cases[0]
    scn0 = swp.case_scenario(sweep.point_scenario(c0.values), c0.ratio, c0.controller)
    sys0 = ex.build_system(scn0, c0.ratio)
    ctrl0 = ex.build_controller(scn0, ex.Case(c0.ratio, c0.controller), sys0)
    y00 = np.concatenate([sys0.minimal(ex.initial_state(scn0, sys0, ex.build_trajectory(scn0))),
                          ctrl0.initial_state()])
    dop853.closed_loop_rhs(sys0.arrays, ctrl0.compiled_law(), ex.build_trajectory(scn0).tables,
                           y00, 0.0)
    stats: dict[str, list] = {}
    for c in cases:
        scn = swp.case_scenario(sweep.point_scenario(c.values), c.ratio, c.controller)
        system = ex.build_system(scn, c.ratio)
        traj = ex.build_trajectory(scn)
        ctrl = ex.build_controller(scn, ex.Case(c.ratio, c.controller), system)
        state0 = ex.initial_state(scn, system, traj)
        args = (system, ctrl, traj, state0, None, ex.build_integrator(scn), 100.0,
                ex.build_guard(scn))
        walls = []
        for compiled in (True, False):
            t0 = time.perf_counter()
            out, _, _, _ = closedloop._run(*args, compiled=compiled)
            walls.append(time.perf_counter() - t0)
        y = np.concatenate([system.minimal(state0), np.asarray(ctrl.initial_state())])
        law = ctrl.compiled_law()

        def call(S=system.arrays, P=law, ref=traj.tables, y=y):
            return dop853.closed_loop_rhs(S, P, ref, y, 1.0)

        call()
        t_call = min(timeit.repeat(call, number=2000, repeat=3)) / 2000
        stats.setdefault(c.controller, []).append((*walls, out.nfev, t_call))
    print("where a run's time goes (31 of the cases):")
    print("  controller  compiled  solve_ivp  rhs evaluations  per evaluation: compiled / "
          "one dispatched call")
    for ctrl, rows in stats.items():
        wc, ws, n, tc = (np.mean([r[i] for r in rows]) for i in range(4))
        print(f"  {ctrl:10s} {wc * 1e3:6.1f} ms  {ws * 1e3:6.1f} ms  {n:10.0f}        "
              f"{wc / n * 1e6:5.1f} us / {tc * 1e6:5.1f} us")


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
        rob = swp.builtin_sweep("robustness")
        warm_up(rob.point_scenario(next(iter(rob.points()))))  # the sampled loop's kernels
        t_rob, res_rob = timed_sweep(rob, os.path.join(tmp, "robustness"), jobs=jobs)
        print(f"robustness study (digital controllers, 1 kHz to 5 Hz), local pool of {jobs}: "
              f"{res_rob.n_run} runs in {t_rob:.1f} s -> {res_rob.n_run / t_rob * 60:.0f} "
              "runs/min")
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("Dask: not installed (pip install 'dualarm[dask]'); skipped")
        else:
            t_dask, res = timed_sweep(sweep, os.path.join(tmp, "dask"), jobs=jobs, dask="local")
            print(f"mass-ratio study, Dask LocalCluster of {jobs}: {res.n_run} runs in "
                  f"{t_dask:.2f} s (cluster start-up included) -> "
                  f"{res.n_run / t_dask * 60:.0f} runs/min")
            # the same sweep on a cluster already running: what a sweep of thousands of
            # cases sees; cases are batched per task
            pairs = dask_against_local(sweep, tmp, jobs)
            t_loc, t_dsk = (sorted(p[i] for p in pairs) for i in (0, 1))
            print(f"the same on a running LocalCluster of {jobs}, in alternation with the local "
                  f"pool (5 each): {t_dsk[0]:.2f}-{t_dsk[-1]:.2f} s against {t_loc[0]:.2f}-"
                  f"{t_loc[-1]:.2f} s; {t_dsk[0] / t_loc[0]:.2f}x the local pool's time best "
                  f"to best, {t_dsk[2] / t_loc[2]:.2f}x median to median (target <= 1.2x)")
            # the overhead per case: the same tiny cases mapped on both executors,
            # cluster and pool already started and warm
            from distributed import Client, LocalCluster

            small = tiny(sweep)
            scns = [swp.case_scenario(small.point_scenario(c.values), c.ratio, c.controller)
                    for c in swp.expand_sweep(small)]
            ctx = multiprocessing.get_context("fork")
            with cf.ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
                list(pool.map(swp.run_sweep_case, scns[:jobs]))
                t_local = min(_timed_map(pool, scns) for _ in range(3))
            with LocalCluster(n_workers=jobs, threads_per_worker=1, dashboard_address=None) as lc, \
                    Client(lc) as client:
                ex = client.get_executor(pure=False)
                client.run(warm_up, small.point_scenario(next(iter(small.points()))))
                t_dask = min(_timed_map(ex, scns) for _ in range(3))
            per = (t_dask - t_local) / len(scns)
            print(f"{len(scns)} tiny cases (t_final 0.01 s), warm executors: local pool "
                  f"{t_local:.2f} s, Dask {t_dask:.2f} s -> Dask overhead per case "
                  f"{per * 1e3:.1f} ms")
        where_time_goes(sweep)
