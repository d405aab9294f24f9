"""Sweeps of spatial scenarios (docs/spatial.md, "Sweeps"): a sweep file in the
planar sweeps' format (docs/sweep.md) whose ``base`` is a spatial scenario file.

Every point of the sweep is a spatial scenario (the base, ``[sweep.set]``, then
the point's axis values, each checked as a scenario file is, before anything is
written) and runs as `dualarm run` runs it, into its own folder
``points/p<i>/`` (`dualarm.study.spatial.run_spatial`: its runs, summary and
manifest; a rerun keeps the runs already finished). The sweep's folder holds:

* ``spatial_sweep.json``: the manifest (the sweep, every point's values and
  folder, which points are complete);
* ``sweep.csv`` and ``sweep.md``: one row per run of every finished point, the
  axis values first, then the run's metrics (`SUMMARY_COLUMNS`);
* ``sweep.toml``: the sweep as it ran;
* ``figures/sweep.{png,pdf}``: the RMS errors against the first swept key
  (`plot_folder`, which ``dualarm sweep plot`` calls with other choices).

Axes take ``values = [...]`` or ``range = { start, stop, num, scale }``;
``combine`` is ``"grid"`` (every combination, the last axis fastest) or
``"zip"``.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from .executors import require_dask
from .folder import MANIFESTS, check_folder
from .scenario import _fmt
from .spatial import SUMMARY_COLUMNS, RunFolder, check_spatial, run_folders
from .spatial_spec import SpatialSpec, _fail, apply_sets, is_spatial, parse_spatial

__all__ = ["SpatialSweep", "is_spatial_sweep", "load_spatial_sweep", "run_spatial_sweep"]

_SWEEP_KEYS = {"name", "description", "base", "combine", "set"}
_AXIS_KEYS = {"key", "values", "range"}


@dataclass(frozen=True)
class SpatialSweep:
    """A checked spatial sweep: its points' scenarios, in order."""

    name: str
    description: str
    source: str
    text: str
    keys: tuple[str, ...]
    points: tuple[tuple, ...]
    specs: tuple[SpatialSpec, ...]


def _base_path(raw: dict, path: Path) -> Path | None:
    base = raw.get("sweep", {}).get("base") if isinstance(raw.get("sweep"), dict) else None
    if not isinstance(base, str) or base == "paper":
        return None
    p = Path(base)
    return p if p.is_absolute() else path.parent / p


def is_spatial_sweep(path: str | os.PathLike) -> bool:
    """Whether a sweep file's ``base`` is a spatial scenario file (`is_spatial`); a
    file that cannot be read is left to the planar sweeps' messages."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
        base = _base_path(raw, path)
        return base is not None and is_spatial(tomllib.loads(base.read_text(encoding="utf-8")))
    except (OSError, ValueError):
        return False


def _values(source: str, i: int, axis) -> tuple[str, list]:
    where = f"axis[{i}]"
    if not isinstance(axis, dict):
        raise _fail(source, where, f"must be a table, got {axis!r}")
    unknown = sorted(set(axis) - _AXIS_KEYS)
    if unknown:
        raise _fail(source, f"{where}.{unknown[0]}", "unknown key (known: key, values, range)")
    key = axis.get("key")
    if not isinstance(key, str) or not key:
        raise _fail(source, f"{where}.key", "must be a scenario key path, e.g. "
                                            "\"controllers.lam\"")
    if ("values" in axis) == ("range" in axis):
        raise _fail(source, where, "give one of values = [...] or range = { start, stop, num }")
    if "values" in axis:
        values = axis["values"]
        if not isinstance(values, list) or not values:
            raise _fail(source, f"{where}.values", "must be a non-empty list")
        return key, values
    r = axis["range"]
    if not isinstance(r, dict) or not {"start", "stop", "num"} <= set(r) or \
            set(r) - {"start", "stop", "num", "scale"}:
        raise _fail(source, f"{where}.range", "must be { start, stop, num, scale }")
    num = r["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise _fail(source, f"{where}.range.num", f"must be a whole number >= 1, got {num!r}")
    scale = r.get("scale", "linear")
    lo, hi = r["start"], r["stop"]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               for v in (lo, hi)):
        raise _fail(source, f"{where}.range", "start and stop must be finite numbers")
    if scale == "log":
        if not (lo > 0 and hi > 0):
            raise _fail(source, f"{where}.range", "a log range needs start and stop > 0")
        values = np.geomspace(lo, hi, num)
    elif scale == "linear":
        values = np.linspace(lo, hi, num)
    else:
        raise _fail(source, f"{where}.range.scale", f"must be linear or log, got {scale!r}")
    return key, [float(v) for v in values]


def load_spatial_sweep(path: str | os.PathLike) -> SpatialSweep:
    """Read and check a spatial sweep file: every point's scenario is built and
    checked (`parse_spatial`); one `DualarmError` naming the point and the key."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except OSError as exc:
        raise DualarmError(f"{path}: cannot read it: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise DualarmError(f"{path}: not valid TOML: {exc}") from None
    unknown = sorted(set(raw) - {"sweep", "axis"})
    if unknown:
        raise _fail(source, unknown[0], "unknown table (known: sweep, axis)")
    head = raw.get("sweep", {})
    bad = sorted(set(head) - _SWEEP_KEYS)
    if bad:
        raise _fail(source, f"sweep.{bad[0]}", f"unknown key (known: "
                                              f"{', '.join(sorted(_SWEEP_KEYS))})")
    base = _base_path(raw, path)
    try:
        base_data = tomllib.loads(base.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise _fail(source, "sweep.base", f"{base}: cannot read a scenario from it: {exc}") \
            from None
    combine = head.get("combine", "grid")
    if combine not in ("grid", "zip"):
        raise _fail(source, "sweep.combine", f"must be grid or zip for a spatial sweep, got "
                                             f"{combine!r}")
    fixed = head.get("set", {})
    if not isinstance(fixed, dict):
        raise _fail(source, "sweep.set", "must be a table of \"key.path\" = value")
    raw_axes = raw.get("axis", [])
    if not isinstance(raw_axes, list):
        raise _fail(source, "axis", "must be an array of tables ([[axis]])")
    axes = [_values(source, i, a) for i, a in enumerate(raw_axes)]
    keys = tuple(k for k, _ in axes)
    for k in keys:
        if keys.count(k) > 1 or k in fixed:
            raise _fail(source, f"axis '{k}'", "is swept twice, or also fixed in [sweep.set]")
    if combine == "zip":
        if len({len(v) for _, v in axes}) > 1:
            raise _fail(source, "sweep.combine", "'zip' needs axes of equal length")
        points = tuple(zip(*(v for _, v in axes), strict=True))
    else:
        points = tuple(itertools.product(*(v for _, v in axes)))
    specs = []
    for i, values in enumerate(points):
        sets = [f"{k}={_fmt(v)}" for k, v in (*fixed.items(), *zip(keys, values, strict=True))]
        where = f"{source} (point {i}: " + ", ".join(
            f"{k} = {v!r}" for k, v in zip(keys, values, strict=True)) + ")"
        data = apply_sets(base_data, sets, where)
        specs.append(parse_spatial(data, where))
    name = head.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _fail(source, "sweep.name", f"must be a non-empty string, got {name!r}")
    return SpatialSweep(name, str(head.get("description", "")), source, text, keys, points,
                        tuple(specs))


def run_spatial_sweep(sweep: SpatialSweep, out: Path, *, jobs: int | None = None,
                      dask: str | None = None, force: bool = False,
                      quiet: bool = False) -> list[dict]:
    """Run every point of ``sweep`` into ``out`` (module docstring); returns the rows
    of ``sweep.csv``. The runs of all points share one executor (``jobs`` local
    processes, default one per core, or ``dask``: `dualarm.study.spatial.run_spatial`),
    so no core waits at the end of a point; ``sweep.csv`` is written again as each
    point completes. Ctrl-C keeps every finished run (`run_spatial`)."""
    require_dask(dask)
    check_folder(out, "spatial_sweep", force=force)
    # every point checked before the first file is written
    checked = [check_spatial(spec) for spec in sweep.specs]
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "sweep.toml", sweep.text)
    done: dict[int, list[dict]] = {}
    _write(out, sweep, done)
    folders = [RunFolder.open(spec, out / "points" / f"p{i}", checked=checked[i], quiet=True)
               for i, spec in enumerate(sweep.specs)]
    index = {id(f): i for i, f in enumerate(folders)}
    if not quiet:
        n = sum(len(f.runs) for f in folders)
        left = sum(len(f.todo) for f in folders)
        print(f"{sweep.name}: {len(folders)} point(s), {n} run(s)"
              + (f", {n - left} kept from the last run" if left < n else "") + f" -> {out}",
              flush=True)

    def point_done(f: RunFolder) -> None:
        i = index[id(f)]
        done[i] = f.finish(figures=False)
        _write(out, sweep, done)
        if not quiet:
            label = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v!r}"
                              for k, v in zip(sweep.keys, sweep.points[i], strict=True))
            at = "cases" in f.spec.data  # payload ratios
            runs = "; ".join(f"{r['controller']}" + (f" at {r['ratio']:g}" if at else "")
                             + f" {r['rms_position_mm']:.3g} mm {r['rms_angle_mrad']:.3g} mrad"
                             + ("" if r["status"] == "completed" else f" ({r['status']})")
                             for r in done[i])
            print(f"point {i + 1} of {len(folders)} ({label}): {runs}", flush=True)

    run_folders(folders, jobs=jobs, dask=dask, quiet=quiet, on_done=point_done)
    return _rows(sweep, done)


def _rows(sweep: SpatialSweep, done: dict) -> list[dict]:
    return [{"point": i, **dict(zip(sweep.keys, sweep.points[i], strict=True)), **r}
            for i in sorted(done) for r in done[i]]


def _cell(v, digits: int = 6) -> str:
    """One CSV cell: a float to ``digits`` digits, a list or table as JSON, quoted as
    needed."""
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, list | dict):
        v = json.dumps(v)
    v = str(v)
    return '"' + v.replace('"', '""') + '"' if ("," in v or '"' in v) else v


def _write(out: Path, sweep: SpatialSweep, done: dict) -> None:
    """``sweep.csv``, ``sweep.md`` and the manifest, after every point."""
    columns = ["point", *sweep.keys, *SUMMARY_COLUMNS]
    rows = _rows(sweep, done)
    atomic_write(out / "sweep.csv", "\n".join(
        [",".join(columns)] + [",".join(_cell(r.get(c, math.nan)) for c in columns)
                               for r in rows]) + "\n")
    shown = ["point", *sweep.keys, "controller", "ratio", "rms_position_mm", "rms_angle_mrad",
             "peak_torque_fraction", "mass_estimate_kg", "status"]
    md = ["| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    md += ["| " + " | ".join(_cell(r.get(c, ""), 3) for c in shown) + " |" for r in rows]
    atomic_write(out / "sweep.md", "\n".join(md) + "\n")
    atomic_write(out / MANIFESTS["spatial_sweep"], json.dumps({
        "dualarm_version": __version__, "kind": "spatial_sweep", "name": sweep.name,
        "keys": list(sweep.keys), "complete": len(done) == len(sweep.specs),
        "points": [{"index": i, "values": list(v), "folder": f"points/p{i}",
                    "complete": i in done} for i, v in enumerate(sweep.points)],
        "files": ["sweep.csv", "sweep.md", "sweep.toml"]}, indent=1, default=float) + "\n")


def is_spatial_sweep_folder(folder: Path) -> bool:
    """Whether ``folder`` holds a spatial sweep's results (its manifest)."""
    return (Path(folder) / MANIFESTS["spatial_sweep"]).is_file()


def plot_folder(folder: Path, *, x: str | None = None, metric: str | None = None,
                where=(), stem: Path | None = None) -> list[str]:
    """Draw a spatial sweep folder's figure (`dualarm.plotting.spatial.plot_spatial_sweep`)
    into ``stem`` (default ``figures/sweep`` or ``figures/sweep-<x>``): the runs of
    ``sweep.csv`` with ``where``'s ``(key, value)`` pairs, against ``x`` (default the
    first swept key). A key or metric it does not have is refused in one line that
    names the ones it has."""
    from ..plotting.spatial import SPATIAL_SWEEP_METRICS, write_spatial_sweep_figure

    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFESTS["spatial_sweep"]).read_text(encoding="utf-8"))
        with open(folder / "sweep.csv", encoding="utf-8", newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, ValueError) as exc:
        raise DualarmError(f"{folder}: not a spatial sweep's results folder ({exc}); run "
                           "the sweep first") from None
    keys = list(manifest["keys"])
    if x is not None and x not in keys:
        raise DualarmError(f"--x {x}: not a swept key of this sweep (its keys: "
                           f"{', '.join(keys)})")
    if metric is not None and metric not in SPATIAL_SWEEP_METRICS:
        raise DualarmError(f"--metric {metric}: one of {', '.join(SPATIAL_SWEEP_METRICS)}")
    columns = set(rows[0]) if rows else {"controller", "ratio", *keys}
    for k, v in where:
        if k not in columns:
            raise DualarmError(f"--where {k}: not a column of sweep.csv (its swept keys: "
                               f"{', '.join(keys)}; or controller, ratio)")
        rows = [r for r in rows if r[k] == v or _same_number(r[k], v)]
    if not rows:
        raise DualarmError(f"{folder}: no finished runs to draw"
                           + (" with those --where values" if where else ""))
    x = x or keys[0]
    if stem is None:
        stem = folder / "figures" / ("sweep" if x == keys[0] and not metric and not where
                                     else f"sweep-{x}")
    return [str(p) for p in write_spatial_sweep_figure(
        stem, rows, x, keys, metric=metric, title=str(manifest.get("name", "")))]


def _same_number(a: str, b: str) -> bool:
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-9)
    except ValueError:
        return False
