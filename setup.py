"""dualarm's build step: compile the numerical kernels into the wheel.

Everything else is in pyproject.toml. After the sources are copied, the kernels
a study uses are compiled once in the build environment (numba writes its cache
beside them) so that the first ``dualarm reproduce`` after ``pip install .``
loads them instead of compiling for about 30 s, and the first spatial run
(its controllers' compiled steps and the fused closed loop) another 100 s
(``dualarm.study.kernel_cache``). Set ``DUALARM_NO_KERNEL_CACHE=1`` to skip it.
A failure here only costs that first-run compile: the build goes on.
"""

import os
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithKernels(build_py):
    def run(self):
        super().run()
        lib = os.path.abspath(self.build_lib)
        for folder, _, files in os.walk(os.path.join(lib, "dualarm")):
            for name in files:  # a kept build/ folder must not ship an older cache
                if name.endswith((".nbi", ".nbc")):
                    os.remove(os.path.join(folder, name))
        if getattr(self, "editable_mode", False) or os.environ.get("DUALARM_NO_KERNEL_CACHE"):
            return
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        code = ("import sys; sys.path.insert(0, sys.argv[1]); "
                "from dualarm.study.kernel_cache import build; build()")
        proc = subprocess.run([sys.executable, "-c", code, lib], env=env)
        if proc.returncode != 0:
            print("dualarm: the kernels were not compiled at build time; the first run "
                  "compiles them (about 30 s; a spatial run's, 40 s more)", file=sys.stderr)


setup(cmdclass={"build_py": BuildPyWithKernels})
