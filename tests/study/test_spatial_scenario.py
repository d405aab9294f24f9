"""Spatial scenarios end to end: the built-ins, `dualarm run` on a spatial file (the
folder it writes, a rerun that keeps finished runs), and bad input that gets one
clear line and writes nothing."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from dualarm import cli
from dualarm.errors import DualarmError
from dualarm.study.spatial import SPATIAL_BUILTINS, apply_sets, parse_spatial, spatial_toml

SHORT = ["--set", "run.t_final=0.3", "--set", "run.samples=7",
         "--set", 'controllers.run=["computed_torque", "reduced", "full"]',
         "--set", "cases.ratios=[0.2, 5.0]"]
#: One ratio, one short run (the tests of one feature of a run).
QUICK = ["--set", "run.t_final=0.2", "--set", "run.samples=5",
         "--set", 'controllers.run=["computed_torque"]', "--set", "cases.ratios=[1.0]"]


def _data(name="two-generic"):
    return tomllib.loads(SPATIAL_BUILTINS[name])


@pytest.mark.parametrize("name", sorted(SPATIAL_BUILTINS))
def test_builtins_parse(name):
    spec = parse_spatial(_data(name), name)
    assert spec.name == name and len(spec.data["arms"]) == 2
    assert spec.digest() == parse_spatial(_data(name), name).digest()


@pytest.mark.parametrize("sets, where", [
    (["payload.colour=\"red\""], "payload.colour: unknown key"),
    (["cases.ratios=[1.0, 1.0]"], "cases.ratios: lists a ratio twice"),
    (["cases.ratios=[1.0, -2.0]"], "cases.ratios[1]: must be > 0"),
    (["cases.ratios=[]"], "cases.ratios: must be a list of payload scales"),
    (["cases.scale=2"], "cases.scale: unknown key"),
    (["arms[0].robot=\"pandaa\""], "arms[0]: give exactly one of"),
    (["payload.mass=-1"], "payload.mass: must be > 0"),
    (["controllers.run=[\"reduced\", \"magic\"]"], "controllers.run: no controller 'magic'"),
    (["trajectory.kind=\"cubic\""], "trajectory.kind: must be \"bangbang\", \"quintic\""),
    (["trajectory.kind=\"waypoints\""], "trajectory.duration: not a key of a waypoints"),
    (["trajectory.shape=\"quintic\""], "trajectory.shape: not a key of a bangbang"),
    (["model.payload_error=-1.5"], "model.payload_error: must be > -1"),
    (["controllers.squeeze=\"hard\""], "controllers.squeeze: must be a finite number"),
])
def test_bad_fields_name_their_key_path(sets, where):
    with pytest.raises(DualarmError) as exc:
        parse_spatial(apply_sets(_data(), sets, "s.toml"), "s.toml")
    assert where in str(exc.value) and "\n" not in str(exc.value)


WAYPOINTS = {"kind": "waypoints", "times": [0.0, 0.5, 1.0], "poses": [
    {"position": [0.45, 0.0, 0.45], "rotation": [0.0, 0.0, 0.1]},
    {"position": [0.5, 0.05, 0.5]},
    {"position": [0.45, 0.0, 0.45], "rotation": [0.0, 0.1, 0.0]}]}


def test_waypoints_and_quintic_parse_into_their_references():
    from dualarm.control.spatial_trajectory import SE3Move, SE3Waypoints
    from dualarm.study.spatial import reference

    data = _data()
    data["trajectory"] = WAYPOINTS
    t = parse_spatial(data, "s.toml").data["trajectory"]
    assert t["shape"] == "quintic" and t["poses"][1]["rotation"] == [0, 0, 0]
    ref = reference(t)
    assert isinstance(ref, SE3Waypoints) and ref.t_final == 1.0
    spec = parse_spatial(data, "s.toml")  # written back as TOML, it reads the same
    assert parse_spatial(tomllib.loads(spatial_toml(spec.data)), "again").digest() == \
        spec.digest()
    assert ref(0.5).p == pytest.approx([0.5, 0.05, 0.5])
    data["trajectory"] = {**_data()["trajectory"], "kind": "quintic"}
    assert isinstance(reference(parse_spatial(data, "s.toml").data["trajectory"]), SE3Move)
    data["trajectory"]["kind"] = "bang_bang"  # the first spatial files' name for it
    assert parse_spatial(data, "s.toml").data["trajectory"]["kind"] == "bangbang"


@pytest.mark.parametrize("change, where", [
    ({"times": [0.0, 1.0, 0.5]}, "trajectory.times: must be increasing"),
    ({"times": [0.0, 1.0]}, "trajectory.times: must be 3 finite numbers"),
    ({"poses": [{"position": [0, 0, 0]}]}, "trajectory.poses: must be a list of at least 2"),
    ({"shape": "cubic"}, "trajectory.shape: must be \"quintic\" or"),
])
def test_bad_waypoints_name_their_key(change, where):
    data = _data()
    data["trajectory"] = {**WAYPOINTS, **change}
    with pytest.raises(DualarmError) as exc:
        parse_spatial(data, "s.toml")
    assert where in str(exc.value)


def test_unknown_robot_names_the_known_ones():
    data = _data()
    del data["arms"][0]["generic"]
    data["arms"][0]["robot"] = "pandaa"
    with pytest.raises(DualarmError, match=r"arms\[0\]\.robot: no robot 'pandaa' \(known: panda"):
        parse_spatial(data, "s.toml")


pin = pytest.importorskip("pinocchio")


def _write(tmp_path, text=None, name="s.toml"):
    path = tmp_path / name
    path.write_text(text or SPATIAL_BUILTINS["two-generic"])
    return path


@pytest.mark.slow
def test_run_writes_the_folder_and_a_rerun_keeps_finished_runs(tmp_path, capsys):
    path = _write(tmp_path)
    out = tmp_path / "res"
    assert cli.main(["run", str(path), "--out", str(out), "--jobs", "2", *SHORT]) == 0
    said = capsys.readouterr().out
    assert "| reduced | 0.2 | 10 |" in said and "| full | 5 | 150 |" in said
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [(r["controller"], r["ratio"]) for r in rows] == [
        (c, r) for r in ("0.2", "5") for c in ("computed_torque", "reduced", "full")]
    assert all(r["status"] == "completed" for r in rows)
    assert all(float(r["rms_position_mm"]) < 50 for r in rows)
    manifest = json.loads((out / "spatial.json").read_text())
    assert manifest["complete"] is True and set(manifest["runs"]) == {
        f"{r['controller']}_r{r['ratio']}" for r in rows}
    for f in ("figures/spatial_errors_r0.2.png", "figures/spatial_errors_r5.pdf",
              "scenario.toml", "summary.md", "runs/reduced_r5.csv"):
        assert (out / f).is_file(), f
    header = (out / "runs" / "reduced_r5.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "x", "x_d"] and "p_hat_m" in header and "tau_A_1" in header
    assert len((out / "runs" / "reduced_r5.csv").read_text().splitlines()) == 8  # 7 samples
    # the payload at 5:1 is 25 times that at 1:5: the estimates start there
    m = {r["ratio"]: float(r["mass_estimate_kg"]) for r in rows if r["controller"] == "full"}
    assert m["5"] > 10 * m["0.2"]
    # the scenario the folder holds runs again as it is
    again = tomllib.loads((out / "scenario.toml").read_text())
    assert parse_spatial(again).digest() == parse_spatial(
        apply_sets(_data(), SHORT[1::2], "s"), "s").digest()
    # a run lost (a kill before it finished): the rerun runs it alone
    before = (out / "runs" / "full_r5.csv").read_text()
    (out / "runs" / "reduced_r5.csv").unlink()
    assert cli.main(["run", str(path), "--out", str(out), *SHORT]) == 0
    said = capsys.readouterr().out
    assert "(5 kept from the last run)" in said
    assert "  reduced_r5 " in said and "  full_r5 " not in said
    assert (out / "runs" / "full_r5.csv").read_text() == before
    assert (out / "runs" / "reduced_r5.csv").is_file()


def test_the_internal_wrench_rule_from_a_scenario(tmp_path, capsys):
    """``controllers.squeeze`` switches the torque split to the internal-wrench rule:
    the run reports the plant's internal wrench at every grasp, and the rule keeps it
    near the target where least squares twists the box by several N m."""
    path = _write(tmp_path)
    peaks = {}
    for squeeze in (None, 0.0, 10.0):
        out = tmp_path / f"res{squeeze}"
        extra = [] if squeeze is None else ["--set", f"controllers.squeeze={squeeze}"]
        assert cli.main(["run", str(path), "--out", str(out), *QUICK, *extra]) == 0
        row = next(csv.DictReader(open(out / "summary.csv")))
        peaks[squeeze] = (float(row["max_internal_force_N"]),
                          float(row["max_internal_moment_Nm"]))
        header = (out / "runs" / "computed_torque_r1.csv").read_text().splitlines()[0]
        assert "int_A_fx" in header and "int_B_mz" in header
    capsys.readouterr()
    assert peaks[None][1] > 5  # least squares: opposed moments at the grasps
    # the model's payload is half the plant's: the rule's target is met to what that
    # error leaves
    assert peaks[0.0][0] < 1 and peaks[0.0][1] < 1
    assert peaks[10.0][0] == pytest.approx(10, abs=1) and peaks[10.0][1] < 1


def test_animate_a_spatial_run(tmp_path, capsys):
    from PIL import Image

    path = _write(tmp_path)
    out = tmp_path / "res"
    assert cli.main(["run", str(path), "--out", str(out), *QUICK]) == 0
    csv_path = out / "runs" / "computed_torque_r1.csv"
    assert "q_A_1" in csv_path.read_text().splitlines()[0]
    assert cli.main(["animate", str(csv_path), "--fps", "20"]) == 0
    gif = csv_path.with_suffix(".gif")
    with Image.open(gif) as im:
        assert im.n_frames == 5
        rgb = np.asarray(im.convert("RGB"), dtype=float)
    # the box is drawn (its orange faces), and the arms (blue and green)
    orange = (rgb[..., 0] > 200) & (rgb[..., 1] > 120) & (rgb[..., 1] < 200) & (rgb[..., 2] < 150)
    blue = (rgb[..., 2] > 150) & (rgb[..., 0] < 80)
    assert orange.sum() > 500 and blue.sum() > 100
    # a CSV outside a results folder: one line
    alone = tmp_path / "alone.csv"
    alone.write_text(csv_path.read_text())
    capsys.readouterr()
    assert cli.main(["animate", str(alone)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scenario.toml" in err[0] and not alone.with_suffix(".gif").exists()


URDF_PRISMATIC = """<robot name="slider">
  <link name="base"/><link name="l1"><inertial><mass value="1"/>
  <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="l1"/>
  <axis xyz="0 0 1"/><limit lower="0" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""


@pytest.mark.parametrize("change, message", [
    (lambda d: d["arms"][0].update({"urdf": "nope.urdf"}) or d["arms"][0].pop("generic"),
     "arms[0].urdf:"),
    (lambda d: d["arms"][0].update({"urdf": "slider.urdf"}) or d["arms"][0].pop("generic"),
     "joint 'slide'"),
    (lambda d: d["trajectory"]["start"].update({"position": [3.0, 0.0, 0.4]}),
     "does not reach grasp"),
    (lambda d: d["payload"].update({"mass": 400.0}), "past its limit"),
    (lambda d: d["cases"].update({"ratios": [1.0, 100.0]}), "60-kg payload (ratio 100) still"),
    (lambda d: d["trajectory"]["end"].update({"position": [1.5, 0.0, 0.45]}),
     "trajectory: at t = "),
])
def test_bad_input_gets_one_line_and_writes_nothing(tmp_path, capsys, change, message):
    (tmp_path / "slider.urdf").write_text(URDF_PRISMATIC)
    data = _data()
    change(data)
    path = tmp_path / "bad.toml"
    path.write_text(spatial_toml(data))
    out = tmp_path / "res"
    assert cli.main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dualarm: error:") and message in err[0], err
    assert not out.exists()


def test_scenario_show_and_check(tmp_path, capsys):
    assert cli.main(["scenario", "show", "two-pandas"]) == 0
    assert 'robot = "panda"' in capsys.readouterr().out
    path = _write(tmp_path)
    assert cli.main(["scenario", "check", str(path)]) == 0
    said = capsys.readouterr().out
    assert "ok, spatial: 2 arms (A 7 joints, B 7 joints)" in said
    assert not Path(tmp_path / "results").exists()


def test_a_path_the_pandas_cannot_hold_still_is_refused(tmp_path, capsys):
    """With the bases 1 m apart the Pandas' wrists would need 1.2 times their limits
    to hold the box at the end of the path (0.97 at its start)."""
    from conftest import robots_installed

    if not robots_installed():
        pytest.skip("example-robot-data is not installed (pip install .[robots])")
    data = _data("two-pandas")
    data["arms"][0]["base_position"] = [0.0, 0.5, 0.0]
    data["arms"][1]["base_position"] = [0.0, -0.5, 0.0]
    path = tmp_path / "far.toml"
    path.write_text(spatial_toml(data))
    assert cli.main(["scenario", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "past its limit of 12 N m" in err[0] and "at t = " in err[0], err


@pytest.mark.slow
def test_a_spatial_run_on_dask_writes_what_the_local_pool_writes(tmp_path, capsys):
    pytest.importorskip("distributed")
    path = _write(tmp_path)
    sets = [*QUICK[:4], "--set", 'controllers.run=["computed_torque", "reduced"]',
            "--set", "cases.ratios=[0.2, 1.0, 5.0]"]
    assert cli.main(["run", str(path), "--out", str(tmp_path / "local"), "--jobs", "2",
                     "--no-figures", *sets]) == 0
    assert cli.main(["run", str(path), "--out", str(tmp_path / "dask"), "--jobs", "2",
                     "--no-figures", "--dask", "local", *sets]) == 0
    names = sorted(p.name for p in (tmp_path / "local" / "runs").iterdir())
    assert len(names) == 6 and names == sorted(p.name for p in (tmp_path / "dask" / "runs"
                                                               ).iterdir())
    for name in ("summary.csv", *(f"runs/{n}" for n in names)):
        assert (tmp_path / "dask" / name).read_text() == (tmp_path / "local" / name
                                                          ).read_text(), name


@pytest.mark.slow
def test_ctrl_c_on_a_spatial_run_keeps_the_finished_runs_and_a_rerun_ends_it(tmp_path):
    import subprocess
    import sys

    from conftest import interrupt_when

    path = _write(tmp_path)
    out = tmp_path / "res"
    sets = ["--set", 'controllers.run=["reduced_arms", "full", "reduced"]']  # they complete
    cmd = [sys.executable, "-m", "dualarm", "run", str(path), "--out", str(out), "--jobs", "2",
           "--no-figures", *sets]
    manifest = out / "spatial.json"
    code, err = interrupt_when(cmd, lambda: manifest.is_file() and bool(  # a first run kept
        json.loads(manifest.read_text())["runs"]))
    assert code == 130, err
    assert "interrupted; finished runs are kept" in err and "Traceback" not in err
    manifest = json.loads((out / "spatial.json").read_text())
    kept = set(manifest["runs"])
    assert manifest["complete"] is False and 1 <= len(kept) < 9
    assert all((out / "runs" / f"{n}.csv").is_file() for n in kept)
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"({len(kept)} kept from the last run)" in again.stdout
    assert json.loads((out / "spatial.json").read_text())["complete"] is True
