"""The build-time kernel cache: merging a second compiling process's numba cache."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from dualarm.study.kernel_cache import merge_cache

KERNEL = """\
from numba import njit


@njit(cache=True)
def f(x):
    return x + 1
"""

CHECK = """\
import toypkg.k as k
assert k.f(1) == 2 and k.f(1.5) == 2.5
hits = sorted(str(s) for s in k.f.stats.cache_hits)
misses = sorted(str(s) for s in k.f.stats.cache_misses)
assert not misses and len(hits) == 2, (hits, misses)
"""


def _run(root: Path, code: str, cache_dir: Path | None = None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, timeout=300,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_a_second_process_cache_merges_so_that_a_new_process_compiles_nothing(tmp_path):
    """One process compiles f(int) into the package's own cache, another f(float) into a
    NUMBA_CACHE_DIR (both as data file number 1); after `merge_cache` a new process
    loads both from the package's cache, and the values are right. Merging again adds
    nothing."""
    pkg = tmp_path / "toypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "k.py").write_text(KERNEL)
    other = tmp_path / "other"
    _run(tmp_path, "import toypkg.k as k; k.f(1)")
    _run(tmp_path, "import toypkg.k as k; k.f(1.5)", cache_dir=other)
    ours = sorted(p.name for p in (pkg / "__pycache__").glob("*.nb[ic]"))
    assert len(ours) == 2 and ours[0].endswith(".1.nbc"), ours  # an index, data file 1

    assert merge_cache(other, pkg) == 1
    assert len(list((pkg / "__pycache__").glob("k.f-*.nbc"))) == 2  # the new one numbered 2
    assert merge_cache(other, pkg) == 0
    _run(tmp_path, CHECK)


def test_a_cache_folder_without_the_package_merges_nothing(tmp_path):
    pkg = tmp_path / "toypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "k.py").write_text(KERNEL)
    (tmp_path / "empty").mkdir()
    assert merge_cache(tmp_path / "empty", pkg) == 0
    assert not (pkg / "__pycache__").exists()
