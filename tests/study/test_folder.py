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
