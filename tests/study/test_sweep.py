"""Sweeps: sweep files, expansion and hashing, local pool against Dask, resume after
interruption, failures recorded, the results table, the command line and figures."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dualarm as da
from dualarm import cli
from dualarm.sim.closedloop import ClosedLoopResult
from dualarm.study import executors
from dualarm.study import runner as experiments
from dualarm.study import sweep as swp
from dualarm.study import sweepfile as sf
from dualarm.study.build import Case
from dualarm.study.runner import METRICS, error_metrics, run_case
from dualarm.study.scenario import paper_scenario, parse_scenario

ROOT = Path(__file__).parents[2]

#: 12 short cases: 3 ratios x 2 gains x 2 controllers, 0.3 s each.
SMALL = """\
[sweep]
name = "small"
base = "paper"

[sweep.set]
"cases.controllers" = ["adaptive", "fixed"]
"cases.t_final" = 0.3

[[axis]]
key = "cases.ratios"
range = { start = 0.2, stop = 5.0, num = 3, scale = "log" }

[[axis]]
key = "controller.lam"
values = [3.0, 6.0]
"""


def small(text: str = SMALL, **replace) -> swp.Sweep:
    for a, b in replace.items():
        text = text.replace(a, b)
    return swp.parse_sweep(text, "small")


def rows(out: Path) -> list[dict]:
    with open(out / swp.TABLE, newline="") as fh:
        return list(csv.DictReader(fh))


def without_wall_time(table: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in table]


def dualarm(*args, **kw):
    return subprocess.run([sys.executable, "-m", "dualarm", *args], capture_output=True,
                          text=True, timeout=600, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small sweep, uninterrupted, in one process."""
    out = tmp_path_factory.mktemp("ref") / "small"
    res = swp.run_sweep(small(), out, jobs=1)
    assert res.complete and res.n_run == 12
    return out


# ---------------------------------------------------------------------------
# sweep files and expansion


def test_builtin_mass_ratio_sweep():
    sw = swp.builtin_sweep("mass-ratio")
    (axis,) = sw.axes
    assert axis.key == "cases.ratios" and axis.scale == "log" and len(axis.values) >= 40
    assert axis.values[0] == 0.05 and axis.values[-1] == 20.0
    assert np.allclose(np.diff(np.log(axis.values)), np.log(400) / 40)
    cases = swp.expand_sweep(sw, check=False)
    assert len(cases) == 3 * len(axis.values)
    assert {c.controller for c in cases} == {"adaptive", "fixed", "full"}
    # the paper's other settings are unchanged, Gamma follows the ratio rule
    scn = sw.point_scenario((axis.values[0],))
    assert scn["controller"]["gamma_scaling"] == "faster"
    assert scn["trajectory"] == paper_scenario()["trajectory"]
    # the shown sweep file is the one that runs
    assert swp.parse_sweep(swp.BUILTIN_SWEEPS["mass-ratio"]).to_toml() == sw.to_toml()


def test_grid_zip_and_point_scenarios():
    grid = small()
    assert grid.n_points == 6
    pts = list(grid.points())
    assert pts[0] == (0.2, 3.0) and pts[1] == (0.2, 6.0)  # the last axis fastest
    scn = grid.point_scenario(pts[3])
    assert scn["cases"]["ratios"] == [1.0] and scn["controller"]["lam"] == 6.0
    zipped = small(**{'name = "small"': 'name = "small"\ncombine = "zip"',
                      "num = 3,": "num = 2,"})
    assert zipped.n_points == 2 and list(zipped.points()) == [(0.2, 3.0), (5.0, 6.0)]
    cases = swp.expand_sweep(grid)
    assert len(cases) == 12 and len({c.id for c in cases}) == 12
    assert [c.point for c in cases[:4]] == [0, 0, 1, 1]


def test_random_axis_is_seeded_and_bounded():
    text = SMALL.replace('values = [3.0, 6.0]', 'random = { distribution = "loguniform", '
                         'low = 2.0, high = 8.0, num = 5, seed = 7 }')
    a, b = small(text).axes[1], small(text).axes[1]
    assert a.values == b.values and len(a.values) == 5 and a.scale == "log"
    assert all(2.0 <= v <= 8.0 for v in a.values)
    other = small(text.replace("seed = 7", "seed = 8")).axes[1]
    assert other.values != a.values
    normal = small(text.replace('"loguniform", low = 2.0, high = 8.0',
                                '"normal", mean = 5.0, std = 0.5')).axes[1]
    assert abs(np.mean(normal.values) - 5.0) < 1.0


def test_case_id_is_a_content_hash_of_the_full_scenario():
    scn = small().point_scenario((1.0, 3.0))
    base = swp.case_id(swp.case_scenario(scn, 1.0, "adaptive"))
    assert base == swp.case_id(swp.case_scenario(scn, 1.0, "adaptive"))
    renamed = json.loads(json.dumps(scn))
    renamed["scenario"]["name"] = "other"
    assert swp.case_id(swp.case_scenario(renamed, 1.0, "adaptive")) == base
    changed = json.loads(json.dumps(scn))
    changed["integrator"]["rtol"] = 1e-8
    assert swp.case_id(swp.case_scenario(changed, 1.0, "adaptive")) != base
    assert swp.case_id(swp.case_scenario(scn, 1.0, "fixed")) != base


BAD = [
    # (replace this, with this) in SMALL -> the message names the place
    ('key = "controller.lam"', 'key = "controller.lambda"',
     "sweep: axis[1] 'controller.lambda': not a scenario field"),
    ("values = [3.0, 6.0]", "values = []", "axis[1] 'controller.lam': values must be a non-empty"),
    ("values = [3.0, 6.0]", 'values = [3.0, "fast"]',
     "axis[1] 'controller.lam': value 'fast': scenario: controller.lam: must be a number"),
    ("values = [3.0, 6.0]", "values = [3.0, -1.0]",
     "axis[1] 'controller.lam': value -1.0: scenario: controller.lam: must be > 0"),
    ("values = [3.0, 6.0]", "values = [3.0, 3.0]", "axis[1] 'controller.lam': lists a value twice"),
    ("num = 3, scale", "num = 0, scale", "axis[0] 'cases.ratios' range.num: must be > 0"),
    ("start = 0.2", "start = -0.2", "axis[0] 'cases.ratios' range: a log range needs start, stop"),
    ("values = [3.0, 6.0]", 'random = { distribution = "uniform", low = 1.0, high = 2.0, num = 3 }',
     "axis[1] 'controller.lam' random: missing seed"),
    ("values = [3.0, 6.0]", "values = [3.0]\nrange = { start = 1, stop = 2, num = 2 }",
     "axis[1] 'controller.lam': needs exactly one of values"),
    ('base = "paper"', 'base = "missing.toml"', "sweep.base: scenario: cannot read"),
    ('base = "paper"', 'base = "paper"\ncombine = "outer"',
     "sweep.combine: must be one of grid, zip, each"),
    ('base = "paper"', 'base = "paper"\ncombine = "zip"',
     "sweep.combine: 'zip' needs axes of equal length, got 'cases.ratios' 3, 'controller.lam' 2"),
    ('"cases.t_final" = 0.3', '"cases.t_final" = "soon"',
     "sweep.set 'cases.t_final': scenario: cases.t_final: must be a number"),
    ('key = "controller.lam"', 'key = "cases.ratios"', "axis 'cases.ratios': is swept twice"),
    ("[[axis]]\nkey = \"controller.lam\"", "[[axes]]\nkey = \"controller.lam\"",
     "unknown key 'axes'"),
    ("[sweep]", "[sweep", "is not valid TOML"),
    # every value is valid on its own, but the point makes an unreachable start
    ('key = "controller.lam"\nvalues = [3.0, 6.0]',
     'key = "trajectory.start[0]"\nvalues = [0.6, 1.9]',
     "sweep: point 1 (cases.ratios = 0.2, trajectory.start[0] = 1.9): makes an invalid "
     "scenario: scenario: trajectory.start:"),
]


@pytest.mark.parametrize("old, new, expected", BAD, ids=[e[2][:40] for e in BAD])
def test_bad_sweep_files_give_one_line_naming_the_axis_and_run_nothing(tmp_path, capsys,
                                                                       old, new, expected):
    assert old in SMALL
    f = tmp_path / "bad.toml"
    f.write_text(SMALL.replace(old, new, 1))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dualarm: error: sweep") and expected in err, err
    assert "\n" not in err and "Traceback" not in err
    assert not out.exists()


# ---------------------------------------------------------------------------
# running, the table, resume


def test_table_rows_hold_the_swept_fields_and_the_study_metrics(reference):
    table = rows(reference)
    cases = swp.expand_sweep(small())
    assert [r["case_id"] for r in table] == [c.id for c in cases]  # case order, once each
    assert list(table[0]) == swp.table_columns(small())
    sw = small()
    for r, c in zip(table, cases, strict=True):
        assert float(r["cases.ratios"]) == float(r["ratio"]) == c.ratio
        assert float(r["controller.lam"]) == c.values[1]
        assert r["status"] == "completed" and float(r["t_end"]) == 0.3
    # a row equals the study's run of that case, bit for bit
    c = cases[5]
    scn = swp.case_scenario(sw.point_scenario(c.values), c.ratio, c.controller)
    o = run_case(scn, Case(c.ratio, c.controller))
    for m in METRICS:
        assert float(table[5][m]) == o.metrics[m]
    manifest = json.loads((reference / swp.MANIFEST).read_text())
    assert manifest["complete"] and manifest["n_cases"] == 12
    assert [a["scale"] for a in manifest["axes"]] == ["log", "linear"]
    assert parse_scenario((reference / "base.toml").read_text())["cases"]["t_final"] == 0.3
    assert swp.parse_sweep((reference / "sweep.toml").read_text()).to_toml() == sw.to_toml()


@pytest.mark.slow
def test_local_pool_and_dask_local_cluster_give_identical_tables(tmp_path, reference):
    pytest.importorskip("distributed")
    local = tmp_path / "local"
    res = swp.run_sweep(small(), local, jobs=2)
    assert res.complete and res.n_run == 12
    dask = tmp_path / "dask"
    res = swp.run_sweep(small(), dask, jobs=2, dask="local")
    assert res.complete and res.n_run == 12
    ref = without_wall_time(rows(reference))
    assert without_wall_time(rows(local)) == ref
    assert without_wall_time(rows(dask)) == ref


@pytest.mark.slow
def test_sweep_on_an_existing_dask_cluster_by_its_address(tmp_path, reference):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None,
                                  processes=True) as cluster:
        out = tmp_path / "remote"
        res = swp.run_sweep(small(), out, dask=cluster.scheduler_address, keep_runs=True)
    assert res.complete and res.n_run == 12
    assert without_wall_time(rows(out)) == without_wall_time(rows(reference))
    # the time series come back to the client, which writes them
    assert len(list((out / "runs").glob("*.csv"))) == 12


def test_interrupted_sweep_resumes_with_only_the_missing_cases(tmp_path, monkeypatch, reference):
    calls = []
    real = swp.run_sweep_case

    def interrupt_after_four(scn, *rest):
        if len(calls) == 4:
            raise KeyboardInterrupt
        calls.append(swp.case_id(scn))
        return real(scn, *rest)

    monkeypatch.setattr(swp, "run_sweep_case", interrupt_after_four)
    out = tmp_path / "s"
    res = swp.run_sweep(small(), out, jobs=1)
    assert res.interrupted and len(rows(out)) == 4
    assert not json.loads((out / swp.MANIFEST).read_text())["complete"]
    # rerun: only the 8 missing cases run, each case ends up exactly once
    calls.clear()
    monkeypatch.setattr(swp, "run_sweep_case", lambda scn, *rest: (calls.append(
        swp.case_id(scn)), real(scn, *rest))[1])
    res = swp.run_sweep(small(), out, jobs=1)
    assert res.complete and res.n_resumed == 4 and res.n_run == 8 and len(calls) == 8
    assert not set(calls) & {r["case_id"] for r in rows(reference)[:4]}
    assert without_wall_time(rows(out)) == without_wall_time(rows(reference))
    # a third run has nothing to do
    calls.clear()
    res = swp.run_sweep(small(), out, jobs=1)
    assert res.n_run == 0 and res.n_resumed == 12 and calls == []


def _wait_rows(path: Path, n: int, proc, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            if path.read_text().count("\n") >= n + 1:
                return
        except FileNotFoundError:
            pass
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before it could be interrupted: {proc.stderr.read()}")
        time.sleep(0.005)
    pytest.fail("no rows appeared")


SLOW = SMALL.replace('"cases.t_final" = 0.3', '"cases.t_final" = 3.0')


@pytest.mark.slow
@pytest.mark.parametrize("sig, extra", [(signal.SIGKILL, []), (signal.SIGINT, []),
                                        (signal.SIGINT, ["--dask", "local"])],
                         ids=["killed", "ctrl-c", "ctrl-c-dask"])
def test_killed_or_ctrl_c_sweep_keeps_finished_cases_and_resumes(tmp_path, sig, extra):
    if extra:
        pytest.importorskip("distributed")
    f = tmp_path / "slow.toml"
    f.write_text(SLOW)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "dualarm", "sweep", str(f), "--out", str(out),
                             "--jobs", "2", "--no-figures", *extra], stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        _wait_rows(out / swp.TABLE, 2, proc)
        os.killpg(proc.pid, sig)  # like Ctrl-C in a terminal: the whole process group
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    kept = rows(out)
    assert 2 <= len(kept) < 12
    assert all(r["status"] == "completed" for r in kept)
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        assert "interrupted" in err and "rerun the same command to resume" in err
        assert "Traceback" not in err  # the workers leave Ctrl-C to the sweep
    # a torn last line (a crash in mid-write) is dropped on resume
    with open(out / swp.TABLE, "a") as fh:
        fh.write("deadbeefdeadbeef,3,1.0,")
    done = {r["case_id"] for r in kept}
    proc = dualarm("sweep", str(f), "--out", str(out), "--jobs", "2", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    assert f"{len(kept)} already recorded, {12 - len(kept)} to run" in proc.stderr
    final = rows(out)
    assert sorted(r["case_id"] for r in final) == sorted(c.id for c in
                                                          swp.expand_sweep(small(SLOW)))
    assert {r["case_id"]: r for r in final if r["case_id"] in done} == \
        {r["case_id"]: r for r in kept}  # the finished cases were not run again


def test_uninterrupted_slow_sweep_equals_the_resumed_one(tmp_path):
    """The resumed table of the test above equals an uninterrupted run (metrics)."""
    a = swp.run_sweep(small(SLOW), tmp_path / "a", jobs=2)
    assert a.complete
    b_dir = tmp_path / "b"
    calls = []
    res = swp.run_sweep(small(SLOW), b_dir, jobs=1,
                        progress=lambda n, r: _Stop(n, calls))
    assert res.interrupted
    swp.run_sweep(small(SLOW), b_dir, jobs=2)
    assert without_wall_time(rows(b_dir)) == without_wall_time(rows(tmp_path / "a"))


class _Stop(swp.Progress):
    """A progress bar that presses Ctrl-C after three cases."""

    def __init__(self, total, calls):
        super().__init__(total, stream=open(os.devnull, "w"))
        self.calls = calls

    def update(self, status):
        super().update(status)
        if self.done == 3:
            raise KeyboardInterrupt


def test_a_failing_case_is_recorded_and_the_others_finish(tmp_path, monkeypatch):
    real = experiments.simulate_tracking

    def broken(system, controller, trajectory, **kw):
        if system.payload.mass == 1.0 and not controller.adapt:  # ratio 1, fixed
            raise RuntimeError("injected failure in the controller")
        return real(system, controller, trajectory, **kw)

    monkeypatch.setattr(experiments, "simulate_tracking", broken)
    out = tmp_path / "s"
    res = swp.run_sweep(small(), out, jobs=2)  # forked workers inherit the patch
    assert res.complete and res.counts == {"completed": 10, "error": 2}
    bad = [r for r in rows(out) if r["status"] == "error"]
    assert len(bad) == 2 and all(r["ratio"] == "1.0" and r["controller"] == "fixed" for r in bad)
    assert all(r["message"] == "RuntimeError: injected failure in the controller" for r in bad)
    assert all(math.isnan(float(r["rms_x"])) for r in bad)
    # recorded errors count as done; --retry-errors reruns exactly them
    monkeypatch.setattr(experiments, "simulate_tracking", real)
    assert swp.run_sweep(small(), out, jobs=1).n_run == 0
    res = swp.run_sweep(small(), out, jobs=1, retry_errors=True)
    assert res.n_run == 2 and res.counts == {"completed": 12}
    assert len(rows(out)) == 12


def test_changing_the_sweep_file_reruns_exactly_the_changed_cases(tmp_path, reference):
    out = tmp_path / "s"
    swp.run_sweep(small(), out, jobs=1)
    changed = small(**{"values = [3.0, 6.0]": "values = [3.0, 9.0]"})
    res = swp.run_sweep(changed, out, jobs=1)
    assert res.n_resumed == 6 and res.n_run == 6 and res.superseded == 6
    lams = sorted({r["controller.lam"] for r in rows(out)})
    assert lams == ["3.0", "9.0"]
    with open(out / swp.SUPERSEDED, newline="") as fh:
        old = list(csv.DictReader(fh))
    assert len(old) == 6 and {r["controller.lam"] for r in old} == {"6.0"}  # kept, not lost
    # a new axis keeps the rows whose full scenario did not change
    text = SMALL + '\n[[axis]]\nkey = "guard.min_sin_elbow"\nvalues = [0.05, 0.02]\n'
    res = swp.run_sweep(swp.parse_sweep(text), out, jobs=1)
    assert res.n_resumed == 6 and res.n_run == 18
    assert "guard.min_sin_elbow" in rows(out)[0]


def test_keep_runs_writes_time_series_and_leaves_the_table_unchanged(tmp_path, reference):
    out = tmp_path / "s"
    swp.run_sweep(small(), out, jobs=2, keep_runs=True)
    table = rows(out)
    assert without_wall_time(table) == without_wall_time(rows(reference))
    for r in table[:3]:
        res = ClosedLoopResult.from_csv(out / "runs" / f"{r['case_id']}.csv")
        m = error_metrics(res.t, res.error)  # (the estimate bound needs the controller)
        assert all(float(r[k]) == m[k] for k in METRICS if k != "estimate_bound")


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    held = executors._lock(out)
    try:
        with pytest.raises(da.DualarmError, match="another dualarm run or sweep is writing"):
            swp.run_sweep(small(), out, jobs=1)
    finally:
        held.close()


def test_progress_bar_shows_counts_throughput_and_eta(tmp_path):
    import io

    buf = io.StringIO()
    bar = swp.Progress(4, stream=buf)
    for s in ("completed", "singular", "completed", "completed"):
        bar.update(s)
    text = buf.getvalue()
    assert "4/4 cases" in text and "/min" in text and "ETA" in text and "1 singular" in text


# ---------------------------------------------------------------------------
# command line and figures


def test_cli_sweep_check_case_show_and_plot(tmp_path, capsys, reference):
    f = tmp_path / "small.toml"
    f.write_text(SMALL)
    assert cli.main(["sweep", str(f), "--check", "--out", str(reference)]) == 0
    assert "ok, 6 point(s), 12 case(s); 12 already recorded" in capsys.readouterr().out
    cid = rows(reference)[7]["case_id"]
    assert cli.main(["sweep", str(f), "--case", cid]) == 0
    scn = parse_scenario(capsys.readouterr().out)
    assert swp.case_id(scn) == cid  # the printed scenario is the case, runnable as is
    assert cli.main(["sweep", "show", "mass-ratio"]) == 0
    shown = swp.parse_sweep(capsys.readouterr().out, "shown")
    builtin = swp.builtin_sweep("mass-ratio")
    assert shown.name == "my-mass-ratio" and shown.axes == builtin.axes  # its own folder
    assert shown.fixed == builtin.fixed and shown.base == builtin.base
    # lines against the ratio need one gain; the heatmap takes both
    assert cli.main(["sweep", "plot", str(reference)]) == 2
    assert "axis 'controller.lam' varies too" in capsys.readouterr().err
    assert cli.main(["sweep", "plot", str(reference), "--where", "controller.lam=3"]) == 0
    assert (reference / "figures" / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["sweep", "plot", str(reference), "--x", "cases.ratios", "--y",
                     "controller.lam", "--metric", "rms_theta"]) == 0
    assert (reference / "figures" / "sweep-cases.ratios-controller.lam.pdf").is_file()
    assert cli.main(["sweep", "plot", str(reference), "--x", "controller"]) == 2
    assert "not a numeric swept field" in capsys.readouterr().err


def test_sweep_figure_drawn_in_two_processes_is_the_same_figure(reference, tmp_path):
    """With a pool a worker draws the PDF while this process draws the PNG: the PNG is
    the one the single-process path draws, bit for bit, and the PDF is a PDF."""
    from dualarm.errors import DualarmError
    from dualarm.plotting import write_sweep_figure
    from dualarm.study.executors import figure_pool
    from dualarm.study.labels import labelled_axes

    table = swp.read_table(reference / swp.TABLE)
    axes = labelled_axes(swp.read_manifest(reference)["axes"])
    kw = {"where": [("controller.lam", "3")]}
    one = write_sweep_figure(tmp_path / "one", table, axes, **kw)
    with figure_pool(1) as pool:
        two = write_sweep_figure(tmp_path / "two", table, axes, pool=pool, **kw)
    assert [Path(p).name for p in two] == ["two.png", "two.pdf"]
    assert Path(two[0]).read_bytes() == Path(one[0]).read_bytes()
    assert Path(two[1]).read_bytes()[:5] == b"%PDF-"
    with pytest.raises(DualarmError, match="varies too"), figure_pool(1) as pool:
        write_sweep_figure(tmp_path / "bad", table, axes, pool=pool)
    assert not list(tmp_path.glob("bad*"))


def test_sweep_figure_minor_grid_is_drawn_where_the_minor_ticks_were(reference, monkeypatch):
    """The log axes' minor grid is one line collection per axis in place of minor ticks
    (`plotting._minor_grids`, for speed): its lines stand where matplotlib puts the minor
    ticks of the same figure drawn the usual way, and no minor tick is left."""
    from matplotlib.collections import LineCollection
    from matplotlib.ticker import NullLocator

    from dualarm import plotting
    from dualarm.study.labels import labelled_axes

    table = swp.read_table(reference / swp.TABLE)
    axes = labelled_axes(swp.read_manifest(reference)["axes"])
    kw = {"where": [("controller.lam", "3")]}
    fig = plotting.plot_sweep(table, axes, **kw)
    with monkeypatch.context() as m:
        m.setattr(plotting, "_minor_grids", lambda axs: None)
        usual = plotting.plot_sweep(table, axes, **kw)
    n_lines = 0
    for ax, ref in zip(fig.axes, usual.axes, strict=True):
        grids = [c for c in ax.collections if isinstance(c, LineCollection)]
        for axis, ref_axis, lims, col in ((ax.xaxis, ref.xaxis, ref.get_xlim(), 0),
                                          (ax.yaxis, ref.yaxis, ref.get_ylim(), 1)):
            if ref_axis.get_scale() != "log":
                continue
            assert isinstance(axis.get_minor_locator(), NullLocator)
            lo, hi = sorted(lims)
            want = [v for v in ref_axis.get_minorticklocs() if lo <= v <= hi]
            at = [sorted(seg[0][col] for seg in g.get_segments()) for g in grids]
            assert sorted(want) in at
            n_lines += len(want)
    assert n_lines > 20  # the x axis is the ratio's, log-scaled, and so are the metrics


def test_sweep_figure_drawn_by_two_figure_workers_is_the_same_figure(reference, tmp_path):
    """`FigureWorkers` (what `dualarm sweep` starts before its cases) draw the PNG and
    the PDF: the PNG is the single-process path's, bit for bit; a figure that cannot be
    drawn raises its error here and writes nothing; a worker that dies is one clear
    error, not a hang."""
    from dualarm.errors import DualarmError
    from dualarm.plotting import write_sweep_figure
    from dualarm.study.executors import figure_workers
    from dualarm.study.labels import labelled_axes

    table = swp.read_table(reference / swp.TABLE)
    axes = labelled_axes(swp.read_manifest(reference)["axes"])
    kw = {"where": [("controller.lam", "3")]}
    one = write_sweep_figure(tmp_path / "one", table, axes, **kw)
    with figure_workers(2) as workers:
        # two processes (one started, one forked from it after its imports), jobs in turn
        pids = [workers.apply_async(os.getpid, ()) for _ in range(4)]
        pids = [j.get() for j in pids]
        assert pids[0] == pids[2] != pids[1] == pids[3] and os.getpid() not in pids
        assert len(workers._procs) == 1 and workers._procs[0].pid == pids[0]
        two = write_sweep_figure(tmp_path / "two", table, axes, pool=workers, **kw)
        assert Path(two[0]).read_bytes() == Path(one[0]).read_bytes()
        assert Path(two[1]).read_bytes()[:5] == b"%PDF-"
        with pytest.raises(DualarmError, match="varies too"):
            write_sweep_figure(tmp_path / "bad", table, axes, pool=workers)
        assert not list(tmp_path.glob("bad*"))
        # the workers go on after an error: jobs answered in order, each to its caller
        jobs = [workers.apply_async(divmod, (n, 3)) for n in range(5)]
        assert [j.get() for j in reversed(jobs)] == [divmod(n, 3) for n in reversed(range(5))]
    assert not any(p.is_alive() for p in workers._procs)
    for pid in set(pids):  # both ended (the forked one reaped by the first)
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    with figure_workers(1) as workers:
        os.kill(workers._procs[0].pid, signal.SIGKILL)
        workers._procs[0].join()
        with pytest.raises(DualarmError, match="figure process died"):
            workers.apply_async(divmod, (1, 1)).get()
    # the forked worker dying is the same error, and killing the first ends the forks
    with figure_workers(2) as workers:
        forked = [workers.apply_async(os.getpid, ()).get() for _ in range(2)][1]  # jobs 0, 1
        os.kill(forked, signal.SIGKILL)
        assert workers.apply_async(divmod, (7, 2)).get() == (3, 1)  # job 2: the first one
        with pytest.raises(DualarmError, match="figure process died"):
            workers.apply_async(divmod, (1, 1)).get()  # job 3: the dead fork
    with figure_workers(2) as workers:
        forked = [workers.apply_async(os.getpid, ()).get() for _ in range(2)][1]
        workers.close(kill=True)
    deadline = time.monotonic() + 10
    while _running(forked):
        assert time.monotonic() < deadline, "the forked figure process outlived the first"
        time.sleep(0.05)


def test_figure_workers_answer_first_the_job_that_finishes_first():
    """`FigureWorkers.first_done` gives the first of jobs in different workers to finish,
    whichever was sent first; a job sent to a chosen worker runs there."""
    from dualarm.study.executors import figure_workers

    with figure_workers(2) as workers:
        pids = [workers.apply_async(os.getpid, (), worker=w).get() for w in (0, 1)]
        assert pids[0] != pids[1]
        slow = workers.apply_async(time.sleep, (1.0,), worker=0)
        fast = workers.apply_async(divmod, (7, 2), worker=1)
        assert workers.first_done([slow, fast]) is fast and fast.get() == (3, 1)
        assert workers.apply_async(os.getpid, (), worker=1).get() == pids[1]
        assert workers.first_done([slow]) is slow and slow.get() is None


def _running(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_cli_sends_the_sweep_figure_by_name_without_importing_matplotlib(tmp_path):
    """With two figure processes, `dualarm sweep` names the figure job
    (`executors.call_named`): its own process never imports matplotlib, and the PNG is
    the single-process path's, bit for bit."""
    from dualarm.plotting import write_sweep_figure
    from dualarm.study.labels import labelled_axes

    folder = tmp_path / "one_lambda"
    assert swp.run_sweep(small(**{"values = [3.0, 6.0]": "values = [5.0]"}), folder,
                         jobs=1).complete
    one = write_sweep_figure(tmp_path / "one", swp.read_table(folder / swp.TABLE),
                             labelled_axes(swp.read_manifest(folder)["axes"]))
    script = f"""
import sys
from pathlib import Path
from dualarm import cli
from dualarm.study import sweep as swp
from dualarm.study.executors import figure_workers
from dualarm.study.labels import labelled_axes
folder = Path({str(folder)!r})
manifest = swp.read_manifest(folder)
with figure_workers(2) as workers:
    paths = cli._default_sweep_figures(folder, manifest, swp.read_table(folder / swp.TABLE),
                                       labelled_axes(manifest["axes"]), workers)
assert "matplotlib" not in sys.modules, "this process imported matplotlib"
print(paths[0])
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    png = Path(proc.stdout.strip().splitlines()[-1])
    assert png == folder / "figures" / "sweep.png"
    assert png.read_bytes() == Path(one[0]).read_bytes()
    assert (folder / "figures" / "sweep.pdf").read_bytes()[:5] == b"%PDF-"


def test_cli_sweep_end_to_end_with_figure(tmp_path):
    f = tmp_path / "one.toml"
    f.write_text(SMALL.replace("values = [3.0, 6.0]", "values = [5.0]"))
    out = tmp_path / "out"
    proc = dualarm("sweep", str(f), "--out", str(out), "--jobs", "2")
    assert proc.returncode == 0, proc.stderr
    assert "6 cases (6 completed)" in proc.stderr and "6/6 cases" in proc.stderr
    assert (out / "figures" / "sweep.png").is_file() and (out / "figures" / "sweep.pdf").is_file()
    assert not list(out.rglob(".*.part"))


def test_sweep_docs_page_lists_every_key():
    text = (ROOT / "docs" / "sweep.md").read_text()
    for key in sorted(sf.SWEEP_KEYS | sf.AXIS_KEYS | sf.RANGE_KEYS | sf.RANDOM_KEYS
                      | set(sf.DISTRIBUTIONS)):
        assert f"`{key}`" in text, key


def test_dask_requested_but_not_installed_is_refused_up_front(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    out = tmp_path / "s"
    with pytest.raises(da.DualarmError, match=r"pip install 'dualarm\[dask\]'"):
        swp.run_sweep(small(), out, dask="local")
    assert not out.exists()


def test_every_builtin_sweep_is_offered_by_the_command_line(capsys, tmp_path):
    for name in swp.BUILTIN_SWEEPS:
        assert cli.main(["sweep", "show", name]) == 0
        assert swp.parse_sweep(capsys.readouterr().out).name == f"my-{name}"
        assert cli.main(["sweep", "--builtin", name, "--check", "--out", str(tmp_path)]) == 0
        assert "ok," in capsys.readouterr().out


def test_a_batched_backend_runs_every_case_once_and_records_each():
    """Dask runs several cases a task (its per-task overhead is milliseconds); every
    case is still recorded once, and a task that fails fails each of its cases."""
    import concurrent.futures as cf

    from dualarm.study import executors

    assert executors.batch_size(123, 2) == 8 and executors.batch_size(5, 2) == 1
    assert executors.batch_size(10**6, 2) == executors.MAX_BATCH
    with cf.ThreadPoolExecutor(2) as pool:
        backend = executors.Backend(pool, 2, lambda: None, batched=True)
        seen = []

        def square(i):
            if i == 77:
                raise OSError("the worker died")  # fails its whole batch
            return i * i

        stop = executors.drive(backend, range(200), lambda i: (square, (i,)),
                               lambda i, r: seen.append((i, r)),
                               lambda i, exc: f"failed: {exc}")
    assert stop is None and sorted(i for i, _ in seen) == list(range(200))
    size = executors.batch_size(200, 2)
    first = 77 // size * size
    failed = {i for i, r in seen if isinstance(r, str)}
    assert failed == set(range(first, min(first + size, 200)))
    assert all(r == i * i for i, r in seen if i not in failed)


def test_the_local_pool_batches_only_short_cases():
    """With ``batch_seconds`` a task holds about that many seconds of cases: one case
    until one has finished, then as many as fit (at most ``max_batch``); cases longer
    than that run one a task, so Ctrl-C never waits for a long batch."""
    import concurrent.futures as cf
    import time as _time

    from dualarm.study import executors

    class Counting(cf.ThreadPoolExecutor):
        sizes: list = []

        def submit(self, fn, calls):
            self.sizes.append(len(calls))
            return super().submit(fn, calls)

    for seconds, expect_batches in ((0.0005, True), (0.02, False)):
        with Counting(2) as pool:
            pool.sizes = []
            backend = executors.Backend(pool, 2, lambda: None, batched=True, max_batch=8,
                                        batch_seconds=0.01)
            seen: list = []

            def nap(j, seconds=seconds):
                _time.sleep(seconds)
                return j

            stop = executors.drive(backend, range(60), lambda i: (nap, (i,)),
                                   lambda i, r, seen=seen: seen.append(r), lambda i, exc: None)
        assert stop is None and sorted(seen) == list(range(60))
        assert pool.sizes[0] == 1 and max(pool.sizes) <= 8
        assert (max(pool.sizes) > 1) == expect_batches, (seconds, pool.sizes)


def test_ctrl_c_is_acted_on_between_steps_never_inside_record():
    """Ctrl-C while `drive` runs does not raise inside ``record`` (or inside the
    executor's bookkeeping, where a KeyboardInterrupt can leave a future's lock held
    and the run waiting forever): the record in progress completes, no new case
    starts, the running ones are recorded, and a second Ctrl-C aborts."""
    import concurrent.futures as cf

    from dualarm.study import executors

    for presses, expect in ((1, "interrupted"), (2, "aborted")):
        aborted = []
        with cf.ThreadPoolExecutor(2) as pool:
            backend = executors.Backend(pool, 2, lambda: None, abort=lambda a=aborted: a.append(1))
            done: list = []

            def record(i, r, done=done, presses=presses):
                if not done:
                    for _ in range(presses):
                        os.kill(os.getpid(), signal.SIGINT)
                        time.sleep(0.02)  # the handler runs here, in this thread
                done.append(r)  # reached: the record was not cut short

            def nap(i):
                time.sleep(0.3 if i else 0.0)
                return i

            stop = executors.drive(backend, range(40), lambda i: (nap, (i,)), record,
                                   lambda i, exc: None)
        assert stop == expect
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert done[0] == 0 and len(done) < 40
        if expect == "interrupted":
            assert not aborted and len(done) > 1  # the running cases were recorded
        else:
            assert aborted


def test_table_lines_reach_the_file_at_once_and_are_synced_on_close(tmp_path):
    from dualarm.study import table

    path = tmp_path / "t.csv"
    path.write_text("a,b\n")
    app = table.TableAppender(path, sync_every=3600.0)
    app.append("1,2\n")
    assert path.read_text() == "a,b\n1,2\n"  # written through before any sync
    app.append("3,4\n")
    app.close()
    app.close()  # idempotent
    assert path.read_text() == "a,b\n1,2\n3,4\n"
