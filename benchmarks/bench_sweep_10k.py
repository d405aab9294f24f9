"""A 10 000-run sweep on the local pool (issue: sweeps of 20 000 runs a minute).

The mass-ratio study at 3334 ratios from 1:20 to 20:1 x (adaptive, fixed, full):
10 002 closed-loop 5-s runs with the sweep preset (``integrator.preset = "sweep"``,
rtol 1e-6), one worker per core, from the command's start to its last row: the
check of every case up front, the kernels' load, the pool's start and the table
included (a warm numba cache, no figure). Prints runs per minute. Target: >= 20 000.

Run:  python benchmarks/bench_sweep_10k.py [--paper]   (--paper: the paper's
tolerances instead of the preset; about twice the time)
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

from dualarm.study import sweep as swp
from dualarm.study.runner import warm_up
from dualarm.study.sweepfile import BUILTIN_SWEEPS


def sweep_10k(paper: bool) -> swp.Sweep:
    """The built-in mass-ratio sweep with 3334 ratios (and the sweep preset unless
    ``paper``): its text, with the grid and the preset changed."""
    text = BUILTIN_SWEEPS["mass-ratio"]
    for old, new in (('name = "mass-ratio"', 'name = "mass-ratio-10k"'),
                     ("num = 41,", "num = 3334,"),
                     ("[sweep.set]\n", "[sweep.set]\n" if paper else
                      '[sweep.set]\n"integrator.preset" = "sweep"\n')):
        assert old in text, f"the built-in mass-ratio sweep no longer has {old!r}"
        text = text.replace(old, new, 1)
    return swp.parse_sweep(text, "mass-ratio-10k")


if __name__ == "__main__":
    paper = "--paper" in sys.argv[1:]
    jobs = os.cpu_count() or 1
    sweep = sweep_10k(paper)
    warm_up(sweep.point_scenario(next(iter(sweep.points()))))  # the numba cache, loaded
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = swp.run_sweep(sweep, os.path.join(tmp, "out"), jobs=jobs)
        wall = time.perf_counter() - t0
    print(f"python {sys.version.split()[0]}, {jobs} cores; tolerances: "
          f"{'paper' if paper else 'sweep preset'}")
    print(f"{res.n_run} runs in {wall:.1f} s (check, pool and table included) -> "
          f"{res.n_run / wall * 60:,.0f} runs/min (target >= 20,000); statuses "
          + ", ".join(f"{getattr(k, 'value', k)} {n}" for k, n in res.counts.items()))
