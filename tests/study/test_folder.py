"""The results-folder contract: names made safe, foreign folders refused, only
dualarm's own files ever removed."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import dualarm as da
from dualarm.study import folder, runner
from dualarm.study.scenario import apply_set, paper_scenario, to_toml

QUICK = ("trajectory.duration=0.5", "cases.ratios=[1.0]", "trajectory.goal=[0.62, 0.18, 0.3]")


def quick(controllers: str = '["adaptive", "fixed"]', name: str = "q"):
    scn = paper_scenario()
    for s in (*QUICK, f"cases.controllers={controllers}"):
        scn = apply_set(scn, s)
    scn["scenario"]["name"] = name
    return scn


def dualarm(*args, cwd):
    return subprocess.run([sys.executable, "-m", "dualarm", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


@pytest.mark.parametrize("name, safe", [
    ("/tmp/x", "tmp-x"), ("../../../tmp/x", "tmp-x"), ("", "scenario"), ("a/b\\c", "a-b-c"),
    ("..", "scenario"), ("paper", "paper"), ("my run 1", "my-run-1"), (".hidden", "hidden"),
])
def test_safe_names(name, safe):
    assert folder.safe_name(name, "scenario") == safe


def test_a_scenario_name_never_decides_where_results_go(tmp_path):
    f = tmp_path / "evil.toml"
    f.write_text(to_toml(quick(name="../../../escape")))
    work = tmp_path / "work"
    work.mkdir()
    proc = dualarm("run", str(f), "--no-figures", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert "not a safe folder name" in proc.stderr
    assert (work / "results" / "escape" / "manifest.json").exists()
    assert not (tmp_path.parent.parent / "escape").exists()


def test_a_foreign_folder_is_refused_and_force_keeps_its_files(tmp_path):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    with pytest.raises(da.DualarmError, match="not empty, and it holds files that are not"):
        runner.run_study(quick(), out, jobs=1, figures=False)
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]  # nothing written
    runner.run_study(quick(), out, jobs=1, figures=False, force=True)
    assert (out / "thesis.tex").read_text() == "years of work"
    # a sweep folder is not a study folder, and the other way round
    (tmp_path / "sw").mkdir()
    (tmp_path / "sw" / "sweep.json").write_text("{}")
    with pytest.raises(da.DualarmError, match="results of a dualarm sweep"):
        runner.run_study(quick(), tmp_path / "sw", jobs=1, figures=False)


def test_a_rerun_removes_only_dualarms_own_files(tmp_path):
    out = tmp_path / "res"
    runner.run_study(quick(), out, jobs=1, figures=False)
    (out / "runs" / "my_2019.csv").write_text("mine")  # the user's, never listed
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "r1_fixed.csv").write_text("outside the folder")
    (out / "notes.tex").write_text("mine too")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["files"] += ["notes.tex", "../outside/r1_fixed.csv", "/etc/passwd"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "linked").symlink_to(outside, target_is_directory=True)
    manifest["files"].append("linked/r1_fixed.csv")
    (out / "manifest.json").write_text(json.dumps(manifest))
    runner.run_study(quick('["adaptive"]'), out, jobs=1, figures=False)
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["my_2019.csv", "r1_adaptive.csv"]
    assert (out / "notes.tex").exists() and (outside / "r1_fixed.csv").exists()
    final = json.loads((out / "manifest.json").read_text())
    assert final["complete"] is True and "notes.tex" not in final["files"]


def test_own_files_keeps_only_dualarm_shaped_names_inside_the_folder(tmp_path):
    (tmp_path / "runs").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "runs" / "x.csv").write_text("")
    (tmp_path / "link.csv").symlink_to(tmp_path / "runs" / "x.csv")
    listed = ["runs/x.csv", "summary.md", "thesis.tex", "../x.csv", "runs/../../x.csv",
              "figures/fig3_configurations.png", "link.csv", 7, "runs/sub/x.csv"]
    assert folder.own_files(tmp_path, listed) == {"runs/x.csv", "summary.md",
                                                  "figures/fig3_configurations.png"}
    other = tmp_path / "other"
    other.mkdir()
    (other / "runs").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    (tmp_path / "elsewhere" / "x.csv").write_text("")
    assert folder.own_files(other, ["runs/x.csv"]) == set()  # through a linked folder


def _coherent(out) -> dict:
    """The folder holds one study: every dualarm file in it is one its manifest lists."""
    manifest = json.loads((out / "manifest.json").read_text())
    present = {p.relative_to(out).as_posix() for p in out.rglob("*")
               if p.is_file() and folder.PREVIOUS not in p.parts and p.name != folder.LOCK_FILE}
    assert present - {"manifest.json"} <= set(manifest["files"]), present
    return manifest


def test_a_rerun_sets_the_previous_study_aside_until_the_new_one_completes(tmp_path):
    out = tmp_path / "res"
    runner.run_study(quick(), out, jobs=1, figures=False)
    first = (out / "summary.csv").read_text()
    prev = folder.set_aside(out)  # what a rerun does first (then it would be killed)
    assert not (out / "manifest.json").exists() and not any((out / "runs").iterdir())
    assert (prev / "summary.csv").read_text() == first
    assert _coherent(prev)["complete"] is True
    # the rerun after the kill: the folder is still a study folder; it completes and
    # the previous study is gone
    res = runner.run_study(quick('["adaptive"]'), out, jobs=1, figures=False)
    assert res.previous is None and not prev.exists()
    assert _coherent(out)["complete"] is True
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["r1_adaptive.csv"]


def test_a_set_aside_cut_off_by_a_kill_is_finished_by_the_rerun(tmp_path):
    out = tmp_path / "res"
    runner.run_study(quick(), out, jobs=1, figures=False)
    # killed after moving one file: the manifest moves last, so it is still in out
    (out / folder.PREVIOUS / "runs").mkdir(parents=True)
    (out / "runs" / "r1_fixed.csv").rename(out / folder.PREVIOUS / "runs" / "r1_fixed.csv")
    prev = folder.set_aside(out)
    assert sorted(p.relative_to(prev).as_posix() for p in prev.rglob("*.csv")) == [
        "runs/r1_adaptive.csv", "runs/r1_fixed.csv", "summary.csv"]
    assert not (out / "manifest.json").exists() and not (out / "summary.csv").exists()


def test_an_interrupted_rerun_is_replaced_and_the_complete_study_kept(tmp_path):
    out = tmp_path / "res"
    runner.run_study(quick(), out, jobs=1, figures=False)
    complete = (out / "summary.csv").read_text()
    folder.set_aside(out)
    # the new study was stopped after one case: its incomplete manifest lists its files
    (out / "runs" / "r1_fixed.csv").write_text("new, incomplete")
    (out / "manifest.json").write_text(json.dumps({
        "dualarm_version": da.__version__, "complete": False, "files": ["runs/r1_fixed.csv"]}))
    (out / "runs" / "mine.csv").write_text("the user's")
    prev = folder.set_aside(out)  # the next rerun: the complete study stays aside
    assert (prev / "summary.csv").read_text() == complete
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["mine.csv"]
    assert not (out / "manifest.json").exists()


@pytest.mark.slow
def test_ctrl_c_during_a_rerun_leaves_the_new_study_incomplete_and_the_old_one_aside(tmp_path):
    import os
    import signal
    import time

    out = tmp_path / "res"
    runner.run_study(quick(), out, jobs=1, figures=False)
    old = (out / "summary.csv").read_text()
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualarm", "reproduce", "--out", str(out), "--jobs", "1",
         "--no-figures", "--set", "cases.ratios=[0.2, 1.0]", "--set",
         'cases.controllers=["fixed"]', "--set", "integrator.max_step=2e-4"],
        stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300

    def started():  # the new study's first case is written
        try:
            manifest = json.loads((out / "manifest.json").read_text())
        except (OSError, ValueError):
            return False
        return manifest["complete"] is False and any((out / "runs").glob("*.csv"))

    while not started():
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert ".previous" in err
    assert _coherent(out)["complete"] is False
    assert (out / folder.PREVIOUS / "summary.csv").read_text() == old
