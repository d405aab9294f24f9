"""Studies: from a scenario to cases, runs, metrics and the files of a results folder.

A study expands a validated scenario (`dualarm.study.scenario`) into cases, one
per payload/arm mass ratio and controller (`dualarm.study.build`); checks every
case before anything is written (bad parameters, unreachable or singular starts
are reported with their key path); runs the cases on the executor layer it
shares with sweeps (`dualarm.study.executors`: a local process pool, or Dask);
and writes, each file atomically, from this process:

* ``runs/<case>.csv``: each case's time series (as soon as it finishes);
* ``summary.csv`` and ``summary.md``: one row per case, tracking-error
  metrics, and the fixed/adaptive RMS ratios;
* ``figures/``: the paper's Figures 3-7 (PNG and PDF);
* ``scenario.toml``: the exact scenario; ``manifest.json`` (written last):
  version, command, times, every case's status and execution path, the files,
  and whether the study is ``complete``.

The folder must be new, empty or a dualarm study (`dualarm.study.folder`).
Rerunning into it replaces the results: the previous study is first moved into
``.previous/`` inside the folder, then the new study's manifest is written as
incomplete (``"complete": false``), listing every file it will write; the
previous study is removed once the new one is complete. dualarm removes only
files of the shapes it writes, listed in its manifest, inside the folder and not
through a symbolic link.
Ctrl-C stops after the running cases: the finished ones are written with their
summary and a manifest marked ``"complete": false`` (no figures); the previous
study stays in ``.previous/``.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import datetime as _dt
import functools
import io
import math
import os
import time
import warnings
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from .._version import __version__
from ..control.registry import IMPROVEMENT_PAIR, REGISTRY, presentation
from ..errors import DualarmError, NonPhysicalParameterWarning
from ..files import atomic_write
from ..sim.closedloop import ClosedLoopResult, simulate_closed_loop, simulate_tracking
from ..sim.guard import RunStatus
from ..sim.integrate import StopFlag
from ..sim.mujoco_plant import simulate_mujoco
from ..sim.record import figure_run
from .build import (
    Case,
    build_controller,
    build_guard,
    build_integrator,
    build_sampling,
    build_system,
    build_trajectory,
    check_scenario,
    initial_state,
)
from .executors import (
    Backend,
    FigureWorkers,
    _lock,
    call_named,
    drive,
    figure_workers,
    open_backend,
    require_dask,
    write_manifest,
)
from .folder import check_folder, discard, set_aside
from .scenario import to_toml
from .spec import as_scenario

__all__ = [
    "METRICS",
    "CaseOutcome",
    "StudyOutcome",
    "error_metrics",
    "nan_metrics",
    "run_case",
    "run_cases",
    "run_study",
    "warm_up",
]

METRICS = ("rms_x", "rms_y", "rms_theta", "max_x", "max_y", "max_theta", "estimate_bound")
SUMMARY_COLUMNS = ("case", "ratio", "controller", "status", "t_end", *METRICS, "wall_time",
                   "message")


@dataclass
class CaseOutcome:
    """What a case produced: its metrics, status and (in memory) its result; with
    ``run_case(..., csv=True)`` also the result's CSV text (made where the case ran,
    so that the workers format in parallel what the parent writes)."""

    case: Case
    status: str
    message: str
    t_end: float
    metrics: dict
    wall_time: float
    result: ClosedLoopResult | None = None
    csv_text: str | None = None


# ---------------------------------------------------------------------------
# running


#: What loading the kernels is called while it runs (`run_study`'s ``busy``).
KERNELS = ("loading the numerical kernels (compiling them, where no cache of them exists: "
           "2-3 min on 2 cores)")


def _quiet(text: str) -> AbstractContextManager:
    return contextlib.nullcontext()


def check_timeout(case_timeout: float | None) -> None:
    """Refuse a case time limit that is not a positive number of seconds."""
    if case_timeout is not None and not (isinstance(case_timeout, int | float)
                                         and case_timeout > 0):
        raise DualarmError(f"case_timeout must be a positive number of seconds (or None: no "
                           f"limit), got {case_timeout!r}")


def nan_metrics() -> dict:
    """The metrics of a case that has none (it failed): NaN, never 0.0."""
    return {k: math.nan for k in METRICS}


def error_metrics(t: np.ndarray, error: np.ndarray) -> dict:
    """RMS and maximum absolute tracking error per coordinate over the samples (and a
    NaN `estimate_bound`, which needs the controller)."""
    if t.size == 0:
        return nan_metrics()
    rms = np.sqrt(np.mean(error**2, axis=0))
    mx = np.max(np.abs(error), axis=0)
    return {"rms_x": rms[0], "rms_y": rms[1], "rms_theta": rms[2],
            "max_x": mx[0], "max_y": mx[1], "max_theta": mx[2], "estimate_bound": math.nan}


def estimate_bound(controller, estimates: np.ndarray | None, p: np.ndarray) -> float:
    """The largest relative error of the payload estimate over a run:
    ``max_t |p^(t) - p|_inf / |p|_inf`` with ``p = [m, I, m x_cm, m y_cm]`` the
    plant's payload (Appendix A); a controller that holds its estimate (``fixed``)
    has its initial one's, one without a payload estimate NaN."""
    if estimates is not None and estimates.shape[1] > 0:
        pe = controller.payload_estimates(estimates)
    else:
        pe = controller.payload_estimate(controller.initial_state())
        pe = None if pe is None else np.asarray(pe, dtype=float).reshape(1, -1)
    if pe is None or pe.size == 0:
        return math.nan
    return float(np.max(np.abs(pe - p)) / np.max(np.abs(p)))


def run_case(scn: dict, case: Case, *, series: bool = True, time_limit: float | None = None,
             stop: StopFlag | None = None, csv: bool = False) -> CaseOutcome:
    """Run one case (in any process: it writes nothing). Never raises for a physical
    stop (singular arm: status ``singular``); an unexpected failure is recorded
    with status ``error`` and its message.

    ``series=False`` records only the tracking error (`simulate_tracking`, the
    sweeps' fast path): the metrics are the same bit for bit and the outcome
    carries no `ClosedLoopResult`. ``time_limit`` (wall-clock seconds) and ``stop``
    end the run short (status ``timed_out`` / ``interrupted``: `simulate_closed_loop`).
    ``csv``: also the result's CSV text (``CaseOutcome.csv_text``; not in the wall time).
    """
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NonPhysicalParameterWarning)
            sc = as_scenario(scn)
            system = build_system(sc, case.ratio)
            traj = build_trajectory(sc)
            state0 = initial_state(sc, system, traj)
            ctrl = build_controller(sc, case, system)
            kw: dict[str, Any] = dict(state0=state0, t_final=sc.cases.t_final,
                      integrator=build_integrator(sc), output_rate=sc.output_rate,
                      guard=build_guard(sc), time_limit=time_limit, stop=stop)
            sampling = build_sampling(sc)
            if sc.engine == "mujoco":
                res = simulate_mujoco(system, ctrl, traj, sampling, state0=state0,
                                      t_final=sc.cases.t_final, output_rate=sc.output_rate,
                                      timestep=sc.timestep, guard=build_guard(sc))
                full = res if series else None
            elif sampling is not None:  # a digital controller: one compiled loop records all
                res = simulate_closed_loop(system, ctrl, traj, sampling=sampling, **kw)
                full = res if series else None
            else:
                full = simulate_closed_loop(system, ctrl, traj, **kw) if series else None
                res = full if full is not None else simulate_tracking(system, ctrl, traj, **kw)
        # a run that failed has no metrics (NaN, never the 0.0 of a lone first sample)
        if res.status.code.measured:
            metrics = error_metrics(res.t, cast(np.ndarray, res.error))
            metrics["estimate_bound"] = estimate_bound(ctrl, res.estimates,
                                                       system.payload.parameters)
        else:
            metrics = nan_metrics()
        wall = time.perf_counter() - t0
        text = full.csv_text() if csv and full is not None else None
        return CaseOutcome(case, res.status.code, res.status.message, res.t_end, metrics,
                           wall, full, text)
    except Exception as exc:  # recorded, the other cases go on
        return CaseOutcome(case, RunStatus.ERROR, f"{type(exc).__name__}: {exc}", math.nan,
                           nan_metrics(), time.perf_counter() - t0, None)


def warm_up(scn: dict) -> float:
    """Compile (or load) the numerical kernels once in this process; returns seconds."""
    t0 = time.perf_counter()
    short = copy.deepcopy(scn)
    short["cases"]["t_final"] = build_trajectory(scn).t_start + 0.02
    # every built-in law is one compiled dispatcher: one short run loads them all
    run_case(short, Case(scn["cases"]["ratios"][0], scn["cases"]["controllers"][0]))
    return time.perf_counter() - t0


def load_kernels(scn: dict, log: Callable[[str], None] | None,
                 busy: Callable[[str], AbstractContextManager] | None) -> float:
    """`warm_up` in this process before the workers start (forked workers share the
    kernels; a Dask LocalCluster's load them from the cache written here), shown by
    ``busy`` (or, without it, said by ``log`` when it compiled); returns seconds."""
    with (busy or _quiet)(KERNELS):
        took = warm_up(scn)
    if log and took > 2.0 and busy in (None, _quiet):
        log(f"numerical kernels compiled in {took:.0f} s (cached for later runs)")
    return took


def run_cases(scn: dict, cases: list[Case], backend: Backend, runs_dir: Path | None,
              progress: Callable[[int, int, CaseOutcome], None] | None = None,
              case_timeout: float | None = None, log: Callable[[str], None] | None = None
              ) -> tuple[list[CaseOutcome], str | None]:
    """Run cases on a backend (`executors.drive`, the executor layer of sweeps too) and
    write each case's ``runs_dir/<case>.csv`` in this process as it finishes (its text
    made by the worker).
    ``case_timeout``: the wall-clock seconds a case may take (`run_case`); ``log``:
    one-line messages (what a first Ctrl-C does).

    Returns the finished cases' outcomes in the order of ``cases`` and why the
    run stopped early (``"interrupted"`` by Ctrl-C, ``"broken"``: a worker died)
    or None.
    """
    outcomes: dict[Case, CaseOutcome] = {}

    def record(case: Case, out: CaseOutcome) -> None:
        if runs_dir is not None and out.csv_text is not None:  # (run with csv=True)
            atomic_write(Path(runs_dir) / f"{case.id}.csv", out.csv_text)
            out.csv_text = None  # written: not kept in memory
        outcomes[case] = out
        if progress:
            progress(len(outcomes), len(cases), out)

    def worker_failed(case: Case, exc: Exception) -> CaseOutcome:
        return CaseOutcome(case, RunStatus.ERROR, f"worker failed: {type(exc).__name__}: {exc}",
                           math.nan, nan_metrics(), math.nan, None)

    run = functools.partial(run_case, time_limit=case_timeout, stop=backend.stop,
                            csv=runs_dir is not None)
    stop = drive(backend, cases, lambda c: (run, (scn, c)), record, worker_failed, log)
    if stop is not None and runs_dir is not None:
        # a Ctrl-C that fell between a case's CSV and its record leaves the CSV without
        # its outcome: remove it, so that the folder lists exactly the cases it holds
        for c in cases:
            path = Path(runs_dir) / f"{c.id}.csv"
            if c not in outcomes and path.is_file() and not path.is_symlink():
                path.unlink()
    return [outcomes[c] for c in cases if c in outcomes], stop


# ---------------------------------------------------------------------------
# writing the results folder


def summary_rows(outcomes: list[CaseOutcome]) -> list[dict]:
    rows = []
    for o in outcomes:
        row = {"case": o.case.id, "ratio": o.case.ratio, "controller": o.case.controller,
               "status": o.status, "t_end": o.t_end, **o.metrics,
               "wall_time": o.wall_time, "message": o.message}
        rows.append(row)
    return rows


def summary_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(v)) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _g(v) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"


def summary_markdown(rows: list[dict], scn: dict) -> str:
    lines = [f"# Results: {scn['scenario']['name']}", "",
             "Tracking error `x_e - x_ed` over the output samples from 0 to `t_end` "
             "(m, m, rad); estimate bound: the payload estimate's largest relative error "
             "`max |p^ - p| / max |p|` over the run.", "",
             "| case | ratio | controller | status | t_end (s) | rms x | rms y | rms theta | "
             "max x | max y | max theta | estimate bound |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['ratio']:g} | {r['controller']} | {r['status']} | "
                     f"{_g(r['t_end'])} | " + " | ".join(_g(r[m]) for m in METRICS) + " |")
    by = {(r["ratio"], r["controller"]): r for r in rows}
    base_c, adapt_c = IMPROVEMENT_PAIR
    ratios = [q for q in sorted({r["ratio"] for r in rows})
              if (q, base_c) in by and (q, adapt_c) in by]
    if ratios:
        lines += ["", f"RMS error of {REGISTRY[base_c].label} divided by RMS error of "
                  f"{REGISTRY[adapt_c].label} (> 1: adaptation tracks better):", "",
                  "| ratio | x | y | theta | note |", "|---|---|---|---|---|"]
        for q in ratios:
            a, b = by[(q, base_c)], by[(q, adapt_c)]
            cells = [_g(a[m] / b[m]) if b[m] > 0 else "inf"
                     for m in ("rms_x", "rms_y", "rms_theta")]
            note = "" if a["status"] == b["status"] == "completed" else "a run stopped early"
            lines.append(f"| {q:g} | " + " | ".join(cells) + f" | {note} |")
    stopped = [r for r in rows if r["status"] != "completed"]
    if stopped:
        lines += ["", "Runs that stopped early:", ""]
        lines += [f"- `{r['case']}`: {r['message']}" for r in stopped]
    return "\n".join(lines) + "\n"


@dataclass
class StudyOutcome:
    """What `run_study` did.

    Attributes
    ----------
    out_dir : Path
    outcomes : list of CaseOutcome
        The finished cases, in case order (all of them unless interrupted).
    files : list of str
        The files written, relative to ``out_dir``.
    compile_time, wall_time : float
        Seconds to load (or compile) the kernels, and in all.
    n_cases : int
        Cases of the study.
    interrupted : bool
        Ctrl-C stopped it after the running cases (a second Ctrl-C: at once); the
        manifest says ``"complete": false``.
    previous : Path or None
        Where the previous study of the folder is kept (``.previous/``) when this
        one did not complete; None otherwise (it was removed, or there was none).
    """

    out_dir: Path
    outcomes: list[CaseOutcome]
    files: list[str]
    compile_time: float
    wall_time: float
    n_cases: int = 0
    interrupted: bool = False
    previous: Path | None = None

    @property
    def n_errors(self) -> int:
        """Cases that failed (raised, or the integrator could not go on): no metrics."""
        return sum(not RunStatus(o.status).measured for o in self.outcomes)


def run_study(
    scn: dict,
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    dask: str | None = None,
    command: str = "",
    figures: bool = True,
    force: bool = False,
    case_timeout: float | None = None,
    progress: Callable[[int, int, CaseOutcome], None] | None = None,
    log: Callable[[str], None] | None = None,
    busy: Callable[[str], AbstractContextManager] | None = None,
    figure_processes: FigureWorkers | None = None,
) -> StudyOutcome:
    """Check, run and write a whole study (see the module docstring).

    Parameters
    ----------
    scn : dict
        A validated scenario.
    out_dir : path
        The results folder.
    jobs : int, optional
        Local worker processes, or the workers of ``dask="local"`` (default: one
        per core, at most one per case).
    dask : str, optional
        ``"local"`` (a Dask LocalCluster) or a scheduler address; None runs on a
        local process pool. The results are the same to the last bit.
    command, figures, progress, log, busy
        The command line recorded in the manifest; whether to draw Figures 3-7;
        ``progress(done, total, outcome)`` after each case; one-line messages;
        ``busy(text)``, a context manager around the pauses a progress bar cannot
        count (loading the kernels, drawing the figures), e.g. `executors.Busy`.
    force : bool
        Write into a folder that is not empty and holds no dualarm study
        (`dualarm.study.folder.check_folder`); only dualarm's files are touched.
    case_timeout : float, optional
        Wall-clock seconds a case may take; a case past them stops with status
        ``timed_out`` and NaN metrics (default: no limit but the integrator's
        ``max_evaluations``).
    figure_processes : executors.FigureWorkers, optional
        Processes that draw Figures 3-7, already started (the command line starts
        them before it imports numba and the kernels, on the core its imports leave
        idle); they are not closed here. None: this call starts two of its own when
        it runs more than one job locally.

    Raises `ScenarioError` before writing anything if any case is invalid, and
    `DualarmError` (also before writing) if Dask is asked for but missing or
    unreachable. Ctrl-C stops after the running cases: the finished ones are
    written with a summary and a manifest marked incomplete
    (``StudyOutcome.interrupted``).
    """
    t_start = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    require_dask(dask)  # before the kernels compile
    check_timeout(case_timeout)
    n_jobs = (os.cpu_count() or 1) if jobs is None else jobs
    # two processes for the figures start first, before any thread (a spinner's) and the
    # case workers: one imports matplotlib while this process checks the cases, loads
    # the kernels and runs them, then forks the other (they die if a check fails); the
    # command line's (figure_processes) started before this process imported numba
    early = figures and dask is None and n_jobs > 1 and figure_processes is None
    with (figure_workers(2) if early else contextlib.nullcontext(
            figure_processes if figures and dask is None else None)) as drawers:
        cases = check_scenario(scn)
        out = Path(out_dir)
        check_folder(out, "study", force=force)
        return _run_checked(scn, cases, out, min(n_jobs, len(cases)), dask, command,
                            figures, case_timeout, progress, log, busy or _quiet, drawers,
                            t_start, started)


def _run_checked(scn, cases, out, n_workers, dask, command, figures, case_timeout, progress,
                 log, busy, drawers, t_start, started) -> StudyOutcome:
    """`run_study` after its checks, with the figure processes ``drawers``
    (`executors.FigureWorkers`; None: the figures are drawn in this process)."""
    if log:
        log(f"dualarm {__version__}: {len(cases)} cases of '{scn['scenario']['name']}' -> "
            f"{out}/")
    compile_time = load_kernels(scn, log, busy)
    # before any file is written: a cluster that cannot be reached changes nothing
    backend = open_backend(n_workers, dask, log, warm_up)
    lock = None
    try:
        runs = out / "runs"
        runs.mkdir(parents=True, exist_ok=True)
        lock = _lock(out)  # one writer per folder, as for sweeps
        previous = set_aside(out)  # never a mix of two studies, whenever this stops
        # until this study's manifest is written last, the folder is not a finished study;
        # meanwhile the manifest lists every file this study may write, so that a rerun
        # after a crash knows which files are dualarm's
        planned = {f"runs/{c.id}.csv" for c in cases} | {
            "summary.csv", "summary.md", "scenario.toml"}
        write_manifest(out / "manifest.json", {
            "command": command, "scenario": "scenario.toml", "n_cases": len(cases),
            "cases": [], "files": sorted(planned)}, started=started, complete=False)
        if backend.warm_workers is not None:
            backend.warm_workers(scn)
        outcomes, stop = run_cases(scn, cases, backend, runs, progress, case_timeout, log)
    except BaseException:
        if lock is not None:
            lock.close()
        raise
    finally:
        backend.close()
    try:
        return _write_study(scn, out, cases, outcomes, stop, previous, command, figures,
                            started, compile_time, t_start, busy, drawers)
    finally:
        lock.close()


def _draw_in(drawers: FigureWorkers, fig_dir: Path, runs: list) -> list[str]:
    """Figures 3-7 drawn by ``drawers``, one figure per job, the slowest first, the next
    to whichever process finishes first (`plotting.write_study_figure_at`, sent by name:
    this process does not import matplotlib); their paths."""
    styles, files = presentation(), []

    def job(worker: int, k: int):
        return drawers.apply_async(call_named, ("dualarm.plotting", "write_study_figure_at",
                                                (fig_dir, runs, k, styles)), worker)

    pending = [job(w, w) for w in range(drawers.n_workers)]
    k = drawers.n_workers
    while pending:
        done = drawers.first_done(pending)
        pending.remove(done)
        paths, n = done.get()
        files += paths
        if k < n:
            pending.append(job(done.k, k))
            k += 1
    return files


def _write_study(scn, out, cases, outcomes, stop, previous, command, figures, started,
                 compile_time, t_start, busy, drawers) -> StudyOutcome:
    """Write the summary, scenario, figures (by ``drawers``, if any) and (last) the
    manifest of a study."""
    files = [f"runs/{o.case.id}.csv" for o in outcomes if o.result is not None]
    rows = summary_rows(outcomes)
    atomic_write(out / "summary.csv", summary_csv(rows))
    atomic_write(out / "summary.md", summary_markdown(rows, scn))
    atomic_write(out / "scenario.toml", to_toml(scn, header=(
        f"Scenario of this study, as run by dualarm {__version__}\n"
        f"command: {command or '(library call)'}")))
    files += ["summary.csv", "summary.md", "scenario.toml"]
    complete = stop is None
    if figures and complete and drawers is not None:
        # one figure per job, the job named (this process need not import matplotlib),
        # the runs as FigureRuns (the figure processes need not import numba)
        runs = [(o.case.ratio, o.case.controller, figure_run(o.result)) for o in outcomes
                if o.result is not None]
        with busy("drawing Figures 3-7"):
            files += _draw_in(drawers, out / "figures", runs)
    elif figures and complete:  # one process (or a Dask cluster's client): all here
        from .. import plotting

        with busy("drawing Figures 3-7"):
            files += plotting.write_study_figures(out / "figures", outcomes, scn)
    files.append("manifest.json")
    write_manifest(out / "manifest.json", {
        "command": command,
        "scenario": "scenario.toml",
        "n_cases": len(cases),
        "cases": [{"case": o.case.id, "ratio": o.case.ratio, "controller": o.case.controller,
                   "status": o.status, "message": o.message,
                   "t_end": None if math.isnan(o.t_end) else o.t_end,
                   "wall_time": round(o.wall_time, 4),
                   "file": f"runs/{o.case.id}.csv" if o.result is not None else None,
                   "execution": o.result.execution.path if o.result is not None else None}
                  for o in outcomes],
        "files": sorted(f for f in files if f != "manifest.json"),
    }, started=started, complete=complete)
    if complete and previous is not None:
        discard(previous)  # the new study is complete: the previous one goes
    if stop == "broken":
        raise DualarmError(f"a worker process died; the {len(outcomes)} finished case(s) are "
                           f"kept in {out}; rerun the same command to run them all")
    return StudyOutcome(out, outcomes, sorted(files), compile_time,
                        time.perf_counter() - t_start, len(cases), stop is not None,
                        None if complete else previous)
