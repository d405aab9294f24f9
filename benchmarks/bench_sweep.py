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
    cases = swp.expand_sweep(sweep, check=False)[::4]  # 31 cases: every controller, all ratios
    scns = {}
    for c in cases:
        scns[c.id] = swp.case_scenario(sweep.point_scenario(c.values), c.ratio, c.controller)
    prof = cProfile.Profile()
    walls: dict[str, list[float]] = {}
    prof.enable()
    for c in cases:
        walls.setdefault(c.controller, []).append(swp.run_sweep_case(scns[c.id])["wall_time"])
    prof.disable()
    st = pstats.Stats(prof)
    total = st.total_tt

    def cum(fragment: str) -> float:
        return max((v[3] for k, v in st.stats.items() if fragment in f"{k[0]}:{k[2]}"),
                   default=0.0)

    rhs = sum(v[2] for k, v in st.stats.items() if k[2] == "closed_loop_rhs")
    ivp = cum("ivp.py:solve_ivp")
    build = cum("experiments.py:build_system") + cum("experiments.py:build_controller")
    print("mean wall time per run (s), profiled sample of 31 cases:")
    for ctrl, w in walls.items():
        print(f"  {ctrl:9s} {np.mean(w):.3f}")
    print("where the time goes (share of the profiled time):")
    print(f"  integration (solve_ivp)          {ivp / total:5.1%}")
    print(f"    of which compiled rhs calls    {rhs / total:5.1%}")
    print(f"  building system and controller   {build / total:5.1%}")
    print(f"  the rest (metrics, start, guard)  {1 - ivp / total - build / total:5.1%}")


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
