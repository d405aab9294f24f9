"""The speed targets (issue: close to the speed of light) in one table, one run.

Each row is measured here, on this machine, with a warm numba cache:

* the closed-loop right-hand side of the paper case (reduced-order law), and the
  forward dynamics (inverse kinematics + eq. 9) in a compiled loop and from Python
  (`bench_control`, `bench_physics`);
* one 5-s paper run through the public API (`simulate_closed_loop`, every signal,
  the paper's default tolerances), 30 runs;
* the warm ``dualarm reproduce`` and the built-in mass-ratio sweep with its figures,
  as a user types them (``python -m dualarm ...``, a new process each), 5 runs;
* a 10 002-run sweep at the sweep preset on the local pool (`bench_sweep_10k`);
* the mass-ratio sweep on a running Dask ``LocalCluster`` against the local pool,
  5 runs of each in alternation.

A row prints its best, median and worst, and is judged on the median. The first
``dualarm reproduce`` after ``pip install .`` needs a fresh virtual environment and
a build (minutes): ``--first-run`` measures it too (`bench_first_run`). The
"before" column is the figure the issue started from.

Run:  python benchmarks/bench_speed.py  [--first-run]   (about 2 minutes without)
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
import time
import warnings

from _common import per_call_us

import dualarm as da
import dualarm.cli

warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)


def _fmt(v: float) -> str:
    return f"{v:,.0f}" if v >= 1000 else f"{v:.3g}"


def _spread(times) -> tuple[float, float, float]:
    t = sorted(times)
    return t[0], t[len(t) // 2], t[-1]


def _command(args, out) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dualarm", *args, "--out", out, "--quiet"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def kernels() -> list[tuple]:
    """The compiled rows: (measure, unit, before, target, [figures])."""
    from bench_control import TRAJ, bench_state, rhs_us
    from bench_physics import TAU, X_MID, XD_MID, compiled_forward_dynamics_us

    system = da.paper_system(1.0)
    state = bench_state(system)
    rhs = [rhs_us(system, da.ReducedOrderAdaptive(system), state) for _ in range(3)]
    mid = system.state(X_MID, XD_MID)
    y = system.minimal(mid)
    fd = [compiled_forward_dynamics_us(system, y) for _ in range(3)]
    api = [per_call_us(lambda: system.forward_dynamics(mid, TAU), 20000) for _ in range(3)]
    ctrl = da.ReducedOrderAdaptive(system)
    da.simulate_closed_loop(system, ctrl, TRAJ)
    runs = []
    for _ in range(30):
        t0 = time.perf_counter()
        da.simulate_closed_loop(system, ctrl, TRAJ)
        runs.append((time.perf_counter() - t0) * 1e3)
    return [("closed-loop right-hand side, paper case", "us", "10", 1.0, rhs),
            ("forward dynamics (IK + eq. 9), compiled", "us", "5.0", 1.5, fd),
            ("forward dynamics from Python (forward_dynamics)", "us", "11.1", 4.0, api),
            ("one 5-s paper run, public API, every signal", "ms", "55-62", 3.0, runs)]


def commands(tmp: str) -> list[tuple]:
    """The command rows: warm ``dualarm reproduce`` and the mass-ratio sweep."""
    _command(["reproduce", "--no-figures"], f"{tmp}/warm-cache")  # the numba cache, warm
    rep = [_command(["reproduce"], f"{tmp}/reproduce{i}") for i in range(5)]
    swp = [_command(["sweep", "--builtin", "mass-ratio"], f"{tmp}/sweep{i}") for i in range(5)]
    return [("warm dualarm reproduce", "s", "5.3", 2.0, rep),
            ("mass-ratio sweep (123 runs), with figures", "s", "5.7", 1.5, swp)]


def sweeps(tmp: str) -> list[tuple]:
    """The 10 000-run sweep's rate, and Dask against the local pool."""
    from bench_sweep import dask_against_local, timed_sweep
    from bench_sweep_10k import sweep_10k

    from dualarm.study import sweep as swp
    from dualarm.study.runner import warm_up

    jobs = os.cpu_count() or 1
    big = sweep_10k(False)
    warm_up(big.point_scenario(next(iter(big.points()))))
    t, res = timed_sweep(big, f"{tmp}/10k", jobs=jobs)
    rows = [("10 002-run sweep (sweep preset), local pool", "runs/min", "1 300", -20000.0,
             [res.n_run / t * 60])]
    if importlib.util.find_spec("distributed") is None:
        print("Dask: not installed (pip install 'dualarm[dask]'); its row is skipped")
        return rows
    pairs = dask_against_local(swp.builtin_sweep("mass-ratio"), tmp, jobs)
    rows.append(("Dask LocalCluster / local pool, mass-ratio sweep", "x", "1.5", 1.2,
                 [d / loc for loc, d in pairs]))
    return rows


def first_run() -> list[tuple]:
    """The first ``dualarm reproduce`` after ``pip install .`` (`bench_first_run`)."""
    from bench_first_run import measure

    return [("first dualarm reproduce after pip install .", "s", "~40", 10.0,
             [measure()[1]])]


def main() -> None:
    print(f"dualarm {da.__version__}, python {sys.version.split()[0]}, {os.cpu_count()} cores")
    if not os.path.exists(importlib.util.cache_from_source(da.cli.__file__)) and \
            sys.flags.dont_write_bytecode:
        print("note: dualarm's modules have no compiled bytecode here and Python writes none "
              "(PYTHONDONTWRITEBYTECODE): each command below compiles them first (about "
              "0.1 s); `pip install .` compiles them once")
    with tempfile.TemporaryDirectory() as tmp:
        rows = kernels() + commands(tmp) + sweeps(tmp)
    if "--first-run" in sys.argv[1:]:
        rows += first_run()
    print("\n| measure | before | target | now: best / median / worst | met |\n"
          "|---|---|---|---|---|")
    for name, unit, before, target, figures in rows:
        lo, med, hi = _spread(figures)
        # a negative target is a floor (runs per minute), a positive one a ceiling
        met = med >= -target if target < 0 else med <= target
        bound = f">= {-target:,.0f}" if target < 0 else f"<= {target:g}"
        now = " / ".join(_fmt(v) for v in ((lo,) if len(figures) == 1 else (lo, med, hi)))
        print(f"| {name} | {before} {unit} | {bound} {unit} | {now} {unit} | "
              f"{'yes' if met else 'NO'} |")


if __name__ == "__main__":
    main()
