"""A small sweep from Python: the control bandwidth lambda against the mass ratio.

Builds a sweep file in memory (the same TOML `dualarm sweep` reads; fields in
docs/sweep.md), runs its 16 short cases on a local process pool, reads the
results table back and prints the fixed/adaptive improvement per case.
Rerunning it resumes: the cases already in the table are skipped.

Run:  python examples/sweep.py
"""

import numpy as np

from dualarm import parse_sweep, read_table, run_sweep

SWEEP = """
[sweep]
name = "lambda-ratio"
base = "paper"

[sweep.set]
"cases.controllers" = ["adaptive", "fixed"]
"cases.t_final" = 1.0                # the first second of the paper's 5-s trajectory

[[axis]]
key = "cases.ratios"
range = { start = 0.2, stop = 5.0, num = 4, scale = "log" }

[[axis]]
key = "controller.lam"
values = [2.5, 5.0]
"""

if __name__ == "__main__":  # worker processes import this file: run only here
    sweep = parse_sweep(SWEEP)
    outcome = run_sweep(sweep, "results/lambda-ratio")
    print(f"{outcome.n_cases} cases, {outcome.n_run} run now, {outcome.n_resumed} resumed: "
          f"{outcome.counts}")
    table = read_table("results/lambda-ratio/sweep.csv")
    fixed, adaptive = table["controller"] == "fixed", table["controller"] == "adaptive"
    for r, lam in zip(table["ratio"][fixed], table["controller.lam"][fixed], strict=True):
        a = adaptive & (table["ratio"] == r) & (table["controller.lam"] == lam)
        f = fixed & (table["ratio"] == r) & (table["controller.lam"] == lam)
        gain = table["rms_x"][f][0] / table["rms_x"][a][0]
        print(f"ratio {r:5.3g}, lambda {lam:4.1f}: RMS x fixed / adaptive = {gain:5.2f}")
    assert np.all(table["status"] == "completed")
