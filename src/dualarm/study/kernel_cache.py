"""The kernels a study needs, compiled at build time into the package (numba's cache).

``pip install .`` builds dualarm's wheel on the user's machine; the build step
(``setup.py``) calls `build` on the freshly built package, so numba writes its
cache files beside the kernels' sources (``__pycache__/*.nbi``, ``*.nbc``) and
they ship in the wheel. numba keys a cached kernel by the sha256 of its source
file, its own version, the Python version and the CPU, so the installed package
loads them instead of compiling (about 30 s, and 40 s more for the spatial
controllers' steps) as long as those match; if one does not (another numba at run
time, another CPU), numba compiles as before.

numba compiles on one core. With two or more, `build` compiles the spatial kernels
(and the public physics calls') in a second process while this one compiles the
planar study's. That process works in a cache folder of its own (``NUMBA_CACHE_DIR``,
seeded with the package's cache), whose entries are then merged into the package's
(`merge_cache`), so that the two processes never write the same index file. This
process then loads the spatial kernels from the package's cache, compiling any that
did not merge.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["build", "merge_cache"]


def build(log=print, jobs: int | None = None) -> float:
    """Compile every kernel that `dualarm reproduce` and the mass-ratio sweep use (not the
    sampled-data loop: a sampled run, the robustness study's too, compiles it once),
    with the argument types they use (the paper's scenario: its check, a short
    closed-loop run with full outputs, and a tracking-only run), the public physics
    calls (`_physics_api`), and the spatial controllers' steps; returns seconds.

    ``jobs``: processes to compile in (default: the cores this process may use); with 2
    or more the spatial half compiles in a second process at the same time (see the
    module docstring)."""
    t0 = time.perf_counter()
    if jobs is None:
        jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
    if jobs > 1:
        _planar_beside_spatial(log)
    else:
        _planar()
    _spatial()  # in parallel: loads what the other process compiled
    took = time.perf_counter() - t0
    log(f"dualarm: numerical kernels compiled into the package in {took:.0f} s")
    return took


def _planar() -> None:
    """The planar study's kernels: `dualarm reproduce` and the mass-ratio sweep."""
    from .build import Case, check_scenario
    from .runner import run_case, warm_up
    from .scenario import paper_scenario

    scn = paper_scenario()
    check_scenario(scn)
    warm_up(scn)
    short = dict(scn, cases={**scn["cases"], "t_final": 0.02})
    run_case(short, Case(1.0, scn["cases"]["controllers"][0]), series=False)


def _spatial() -> None:
    """The public physics calls and the spatial kernels (together about as long to
    compile as the planar study's)."""
    _physics_api()
    from ..control import spatial_full_kernels, spatial_kernels, spatial_trajectory
    from ..model import spatial_kernels as chain_kernels
    from ..model import spatial_pin, spatial_rnea
    from ..sim import spatial_dop853, spatial_loop

    spatial_kernels.warm_up()  # the spatial controllers' compiled steps (about 40 s)
    spatial_full_kernels.warm_up()  # the full-order law's
    spatial_pin.warm_up()  # the Pinocchio plant's conversions
    spatial_trajectory.warm_up()  # SE(3) moves
    chain_kernels.warm_up()  # the compiled plant
    spatial_rnea.warm_up()  # the arms' terms
    spatial_loop.warm_up()  # the fused closed loop (about 60 s)
    spatial_dop853.warm_up()  # DOP853 around it


def _planar_beside_spatial(log) -> None:
    """`_planar` here while `_spatial` compiles in a second process, in a cache folder
    of its own seeded with the package's; then its entries merged into the package's
    cache. A failure of that process only costs its kernels' compile here."""
    import dualarm

    pkg = Path(dualarm.__file__).parent
    with tempfile.TemporaryDirectory(prefix="dualarm-kernels-") as tmp:
        try:
            _seed(pkg, Path(tmp))
        except Exception:  # noqa: BLE001 (e.g. another numba's cache layout): one process
            _planar()
            return
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        code = ("import sys; sys.path.insert(0, sys.argv[1]); "
                "from dualarm.study.kernel_cache import _spatial; _spatial()")
        child = subprocess.Popen([sys.executable, "-c", code, str(pkg.parent)], env=env)
        try:
            _planar()
        finally:
            rc = child.wait()
        if rc != 0:
            log(f"dualarm: the second compiling process failed (exit code {rc}); what it "
                "did not compile compiles here")
        try:  # (numba writes each cache file whole: what it wrote merges)
            merge_cache(Path(tmp), pkg)
        except Exception:  # noqa: BLE001 (what did not merge compiles in `_spatial`)
            pass


def _package_dirs(pkg: Path):
    """``(folder, its subfolder of a NUMBA_CACHE_DIR)`` for every folder of the package
    that holds Python sources (numba's `_CacheLocator` names the subfolder)."""
    from numba.core.caching import _CacheLocator

    for d in sorted({p.parent for p in pkg.rglob("*.py")}):
        yield d, _CacheLocator.get_suitable_cache_subpath(str(d / "__init__.py"))


def _seed(pkg: Path, cache_dir: Path) -> None:
    """Copy the package's numba cache into ``cache_dir`` (a NUMBA_CACHE_DIR's layout), so
    that a process compiling there loads what is already compiled."""
    for d, sub in _package_dirs(pkg):
        files = list((d / "__pycache__").glob("*.nb[ic]"))
        if files:
            (cache_dir / sub).mkdir(parents=True, exist_ok=True)
            for p in files:
                shutil.copy2(p, cache_dir / sub / p.name)


def merge_cache(cache_dir: Path, pkg: Path) -> int:
    """Add to the package ``pkg``'s numba cache (its folders' ``__pycache__``) the entries
    of the NUMBA_CACHE_DIR ``cache_dir`` that it lacks; returns how many were added.

    An index file (``.nbi``) maps each compiled signature to a data file (``.nbc``);
    an entry the package already has is kept, a new one gets the first free data file
    number, and the index is rewritten (atomically, as numba writes it; a package index
    numba would not use, another version's or another source's, is replaced). An index
    that cannot be read, or that another numba wrote, is skipped: its kernels then
    compile at first use, as without a cache."""
    added = 0
    for d, sub in _package_dirs(pkg):
        src = cache_dir / sub
        if not src.is_dir():
            continue
        for index in sorted(src.glob("*.nbi")):
            try:
                added += _merge_index(index, d / "__pycache__")
            except Exception:  # noqa: BLE001 (a cache that does not merge is only slower)
                continue
    return added


def _read_index(path: Path):
    """``(numba version, source stamp, {key: data file name})`` of an index file (the
    format of numba's ``IndexDataCacheFile``)."""
    with open(path, "rb") as f:
        version = pickle.load(f)
        stamp, overloads = pickle.loads(f.read())
    return version, stamp, overloads


def _merge_index(index: Path, dest: Path) -> int:
    """Merge one index file and its data files into the folder ``dest``; returns the
    entries added."""
    import numba
    from numba.core.caching import IndexDataCacheFile

    version, stamp, theirs = _read_index(index)
    if version != numba.__version__:
        return 0
    base = index.name[: -len(".nbi")]
    target = IndexDataCacheFile(str(dest), base, stamp)
    ours = dict(target._load_index())  # ({} when missing, another version's or source's)
    new = {k: v for k, v in theirs.items() if k not in ours}
    if not new:
        return 0
    dest.mkdir(exist_ok=True)
    used = set(ours.values())
    i = 1
    for key, name in new.items():
        while f"{base}.{i}.nbc" in used:
            i += 1
        data = f"{base}.{i}.nbc"
        tmp = dest / f"{data}.tmp.{os.getpid()}"
        shutil.copyfile(index.parent / name, tmp)
        os.replace(tmp, dest / data)
        used.add(data)
        ours[key] = data
    target._save_index(ours)
    return len(new)


def _physics_api() -> None:
    """The public physics calls on the paper's system (`CooperativeSystem`: state,
    forward dynamics, mass matrix, the integrator's derivative), which a study does not
    make: a user's first `forward_dynamics` then loads instead of compiling (7-9 s)."""
    import warnings

    import numpy as np

    from ..errors import NonPhysicalParameterWarning
    from ..model.presets import PAPER_START, paper_system

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)  # Table 1 literally
        system = paper_system(1.0)
    state = system.state(PAPER_START, np.zeros(3))
    tau = np.zeros(sum(system.n_joints))
    system.forward_dynamics(state, tau)
    system.mass_matrix(state)
    system.derivative(system.minimal(state), tau)
