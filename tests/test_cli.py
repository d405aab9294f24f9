"""The command line end to end: outputs, bad input, atomic writes, reruns."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dualarm as da
from dualarm import cli
from dualarm import files as _io
from dualarm.sim.closedloop import ClosedLoopResult
from dualarm.study.runner import METRICS, error_metrics
from dualarm.study.scenario import paper_scenario, parse_scenario, to_toml
from dualarm.study.schema_doc import schema_markdown

ROOT = Path(__file__).parents[1]
SHORT = ["--set", "trajectory.duration=1.0", "--set", "cases.ratios=[1.0]",
         "--set", "trajectory.goal=[0.64, 0.12, 0.21]", "--jobs", "2"]


def dualarm(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dualarm", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=900)


@pytest.fixture(scope="module")
def short_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "res"
    proc = dualarm("reproduce", "--out", str(out), *SHORT)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_short_study_writes_every_file(short_study):
    out, proc = short_study
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["dualarm_version"] == da.__version__
    assert "dualarm reproduce" in manifest["command"]
    assert [c["case"] for c in manifest["cases"]] == ["r1_adaptive", "r1_fixed", "r1_full"]
    for f in manifest["files"]:
        assert (out / f).is_file(), f
    for stem in ("fig3_configurations", "fig4_rho", "fig5_error_x", "fig6_error_y",
                 "fig7_error_theta"):
        assert (out / "figures" / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / "figures" / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    # the scenario written is the exact one that ran (the --set overrides included)
    scn = parse_scenario((out / "scenario.toml").read_text())
    assert scn["trajectory"]["duration"] == 1.0 and scn["cases"]["ratios"] == [1.0]
    assert "[3/3]" in proc.stderr and "note: " in proc.stderr  # progress, non-physical note
    assert not list(out.rglob(".*.part"))


def test_summary_equals_metrics_recomputed_from_run_csvs(short_study):
    out, _ = short_study
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["case"] for r in rows] == ["r1_adaptive", "r1_fixed", "r1_full"]
    for row in rows:
        run = ClosedLoopResult.from_csv(out / "runs" / f"{row['case']}.csv")
        assert row["status"] == run.status.code
        assert float(row["t_end"]) == run.t_end
        np.testing.assert_allclose(run.t, np.arange(run.t.size) / 100.0)
        err = np.column_stack([run.columns()[f"e_{c}"] for c in ("x", "y", "theta")])
        metrics = error_metrics(run.t, err)
        # the payload's estimates are the last four of every built-in law's state
        p = da.paper_system(1.0).payload.parameters
        metrics["estimate_bound"] = np.max(np.abs(run.estimates[:, -4:] - p)) / np.max(np.abs(p))
        for m in METRICS:
            assert float(row[m]) == pytest.approx(metrics[m], rel=1e-12, abs=1e-300)
    md = (out / "summary.md").read_text()
    assert "| r1_fixed | 1 | fixed |" in md and "fixed parameters divided by" in md


#: Runs the command line with every figure process noting, when it ends, whether it
#: imported numba (``PROBE_OUT``: the file the notes go to).
PROBE = """
import os, sys
from dualarm import cli
from dualarm.study import executors
serve = executors._serve_figures
def probe(conn):
    try:
        return serve(conn)
    finally:
        with open(os.environ["PROBE_OUT"], "a") as f:
            f.write(f"{'numba' in sys.modules}\\n")
executors._serve_figures = probe
sys.exit(cli.main(sys.argv[1:]))
"""


@pytest.mark.parametrize("command", ["reproduce", "sweep"])
def test_figure_processes_start_before_numba_and_draw_the_same_figures(tmp_path, command):
    """The two figure processes of a study or sweep start before the command imports
    numba and the kernels (`cli._figure_processes`) and draw without importing them
    (a study's from `dualarm.sim.record.FigureRun`s): the same pixels as the figures
    drawn in one process (``--jobs 1``)."""
    from PIL import Image

    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    env = {**os.environ, "PROBE_OUT": str(tmp_path / "probe.txt")}
    if command == "reproduce":
        args, stems = ["reproduce", *SHORT[:-2]], ["fig3_configurations", "fig4_rho",
                                                   "fig5_error_x", "fig6_error_y",
                                                   "fig7_error_theta"]
    else:
        sweep = tmp_path / "s.toml"
        sweep.write_text('[sweep]\nname = "s"\nbase = "paper"\n[sweep.set]\n'
                         '"trajectory.duration" = 0.5\n[[axis]]\nkey = "cases.ratios"\n'
                         'values = [0.5, 1.0, 2.0]\n')
        args, stems = ["sweep", str(sweep)], ["sweep"]
    proc = subprocess.run([sys.executable, str(probe), *args, "--out", str(tmp_path / "two"),
                           "--quiet"], capture_output=True, text=True, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "probe.txt").read_text().split() == ["False", "False"]
    one = dualarm(*args, "--out", str(tmp_path / "one"), "--quiet", "--jobs", "1")
    assert one.returncode == 0, one.stderr
    for stem in stems:
        two, mine = (np.asarray(Image.open(tmp_path / d / "figures" / f"{stem}.png"))
                     for d in ("two", "one"))
        assert np.array_equal(two, mine), stem
        assert (tmp_path / "two" / "figures" / f"{stem}.pdf").stat().st_size > 1000


@pytest.mark.parametrize("argv, started", [
    (["reproduce"], True), (["run", "x.toml", "--jobs", "2"], True),
    (["sweep", "--builtin", "mass-ratio"], True), (["reproduce", "--no-figures"], False),
    (["reproduce", "--jobs", "1"], False), (["reproduce", "--dask", "local"], False),
    (["sweep", "--builtin", "mass-ratio", "--check"], False),
    (["sweep", "--builtin", "mass-ratio", "--case", "p0_adaptive"], False),
    (["scenario", "show", "paper"], False), (["animate", "x.csv"], False)])
def test_figure_processes_start_only_for_the_commands_that_use_them(argv, started,
                                                                     monkeypatch):
    import contextlib

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    args = cli._parser().parse_args(argv)
    assert (not isinstance(cli._figure_processes(args), contextlib.nullcontext)) == started


def test_rerun_replaces_results_coherently(tmp_path):
    out = tmp_path / "res"
    base = ["--out", str(out), "--no-figures", "--quiet", *SHORT]
    assert cli.main(["reproduce", *base]) == 0
    assert (out / "runs" / "r1_full.csv").exists()
    assert cli.main(["reproduce", *base, "--set", 'cases.controllers=["adaptive"]']) == 0
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["r1_adaptive.csv"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert [c["case"] for c in manifest["cases"]] == ["r1_adaptive"]
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["case"] for r in rows] == ["r1_adaptive"]


BAD = [
    ('links.inertia_abot = "com"', "links.inertia_abot: unknown key"),
    ("payload.mass = -1.0", "payload.mass: must be > 0 (kg), got -1.0"),
    ('controller.lam = "fast"', "controller.lam: must be a number (rad/s), got a string"),
    ("cases.ratios = 5.0", "cases.ratios: must be an array, got a number 5.0"),
    ("trajectory.start = [1.6, 0.2, 0.35]", "trajectory.start: arm 'A' cannot reach"),
]


def _write_bad(tmp_path, edit: str) -> Path:
    text = to_toml(paper_scenario(), comments=False)
    if edit:
        section, _, assignment = edit.partition(".")
        key = assignment.split(" = ")[0]
        lines = text.splitlines()
        start = lines.index(f"[{section}]")
        for i in range(start + 1, len(lines)):
            if lines[i].startswith(f"{key} = ") or lines[i] == "" or lines[i].startswith("["):
                if lines[i].startswith(f"{key} = "):
                    lines[i] = assignment
                else:
                    lines.insert(i, assignment)
                break
        text = "\n".join(lines) + "\n"
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("edit,expected", BAD)
def test_bad_scenarios_give_one_line_and_write_nothing(tmp_path, capsys, edit, expected):
    path = _write_bad(tmp_path, edit)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dualarm: error: scenario: ")
    assert expected in err[0]
    assert not out.exists()


def test_missing_field_and_singular_start(tmp_path, capsys):
    text = to_toml(paper_scenario(), comments=False).replace("mass = 1.0\ninertia = 0.2\n",
                                                              "inertia = 0.2\n")
    p = tmp_path / "missing.toml"
    p.write_text(text)
    assert cli.main(["scenario", "check", str(p)]) == 2
    assert "payload.mass: missing (required (kg): mass)" in capsys.readouterr().err
    # a start with arm A's elbow straight: |sin q2| below the guard
    assert cli.main(["reproduce", "--out", str(tmp_path / "o"), "--quiet", "--set",
                     "guard.min_sin_elbow=0.99"]) == 2
    err = capsys.readouterr().err
    assert "trajectory.start: the start is singular: arm 'A'" in err
    assert not (tmp_path / "o").exists()


def test_bad_toml_and_bad_set(tmp_path, capsys):
    p = tmp_path / "x.toml"
    p.write_text("[payload\nmass = 1")
    assert cli.main(["run", str(p)]) == 2
    assert "is not valid TOML" in capsys.readouterr().err
    assert cli.main(["reproduce", "--set", "nokey"]) == 2
    assert "--set needs KEY=VALUE" in capsys.readouterr().err
    assert cli.main(["reproduce", "--set", "arms[7].elbow=1"]) == 2
    assert "arms[7]: no such entry" in capsys.readouterr().err


def test_interrupted_write_leaves_no_complete_looking_file(tmp_path, monkeypatch):
    target = tmp_path / "summary.csv"

    def boom(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(_io.os, "fsync", boom)
    with pytest.raises(KeyboardInterrupt):
        _io.atomic_write(target, "case,status\n" * 1000)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    target.write_text("old complete file\n")
    monkeypatch.setattr(_io.os, "replace", lambda a, b: (_ for _ in ()).throw(OSError("disk")))
    with pytest.raises(OSError):
        _io.atomic_write(target, "new")
    assert target.read_text() == "old complete file\n"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.csv"]


def test_written_files_have_normal_permissions(tmp_path):
    p = _io.atomic_write(tmp_path / "f.txt", "x")
    assert os.stat(p).st_mode & 0o777 == _io.FILE_MODE


def test_every_command_has_help_with_examples():
    for cmd in ([], ["reproduce"], ["run"], ["scenario"], ["animate"]):
        proc = dualarm(*cmd, "--help")
        assert proc.returncode == 0, (cmd, proc.stderr)
        assert "examples:" in proc.stdout, cmd


def test_scenario_show_round_trips_and_check(tmp_path, capsys):
    assert cli.main(["scenario", "show", "paper"]) == 0
    text = capsys.readouterr().out
    assert parse_scenario(text) == paper_scenario()
    assert "# paper notes item 7" in text
    p = tmp_path / "paper.toml"
    p.write_text(text)
    assert cli.main(["scenario", "check", str(p)]) == 0
    assert "ok, 9 case(s)" in capsys.readouterr().out


def test_scenario_docs_page_is_current():
    assert (ROOT / "docs" / "scenario.md").read_text() == schema_markdown()


def test_animate(short_study, tmp_path):
    out, _ = short_study
    gif = tmp_path / "a.gif"
    assert cli.main(["animate", str(out / "runs" / "r1_adaptive.csv"), "--out", str(gif),
                     "--fps", "5"]) == 0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    assert cli.main(["animate", str(tmp_path / "nope.csv")]) == 2


@pytest.mark.slow
def test_full_reproduce_matches_the_papers_findings(tmp_path):
    """The whole `dualarm reproduce` (as in the README) and the paper's qualitative claims:
    adaptation reduces the tracking error substantially at every mass ratio."""
    out = tmp_path / "paper"
    proc = dualarm("reproduce", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = {(float(r["ratio"]), r["controller"]): r
            for r in csv.DictReader((out / "summary.csv").open())}
    assert {q for q, _ in rows} == {0.2, 1.0, 5.0}
    for q in (0.2, 1.0, 5.0):
        assert rows[(q, "adaptive")]["status"] == "completed"
        for c in ("x", "y", "theta"):
            fixed, adaptive = float(rows[(q, "fixed")][f"rms_{c}"]), float(
                rows[(q, "adaptive")][f"rms_{c}"])
            assert fixed / adaptive > 3.0, (q, c)
    assert all(math.isfinite(float(r["rms_x"])) for r in rows.values())


@pytest.mark.parametrize("body, code, lines", [
    # success: the exit without the interpreter's teardown flushes the (piped, so
    # block-buffered) output and runs the atexit handlers first
    ("print('made it'); return 0", 0, ["made it", "atexit ran"]),
    ("print('failed'); return 2", 2, ["failed", "atexit ran"]),  # Python's usual exit
    # a thread that is still running: Python's usual exit, which waits for it (its line
    # comes before or after atexit's)
    ("threading.Thread(target=lambda: (time.sleep(0.3), print('thread done'))).start(); "
     "return 0", 0, ["atexit ran", "thread done"]),
])
def test_the_command_exits_with_its_code_and_its_output(body, code, lines):
    script = (
        "import atexit, sys, threading, time\n"
        "from dualarm import cli\n"
        "atexit.register(lambda: print('atexit ran'))\n"
        f"def main():\n    {body}\n"
        "cli.main = main\n"
        "cli.run()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == code, proc.stderr
    got = proc.stdout.splitlines()
    assert (sorted(got) if "thread" in body else got) == lines


@pytest.mark.parametrize("given, seen", [(None, "1"), ("3", "3")])
def test_the_command_uses_one_blas_thread_unless_told(given, seen):
    # read by OpenBLAS when numpy loads: the command's main imports numpy, after
    # run() set them (the worker processes it forks inherit them)
    script = (
        "import os, sys\n"
        "from dualarm import cli\n"
        "def main():\n"
        "    assert 'numpy' not in sys.modules\n"
        "    print(*(os.environ[v] for v in cli.BLAS_THREADS))\n"
        "    return 0\n"
        "cli.main = main\n"
        "cli.run()\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in cli.BLAS_THREADS}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [seen, "1", "1"]
