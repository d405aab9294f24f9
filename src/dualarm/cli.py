"""The ``dualarm`` command line: reproduce the paper, run scenarios, animate runs.

Every command prints one clear line and exits non-zero on bad input; ``--help``
on each command shows examples.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import math
import os
import shlex
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from ._version import __version__
from .errors import DualarmError

EXAMPLES_MAIN = """\
examples:
  dualarm reproduce                              # the paper's experiment -> results/paper
  dualarm reproduce --set links.inertia_about=com --out results/paper-com
  dualarm scenario show paper > my.toml          # a commented scenario to edit
  dualarm run my.toml --out results/mine
  dualarm animate results/paper/runs/r1_adaptive.csv
  dualarm sweep --builtin mass-ratio             # 123 runs -> results/mass-ratio
  dualarm sweep my-sweep.toml --dask local
"""

EXAMPLES_REPRODUCE = """\
examples:
  dualarm reproduce
  dualarm reproduce --out results/com --set links.inertia_about=com
  dualarm reproduce --set controller.gamma_scaling=literal --set 'cases.ratios=[1]'
  dualarm reproduce --jobs 1 --no-figures
  dualarm reproduce --set 'cases.controllers=["adaptive", "computed_torque"]'
  dualarm reproduce --dask local                 # the same results on a Dask LocalCluster

Writes DIR/summary.csv, DIR/summary.md, DIR/runs/<case>.csv, DIR/figures/*.png|pdf,
DIR/scenario.toml and DIR/manifest.json. Ctrl-C stops after the running cases and keeps
the finished ones (exit code 130). A case that stops early (an arm near a
singular configuration) is reported with its status and its metrics up to the stop;
a case that failed (an error, or the integrator could not go on) has NaN metrics.
Exit code 0 unless a case failed (1) or the input is bad (2).
"""

EXAMPLES_RUN = """\
examples:
  dualarm scenario show paper > my.toml && dualarm run my.toml
  dualarm run my.toml --out results/mine --set trajectory.duration=3
  dualarm scenario show two-pandas > pandas.toml && dualarm run pandas.toml   # 3D

The scenario fields, units and defaults are listed in docs/scenario.md.
"""

EXAMPLES_SCENARIO = """\
examples:
  dualarm scenario show paper            # the paper's scenario, commented TOML
  dualarm scenario show two-pandas       # two Panda arms carry a box in 3D
  dualarm scenario check my.toml         # validate a file and every case's start
"""

EXAMPLES_SWEEP = """\
examples:
  dualarm sweep --builtin mass-ratio             # ratio 0.05-20 -> results/mass-ratio
  dualarm sweep --builtin robustness             # 432 runs -> results/robustness
  dualarm sweep show mass-ratio > my-sweep.toml  # a sweep file to edit
  dualarm sweep my-sweep.toml                    # -> results/my-mass-ratio
  dualarm sweep my-sweep.toml --check            # validate every case, run nothing
  dualarm sweep my-sweep.toml --dask local       # Dask LocalCluster: pip install 'dualarm[dask]'
  dualarm sweep my-sweep.toml --dask tcp://scheduler:8786
  dualarm sweep plot results/my-mass-ratio --x cases.ratios
  # with a second axis (say controller.lam) in the file: a heatmap, or a slice
  dualarm sweep plot results/my-mass-ratio --x cases.ratios --y controller.lam --metric rms_theta
  dualarm sweep plot results/my-mass-ratio --x cases.ratios --where controller.lam=5.0

Writes DIR/sweep.csv (one row per case, appended as cases finish), DIR/sweep.json,
DIR/sweep.toml, DIR/base.toml and DIR/figures/sweep.png|pdf; --keep-runs adds
DIR/runs/<case_id>.csv. Rerunning the same command resumes: recorded cases are
skipped. Ctrl-C stops after the running cases (exit code 130). The sweep file's
fields are in docs/sweep.md. Exit code 0, 1 if a case failed (an error, or the
integrator could not go on: its metrics are NaN), 2 on bad input.
"""

EXAMPLES_ANIMATE = """\
examples:
  dualarm animate results/paper/runs/r1_adaptive.csv
  dualarm animate run.csv --out run.gif --fps 25 --speed 0.5
  dualarm animate results/two-pandas/runs/reduced_arms.csv   # a spatial run, in 3-D
"""


def _parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(
        prog="dualarm", formatter_class=fmt, epilog=EXAMPLES_MAIN,
        description="Simulate and control planar cooperative manipulation: several arms "
                    "rigidly holding one payload.")
    p.add_argument("--version", action="version", version=f"dualarm {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def study_options(sp):
        sp.add_argument("--out", metavar="DIR", help="results folder")
        sp.add_argument("--jobs", type=int, metavar="N", default=None,
                        help="parallel processes (default: one per core)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field by its key path (repeatable)")
        sp.add_argument("--dask", metavar="ADDRESS",
                        help="run the cases on a Dask cluster: a scheduler address (one you "
                             "trust: Dask moves data with pickle), or 'local' to start one (pip "
                             "install 'dualarm[dask]')")
        sp.add_argument("--no-figures", action="store_true", help="skip the figures")
        sp.add_argument("--force", action="store_true",
                        help="write into a folder that holds other files (only dualarm's own "
                             "files are ever replaced or removed)")
        sp.add_argument("--case-timeout", type=_seconds, metavar="SECONDS", default=None,
                        help="wall-clock limit of one case: past it the case stops as "
                             "timed_out (default: none)")
        sp.add_argument("--quiet", action="store_true", help="print only errors")

    rp = sub.add_parser("reproduce", formatter_class=fmt, epilog=EXAMPLES_REPRODUCE,
                        help="run the paper's experiment and write its results and figures",
                        description="Run the paper's experiment (section 5): three mass "
                                    "ratios, adaptation on and off, and the full-order "
                                    "controller.")
    study_options(rp)
    run = sub.add_parser("run", formatter_class=fmt, epilog=EXAMPLES_RUN,
                         help="run a scenario file", description="Run a scenario file.")
    run.add_argument("scenario", metavar="SCENARIO.toml")
    study_options(run)
    sc = sub.add_parser("scenario", formatter_class=fmt, epilog=EXAMPLES_SCENARIO,
                        help="show or check scenarios", description="Show or check scenarios.")
    scs = sc.add_subparsers(dest="action", metavar="ACTION")
    show = scs.add_parser("show", help="print a built-in scenario as commented TOML",
                          formatter_class=fmt, epilog=EXAMPLES_SCENARIO)
    show.add_argument("name", choices=["paper", "two-pandas", "two-generic"])
    chk = scs.add_parser("check", help="validate a scenario file", formatter_class=fmt,
                         epilog=EXAMPLES_SCENARIO)
    chk.add_argument("file", metavar="SCENARIO.toml")
    chk.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    sw = sub.add_parser("sweep", formatter_class=fmt, epilog=EXAMPLES_SWEEP,
                        help="run a parameter sweep (also: sweep plot DIR, sweep show NAME)",
                        description="Run a parameter sweep: many variations of a scenario, on "
                                    "a local process pool (default) or a Dask cluster. "
                                    "'dualarm sweep plot DIR' draws a sweep's results; "
                                    "'dualarm sweep show NAME' prints a built-in sweep file.")
    src = sw.add_mutually_exclusive_group(required=True)
    src.add_argument("file", metavar="SWEEP.toml", nargs="?", help="the sweep file")
    src.add_argument("--builtin", metavar="NAME", choices=["mass-ratio", "robustness"],
                     help="a built-in sweep: mass-ratio (the paper's ratios, 123 runs), "
                     "robustness (rate, noise, limits, model error; 432 runs)")
    sw.add_argument("--out", metavar="DIR", help="results folder (default: results/NAME)")
    sw.add_argument("--jobs", type=int, metavar="N", default=None,
                    help="local worker processes, or workers of --dask local (default: one "
                         "per core)")
    sw.add_argument("--dask", metavar="ADDRESS",
                    help="run on a Dask cluster: a scheduler address (one you trust: Dask "
                         "moves data with pickle), or 'local' to start one")
    sw.add_argument("--keep-runs", action="store_true",
                    help="also write each case's time series (DIR/runs/<case_id>.csv)")
    sw.add_argument("--retry-errors", action="store_true",
                    help="rerun the recorded cases whose status is 'error' or 'timed_out'")
    sw.add_argument("--case-timeout", type=_seconds, metavar="SECONDS", default=None,
                    help="wall-clock limit of one case: past it the case is recorded as "
                         "timed_out (default 300; 0: none)")
    sw.add_argument("--check", action="store_true",
                    help="validate every case and say what would run; run nothing")
    sw.add_argument("--case", metavar="ID",
                    help="print the full scenario of one case (its case_id) and exit")
    sw.add_argument("--no-figures", action="store_true", help="skip the figure")
    sw.add_argument("--force", action="store_true",
                    help="write into a folder that holds other files")
    sw.add_argument("--max-cases", type=int, metavar="N", default=100_000,
                    help="refuse a sweep of more cases than this (default 100000)")
    sw.add_argument("--quiet", action="store_true", help="print only errors")
    an = sub.add_parser("animate", formatter_class=fmt, epilog=EXAMPLES_ANIMATE,
                        help="animate a run CSV as a GIF",
                        description="Animate a run: arms and payload moving, the desired "
                                    "payload pose ghosted. A spatial run's CSV (from "
                                    "runs/ of a spatial results folder) is drawn in 3-D, "
                                    "its arms from the folder's scenario.toml.")
    an.add_argument("csv", metavar="RUN.csv")
    an.add_argument("--out", metavar="FILE.gif", help="output (default: RUN.gif)")
    an.add_argument("--fps", type=int, default=20, help="frames per second (default 20)")
    an.add_argument("--speed", type=float, default=1.0,
                    help="playback speed relative to real time (default 1)")
    return p


def _sweep_aux_parser(action: str) -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    if action == "plot":
        p = argparse.ArgumentParser(
            prog="dualarm sweep plot", formatter_class=fmt, epilog=EXAMPLES_SWEEP,
            description="Draw a sweep's metrics against one swept field (a curve per "
                        "controller, with the fixed/adaptive improvement factor) or two "
                        "(a heatmap per controller).")
        p.add_argument("dir", metavar="DIR", help="a sweep's results folder")
        p.add_argument("--x", metavar="KEY", help="swept field on the x axis (default: the "
                                                  "first numeric axis)")
        p.add_argument("--y", metavar="KEY", help="second swept field: draw heatmaps")
        p.add_argument("--metric", metavar="NAME",
                       help="rms_x, rms_y, rms_theta, max_x, max_y, max_theta, t_end or "
                            "wall_time (default: the RMS errors; heatmap: rms_x)")
        p.add_argument("--where", action="append", default=[], metavar="KEY=VALUE",
                       help="keep only rows with this value (repeatable)")
        p.add_argument("--out", metavar="FILE", help="output stem or .png/.pdf file (default: "
                                                     "DIR/figures/sweep[-X[-Y]])")
        return p
    p = argparse.ArgumentParser(prog="dualarm sweep show", formatter_class=fmt,
                                epilog=EXAMPLES_SWEEP, description="Print a built-in sweep file.")
    p.add_argument("name", choices=["mass-ratio", "robustness"])
    return p


def _sweep(args) -> int:
    from .study import sweep as swp
    from .study.spatial_sweep import is_spatial_sweep

    if args.jobs is not None and args.jobs < 1:
        raise DualarmError(f"--jobs must be >= 1, got {args.jobs}")
    if args.file and is_spatial_sweep(args.file):
        return _spatial_sweep(args)
    if args.max_cases < 1:
        raise DualarmError(f"--max-cases must be >= 1, got {args.max_cases}")
    sweep = swp.builtin_sweep(args.builtin) if args.builtin else swp.load_sweep(
        args.file, max_cases=args.max_cases)
    out = Path(args.out) if args.out else _default_out(args, sweep.name, "sweep")
    if args.case:
        cases = swp.expand_sweep(sweep, check=False)
        hit = [c for c in cases if c.id == args.case]
        if not hit:
            raise DualarmError(f"no case {args.case} in this sweep ({len(cases)} cases; ids are "
                               "the case_id column of sweep.csv)")
        from .study.scenario import to_toml

        c = hit[0]
        scn = swp.case_scenario(sweep.point_scenario(c.values), c.ratio, c.controller)
        sys.stdout.write(to_toml(scn, header=f"case {c.id} of sweep '{sweep.name}' (point "
                                             f"{c.point}); run it with: dualarm run FILE.toml"))
        return 0
    if args.check:
        cases = swp.expand_sweep(sweep)
        recorded = swp.recorded_case_ids(out)
        n_done = sum(c.id in recorded for c in cases)
        print(f"{args.file or args.builtin}: ok, {sweep.n_points} point(s), {len(cases)} "
              f"case(s); {n_done} already recorded in {out}/, {len(cases) - n_done} to run")
        return 0
    # the figure's PNG and PDF: drawn by the two processes `main` started
    # (`_figure_processes`), if it did
    return _run_sweep(args, sweep, out, args.figure_processes)


def _run_sweep(args, sweep, out: Path, workers) -> int:
    """`_sweep`'s run and its default figure (drawn by ``workers``, if any)."""
    from .study import sweep as swp
    from .study.build import nonphysical_note

    notes = [f"note: {n}" for n in (nonphysical_note(sweep.base),) if n]

    def log(message: str) -> None:  # the note comes after the check, with the first message
        while notes:
            _say(args, notes.pop())
        _say(args, message)

    progress = None if args.quiet else (lambda n, r: swp.Progress(n, r))
    res = swp.run_sweep(sweep, out, jobs=args.jobs, dask=args.dask, keep_runs=args.keep_runs,
                        retry_errors=args.retry_errors, force=args.force,
                        case_timeout=swp.CASE_TIMEOUT if args.case_timeout is None
                        else args.case_timeout or None, progress=progress,
                        command=shlex.join(["dualarm", *sys.argv[1:]]), log=log,
                        busy=_busy(args))
    counts = ", ".join(f"{n} {s}" for s, n in sorted(res.counts.items()))
    if res.interrupted:
        _stop_listening()
        print(f"dualarm: interrupted: {res.n_resumed + res.n_run} of {res.n_cases} cases are "
              f"recorded in {out / swp.TABLE}; rerun the same command to resume",
              file=sys.stderr)
        return 130
    _say(args, f"sweep '{sweep.name}': {res.n_cases} cases ({counts}); ran {res.n_run} in "
               f"{res.wall_time:.1f} s, {res.n_resumed} resumed -> {out / swp.TABLE}")
    if not args.no_figures:
        from .study.labels import labelled_axes

        manifest = swp.read_manifest(out)
        axes = labelled_axes(manifest["axes"])
        table = swp.read_table(out / swp.TABLE)
        try:
            with _busy(args)("drawing the sweep figure"):
                paths = _default_sweep_figures(out, manifest, table, axes, workers)
            _say(args, f"figure{'s' if len(paths) > 2 else ''}: "
                       f"{', '.join(paths[:max(1, len(paths) // 2)])}")
        except DualarmError as exc:
            _say(args, f"no default figure ({exc}); draw one with: dualarm sweep plot {out} ...")
    if res.n_errors:
        print(f"dualarm: error: {res.n_errors} case(s) failed; their messages are in the "
              f"message column of {out / swp.TABLE}", file=sys.stderr)
        return 1
    return 0


def _default_sweep_figures(folder: Path, manifest: dict, table: dict, axes: list[dict],
                           pool) -> list[str]:
    """A sweep folder's default figures (PNGs first): a one-at-a-time sweep's one per
    ratio, any other's `write_sweep_figure` in ``figures/sweep``."""
    if manifest.get("combine") == "each":
        from .plotting.each import write_each_figures

        return write_each_figures(folder / "figures", table, axes, pool=pool)
    stem = folder / "figures" / "sweep"
    if getattr(pool, "n_workers", 1) >= 2:
        # both formats drawn by the figure processes, the job named by its module and
        # function: this process does not import matplotlib (0.18 s) to send it, and
        # the figure processes not the registry (and numba) to draw it
        from .control.registry import presentation
        from .study.executors import call_named

        jobs = [pool.apply_async(call_named, ("dualarm.plotting", "save_sweep_format",
                                              (stem, table, axes, ext, presentation())))
                for ext in ("png", "pdf")]
        return [str(job.get()) for job in jobs]
    from .plotting import write_sweep_figure

    return write_sweep_figure(stem, table, axes, pool=pool)


def _sweep_plot(args) -> int:
    from .plotting import write_sweep_figure
    from .study import sweep as swp
    from .study.labels import labelled_axes

    d = Path(args.dir)
    where = []
    for w in args.where:
        if "=" not in w:
            raise DualarmError(f"--where needs KEY=VALUE, got {w!r}")
        k, _, v = w.partition("=")
        where.append((k.strip(), v.strip()))
    stem = None
    if args.out:
        stem = Path(args.out)
        stem = stem.with_suffix("") if stem.suffix in (".png", ".pdf") else stem
    from .study.spatial_sweep import is_spatial_sweep_folder, plot_folder

    if is_spatial_sweep_folder(d):
        if args.y:
            raise DualarmError("--y: a spatial sweep's figure draws its metrics against one "
                               "swept key (--x), a line per controller and other key value")
        paths = plot_folder(d, x=args.x, metric=args.metric, where=where, stem=stem)
        print(f"wrote {', '.join(paths)}", file=sys.stderr)
        return 0
    manifest = swp.read_manifest(d)
    if stem is None:
        parts = ["sweep", *(k.replace("[", "").replace("]", "") for k in (args.x, args.y) if k)]
        stem = d / "figures" / "-".join(parts)
    from .study.executors import figure_pool

    table = swp.read_table(d / swp.TABLE)
    each = manifest.get("combine") == "each" and not (args.x or args.y or args.metric or where
                                                       or args.out)
    axes = labelled_axes(manifest["axes"])
    with figure_pool(1) if (os.cpu_count() or 1) > 1 else contextlib.nullcontext(None) as pool:
        if each:  # one-at-a-time: its own figures, one per ratio
            paths = _default_sweep_figures(d, manifest, table, axes, pool)
        else:
            paths = write_sweep_figure(stem, table, axes, pool=pool, x=args.x, y=args.y,
                                       metric=args.metric, where=where)
    print(f"wrote {', '.join(paths)}", file=sys.stderr)
    return 0


def _stop_listening() -> None:
    """After an interruption has been handled, a further Ctrl-C while the process
    exits changes nothing (and must not end it with a traceback)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _busy(args):
    """``busy(text)``: a spinner with the elapsed time while text is being done
    (`executors.Busy`), or nothing with ``--quiet``."""
    if getattr(args, "quiet", False):
        import contextlib

        return lambda text: contextlib.nullcontext()
    from .study.executors import Busy

    return Busy


def _seconds(text: str) -> float:
    """A ``--case-timeout`` value: seconds >= 0 (0: no limit)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (0 <= value < math.inf):
        raise argparse.ArgumentTypeError(f"expected seconds >= 0 (0: no limit), got {text!r}")
    return value


def _say(args, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr, flush=True)


def _default_out(args, name: str, what: str) -> Path:
    """``results/<name>``, the name made a safe single folder name (said when changed)."""
    from .study.folder import safe_name

    safe = safe_name(name, what)
    if safe != name:
        _say(args, f"note: the {what} name {name!r} is not a safe folder name; writing to "
                   f"results/{safe}/ (choose the folder with --out)")
    return Path("results") / safe


def _spatial_file(path: str) -> bool:
    """Whether a scenario file is a spatial one (it has an ``[[arms]]`` array); a file
    that cannot be read or parsed is left to the planar loader's messages."""
    import tomllib

    from .study.spatial import is_spatial

    try:
        return is_spatial(tomllib.loads(Path(path).read_text(encoding="utf-8")))
    except (OSError, ValueError):
        return False


def _spatial_sweep(args) -> int:
    """``dualarm sweep`` on a sweep of a spatial scenario (`dualarm.study.spatial_sweep`)."""
    _end_figure_processes(args)
    from .study.spatial_sweep import load_spatial_sweep, run_spatial_sweep

    for flag, given in (("--case", args.case),
                        ("--keep-runs", args.keep_runs), ("--retry-errors", args.retry_errors),
                        ("--case-timeout", args.case_timeout is not None)):
        if given:
            raise DualarmError(f"{flag}: not for a sweep of a spatial scenario (its points "
                               "run as `dualarm run` runs them, each run's samples kept)")
    sweep = load_spatial_sweep(args.file)
    out = Path(args.out) if args.out else _default_out(args, sweep.name, "sweep")
    if args.check:
        from .study.spatial import check_spatial, runs_of

        for spec in sweep.specs:
            check_spatial(spec)
        n = sum(len(runs_of(spec)) for spec in sweep.specs)
        print(f"{args.file}: ok, spatial: {len(sweep.specs)} point(s), {n} run(s)")
        return 0
    t0 = time.perf_counter()
    rows = run_spatial_sweep(sweep, out, jobs=args.jobs, dask=args.dask, force=args.force,
                             quiet=args.quiet)
    if not args.no_figures:
        from .study.spatial_sweep import plot_folder

        plot_folder(out)
    if not args.quiet:
        print((out / "sweep.md").read_text(encoding="utf-8"), end="")
        print(f"wrote {out}/ (sweep.csv, sweep.md, points/, "
              f"{'' if args.no_figures else 'figures/, '}spatial_sweep.json) in "
              f"{time.perf_counter() - t0:.1f} s")
    return 0 if all(r["status"] == "completed" for r in rows) else 1


def _spatial(args) -> int:
    """``dualarm run`` on a spatial scenario (`dualarm.study.spatial`)."""
    _end_figure_processes(args)
    from .study.spatial import load_spatial, run_spatial

    if args.jobs is not None and args.jobs < 1:
        raise DualarmError(f"--jobs must be >= 1, got {args.jobs}")
    spec = load_spatial(args.scenario, args.set)
    out = Path(args.out) if args.out else _default_out(args, spec.name, "scenario")
    t0 = time.perf_counter()
    rows = run_spatial(spec, out, jobs=args.jobs, force=args.force,
                       figures=not args.no_figures, quiet=args.quiet, dask=args.dask)
    if not args.quiet:
        print((out / "summary.md").read_text(encoding="utf-8"), end="")
        print(f"wrote {out}/ (summary.csv, summary.md, runs/, "
              f"{'' if args.no_figures else 'figures/, '}spatial.json) in "
              f"{time.perf_counter() - t0:.1f} s")
    return 0 if all(r["status"] == "completed" for r in rows) else 1


def _study(args, scn: dict, default_name: str) -> int:
    from .sim.guard import RunStatus
    from .study import build, executors, runner
    from .study.scenario import apply_set

    for s in args.set:
        scn = apply_set(scn, s)
    if args.jobs is not None and args.jobs < 1:
        raise DualarmError(f"--jobs must be >= 1, got {args.jobs}")
    out = Path(args.out) if args.out else _default_out(args, default_name, "scenario")
    note = build.nonphysical_note(scn)
    if note:
        _say(args, f"note: {note}")

    bar: list = []

    def progress(i, n, o):
        m = o.metrics
        rms = ", ".join("nan" if m[k] != m[k] else f"{m[k]:.1e}"
                        for k in ("rms_x", "rms_y", "rms_theta"))
        if not bar:
            bar.append(executors.Progress(n))
        bar[0].update(o.status, f"[{i}/{n}] {o.case.id:16s} {o.status:10s} t_end "
                                f"{o.t_end:5.2f} s  rms ({rms})  {o.wall_time:.2f} s")

    t0 = time.perf_counter()
    try:
        study = runner.run_study(
            scn, out, jobs=args.jobs, dask=args.dask, figures=not args.no_figures,
            force=args.force, case_timeout=args.case_timeout or None,
            progress=None if args.quiet else progress,
            command=shlex.join(["dualarm", *sys.argv[1:]]), log=lambda m: _say(args, m),
            busy=_busy(args), figure_processes=args.figure_processes)
    finally:
        if bar:
            bar[0].close()
    if study.interrupted:
        _stop_listening()
        print(f"dualarm: interrupted: {len(study.outcomes)} of {study.n_cases} cases finished "
              f"and are kept in {out}/ (runs/, summary.csv; manifest.json says complete: "
              "false); rerun the same command to run them all"
              + (f"; the previous study is kept in {study.previous}/ until then"
                 if study.previous else ""), file=sys.stderr)
        return 130
    stopped = [o for o in study.outcomes if o.status != RunStatus.COMPLETED]
    _say(args, f"wrote {len(study.files)} files to {out}/ in {time.perf_counter() - t0:.1f} s "
               f"(summary.md, summary.csv, runs/, figures/, scenario.toml, manifest.json)"
               + (f"; {len(stopped)} case(s) stopped early, see summary.md" if stopped else ""))
    if study.n_errors:
        bad = [o for o in study.outcomes if not RunStatus(o.status).measured]
        print(f"dualarm: error: {len(bad)} case(s) failed: "
              + "; ".join(f"{o.case.id}: {o.message}" for o in bad), file=sys.stderr)
        return 1
    return 0


def _animate(args) -> int:
    from .plotting import animate
    from .sim.closedloop import ClosedLoopResult

    src = Path(args.csv)
    if not src.is_file():
        raise DualarmError(f"{src}: no such file")
    if not (args.fps > 0 and args.speed > 0):
        raise DualarmError("--fps and --speed must be > 0")
    out = Path(args.out) if args.out else src.with_suffix(".gif")
    from .study.spatial import animate_spatial_run, is_spatial_run, run_scenario

    if is_spatial_run(src):
        run_scenario(src)  # the arms come from the folder's scenario: there must be one
        with _busy(args)(f"writing {out}"):
            animate_spatial_run(src, out, fps=args.fps, speed=args.speed)
        print(f"wrote {out}", file=sys.stderr)
        return 0
    res = ClosedLoopResult.from_csv(src)
    with _busy(args)(f"writing {out}"):
        animate(res, out, fps=args.fps, speed=args.speed)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dualarm`` command; returns the exit code."""
    parser = _parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if len(argv) >= 2 and argv[0] == "sweep" and argv[1] in ("plot", "show"):
        aux = _sweep_aux_parser(argv[1])
        args = aux.parse_args(argv[2:])
        args.command = f"sweep-{argv[1]}"
    else:
        args = parser.parse_args(argv)
    warnings.simplefilter("ignore", category=DeprecationWarning)
    from .errors import NonPhysicalParameterWarning

    warnings.simplefilter("ignore", NonPhysicalParameterWarning)  # said once as a note
    try:
        with _figure_processes(args) as args.figure_processes:
            return _command(args, parser)
    except (DualarmError, ValueError, OSError) as exc:
        print(f"dualarm: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _stop_listening()
        print("dualarm: interrupted; finished runs are kept", file=sys.stderr)
        return 130


def _command(args, parser) -> int:
    """`main`'s dispatch of a parsed command line to the command; returns the exit code."""
    if args.command == "reproduce":
        from .study.scenario import paper_scenario

        return _study(args, paper_scenario(), "paper")
    if args.command == "run":
        from .study.scenario import load_scenario

        if _spatial_file(args.scenario):
            return _spatial(args)
        scn = load_scenario(args.scenario)
        return _study(args, scn, scn["scenario"]["name"])
    if args.command == "scenario":
        from .study.scenario import apply_set, load_scenario, paper_scenario, to_toml

        if args.action == "show" and args.name != "paper":
            from .study.spatial import SPATIAL_BUILTINS

            sys.stdout.write(SPATIAL_BUILTINS[args.name])
            return 0
        if args.action == "check" and _spatial_file(args.file):
            from .study.spatial import check_spatial, load_spatial

            spec = load_spatial(args.file, args.set)
            b = check_spatial(spec)
            print(f"{args.file}: ok, spatial: {len(b.plant.arms)} arms "
                  f"({', '.join(f'{a.name} {a.n} joints' for a in b.plant.arms)}), "
                  f"controllers {', '.join(spec.data['controllers']['run'])}")
            return 0
        if args.action == "show":
            sys.stdout.write(to_toml(paper_scenario(), header=(
                "The paper's experiment as a dualarm scenario (dualarm scenario show "
                "paper).\nEdit and run it with: dualarm run FILE.toml\n"
                "Every field, its unit and default: docs/scenario.md")))
            return 0
        if args.action == "check":
            from .study.build import check_scenario

            scn = load_scenario(args.file)
            for s in args.set:
                scn = apply_set(scn, s)
            cases = check_scenario(scn)
            print(f"{args.file}: ok, {len(cases)} case(s): "
                  + ", ".join(c.id for c in cases))
            return 0
        parser.parse_args(["scenario", "--help"])
    if args.command == "animate":
        return _animate(args)
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "sweep-plot":
        return _sweep_plot(args)
    if args.command == "sweep-show":
        from .study.sweep import BUILTIN_SWEEPS

        # a copy to edit gets its own name, so that it does not resume into the
        # built-in's results folder
        mine = f"my-{args.name}"
        text = BUILTIN_SWEEPS[args.name].replace(f'name = "{args.name}"', f'name = "{mine}"')
        sys.stdout.write(f"# A copy of the built-in sweep '{args.name}', renamed '{mine}': "
                         f"its results go to results/{mine}\n# (edit the name, or choose "
                         f"the folder with --out).\n{text}")
        return 0
    parser.print_help(sys.stderr)
    return 2


def _figure_processes(args):
    """Two processes that draw a planar study's or sweep's figures
    (`dualarm.study.executors.FigureWorkers`), as a context manager, or None's.

    They start now, before this process imports numba and the kernels (0.5-0.7 s),
    and import matplotlib on the core those imports leave idle; what they draw needs
    neither (`dualarm.sim.record.FigureRun`). Not for the commands that draw in this
    process (``--jobs 1``, one core, ``--dask`` for a study) or draw nothing; a
    spatial scenario's or sweep's path ends them (`_end_figure_processes`).
    """
    draws = (args.command in ("reproduce", "run") and args.dask is None
             or args.command == "sweep" and not (args.check or args.case))
    if not draws or args.no_figures or args.jobs == 1 or (os.cpu_count() or 1) < 2:
        return contextlib.nullcontext(None)
    from .study.executors import figure_workers

    return figure_workers(2)


def _end_figure_processes(args) -> None:
    """End `_figure_processes` that this command does not use (a spatial one's)."""
    if getattr(args, "figure_processes", None) is not None:
        args.figure_processes.close(kill=True)
        args.figure_processes = None

#: The environment variables that set the BLAS libraries' threads (`run` sets them to 1).
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def run() -> None:
    """The ``dualarm`` command and ``python -m dualarm``: `main`, and its exit code.

    After a command that succeeded, the process ends without Python's interpreter
    teardown, which frees every module and object one by one: numba's, LLVM's and
    matplotlib's took 0.1-0.2 s of a 2-s ``dualarm reproduce`` here. By then every
    file is written and closed (atomically) and the worker processes have been
    joined; the ``atexit`` handlers run here first (and are cleared), then the output
    streams are flushed. Any other exit (an error, Ctrl-C, a thread still running) is
    Python's usual one.

    The command, and the worker processes it starts, use one BLAS thread unless the
    environment says otherwise (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``,
    ``MKL_NUM_THREADS``; as Dask's workers do): dualarm's matrices are 3x3 to 14x14 and
    a study runs one case per core, so more threads only compete for the cores
    (OpenBLAS's, numpy's and scipy's, spun for 0.2 CPU-s of a 1.5-s sweep here).
    """
    for var in BLAS_THREADS:  # read when numpy loads: main imports it
        os.environ.setdefault(var, "1")
    code = main()
    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)  # (CPython's)
    if code == 0 and run_exitfuncs is not None and all(
            t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        run_exitfuncs()
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError):  # a closed pipe: Python's exit says so
            sys.exit(code)
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
