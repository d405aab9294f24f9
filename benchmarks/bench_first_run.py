"""What a user waits for after cloning: ``pip install .`` into a fresh virtual
environment, then the first ``dualarm reproduce`` (and a second one).

The build compiles the numerical kernels into the wheel (setup.py,
``dualarm.study.kernel_cache``), so the first run loads them instead of
compiling. ``DUALARM_NO_KERNEL_CACHE=1`` in the environment measures the old way
(the first run compiles).

Run:  python benchmarks/bench_first_run.py          (about 2 minutes)
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).parents[1]


def timed(cmd, **kw) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, **kw)
    return time.perf_counter() - t0


def measure() -> tuple[float, float, float]:
    """Seconds of ``pip install .`` into a fresh venv, then of the first and the second
    ``dualarm reproduce`` there."""
    with tempfile.TemporaryDirectory() as tmp:
        venv = pathlib.Path(tmp) / "venv"
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        py = str(venv / "bin" / "python")
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        install = timed([py, "-m", "pip", "install", "--quiet", str(ROOT)], env=env,
                        stderr=subprocess.DEVNULL)
        tool = str(venv / "bin" / "dualarm")
        first = timed([tool, "reproduce", "--out", f"{tmp}/first", "--quiet"], env=env, cwd=tmp)
        second = timed([tool, "reproduce", "--out", f"{tmp}/second", "--quiet"], env=env,
                       cwd=tmp)
    return install, first, second


if __name__ == "__main__":
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores; "
          f"kernel cache at build: {'off' if os.environ.get('DUALARM_NO_KERNEL_CACHE') else 'on'}")
    install, first, second = measure()
    print(f"pip install . (fresh venv, wheel build included): {install:6.1f} s")
    print(f"first dualarm reproduce after the install:        {first:6.1f} s   (target <= 10 s)")
    print(f"second dualarm reproduce:                         {second:6.1f} s")
