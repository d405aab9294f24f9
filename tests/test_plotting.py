"""Figures a reader can trust: marks explained, failed runs marked, axes named with
symbols and units, ticks at sampled values, no curve flattening the others."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper

import dualarm as da
from dualarm import plotting
from dualarm.control.adaptive import ReducedOrderAdaptive
from dualarm.control.trajectory import BangBang
from dualarm.study.labels import field_label, labelled_axes


def _table(ctrls, xs, ys=None, metric_of=None, status_of=None):
    rows = []
    for c in ctrls:
        for x in xs:
            for y in (ys if ys is not None else [None]):
                v = metric_of(c, x, y)
                st = status_of(c, x, y) if status_of else "completed"
                rows.append((c, x, y, v, st))
    table = {"case_id": np.array([f"id{i}" for i in range(len(rows))]),
             "controller": np.array([r[0] for r in rows]),
             "status": np.array([r[4] for r in rows]),
             "controller.lam": np.array([float(r[1]) for r in rows])}
    if ys is not None:
        table["integrator.rtol"] = np.array([float(r[2]) for r in rows])
    for m in ("rms_x", "rms_y", "rms_theta"):
        table[m] = np.array([r[3] for r in rows])
    return table


def _texts(fig) -> str:
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        out += [t.get_text() for t in ax.texts]
    return "\n".join(out)


def test_field_labels_have_symbols_and_units():
    assert field_label("controller.lam") == "λ (rad/s)"
    assert field_label("cases.ratios") == "payload/arm mass ratio"
    assert field_label("controller.gamma[1]").startswith("Γ₂₂")
    assert field_label("trajectory.goal[2]") == "goal pose θ (rad)"
    assert field_label("arms[0].base[2]") == "arms[0].base[2] (rad)"
    assert field_label("integrator.dt") == "integrator.dt (s)"
    assert labelled_axes([{"key": "controller.lam"}])[0]["label"] == "λ (rad/s)"


def test_failed_runs_are_marked_and_a_rounding_level_curve_does_not_flatten_the_rest():
    def metric(c, x, y):
        if c == "fixed" and x == 3.0:
            return np.nan  # a failed run
        return {"adaptive": 1e-3, "fixed": 1e-2, "full": 2e-16}[c] / x

    table = _table(["adaptive", "fixed", "full"], [1.0, 2.0, 3.0, 4.0], metric_of=metric,
                   status_of=lambda c, x, y: "timed_out" if (c, x) == ("fixed", 3.0)
                   else "completed")
    axes = labelled_axes([{"key": "controller.lam", "scale": "linear"}])
    fig = plotting.plot_sweep(table, axes)
    text = _texts(fig)
    assert "x at the bottom: the run failed or timed out" in text
    assert "full-order adaptive: 5.0e-17 to 2.0e-16, below this axis" in text
    assert "λ (rad/s)" in text
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo > 1e-5 and hi < 1  # the axis spans the two comparable curves only
    failed = [ln for ln in ax.lines if ln.get_marker() == "x"]
    assert len(failed) == 1 and list(failed[0].get_xdata()) == [3.0]


def test_heatmap_cells_and_ticks_are_at_the_sampled_values():
    xs, ys = [1.0, 2.0, 7.5], [1e-9, 1e-6, 1e-3]
    table = _table(["adaptive", "full"], xs, ys,
                   metric_of=lambda c, x, y: (1e-3 if c == "adaptive" else 1e-16) * x,
                   status_of=lambda c, x, y: "failed" if (x, y) == (7.5, 1e-3) else "completed")
    table["rms_x"][(table["controller.lam"] == 7.5) & (table["integrator.rtol"] == 1e-3)] = np.nan
    axes = labelled_axes([{"key": "controller.lam", "scale": "linear"},
                          {"key": "integrator.rtol", "scale": "log"}])
    fig = plotting.plot_sweep(table, axes, x="controller.lam", y="integrator.rtol")
    heat = [ax for ax in fig.axes if ax.get_title()]
    assert [t.get_text() for t in heat[0].get_xticklabels()] == ["1", "2", "7.5"]
    assert [t.get_text() for t in heat[0].get_yticklabels()] == ["1e-09", "1e-06", "0.001"]
    assert "own colour scale" in heat[1].get_title()  # 1e-16 does not share the scale
    assert "x: the run failed or timed out" in _texts(fig)


def test_fig3_explains_every_mark_and_shows_the_desired_pose():
    system = paper("distal")
    res = da.simulate_closed_loop(system, ReducedOrderAdaptive(system),
                                  BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0), t_final=1.0)
    fig = plotting._configurations_figure(res, "1:1, adaptive")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["payload", "desired payload pose", "payload reference point",
                      "arm A (links, joints)", "arm B (links, joints)", "arm base",
                      "grasp (end effector)"]
    ax = fig.axes[0]
    desired = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    payload = [ln for ln in ax.lines if ln.get_linewidth() == 6]
    assert desired and payload and min(d.get_zorder() for d in desired) > max(
        p.get_zorder() for p in payload)  # drawn over the actual pose
    w, h = fig.get_size_inches()
    assert w < 9  # sized to the drawing: no empty half


@pytest.mark.parametrize("tty", [False, True])
def test_busy_says_what_it_does_and_how_long_it_took(tty):
    import io
    import time

    from dualarm.study.executors import Busy

    class Stream(io.StringIO):
        def isatty(self):
            return tty

    s = Stream()
    with Busy("drawing", stream=s):
        time.sleep(1.1 if not tty else 0.6)
    text = s.getvalue()
    assert "drawing" in text and "done in" in text
    if tty:
        assert "\r| drawing... 0 s" in text


def test_the_study_figures_one_job_each_slowest_first(tmp_path):
    """`write_study_figure_at` writes figure k of a study's figures, slowest first by
    `FIGURE_COST`, from results or their `FigureRun`s alike; past the last it writes
    nothing; it says how many there are (Fig. 4 only with an adaptive run)."""
    from dualarm.control.computed_torque import ComputedTorque
    from dualarm.sim.record import figure_run

    system = paper("distal")
    traj = BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
    adaptive = da.simulate_closed_loop(system, ReducedOrderAdaptive(system), traj, t_final=0.5)
    ct = da.simulate_closed_loop(system, ComputedTorque.with_bandwidth(system, 10.0), traj,
                                 t_final=0.5)
    runs = [(1.0, "adaptive", figure_run(adaptive)), (1.0, "computed_torque", ct)]
    order = sorted(plotting.STUDY_FIGURES, key=lambda n: -plotting.FIGURE_COST[n])
    fig_dir = tmp_path / "figures"
    for k, name in enumerate(order):
        paths, n = plotting.write_study_figure_at(fig_dir, runs, k)
        assert n == 5 and paths == [f"figures/{name}.png", f"figures/{name}.pdf"]
    assert plotting.write_study_figure_at(fig_dir, runs, 5) == ([], 5)
    assert sorted(p.name for p in fig_dir.iterdir()) == sorted(
        f"{n}.{e}" for n in order for e in ("png", "pdf"))
    without_rho = [r for r in runs if r[1] != "adaptive"]
    assert plotting.write_study_figure_at(tmp_path / "b", without_rho, 4)[1] == 4


def test_a_figure_is_laid_out_once_and_drawn_once_per_format(tmp_path, monkeypatch):
    """`_save` runs a constrained figure's layout itself and drops the engine, so each
    format's save draws the figure once (matplotlib draws a figure that has a layout
    engine, even ``"none"``'s placeholder, twice: once without output to lay it out);
    the axes get the positions, and the PNG the pixels, of matplotlib's own save."""
    import io
    from pathlib import Path

    from matplotlib.figure import Figure
    from PIL import Image

    def figure():
        fig = Figure(figsize=(4, 3), layout="constrained")
        ax = fig.subplots()
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel(r"a long label with $\theta_e$, so that the layout moves the axes")
        fig.suptitle("a title")
        return fig

    theirs = figure()
    buf = io.BytesIO()
    theirs.savefig(buf, format="png", dpi=plotting.DPI)
    fig = figure()
    draws = []
    real = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, r: (draws.append(1), real(self, r))[1])
    paths = plotting._save(fig, tmp_path / "f")
    assert [Path(p).suffix for p in paths] == [".png", ".pdf"]
    assert len(draws) == 2 and fig.get_layout_engine() is None
    assert fig.axes[0].get_position().y0 > 0.11  # laid out: above the default subplot's
    assert np.array_equal(fig.axes[0].get_position().get_points(),
                          theirs.axes[0].get_position().get_points())
    mine = np.asarray(Image.open(paths[0]))
    assert np.array_equal(mine, np.asarray(Image.open(io.BytesIO(buf.getvalue()))))


def test_the_figures_import_neither_numba_nor_the_kernels():
    """What a figure process imports to draw (`dualarm.plotting`, its one-at-a-time and
    spatial figures, `dualarm.sim.record`, the figure processes' own module) needs
    neither numba nor the registry: the process starts before them."""
    import subprocess
    import sys

    code = ("import sys; import dualarm.plotting, dualarm.plotting.each, "
            "dualarm.plotting.spatial, dualarm.sim.record, dualarm.study.executors; "
            "print(sorted(m for m in sys.modules if m == 'numba' or m.startswith("
            "('dualarm.model', 'dualarm.control', 'dualarm.study.runner'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=300).stdout
    assert out.strip() == "[]"


def test_a_figure_job_brings_the_registry_s_styles():
    """`presentation` is the registry's; a figure job's copy (`_adopt`) is used as given
    by a process that has none, and does not replace one it has."""
    from dualarm.control import registry

    assert plotting.presentation() == registry.presentation()
    assert plotting._style("adaptive")["label"] == registry.REGISTRY["adaptive"].label
    assert plotting._style("mine") == {"label": "mine"}
    plotting._adopt({"styles": {}, "pair": ("a", "b")})  # this process has one: kept
    assert plotting.presentation()["pair"] == registry.IMPROVEMENT_PAIR


def test_a_panel_title_placed_where_matplotlib_would_place_it():
    """`_panel_title` gives the title's place (`TITLE_Y`), which saves matplotlib placing
    it at every draw: the same pixels as the title it places, on a panel of errors of
    any size (an offset text at the top left included)."""
    import io

    from matplotlib.figure import Figure
    from PIL import Image

    def png(scale, given):
        fig = Figure(figsize=(12, 3.6), layout="constrained")
        for i, ax in enumerate(fig.subplots(1, 3)):
            ax.plot(np.linspace(0, 5, 50), scale * np.sin(np.linspace(0, 5, 50)))
            if given:
                plotting._panel_title(ax, "abc"[i], 0.2)
            else:
                ax.set_title(f"({'abc'[i]}) payload/arm 1:5", fontsize=10)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=plotting.DPI)
        return np.asarray(Image.open(buf))

    for scale in (1.0, 1e-13, 1e7):
        assert np.array_equal(png(scale, True), png(scale, False)), scale
