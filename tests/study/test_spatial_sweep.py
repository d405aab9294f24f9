"""Sweeps of spatial scenarios (`dualarm.study.spatial_sweep`): `dualarm sweep` on a
sweep file whose base is a spatial scenario, its folder, a rerun that keeps the
finished points, Dask, Ctrl-C, and bad input that gets one line and writes nothing."""

from __future__ import annotations

import csv
import json

import pytest

pytest.importorskip("pinocchio")

from conftest import interrupt_when  # noqa: E402

from dualarm import cli  # noqa: E402
from dualarm.study.spatial import SPATIAL_BUILTINS  # noqa: E402

SWEEP = """\
[sweep]
name = "tiny"
base = "generic.toml"
[sweep.set]
"run.t_final" = 0.1
"run.samples" = 3
"controllers.run" = ["computed_torque"]
"cases.ratios" = [1.0]
[[axis]]
key = "controllers.lam"
values = [3.0, 6.0]
[[axis]]
key = "payload.mass"
range = { start = 0.3, stop = 0.9, num = 2 }
"""


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "generic.toml").write_text(SPATIAL_BUILTINS["two-generic"])
    (tmp_path / "tiny.toml").write_text(SWEEP)
    return tmp_path


def test_a_spatial_sweep_runs_every_point_and_resumes(folder, capsys):
    out = folder / "res"
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [(r["controllers.lam"], r["payload.mass"]) for r in rows] == [
        ("3", "0.3"), ("3", "0.9"), ("6", "0.3"), ("6", "0.9")]
    assert all(r["status"] == "completed" and r["controller"] == "computed_torque"
               for r in rows)
    # the heavier box, modelled at half its mass, is tracked worse; the stiffer gain helps
    rms = {(r["controllers.lam"], r["payload.mass"]): float(r["rms_position_mm"]) for r in rows}
    assert rms[("3", "0.9")] > rms[("3", "0.3")] and rms[("6", "0.9")] < rms[("3", "0.9")]
    manifest = json.loads((out / "spatial_sweep.json").read_text())
    assert manifest["complete"] and [p["folder"] for p in manifest["points"]] == [
        f"points/p{i}" for i in range(4)]
    assert (out / "points" / "p3" / "runs" / "computed_torque_r1.csv").is_file()
    assert (out / "sweep.toml").read_text() == SWEEP
    assert (out / "figures" / "sweep.png").stat().st_size > 10_000  # against controllers.lam
    # a point's run lost: the rerun runs it alone and keeps the rest
    before = (out / "points" / "p0" / "runs" / "computed_torque_r1.csv").read_text()
    (out / "points" / "p2" / "runs" / "computed_torque_r1.csv").unlink()
    capsys.readouterr()
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--out", str(out)]) == 0
    assert (out / "points" / "p0" / "runs" / "computed_torque_r1.csv").read_text() == before
    assert (out / "points" / "p2" / "runs" / "computed_torque_r1.csv").is_file()
    assert len(list(csv.DictReader(open(out / "sweep.csv")))) == 4


@pytest.mark.parametrize("change, message", [
    (lambda s: s.replace('values = [3.0, 6.0]', 'values = [3.0, -6.0]'),
     "(point 2: controllers.lam = -6.0, payload.mass = 0.3): controllers.lam: must be > 0"),
    (lambda s: s.replace('key = "payload.mass"', 'key = "payload.mass"\nstep = 2'),
     "axis[1].step: unknown key"),
    (lambda s: s.replace('base = "generic.toml"', 'base = "generic.toml"\ncombine = "each"'),
     "sweep.combine: must be grid or zip"),
    (lambda s: s.replace('num = 2', 'num = 0'), "axis[1].range.num: must be a whole number"),
    (lambda s: s.replace('"controllers.lam"', '"run.t_final"'), "axis 'run.t_final': is swept "
                                                                "twice, or also fixed"),
])
def test_bad_spatial_sweeps_get_one_line_and_write_nothing(folder, capsys, change, message):
    (folder / "bad.toml").write_text(change(SWEEP))
    out = folder / "res"
    assert cli.main(["sweep", str(folder / "bad.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_sweep_plot_draws_a_spatial_sweep_and_refuses_what_it_has_not(folder, capsys):
    out = folder / "res"
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--out", str(out), "--quiet",
                     "--no-figures"]) == 0
    assert not (out / "figures").exists()
    assert cli.main(["sweep", "plot", str(out), "--x", "payload.mass", "--metric",
                     "peak_torque_fraction", "--where", "controllers.lam=6"]) == 0
    png = out / "figures" / "sweep-payload.mass.png"
    assert png.stat().st_size > 10_000 and png.with_suffix(".pdf").is_file()
    assert str(png) in capsys.readouterr().err
    for args, message in ((["--x", "run.t_final"], "--x run.t_final: not a swept key of this "
                                                   "sweep (its keys: controllers.lam, "
                                                   "payload.mass)"),
                          (["--y", "payload.mass"], "--y: a spatial sweep's figure draws"),
                          (["--metric", "rms_x"], "--metric rms_x: one of rms_position_mm"),
                          (["--where", "controllers.lam=9"], "no finished runs to draw with "
                                                             "those --where values")):
        assert cli.main(["sweep", "plot", str(out), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err


def test_check_and_the_flags_a_spatial_sweep_does_not_take(folder, capsys, monkeypatch):
    monkeypatch.chdir(folder)
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--check"]) == 0
    assert "ok, spatial: 4 point(s), 4 run(s)" in capsys.readouterr().out
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--keep-runs"]) == 2
    assert "--keep-runs: not for a sweep of a spatial scenario" in capsys.readouterr().err
    assert not (folder / "results").exists()


@pytest.mark.slow
def test_a_spatial_sweep_on_dask_writes_what_the_local_pool_writes(folder, capsys):
    pytest.importorskip("distributed")
    local, dask = folder / "local", folder / "dask"
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--out", str(local), "--jobs", "2",
                     "--no-figures", "--quiet"]) == 0
    assert cli.main(["sweep", str(folder / "tiny.toml"), "--out", str(dask), "--jobs", "2",
                     "--no-figures", "--dask", "local"]) == 0
    out = capsys.readouterr().out
    assert "tiny: 4 point(s), 4 run(s)" in out and "point 4 of 4" in out
    names = ["sweep.csv", *(f"points/p{i}/{f}" for i in range(4)
                            for f in ("summary.csv", "runs/computed_torque_r1.csv"))]
    for name in names:
        assert (dask / name).read_text() == (local / name).read_text(), name
    assert json.loads((dask / "spatial_sweep.json").read_text())["complete"]


@pytest.mark.slow
def test_ctrl_c_on_a_spatial_sweep_keeps_the_finished_runs_and_a_rerun_ends_it(folder):
    import subprocess
    import sys

    # 12 runs: more than the 4 (two per worker) in flight when Ctrl-C comes
    longer = SWEEP.replace('"run.t_final" = 0.1', '"run.t_final" = 1.0').replace(
        '"run.samples" = 3', '"run.samples" = 11').replace(
        '["computed_torque"]', '["computed_torque", "reduced", "full"]')
    (folder / "longer.toml").write_text(longer)
    out = folder / "res"
    cmd = [sys.executable, "-m", "dualarm", "sweep", str(folder / "longer.toml"), "--out",
           str(out), "--jobs", "2", "--no-figures"]
    code, err = interrupt_when(cmd, lambda: any(  # until a first run is kept
        json.loads(m.read_text()).get("runs") for m in out.glob("points/p*/spatial.json")
        if m.stat().st_size))
    assert code == 130, err
    assert "Traceback" not in err
    kept = sum(len(json.loads(m.read_text())["runs"]) for m in out.glob("points/p*/spatial.json"))
    assert 1 <= kept < 12
    assert json.loads((out / "spatial_sweep.json").read_text())["complete"] is False
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"12 run(s), {kept} kept from the last run" in again.stdout
    assert json.loads((out / "spatial_sweep.json").read_text())["complete"] is True
    assert len(list(csv.DictReader(open(out / "sweep.csv")))) == 12
