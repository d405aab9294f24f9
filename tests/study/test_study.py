"""Studies (`dualarm reproduce` / `dualarm run`): one executor layer with sweeps, the
same results on every backend, Ctrl-C keeps what finished, built-in controllers from
the registry."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import dualarm as da
from dualarm.study import runner
from dualarm.study.scenario import apply_set, paper_scenario, to_toml

ROOT = Path(__file__).parents[2]
SHORT = ["--set", "trajectory.duration=1.0", "--set", "cases.ratios=[1.0]",
         "--set", "trajectory.goal=[0.64, 0.12, 0.21]"]


def dualarm(*args):
    return subprocess.run([sys.executable, "-m", "dualarm", *args], capture_output=True,
                          text=True, timeout=900)


def summary(out: Path) -> list[dict]:
    with open(out / "summary.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(fh)]


def run_data(out: Path) -> dict[str, list[str]]:
    """Every run CSV, its version and execution lines aside."""
    return {p.name: [ln for ln in p.read_text().splitlines()
                     if not ln.startswith(("# dualarm_version", "# execution"))]
            for p in sorted((out / "runs").glob("*.csv"))}


def short_scenario(controllers: str = '["adaptive", "fixed", "full", "computed_torque"]'):
    scn = paper_scenario()
    for s in ("trajectory.duration=1.0", "cases.ratios=[0.2, 5.0]",
              "trajectory.goal=[0.64, 0.12, 0.21]", f"cases.controllers={controllers}"):
        scn = apply_set(scn, s)
    return scn


@pytest.fixture(scope="module")
def pooled(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool") / "res"
    res = runner.run_study(short_scenario(), out, jobs=2, figures=False)
    assert not res.interrupted and res.n_errors == 0 and len(res.outcomes) == 8
    return out


def test_in_process_and_pool_give_identical_results(pooled, tmp_path):
    res = runner.run_study(short_scenario(), tmp_path / "one", jobs=1, figures=False)
    assert len(res.outcomes) == 8
    assert summary(tmp_path / "one") == summary(pooled)
    assert run_data(tmp_path / "one") == run_data(pooled)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_pools_results_to_the_last_bit(pooled, tmp_path):
    pytest.importorskip("distributed")
    res = runner.run_study(short_scenario(), tmp_path / "dask", jobs=2, dask="local",
                           figures=False)
    assert len(res.outcomes) == 8 and not res.interrupted
    assert summary(tmp_path / "dask") == summary(pooled)
    assert run_data(tmp_path / "dask") == run_data(pooled)


@pytest.mark.slow
def test_cli_run_with_dask_local_gives_the_same_summary(tmp_path):
    pytest.importorskip("distributed")
    f = tmp_path / "short.toml"
    f.write_text(to_toml(short_scenario('["adaptive", "computed_torque"]')))
    a = dualarm("run", str(f), "--out", str(tmp_path / "a"), "--no-figures")
    b = dualarm("run", str(f), "--out", str(tmp_path / "b"), "--no-figures", "--dask", "local")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert "Dask: a LocalCluster of" in b.stderr
    assert summary(tmp_path / "a") == summary(tmp_path / "b")
    assert run_data(tmp_path / "a") == run_data(tmp_path / "b")


def test_every_built_in_controller_runs_compiled_in_a_study(pooled):
    rows = summary(pooled)
    assert sorted({r["controller"] for r in rows}) == sorted(
        ["adaptive", "fixed", "full", "computed_torque"])
    for r in rows:
        assert r["status"] == "completed"
        head = (pooled / "runs" / f"{r['case']}.csv").read_text().splitlines()[:16]
        assert "# execution: compiled" in head, r["case"]
    for r in rows:
        if r["controller"] == "computed_torque":  # the exact model: integration noise only
            assert max(float(r[k]) for k in ("max_x", "max_y", "max_theta")) < 1e-9


def test_cli_reproduce_with_the_computed_torque_controller(tmp_path):
    proc = dualarm("reproduce", "--out", str(tmp_path / "ct"), *SHORT, "--set",
                   'cases.controllers=["adaptive", "computed_torque"]')
    assert proc.returncode == 0, proc.stderr
    assert "r1_computed_torque" in proc.stderr
    assert (tmp_path / "ct" / "figures" / "fig5_error_x.png").exists()
    manifest = json.loads((tmp_path / "ct" / "manifest.json").read_text())
    assert manifest["complete"] is True
    assert [c["case"] for c in manifest["cases"]] == ["r1_adaptive", "r1_computed_torque"]


@pytest.mark.slow
def test_ctrl_c_during_reproduce_keeps_the_finished_cases_and_says_so(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualarm", "reproduce", "--out", str(out), "--jobs", "2",
         "--no-figures", "--set", "cases.ratios=[0.2, 0.5, 1.0, 2.0, 5.0]",
         "--set", "integrator.rtol=1e-12", "--set", "integrator.atol=1e-14"],
        stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while not any((out / "runs").glob("*.csv")):
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"no case finished before the end: {proc.stderr.read()}")
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)  # like Ctrl-C in a terminal: the process group
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "interrupted:" in err and "finished and are kept" in err
    assert "Traceback" not in err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is False and manifest["finished"] is None
    kept = [c["case"] for c in manifest["cases"]]
    assert 1 <= len(kept) < 15
    assert sorted(p.stem for p in (out / "runs").glob("*.csv")) == sorted(kept)
    assert [r["case"] for r in summary(out)] == kept


def test_the_computed_torque_controller_in_a_sweep(tmp_path):
    from dualarm.study import sweep as swp

    sweep = swp.parse_sweep("""
[sweep]
name = "ct"
base = "paper"
[sweep.set]
"cases.controllers" = ["computed_torque"]
"cases.t_final" = 1.0
[[axis]]
key = "cases.ratios"
values = [0.2, 1.0, 5.0]
""", "ct")
    res = swp.run_sweep(sweep, tmp_path / "ct", jobs=2, keep_runs=True)
    assert res.complete and res.counts == {"completed": 3}
    table = swp.read_table(tmp_path / "ct" / swp.TABLE)
    assert list(table["controller"]) == ["computed_torque"] * 3
    assert max(table["max_x"].max(), table["max_y"].max(), table["max_theta"].max()) < 1e-9
    for cid in table["case_id"]:
        head = (tmp_path / "ct" / "runs" / f"{cid}.csv").read_text().splitlines()[:16]
        assert "# execution: compiled" in head


def _children(pid: int) -> set[int]:
    """Pids of the live child processes of ``pid`` (Linux /proc)."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited


def _start(args, out: Path):
    proc = subprocess.Popen([sys.executable, "-m", "dualarm", *args], stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.monotonic() + 300
    while not any((out / "runs").glob("*.csv")) and not (out / "sweep.csv").exists() or \
            len(_children(proc.pid)) < 2:
        if proc.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f"the run ended before it could be killed: {proc.stderr.read()}")
        time.sleep(0.01)
    return proc


SLOW_STUDY = ["--jobs", "2", "--no-figures", "--set", "cases.ratios=[0.2, 0.5, 1.0, 2.0, 5.0]",
              "--set", "integrator.rtol=1e-12", "--set", "integrator.atol=1e-14"]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("command", ["reproduce", "run", "sweep"])
def test_kill_9_of_the_parent_leaves_no_worker_and_the_rerun_works(tmp_path, command):
    out = tmp_path / "out"
    if command == "run":
        f = tmp_path / "paper.toml"
        f.write_text(to_toml(paper_scenario()))
        args = ["run", str(f), "--out", str(out), *SLOW_STUDY]
    elif command == "sweep":
        f = tmp_path / "s.toml"
        f.write_text('[sweep]\nname = "k"\nbase = "paper"\n[sweep.set]\n'
                     '"integrator.rtol" = 1e-12\n"integrator.atol" = 1e-14\n'
                     '[[axis]]\nkey = "cases.ratios"\nvalues = [0.2, 0.5, 1.0, 2.0, 5.0]\n')
        args = ["sweep", str(f), "--out", str(out), "--jobs", "2", "--no-figures"]
    else:
        args = ["reproduce", "--out", str(out), *SLOW_STUDY]
    proc = _start(args, out)
    workers = _children(proc.pid)
    try:
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone, not its process group
        proc.wait(timeout=30)
        deadline = time.monotonic() + 30
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [w for w in workers if _alive(w)], "workers outlived their parent"
    finally:
        for w in workers:
            try:
                os.kill(w, signal.SIGKILL)
            except OSError:
                pass
    again = dualarm(*args)  # the folder lock died with its holder
    assert again.returncode == 0, again.stderr


@pytest.mark.slow
def test_a_second_ctrl_c_stops_at_once_without_a_traceback(tmp_path):
    """The first Ctrl-C waits for the running cases (each takes seconds here); the
    second ends them at once, keeps the finished ones and exits 130."""
    out = tmp_path / "out"
    proc = _start(["reproduce", "--out", str(out), "--jobs", "2", "--no-figures", "--set",
                   "integrator.max_step=2e-4", "--set", "cases.ratios=[0.2, 1.0]"], out)
    try:
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.3)
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert time.monotonic() - t0 < 10
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted:" in err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is False
    assert sorted(p.stem for p in (out / "runs").glob("*.csv")) == sorted(
        c["case"] for c in manifest["cases"])


def test_a_second_run_into_the_same_folder_is_refused(tmp_path):
    from dualarm.study import executors

    out = tmp_path / "busy"
    out.mkdir()
    held = executors._lock(out)
    try:
        with pytest.raises(da.DualarmError, match="another dualarm run or sweep is writing"):
            runner.run_study(short_scenario('["fixed"]'), out, jobs=1, figures=False)
    finally:
        held.close()
    res = runner.run_study(short_scenario('["fixed"]'), out, jobs=1, figures=False)
    assert len(res.outcomes) == 2


def test_a_failed_case_has_nan_metrics_and_a_non_zero_exit(tmp_path):
    """A case that does not finish (here: out of its evaluation budget) has NaN
    metrics (not the 0.0 of a lone sample), and the command says so with exit 1."""
    args = ["reproduce", "--out", str(tmp_path / "f"), "--no-figures", "--jobs", "1",
            "--set", "integrator.max_evaluations=1000", "--set", "cases.ratios=[1.0]",
            "--set", 'cases.controllers=["adaptive"]']
    proc = dualarm(*args)
    assert proc.returncode == 1, proc.stderr
    assert "1 case(s) failed" in proc.stderr and "r1_adaptive" in proc.stderr
    (row,) = summary(tmp_path / "f")
    assert row["status"] == "timed_out"
    assert all(row[k] == "nan" for k in ("rms_x", "rms_y", "rms_theta", "max_x"))


def test_an_integrator_failure_has_nan_metrics():
    """With the guard off the elbow straightens and the integrator gives up."""
    from dualarm.study.build import Case

    scn = short_scenario('["adaptive"]')
    for s in ("guard.min_sin_elbow=0", "trajectory.goal=[1.4, 0.0, 0.0]",
              "trajectory.duration=3.0", "integrator.rtol=1e-6", "integrator.atol=1e-8"):
        scn = apply_set(scn, s)
    out = runner.run_case(scn, Case(1.0, "adaptive"))
    assert out.status == "failed" and all(v != v for v in out.metrics.values())


def test_a_case_formats_its_csv_where_it_runs():
    """``run_case(..., csv=True)`` (what a study's workers run) carries the run's CSV
    text, the text `to_csv` writes; the wall time does not include making it."""
    from dualarm.study.build import Case

    scn = short_scenario('["adaptive"]')
    out = runner.run_case(scn, Case(1.0, "adaptive"), csv=True)
    assert out.result is not None and out.csv_text == out.result.csv_text()
    assert runner.run_case(scn, Case(1.0, "adaptive")).csv_text is None


def test_scenario_check_refuses_a_goal_out_of_reach():
    from dualarm.study.build import check_scenario
    from dualarm.study.scenario import ScenarioError

    scn = apply_set(short_scenario('["adaptive"]'), "trajectory.goal=[1.4, 0.0, 0.0]")
    with pytest.raises(ScenarioError, match="the reference leaves the arms' reach at t = "):
        check_scenario(scn)


def test_a_runaway_case_is_timed_out_with_nan_metrics(tmp_path):
    scn = apply_set(short_scenario('["adaptive"]'), "integrator.max_evaluations=1000")
    res = runner.run_study(scn, tmp_path / "t", jobs=1, figures=False)
    assert [o.status for o in res.outcomes] == ["timed_out", "timed_out"] and res.n_errors == 2
    assert all(v != v for o in res.outcomes for v in o.metrics.values())  # NaN
    assert "max_evaluations" in res.outcomes[0].message


def test_dask_asked_for_but_missing_is_refused_before_anything_runs(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    with pytest.raises(da.DualarmError, match=r"pip install 'dualarm\[dask\]'"):
        runner.run_study(short_scenario('["fixed"]'), tmp_path / "d", dask="local")
    assert not (tmp_path / "d").exists()


@pytest.mark.slow
def test_ctrl_c_twice_ends_a_long_compiled_case_running_in_this_process(tmp_path):
    """--jobs 1 runs the case in a thread of the CLI's process: the first Ctrl-C
    waits for it, the second sets its stop flag and the compiled integration ends
    at once."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "dualarm", "reproduce", "--out", str(out),
                             "--jobs", "1", "--no-figures", "--set", "integrator.max_step=1e-6",
                             "--set", "cases.ratios=[1.0]"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not (out / "manifest.json").exists():  # the cases are running
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(proc.pid, signal.SIGINT)
        time.sleep(0.5)
        assert proc.poll() is None  # the first Ctrl-C waits for the running case
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert time.monotonic() - t0 < 10
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted:" in err
    assert json.loads((out / "manifest.json").read_text())["complete"] is False


def test_case_timeout_ends_a_runaway_case_in_a_run_and_a_sweep(tmp_path):
    scn = apply_set(short_scenario('["adaptive"]'), "integrator.max_step=1e-6")
    scn = apply_set(scn, "cases.ratios=[1.0]")
    f = tmp_path / "slow.toml"
    f.write_text(to_toml(scn))
    proc = dualarm("run", str(f), "--out", str(tmp_path / "r"), "--no-figures", "--jobs", "1",
                   "--case-timeout", "1")
    assert proc.returncode == 1, proc.stderr
    assert "wall-clock limit of 1 s" in proc.stderr and "Traceback" not in proc.stderr
    rows = summary(tmp_path / "r")
    assert [r["status"] for r in rows] == ["timed_out"] and rows[0]["rms_x"] == "nan"
    sw = tmp_path / "s.toml"
    sw.write_text(f'[sweep]\nname = "slow"\nbase = "{f.as_posix()}"\n'
                  '[[axis]]\nkey = "controller.lam"\nvalues = [5.0]\n')
    proc = dualarm("sweep", str(sw), "--out", str(tmp_path / "s"), "--no-figures", "--jobs",
                   "1", "--case-timeout", "1")
    assert proc.returncode == 1, proc.stderr
    table = da.read_table(tmp_path / "s" / "sweep.csv")
    assert list(table["status"]) == ["timed_out"]
    proc = dualarm("sweep", str(sw), "--out", str(tmp_path / "s"), "--no-figures", "--jobs",
                   "1", "--case-timeout", "0.5", "--retry-errors")
    assert "0 already recorded, 1 to run" in proc.stderr, proc.stderr
    bad = dualarm("run", str(f), "--case-timeout", "-1")
    assert bad.returncode == 2 and "expected seconds >= 0" in bad.stderr


def test_a_run_that_would_not_fit_in_memory_is_refused_before_it_starts(monkeypatch):
    from dualarm.study import build
    from dualarm.study.build import check_scenario
    from dualarm.study.scenario import ScenarioError

    monkeypatch.setattr(build, "_memory", lambda: 2.0**30)  # a 1 GiB machine
    scn = apply_set(short_scenario('["adaptive"]'), "output.rate=100000")
    scn = apply_set(scn, "trajectory.duration=100.0")
    with pytest.raises(ScenarioError, match=r"output.rate: a run would hold about .* GiB of "
                       r"samples .* this machine has 1.0 GiB"):
        check_scenario(scn)
    check_scenario(short_scenario('["adaptive"]'))  # the paper's size fits


def test_a_fresh_process_loads_a_studys_kernels_from_the_cache_without_compiling():
    """What ``pip install .`` ships (numba's cache, compiled at build time by
    ``study.kernel_cache``) or a previous run left: a new process that runs a study's
    kernels compiles none of them."""
    code = (
        "import sys\n"
        "from numba.core.registry import CPUDispatcher\n"
        "from dualarm.study.kernel_cache import build; build(log=lambda m: None)\n"
        "from dualarm.sim import dop853, signals\n"
        "kernels = [f for name, mod in sys.modules.items() if name.startswith('dualarm')\n"
        "           for f in vars(mod).values() if isinstance(f, CPUDispatcher)]\n"
        "missed = [f.py_func.__qualname__ for f in kernels if f.stats.cache_misses]\n"
        "assert not missed, missed\n"
        "for f in (dop853.dop853_closed_loop, signals.closed_loop_signals):\n"
        "    assert f.stats.cache_hits, f\n")
    # fills the cache if it is empty (that process then compiles: its check fails)
    subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=600)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr


def test_the_installed_package_ships_the_compiled_kernels():
    """A non-editable install (``pip install .``, as in CI) carries numba's cache of
    the study kernels beside their sources."""
    pkg = Path(da.__file__).parent
    if "site-packages" not in pkg.parts and "dist-packages" not in pkg.parts:
        pytest.skip("dualarm is imported from a source tree, not an installed wheel")
    cached = {p.name.split("-")[0] for p in (pkg / "sim" / "__pycache__").glob("*.nbi")}
    assert "dop853.dop853_closed_loop" in cached
    # the spatial loop's, compiled in the build's second process and merged in
    assert {"spatial_loop.close_loop", "spatial_dop853.dop853_piece"} <= cached
