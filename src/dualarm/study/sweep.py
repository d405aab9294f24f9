"""Parameter sweeps: many variations of a scenario, on a local process pool or a Dask cluster.

A sweep file (``SWEEP.toml``, fields in ``docs/sweep.md``) names a base
scenario (a scenario file or the built-in ``paper``), optional fixed
overrides, and axes: scenario fields by key path (`dualarm.study.scenario`), each
with explicit values, a linear or logarithmic range, or seeded random
samples; the axes are combined as a grid (every combination) or zipped (the
i-th values together). Every point of the sweep is a full scenario; its
cases (payload/arm mass ratios x controllers, as in a study) are the sweep's
cases, each identified by a content hash of its full scenario.

`run_sweep` checks every case before anything runs, then runs the cases not
yet in the results table and appends one row per case as it finishes:

* ``sweep.csv``: one row per case: its id (hash), point, the swept fields,
  ratio, controller, status, the `summary.csv` metrics, wall time, message;
* ``sweep.json``: the manifest (axes and their scales, counts, whether the
  sweep is complete); ``sweep.toml`` and ``base.toml``: what was run;
* ``runs/<id>.csv`` with ``keep_runs``: each case's time series;
* ``superseded.csv``: rows of an earlier sweep file in this folder that no
  case of the current one matches (kept, never deleted).

Rerunning the same sweep resumes it: rows whose id is a case of the sweep are
kept and only the other cases run. The table is CSV, not Parquet, because it
is written incrementally: one complete line per finished case, appended and
flushed, so a crash loses at most the cases still running and a torn last
line is recognised and dropped; at about 250 bytes a row, 100 000 cases are
25 MB, which CSV readers (Python's csv, pandas, polars, R) load in a fraction
of a second. A finished sweep's table
is rewritten in case order (atomically), so equal sweeps give equal files
apart from the wall-time column.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from ..sim.guard import RunStatus
from ..sim.integrate import StopFlag
from .build import Case, check_scenario, expand_cases
from .executors import Progress, _lock, drive, open_backend, require_dask, write_manifest
from .folder import check_folder
from .runner import check_timeout, load_kernels, nan_metrics, run_case, warm_up
from .scenario import (
    ScenarioError,
    to_toml,
)
from .sweepfile import (
    BUILTIN_SWEEPS,
    Axis,
    Sweep,
    SweepCase,
    SweepError,
    builtin_sweep,
    load_sweep,
    parse_sweep,
)
from .table import (
    HASH_TAG,
    MANIFEST,
    RESULT_COLUMNS,
    SUPERSEDED,
    TABLE,
    TableAppender,
    _line,
    _read_rows,
    _row_line,
    _supersede,
    read_manifest,
    read_table,
    recorded_case_ids,
    table_columns,
)

__all__ = [
    "SweepError",
    "Axis",
    "Sweep",
    "SweepCase",
    "SweepOutcome",
    "BUILTIN_SWEEPS",
    "parse_sweep",
    "load_sweep",
    "builtin_sweep",
    "expand_sweep",
    "case_scenario",
    "case_id",
    "run_sweep",
    "run_sweep_case",
    "read_table",
    "recorded_case_ids",
    "read_manifest",
    "Progress",
    "table_columns",
]

#: The default wall-clock limit of one sweep case (s): a paper case takes 0.03 s.
CASE_TIMEOUT = 300.0
#: Recorded statuses that ``--retry-errors`` runs again.
RETRIED = (RunStatus.ERROR, RunStatus.TIMED_OUT)


# ---------------------------------------------------------------------------
# cases


def case_scenario(point_scn: dict, ratio: float, controller: str) -> dict:
    """The full scenario of one case: its point's scenario with one ratio and controller."""
    # only the cases section differs: the rest is shared with the point's scenario,
    # which nothing modifies (a deep copy of each case cost 0.5 ms)
    return {**point_scn, "cases": {**point_scn["cases"], "ratios": [float(ratio)],
                                    "controllers": [controller]}}


def case_id(case_scn: dict) -> str:
    """Content hash (16 hex digits) of a case's full scenario, without its
    ``scenario`` section (name and description do not change a run)."""
    body = {k: v for k, v in case_scn.items() if k != "scenario"}
    text = json.dumps([HASH_TAG, body], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _point_label(sweep: Sweep, values: tuple) -> str:
    return ", ".join(f"{a.key} = {v!r}" for a, v in zip(sweep.axes, values, strict=True))


def expand_sweep(sweep: Sweep, *, check: bool = True) -> list[SweepCase]:
    """Every case of the sweep, point-major. With ``check`` (default) every point's
    scenario is checked as a study would be (parameters, reachable and
    non-singular start); the first problem raises `SweepError` naming the point
    and its axis values."""
    cases: list[SweepCase] = []
    seen: dict[str, int] = {}
    for p, values in enumerate(sweep.points()):
        try:
            scn = sweep.point_scenario(values)
            if check:
                check_scenario(scn)
        except ScenarioError as exc:
            where = f"point {p} ({_point_label(sweep, values)})" if sweep.axes else "base"
            raise SweepError(where, f"makes an invalid scenario: {exc}") from None
        for c in expand_cases(scn):
            # a shallow copy is enough to hash: only the cases section differs
            cid = case_id({**scn, "cases": {**scn["cases"], "ratios": [float(c.ratio)],
                                            "controllers": [c.controller]}})
            if cid in seen:
                raise SweepError(f"point {p} ({_point_label(sweep, values)})",
                                 f"case {c.id} is the same run as one of point {seen[cid]}: "
                                 "two points describe one scenario")
            seen[cid] = p
            cases.append(SweepCase(cid, p, tuple(values), c.ratio, c.controller))
    return cases


# ---------------------------------------------------------------------------
# the case function (the same on every executor)


def run_sweep_case(case_scn: dict, keep_run: bool = False, time_limit: float | None = None,
                   stop: StopFlag | None = None) -> dict:
    """Run one case's full scenario; returns its table entries (and, with
    ``keep_run``, the time-series CSV text under ``"csv"``). Never raises for a
    case that fails: its status is ``error`` with the message. ``time_limit`` and
    ``stop``: as for `run_case`."""
    c = case_scn["cases"]
    o = run_case(case_scn, Case(float(c["ratios"][0]), c["controllers"][0]), series=keep_run,
                 time_limit=time_limit, stop=stop, csv=keep_run)
    out: dict[str, Any] = {"status": o.status, "t_end": o.t_end, **o.metrics,
                           "wall_time": o.wall_time, "message": o.message}
    if o.csv_text is not None:
        out["csv"] = o.csv_text
    return out



# ---------------------------------------------------------------------------
# running


@dataclass
class SweepOutcome:
    """What `run_sweep` did."""

    out_dir: Path
    n_cases: int
    n_resumed: int
    n_run: int
    counts: dict
    interrupted: bool
    wall_time: float
    superseded: int = 0

    @property
    def n_errors(self) -> int:
        """Cases that failed (raised, or the integrator could not go on): no metrics."""
        return sum(n for st, n in self.counts.items() if not RunStatus(st).measured)

    @property
    def complete(self) -> bool:
        return not self.interrupted



def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    dask: str | None = None,
    keep_runs: bool = False,
    retry_errors: bool = False,
    force: bool = False,
    case_timeout: float | None = CASE_TIMEOUT,
    command: str = "",
    progress: Callable[[int, int], Progress] | None = None,
    log: Callable[[str], None] | None = None,
    busy: Callable[[str], AbstractContextManager] | None = None,
) -> SweepOutcome:
    """Check and run a sweep into ``out_dir``, resuming a previous run of it.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path
        Results folder (see the module docstring).
    jobs : int, optional
        Local worker processes, or Dask workers with ``dask="local"``
        (default: one per core).
    dask : str, optional
        ``"local"`` (start a `distributed.LocalCluster`) or a scheduler
        address; None runs on a local process pool.
    keep_runs : bool
        Also write each case's time series to ``runs/<case_id>.csv``.
    retry_errors : bool
        Rerun cases recorded with status ``error`` or ``timed_out`` (otherwise
        they count as done, like every recorded case).
    force : bool
        Write into a folder that is not empty and holds no dualarm sweep.
    case_timeout : float or None
        Wall-clock seconds a case may take (default `CASE_TIMEOUT`); past them it
        is recorded as ``timed_out`` with NaN metrics. None: no limit but the
        integrator's ``max_evaluations``.
    progress : callable, optional
        ``progress(total, resumed)`` returns a `Progress` to update.
    log : callable, optional
        Receives one-line messages.
    busy : callable, optional
        ``busy(text)``: a context manager around loading the kernels (as for
        `run_study`).

    Raises `SweepError` before anything is written if a case is invalid. A
    KeyboardInterrupt stops submitting cases, lets the running ones finish
    and records them; the outcome then has ``interrupted=True``.
    """
    t_start = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    require_dask(dask)
    check_timeout(case_timeout)
    cases = expand_sweep(sweep)
    out = Path(out_dir)
    check_folder(out, "sweep", force=force)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    try:
        return _run_locked(sweep, cases, out, jobs, dask, keep_runs, retry_errors, command,
                           progress, log, started, t_start, case_timeout,
                           busy)
    finally:
        lock.close()


def _run_locked(sweep, cases, out, jobs, dask, keep_runs, retry_errors, command, progress, log,
                started, t_start, case_timeout, busy) -> SweepOutcome:
    columns = table_columns(sweep)
    table = out / TABLE
    if keep_runs:
        (out / "runs").mkdir(exist_ok=True)
    ids = {c.id: c for c in cases}
    # resume: keep the recorded rows of this sweep's cases, set the others aside;
    # ``lines`` holds the table line of every recorded case, ``results`` its entries
    lines: dict[str, str] = {}
    results: dict[str, dict] = {}
    old = _read_rows(table)
    stale = []
    for r in old:
        c = ids.get(r["case_id"])
        if c is None:
            stale.append(r)
        elif not (retry_errors and r["status"] in RETRIED) and c.id not in lines:
            try:
                res = {k: (r[k] if k in ("status", "message") else float(r[k]))
                       for k in RESULT_COLUMNS[2:]}
            except (ValueError, KeyError):  # a damaged row, or one of a table written
                # before a metric was added: the case runs again
                continue
            lines[c.id] = _row_line(c, res)
            results[c.id] = res
    n_resumed = len(lines)
    todo = [c for c in cases if c.id not in lines]
    if log:
        log(f"dualarm {__version__}: sweep '{sweep.name}': {sweep.n_points} point(s), "
            f"{len(cases)} case(s); {n_resumed} already recorded, {len(todo)} to run -> {out}/")
    backend = None
    first = sweep.point_scenario(todo[0].values) if todo else None
    if first is not None:
        load_kernels(first, log, busy)
        n_workers = (os.cpu_count() or 1) if jobs is None else jobs
        # before any file is written: a cluster that cannot be reached changes nothing
        backend = open_backend(n_workers, dask, log, warm_up)
    stop = None
    bar = None
    try:
        if stale:
            _supersede(out / SUPERSEDED, stale)
            if log:
                log(f"{len(stale)} recorded row(s) match no case of this sweep: moved to "
                    f"{SUPERSEDED}")
        _write_table(table, columns, cases, lines)
        atomic_write(out / "sweep.toml", f"# sweep as run by dualarm {__version__}\n"
                     + sweep.to_toml())
        atomic_write(out / "base.toml", to_toml(sweep.base, header=(
            f"Base scenario of sweep '{sweep.name}' (its [sweep.set] applied)")))
        _write_manifest(out, sweep, cases, results, command, started, False)
        if backend is not None:
            if backend.warm_workers is not None:
                backend.warm_workers(cast(dict, first))
            bar = progress(len(todo), n_resumed) if progress else None
            stop = _drive(sweep, todo, backend, table, lines, results, out, keep_runs, bar,
                          case_timeout, log)
    finally:
        if bar:
            bar.close()
        if backend is not None:
            backend.close()
    interrupted = stop is not None
    if stop == "broken":
        _write_manifest(out, sweep, cases, results, command, started, False)
        raise DualarmError(f"a worker process died; the {len(results)} finished case(s) "
                           f"are kept in {table}; rerun the same command to resume")
    complete = not interrupted
    if complete:  # the whole table again, in case order
        _write_table(table, columns, cases, lines)
    _write_manifest(out, sweep, cases, results, command, started, complete)
    return SweepOutcome(out, len(cases), n_resumed, len(results) - n_resumed,
                        _counts(results), interrupted, time.perf_counter() - t_start, len(stale))


def _write_table(table: Path, columns: list[str], cases: list[SweepCase],
                 lines: dict[str, str]) -> None:
    """The table, atomically: its header and the recorded cases' lines, in case order."""
    atomic_write(table, _line(columns) + "".join(lines[c.id] for c in cases if c.id in lines))


def _counts(results: dict[str, dict]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for r in results.values():
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return counts


def _drive(sweep, todo, backend, table, lines, results, out, keep_runs, bar, case_timeout,
           log) -> str | None:
    """Run the cases on the backend (`executors.drive`) and record each as it finishes:
    appended to the table file, and into ``lines`` and ``results``."""
    point_cache: dict[int, dict] = {}

    def call(c: SweepCase):
        scn = point_cache.get(c.point)
        if scn is None:
            point_cache.clear()
            scn = point_cache[c.point] = sweep.point_scenario(c.values)
        return run_sweep_case, (case_scenario(scn, c.ratio, c.controller), keep_runs,
                                case_timeout, backend.stop)

    appender = TableAppender(table)

    def record(c: SweepCase, res: dict) -> None:
        text = res.pop("csv", None)
        if text is not None:
            atomic_write(out / "runs" / f"{c.id}.csv", text)
        lines[c.id] = _row_line(c, res)
        appender.append(lines[c.id])
        results[c.id] = res
        if bar:
            bar.update(res["status"])

    def worker_failed(c: SweepCase, exc: Exception) -> dict:
        return {"status": RunStatus.ERROR, "t_end": math.nan, **nan_metrics(),
                "wall_time": math.nan, "message": f"worker failed: {type(exc).__name__}: {exc}"}

    try:
        return drive(backend, todo, call, record, worker_failed, log)
    finally:
        appender.close()


def _write_manifest(out, sweep, cases, results, command, started, complete):
    write_manifest(out / MANIFEST, {
        "name": sweep.name,
        "description": sweep.description,
        "command": command,
        "base": sweep.base_source,
        "combine": sweep.combine,
        "axes": [{"key": a.key, "scale": a.scale, "n": len(a.values), "group": a.group,
                  "base": a.base} for a in sweep.axes],
        "n_points": sweep.n_points,
        "n_cases": len(cases),
        "n_recorded": len(results),
        "counts": _counts(results),
        "table": TABLE,
    }, started=started, complete=complete)
