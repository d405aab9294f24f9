"""Wall time of `dualarm reproduce` (issue: reproduce the paper from the command line).

* cold: an empty numba cache (as an editable install's first run; `pip install .`
  builds the cache into the package, see `bench_first_run`): every kernel is compiled;
* warm: the cache from the cold run is reused (target: at most 2 s).

Both include running all nine cases on the machine's cores and writing every
file, figures included.

Run:  python benchmarks/bench_reproduce.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time


def timed(env, out) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dualarm", "reproduce", "--out", out, "--quiet"],
                   env=env, check=True)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba-cache"))
        cold = timed(env, os.path.join(tmp, "cold"))
        warm = [timed(env, os.path.join(tmp, f"warm{i}")) for i in range(3)]
    print(f"dualarm reproduce, cold (compiles the kernels): {cold:6.1f} s")
    print(f"dualarm reproduce, warm (best of 3):            {min(warm):6.1f} s   (target <= 2 s)")
