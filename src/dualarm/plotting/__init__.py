"""Figures and animations of runs (matplotlib, object-oriented: no pyplot state).

Plot functions take ``ax=None`` (a new figure is made) and return what they
drew; nothing here shows a window. The study figures are the paper's
Figures 3-7: the initial and final configurations drawn to scale, the
normalised parameters rho, and the x, y, theta tracking errors, adaptive
against fixed parameters (and the full-order controller), per mass ratio.
"""

from __future__ import annotations

import functools
import io
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from ..errors import DualarmError
from ..files import atomic_write

if TYPE_CHECKING:  # this module imports neither numba nor the kernels (a figure process)
    from ..sim.closedloop import ClosedLoopResult
    from ..sim.result import SimulationResult

__all__ = [
    "arm_points",
    "plot_configuration",
    "configuration_legend",
    "plot_errors",
    "plot_rho",
    "ratio_label",
    "write_study_figures",
    "write_study_figure",
    "write_study_figure_at",
    "plot_sweep",
    "write_sweep_figure",
    "save_sweep_format",
    "save_png_and_pdf",
    "save_formats_async",
    "animate",
]

#: `presentation`, once read (from the registry, or given by a figure job's sender).
_PRESENTATION: dict = {}


def presentation() -> dict:
    """The built-in controllers' line styles and legend labels, and the paper's
    comparison pair (`dualarm.control.registry.presentation`). A figure job carries
    its sender's, so that a figure process need not import the registry (and numba)."""
    if not _PRESENTATION:
        from ..control import registry

        _PRESENTATION.update(registry.presentation())
    return _PRESENTATION


def _adopt(given: dict | None) -> None:
    """A figure job's `presentation` (its sender's), used unless this process has one."""
    if given is not None and not _PRESENTATION:
        _PRESENTATION.update(given)


def _style(name: str) -> dict:
    """Line style and label of controller ``name`` (its name alone if not built in)."""
    return presentation()["styles"].get(name, {"label": name})


COORDS = (("x", r"$x_e$ error (mm)", "fig5_error_x"), ("y", r"$y_e$ error (mm)", "fig6_error_y"),
          ("theta", r"$\theta_e$ error (mrad)", "fig7_error_theta"))
#: Tracking errors are drawn in mm and mrad, the units the summaries quote.
ERROR_SCALE = 1e3


def _needs(result: SimulationResult, *names: str) -> tuple:
    """The named fields of a result, or a `DualarmError` naming the missing ones."""
    values = tuple(getattr(result, n) for n in names)
    missing = [n for n, v in zip(names, values, strict=True) if v is None]
    if missing:
        raise DualarmError(f"this figure needs a run that recorded {', '.join(missing)} "
                           "(a closed-loop run from simulate_closed_loop or its CSV)")
    return values


def ratio_label(r: float) -> str:
    """Payload/arm mass ratio as the paper writes it: 1:5, 1:1, 5:1."""
    if r >= 1:
        return f"{r:g}:1"
    return f"1:{1 / r:g}"


def arm_points(geometry: dict, k: int, q: np.ndarray) -> np.ndarray:
    """Base, joint and tip positions (n+1, 2) of arm k at joint angles q."""
    arm = geometry["arms"][k]
    x, y, a = arm["base"]
    pts = [(x, y)]
    for length, qi in zip(arm["lengths"], q, strict=True):
        a += qi
        x += length * math.cos(a)
        y += length * math.sin(a)
        pts.append((x, y))
    return np.array(pts)


def _payload_points(geometry: dict, pose) -> np.ndarray:
    """Reference point and grasp points of the payload at ``pose`` (K+1, 2)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    pts = [(x, y)] + [(x + c * g[0] - s * g[1], y + s * g[0] + c * g[1])
                      for g in geometry["grasps"]]
    return np.array(pts)


def _new_ax(ax, **kw):
    if ax is not None:
        return ax
    fig = Figure(figsize=kw.pop("figsize", (5, 4)), layout="constrained")
    return fig.add_subplot(1, 1, 1)


#: The marks of `plot_configuration`, for a legend (`configuration_legend`).
_DESIRED = dict(color="C2", lw=1.6, ls="--", zorder=5)
_REFERENCE = dict(marker="P", color="w", mec="k", mew=0.8, ms=8, ls="none", zorder=6)


def plot_configuration(result: ClosedLoopResult, index: int = 0, *, ax=None, ghost: bool = True):
    """The arms and payload at one sample, to scale, with the desired payload pose
    drawn over it (dashed: visible where it coincides with the actual one).

    Marks: arm bases (triangles), joints (dots), grasps (open squares), the
    payload (thick grey) and its reference point x_e (a plus). Returns the list
    of artists; `configuration_legend` explains them.
    """
    ax = _new_ax(ax)
    geo, q = _needs(result, "geometry", "q")
    artists = []
    pay = _payload_points(geo, result.x[index])
    for p in pay[1:]:
        artists += ax.plot([pay[0, 0], p[0]], [pay[0, 1], p[1]], color="0.35", lw=6,
                           solid_capstyle="round", zorder=3)
    artists += ax.plot(*pay[0], **_REFERENCE)
    if ghost and result.x_ref is not None:
        ref = _payload_points(geo, result.x_ref[index])
        for p in ref[1:]:
            artists += ax.plot([ref[0, 0], p[0]], [ref[0, 1], p[1]], **_DESIRED)
    for k in range(len(result.arm_names)):
        pts = arm_points(geo, k, q[index, result.arm_slice(k)])
        artists += ax.plot(pts[:, 0], pts[:, 1], "-o", color=f"C{k}", lw=2, ms=4, zorder=4)
        artists += ax.plot(*pts[0], marker="^", color=f"C{k}", ms=10, zorder=4)
        artists += ax.plot(*pts[-1], marker="s", color=f"C{k}", ms=7, mfc="none", mew=1.5,
                           zorder=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    return artists


def configuration_legend(arm_names) -> tuple[list, list[str]]:
    """Legend handles and labels for every mark of `plot_configuration`."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="0.35", lw=6), Line2D([], [], **_DESIRED),
               Line2D([], [], **_REFERENCE)]
    labels = ["payload", "desired payload pose", "payload reference point"]
    for k, name in enumerate(arm_names):
        handles.append(Line2D([], [], color=f"C{k}", lw=2, marker="o", ms=4))
        labels.append(f"arm {name} (links, joints)")
    handles += [Line2D([], [], color="0.3", marker="^", ms=9, ls="none"),
                Line2D([], [], color="0.3", marker="s", ms=7, mfc="none", mew=1.5, ls="none")]
    labels += ["arm base", "grasp (end effector)"]
    return handles, labels


def plot_errors(runs: dict[str, ClosedLoopResult], coord: str, *, ax=None):
    """Tracking error of one coordinate (``"x"``, ``"y"``, ``"theta"``) versus time,
    one line per controller (``runs``: controller name -> result)."""
    ax = _new_ax(ax)
    j = ("x", "y", "theta").index(coord)
    artists = []
    for name, res in runs.items():
        st = _style(name)
        (error,) = _needs(res, "error")
        artists += ax.plot(res.t, ERROR_SCALE * error[:, j], **st)
        if res.status.code != "completed" and res.t.size:
            artists += ax.plot(res.t[-1], ERROR_SCALE * error[-1, j], "x", color=st.get("color"),
                               ms=9, label=f"{name}: stopped ({res.status.code})")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(next(label for c, label, _ in COORDS if c == coord))
    ax.grid(True, alpha=0.3)
    return artists


def plot_rho(result: ClosedLoopResult, *, ax=None):
    """Normalised parameters rho = [p1/M11, p1/M22, p2/M33] versus time (Fig. 4)."""
    ax = _new_ax(ax)
    artists: list = []
    if result.rho is None:
        return artists
    for j, (lab, ls) in enumerate(((r"$\rho_1 = p_1/M_{11}$", "-"),
                                   (r"$\rho_2 = p_1/M_{22}$", "--"),
                                   (r"$\rho_3 = p_2/M_{33}$", ":"))):
        artists += ax.plot(result.t, result.rho[:, j], ls, label=lab)
    ax.axhline(1.0, color="0.5", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"normalised parameter $\rho$ (1)")
    ax.grid(True, alpha=0.3)
    return artists


#: The formats every figure is saved in, in this order.
FORMATS = ("png", "pdf")


#: The resolution of the saved figures (dots per inch; the PDFs' images and layout too).
DPI = 150


def _save(fig: Figure, stem: Path, formats=FORMATS) -> list[Path]:
    _lay_out(fig, DPI)
    paths = []
    for ext in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=DPI)
        paths.append(atomic_write(stem.parent / f"{stem.name}.{ext}", buf.getvalue()))
    return paths


def _lay_out(fig: Figure, dpi: float) -> None:
    """Run ``fig``'s layout engine once, as a PNG's save at ``dpi`` would, then remove
    the engine, keeping the positions.

    A save draws a figure that has a layout engine (even ``"none"``'s placeholder)
    twice: once without output, to lay it out, then for the file. Laid out here, every
    format's save draws it once, with the same pixels: Figures 3-7 took 0.13-0.34 s
    less of 1.7-2.9 s in one process (5 runs each, in alternation). Every format gets
    the PNG's layout, a PDF drawn alone too.
    """
    engine = fig.get_layout_engine()
    if engine is not None and fig.axes:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        before = fig.dpi
        FigureCanvasAgg(fig)  # the renderer the layout measures text with: a PNG's
        fig.dpi = dpi
        try:
            engine.execute(fig)
        except ValueError:  # as matplotlib's draw: the layout cannot be made; kept as is
            pass
        finally:
            fig.dpi = before
    with matplotlib.rc_context({"figure.autolayout": False,
                                "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)


#: Where an axes title goes, given (``set_title(y=...)``): matplotlib otherwise places
#: it again at every layout pass and draw, from the y axis's tick labels, to clear an
#: offset text at the top left that a centred title on these panels does not meet:
#: 13-15 % of drawing and saving Fig. 5, the same pixels.
TITLE_Y = 1.0


def _panel_title(ax, letter: str, ratio: float) -> None:
    ax.set_title(f"({letter}) payload/arm {ratio_label(ratio)}", fontsize=10, y=TITLE_Y)


def _configurations_figure(res: ClosedLoopResult, what: str) -> Figure:
    """Fig. 3: the initial and final configurations side by side, sized to the
    drawing (equal axes), the legend to the right."""
    probe = Figure()
    ax = probe.add_subplot(1, 1, 1)
    for i in (0, res.t.size - 1):
        plot_configuration(res, i, ax=ax)
    ax.margins(0.06)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    height = 4.4
    panel = max(1.6, min(4.5, (height - 1.2) * (x1 - x0) / (y1 - y0)))
    fig = Figure(figsize=(2 * panel + 3.4, height), layout="constrained")
    axs = fig.subplots(1, 2, sharex=True, sharey=True)
    for ax, i, title in ((axs[0], 0, "(a) initial configuration"),
                         (axs[1], res.t.size - 1, f"(b) final configuration, t = "
                                                  f"{res.t[-1]:.2f} s")):
        plot_configuration(res, i, ax=ax)
        ax.set_title(title, fontsize=10, y=TITLE_Y)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    axs[1].set_ylabel("")
    handles, labels = configuration_legend(res.arm_names)
    fig.legend(handles, labels, loc="outside right center", fontsize=8, frameon=False)
    fig.suptitle(f"Configurations ({what})", fontsize=11)
    return fig


#: The figures of a study, in order (each a PNG and a PDF in ``figures/``).
STUDY_FIGURES = ("fig3_configurations", "fig4_rho", *(stem for _, _, stem in COORDS))
#: What each study figure takes to draw and save as PNG and PDF, relative (measured on
#: 2 cores: 0.22-0.42 s for Fig. 3 to 0.41-0.46 s for Fig. 5; laid out once, titles
#: placed, 0.26-0.27 s for Fig. 3 to 0.31-0.5 s for the others): `write_study_figures`
#: and `write_study_figure_at` start the slowest first, so that processes that take
#: the next figure when they finish one finish together.
FIGURE_COST = {"fig3_configurations": 0.22, "fig4_rho": 0.27, "fig5_error_x": 0.42,
               "fig6_error_y": 0.31, "fig7_error_theta": 0.30}


def write_study_figures(fig_dir: Path, outcomes, scn: dict, *, map=map) -> list[str]:
    """Figures 3-7 of a study as PNG and PDF; returns their paths relative to the
    study folder. ``map`` draws them (one call per figure, any order: a process
    pool's ``map`` draws them in parallel)."""
    fig_dir = Path(fig_dir)
    by = _by_ratio((o.case.ratio, o.case.controller, o.result) for o in outcomes
                   if o.result is not None)
    names = _study_figure_names(by)
    # the slowest figure first, so that a pool's workers finish together
    order = _slowest_first(names)
    drawn = dict(zip(order, map(functools.partial(write_study_figure, fig_dir, by=by), order),
                     strict=True))
    return _relative(fig_dir, [p for n in names for p in drawn[n]])


def _slowest_first(names: list[str]) -> list[str]:
    """Study figures by `FIGURE_COST`, the slowest first."""
    return sorted(names, key=lambda n: -FIGURE_COST[n])


def _relative(fig_dir: Path, written: list) -> list[str]:
    """Paths written in ``fig_dir``, relative to the study folder (its parent)."""
    return [str(Path(p).relative_to(fig_dir.parent)) for p in written]


def _by_ratio(runs) -> dict[float, dict[str, ClosedLoopResult]]:
    """``(ratio, controller, result)`` triples by ratio and controller (``by`` of
    `write_study_figure`)."""
    by: dict[float, dict[str, ClosedLoopResult]] = {}
    for ratio, controller, result in runs:
        by.setdefault(ratio, {})[controller] = result
    return by


def _study_figure_names(by: dict) -> list[str]:
    """The figures of `STUDY_FIGURES` that the results ``by`` (ratio -> controller ->
    result) have data for: Fig. 4 only with an adaptive run; none without results."""
    if not by:
        return []
    has_rho = any(v.rho is not None for d in by.values() for v in d.values())
    return [n for n in STUDY_FIGURES if n != "fig4_rho" or has_rho]


def write_study_figure_at(fig_dir: Path, runs: list, k: int,
                          styles: dict | None = None) -> tuple[list[str], int]:
    """Figure ``k`` of a study's figures (`write_study_figures`), slowest first by
    `FIGURE_COST`: a figure process's job, which the study sends by name, the next
    ``k`` to whichever process finishes first. ``runs``: the cases' results as
    ``(ratio, controller, result)`` triples (a result, or its
    `dualarm.sim.record.FigureRun`); ``styles``: the sender's `presentation`.
    Returns the paths written (none if ``k`` is past the last figure), relative to the
    study folder, and how many figures the study has.
    """
    _adopt(styles)
    fig_dir = Path(fig_dir)
    by = _by_ratio(runs)
    names = _slowest_first(_study_figure_names(by))
    written = write_study_figure(fig_dir, names[k], by=by) if k < len(names) else []
    return _relative(fig_dir, written), len(names)


def write_study_figure(fig_dir: Path, name: str, *, by: dict) -> list[Path]:
    """One figure of `STUDY_FIGURES` (``by``: ratio -> controller -> result), saved."""
    ratios = sorted(by)
    letters = "abcdefghijklmnopqrstuvwxyz"
    if name == "fig3_configurations":  # the middle ratio's first controller
        mid = ratios[len(ratios) // 2]
        ctrl = next(iter(by[mid]))
        return _save(_configurations_figure(by[mid][ctrl], f"{ratio_label(mid)}, {ctrl}"),
                     fig_dir / name)
    if name == "fig4_rho":  # normalised parameters of the adaptive runs
        with_rho = [r for r in ratios if any(v.rho is not None for v in by[r].values())]
        fig = Figure(figsize=(4 * len(with_rho), 3.6), layout="constrained")
        axs = np.atleast_1d(fig.subplots(1, len(with_rho), sharey=True))
        for i, r in enumerate(with_rho):
            adapt_c = presentation()["pair"][1]  # the paper's Fig. 4: the adaptive runs
            ctrl = adapt_c if adapt_c in by[r] else next(
                k for k, v in by[r].items() if v.rho is not None)
            plot_rho(by[r][ctrl], ax=axs[i])
            _panel_title(axs[i], letters[i], r)
            if i:
                axs[i].set_ylabel("")  # the panels share the y axis
        axs[0].legend(fontsize=8)
        fig.suptitle(r"Normalised parameters $\rho$ (adaptive, reduced order)", fontsize=11)
        return _save(fig, fig_dir / name)
    coord = next(c for c, _, stem in COORDS if stem == name)  # Figs. 5-7: tracking errors
    fig = Figure(figsize=(4 * len(ratios), 3.6), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(ratios)))
    for i, r in enumerate(ratios):
        plot_errors(by[r], coord, ax=axs[i])
        _panel_title(axs[i], letters[i], r)
    axs[0].legend(fontsize=8)
    symbol = {"x": "$x_e$", "y": "$y_e$", "theta": r"$\theta_e$"}[coord]
    fig.suptitle(f"{symbol} tracking error, adaptation on and off", fontsize=11)
    return _save(fig, fig_dir / name)


# ---------------------------------------------------------------------------
# sweeps

SWEEP_METRICS = {"rms_x": "RMS $x_e$ error (m)", "rms_y": "RMS $y_e$ error (m)",
                 "rms_theta": r"RMS $\theta_e$ error (rad)", "max_x": "max $|x_e|$ error (m)",
                 "max_y": "max $|y_e|$ error (m)", "max_theta": r"max $|\theta_e|$ error (rad)",
                 "estimate_bound": r"estimate bound $|\hat p - p|_\infty / |p|_\infty$",
                 "t_end": "end time (s)", "wall_time": "wall time per run (s)"}
#: A curve whose largest value is this many times below every other curve's smallest
#: (the exact-model controller at rounding level, 1e-16) is left off the log axis,
#: with a note, so that it does not squeeze the others.
OFF_SCALE = 1e4
#: At most this many tick labels along a heatmap axis (at sampled values).
MAX_TICKS = 8


def _match(col: np.ndarray, value: str) -> np.ndarray:
    if col.dtype.kind == "f":
        try:
            v = float(value)
        except ValueError:
            return np.zeros(col.shape, dtype=bool)
        return np.isclose(col, v, rtol=1e-9, atol=0.0)
    return col == value


def _sweep_selection(table: dict, axes: list[dict], x, y, where) -> tuple:
    """Rows selected by ``where``, the x (and y) axis and their scales."""
    n = len(table["case_id"])
    mask = np.ones(n, dtype=bool)
    for key, value in where:
        if key not in table:
            raise DualarmError(f"--where {key}: no such column (columns: "
                               f"{', '.join(table)})")
        mask &= _match(table[key], value)
    if not mask.any():
        raise DualarmError("no rows left after --where " + ", ".join(f"{k}={v}" for k, v in where))
    numeric = [a["key"] for a in axes if table[a["key"]].dtype.kind == "f"]
    scales = {a["key"]: a["scale"] for a in axes}
    for name, key in (("--x", x), ("--y", y)):
        if key is not None and key not in numeric:
            raise DualarmError(f"{name} {key}: not a numeric swept field (numeric axes: "
                               f"{', '.join(numeric) or 'none'})")
    if x is None:
        if not numeric:
            raise DualarmError("the sweep has no numeric axis to plot against")
        x = numeric[0]
    free = [k for k in numeric if k not in (x, y) and np.unique(table[k][mask]).size > 1]
    if free:
        k = free[0]
        vals = ", ".join(f"{v:g}" for v in np.unique(table[k][mask])[:5])
        raise DualarmError(f"axis '{k}' varies too ({vals}, ...): pick one value with "
                           f"--where {k}=VALUE, or plot it with --y {k}")
    return mask, x, y, scales


def _controllers(col: np.ndarray) -> list[str]:
    order = [c for c in presentation()["styles"] if c in set(col)]
    return order + sorted(set(col) - set(order))


def plot_sweep(table: dict, axes: list[dict], *, x: str | None = None, y: str | None = None,
               metric: str | None = None, where=()) -> Figure:
    """Swept metrics against one swept field (one curve per controller) or two (heatmaps).

    Parameters
    ----------
    table : dict
        Columns of a sweep's results table (`dualarm.study.sweep.read_table`).
    axes : list of dict
        The sweep's axes (``key``, ``scale``) from its ``sweep.json``.
    x, y : str, optional
        Swept fields (key paths). Default x: the first numeric axis; with
        ``y`` a heatmap per controller of one metric.
    metric : str, optional
        One column to draw (default: the three RMS errors, with the
        fixed/adaptive improvement factor when both controllers ran; for a
        heatmap ``rms_x``).
    where : sequence of (key, value)
        Keep only the rows whose column equals the value (needed when more
        axes vary than are drawn).

    Runs that stopped early at a singular arm are drawn with open circles;
    failed runs (NaN metrics: failed, timed out, error) as x marks. A swept axis
    of ``scale = "log"`` is drawn on a log scale; metric axes are logarithmic when
    every value is positive, and a curve far below the others (the exact-model
    controller at 1e-16) is left off with a note (`OFF_SCALE`). Heatmap cells
    are one per sampled pair, ticks at the sampled values. The axes' ``label``
    entries (`dualarm.study.labels.labelled_axes`) name them.
    """
    mask, x, y, scales = _sweep_selection(table, axes, x, y, where)
    labels = {a["key"]: a.get("label") or _axis_label(a["key"]) for a in axes}
    if metric is not None and metric not in SWEEP_METRICS:
        raise DualarmError(f"--metric {metric}: one of {', '.join(SWEEP_METRICS)}")
    ctrls = _controllers(table["controller"][mask])
    if y is not None:
        return _sweep_heatmaps(table, mask, x, y, metric or "rms_x", scales, ctrls, labels)
    metrics = [metric] if metric else ["rms_x", "rms_y", "rms_theta"]
    base_c, adapt_c = presentation()["pair"]
    pair = metric is None and {base_c, adapt_c} <= set(ctrls)
    n_panels = len(metrics) + pair
    fig = Figure(figsize=(6.4, 2.3 * n_panels + 0.8), layout="constrained")
    axs = fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0]
    xs = table[x]
    marks: set[str] = set()
    for ax, m in zip(axs, metrics, strict=False):
        marks |= _metric_panel(ax, table, mask, xs, m, ctrls)
    if pair:
        _improvement_panel(axs[-1], table, mask, xs)
    axs[0].legend(fontsize=8, loc="best")
    notes = {"stopped": "open circles: the run stopped early (an arm near a singularity)",
             "failed": "x at the bottom: the run failed or timed out (no metrics)"}
    if marks:
        axs[0].set_title("; ".join(notes[k] for k in sorted(marks, reverse=True)), fontsize=8,
                         y=TITLE_Y)
    for ax in axs:
        if scales.get(x) == "log":
            ax.set_xscale("log")
    axs[-1].set_xlabel(labels.get(x, _axis_label(x)))
    _minor_grids(axs)
    return fig


def _minor_grids(axs) -> None:
    """The minor grid lines of the log axes of ``axs`` drawn as one line collection per
    axis, in the grid's style, instead of from minor ticks (which go, marks and all).

    matplotlib makes a tick object (its marks, labels and grid line) for each of the
    30-40 minor ticks of a log axis, at every layout pass: saving the mass-ratio
    sweep's four-panel figure took 0.5 s, 0.3 s of it on minor ticks. Call it last:
    the lines are placed at the limits the axes have then. (All axes' lines first,
    then no minor ticks: axes that share an axis share its locator.)
    """
    import matplotlib as mpl
    from matplotlib.collections import LineCollection
    from matplotlib.ticker import NullLocator

    rc = mpl.rcParams
    grids = []
    for ax in axs:
        for axis, transform, lims, vertical in (
                (ax.xaxis, ax.get_xaxis_transform(), ax.get_xlim(), True),
                (ax.yaxis, ax.get_yaxis_transform(), ax.get_ylim(), False)):
            if axis.get_scale() == "log":
                lo, hi = sorted(lims)
                locs = [v for v in axis.get_minorticklocs() if lo <= v <= hi]
                grids.append((ax, axis, transform, [[(v, 0.0), (v, 1.0)] if vertical
                                                    else [(0.0, v), (1.0, v)] for v in locs]))
    for ax, axis, transform, segments in grids:
        axis.set_minor_locator(NullLocator())
        ax.add_collection(LineCollection(
            segments, transform=transform, colors=rc["grid.color"], alpha=0.3,
            linewidths=rc["grid.linewidth"], linestyles=rc["grid.linestyle"],
            zorder=axis.get_zorder()), autolim=False)  # the grid's (`set_axisbelow`)


def _metric_panel(ax, table, mask, xs, m, ctrls) -> set[str]:
    """One metric against x, a curve per controller: runs that stopped early with open
    circles, failed runs (NaN metrics) as x marks along the bottom; a curve far below
    the others on a log axis is left off it with a note (`OFF_SCALE`). Returns the
    kinds of marks drawn."""
    marks: set[str] = set()
    ranges = {}
    for c in ctrls:
        sel = mask & (table["controller"] == c)
        order = np.argsort(xs[sel])
        xv, yv = xs[sel][order], table[m][sel][order]
        status = table["status"][sel][order]
        st = _style(c)
        (line,) = ax.plot(xv, yv, color=st.get("color"), linestyle=st.get("linestyle", "-"),
                          marker="o", markersize=3, label=st["label"])
        finite = np.isfinite(yv)
        early = finite & (status != "completed")
        if early.any():
            marks.add("stopped")
            ax.plot(xv[early], yv[early], linestyle="none", marker="o", markersize=6,
                    markerfacecolor="white", color=line.get_color())
        if (~finite).any():
            marks.add("failed")
            ax.plot(xv[~finite], np.full((~finite).sum(), 0.03), linestyle="none", marker="x",
                    markersize=7, mew=1.5, color=line.get_color(), clip_on=False,
                    transform=ax.get_xaxis_transform())
        if finite.any():
            ranges[c] = (float(yv[finite].min()), float(yv[finite].max()))
    vals = np.array([v for r in ranges.values() for v in r])
    if vals.size and np.all(vals > 0):
        ax.set_yscale("log")
        low = _off_scale(ranges)
        if low:
            kept = [r for c, r in ranges.items() if c not in low]
            lo, hi = min(r[0] for r in kept), max(r[1] for r in kept)
            ax.set_ylim(lo / 2, hi * 2)
            ax.text(0.01, 0.04, "; ".join(
                f"{_style(c)['label']}: {ranges[c][0]:.1e} to "
                f"{ranges[c][1]:.1e}, below this axis" for c in low),
                transform=ax.transAxes, fontsize=7, color="0.3", va="bottom")
    ax.set_ylabel(SWEEP_METRICS[m])
    ax.grid(True, alpha=0.3)  # the minor grid: `_minor_grids`
    return marks


def _off_scale(ranges: dict) -> list[str]:
    """Controllers whose curves lie more than `OFF_SCALE` below all the others."""
    low: list[str] = []
    rest = dict(ranges)
    while len(rest) > 1:
        c = min(rest, key=lambda k: rest[k][1])
        if rest[c][1] * OFF_SCALE > min(r[0] for k, r in rest.items() if k != c):
            break
        low.append(c)
        del rest[c]
    return low


def _improvement_panel(ax, table, mask, xs) -> None:
    """RMS error of the fixed-parameter controller over the adaptive one's."""
    pair = presentation()["pair"]
    base_c, adapt_c = pair
    by = {}
    for c in pair:
        sel = mask & (table["controller"] == c)
        by[c] = {float(v): i for v, i in zip(xs[sel], np.flatnonzero(sel), strict=True)}
    common = sorted(set(by[base_c]) & set(by[adapt_c]))
    for m, color, name in (("rms_x", "tab:purple", "$x_e$"), ("rms_y", "tab:orange", "$y_e$"),
                           ("rms_theta", "tab:brown", r"$\theta_e$")):
        f = np.array([table[m][by[base_c][v]] for v in common])
        a = np.array([table[m][by[adapt_c][v]] for v in common])
        ax.plot(common, f / a, marker="o", markersize=3, color=color, label=name)
    ax.axhline(1.0, color="0.5", linewidth=0.8)
    ax.set_yscale("log")
    ax.set_ylabel("RMS fixed / adaptive (1)")
    ax.legend(fontsize=8, ncol=3, title="improvement factor", title_fontsize=8)
    ax.grid(True, alpha=0.3)  # the minor grid: `_minor_grids`


def _axis_label(key: str) -> str:
    return "payload/arm mass ratio" if key == "cases.ratios" else key


def _sampled_ticks(axis, values: np.ndarray) -> None:
    """Ticks of a heatmap axis (cells at 0, 1, ...) labelled with the sampled values
    (at most `MAX_TICKS` of them, evenly picked)."""
    step = max(1, math.ceil(values.size / MAX_TICKS))
    idx = np.arange(0, values.size, step)
    axis.set_ticks(idx, labels=[_tick_text(v) for v in values[idx]])


def _tick_text(v: float) -> str:
    v = float(v)
    return f"{int(v):,}" if v.is_integer() and abs(v) < 1e7 else f"{v:.3g}"


def _heat_norm(vals: np.ndarray):
    from matplotlib.colors import LogNorm, Normalize

    fin = vals[np.isfinite(vals)]
    if not fin.size:
        return Normalize(0.0, 1.0)
    return LogNorm(fin.min(), fin.max()) if np.all(fin > 0) else Normalize(fin.min(), fin.max())


def _sweep_heatmaps(table, mask, x, y, metric, scales, ctrls, labels) -> Figure:
    """One heatmap of ``metric`` per controller: a cell per sampled (x, y) pair, equal
    in size whatever the spacing, ticks at the sampled values; failed runs marked x.
    A controller far below the others (`OFF_SCALE`) gets its own colour scale."""
    xu = np.unique(table[x][mask])
    yu = np.unique(table[y][mask])
    grids, failed, ranges = {}, {}, {}
    for c in ctrls:
        grid = np.full((yu.size, xu.size), np.nan)
        bad = []
        seen = set()
        for i in np.flatnonzero(mask & (table["controller"] == c)):
            jx = int(np.searchsorted(xu, table[x][i]))
            jy = int(np.searchsorted(yu, table[y][i]))
            if (jy, jx) in seen:
                raise DualarmError(f"two rows of controller {c} at {x} = {table[x][i]:g}, "
                                   f"{y} = {table[y][i]:g}: choose with --where")
            seen.add((jy, jx))
            grid[jy, jx] = table[metric][i]
            if not math.isfinite(table[metric][i]):
                bad.append((jx, jy))
        grids[c], failed[c] = grid, bad
        fin = grid[np.isfinite(grid)]
        if fin.size:
            ranges[c] = (float(fin.min()), float(fin.max()))
    positive = all(r[0] > 0 for r in ranges.values())
    apart = set(_off_scale(ranges)) if positive else set()
    shared = [c for c in ctrls if c not in apart]
    main_norm = _heat_norm(np.concatenate([grids[c].ravel() for c in shared] or [[]]))
    fig = Figure(figsize=(4.0 * len(ctrls) + 0.8 * (1 + len(apart)), 3.8), layout="constrained")
    axs = fig.subplots(1, len(ctrls), squeeze=False)[0]
    shared_mesh = None
    for ax, c in zip(axs, ctrls, strict=True):
        norm = _heat_norm(grids[c].ravel()) if c in apart else main_norm
        mesh = ax.pcolormesh(np.arange(xu.size + 1) - 0.5, np.arange(yu.size + 1) - 0.5,
                             grids[c], norm=norm, shading="flat")
        if failed[c]:
            fx, fy = zip(*failed[c], strict=True)
            ax.plot(fx, fy, linestyle="none", marker="x", color="k", markersize=8, mew=1.5)
        ax.set_title(_style(c)["label"]
                     + (" (own colour scale)" if c in apart else ""), fontsize=9, y=TITLE_Y)
        ax.set_xlabel(labels.get(x, x))
        _sampled_ticks(ax.xaxis, xu)
        _sampled_ticks(ax.yaxis, yu)
        if c in apart:
            fig.colorbar(mesh, ax=ax, label=SWEEP_METRICS[metric])
        else:
            shared_mesh = mesh
    axs[0].set_ylabel(labels.get(y, y))
    if any(failed.values()):
        fig.suptitle("x: the run failed or timed out (no metrics)", fontsize=8)
    if shared_mesh is not None:
        fig.colorbar(shared_mesh, ax=[a for a, c in zip(axs, ctrls, strict=True)
                                      if c not in apart], label=SWEEP_METRICS[metric])
    return fig


def write_sweep_figure(stem: str | os.PathLike, table: dict, axes: list[dict], *, pool=None,
                       **kw) -> list[str]:
    """`plot_sweep` saved as ``stem.png`` and ``stem.pdf``; returns the paths.

    With ``pool`` (a process pool, `dualarm.study.executors.figure_pool`) one of
    its workers draws the PDF while this process draws the PNG: each format
    takes about as long as the other (0.5-0.6 s for the mass-ratio sweep here).
    """
    return [str(p) for p in save_png_and_pdf(Path(stem), plot_sweep, (table, axes), kw, pool)]


def save_sweep_format(stem: str | os.PathLike, table: dict, axes: list[dict], ext: str,
                      styles: dict | None = None) -> Path:
    """`write_sweep_figure`'s figure in one format, ``ext`` ("png" or "pdf"): a figure
    process's job, which `dualarm sweep` sends by name
    (`dualarm.study.executors.call_named`) with its `presentation` (``styles``)."""
    return _save_format(Path(stem), plot_sweep, (table, axes), {}, ext, styles)


def save_png_and_pdf(stem: Path, plot, args: tuple, kw: dict, pool=None) -> tuple[Path, Path]:
    """The figure ``plot(*args, **kw)`` saved as ``stem.png`` and ``stem.pdf``. With
    ``pool`` a worker of it draws the PDF (``plot`` and its arguments must pickle:
    a module-level function) while this process draws the PNG; a pool with an
    ``n_workers`` of two or more (`dualarm.study.executors.FigureWorkers`) draws both."""
    if pool is None:
        png, pdf = _save(plot(*args, **kw), stem)
        return png, pdf
    png_job, pdf_job = save_formats_async(pool, stem, plot, args, kw)
    png = _png_of(png_job, stem, plot, args, kw)
    return png, pdf_job.get()


def save_formats_async(pool, stem: Path, plot, args: tuple, kw: dict):
    """The PDF of ``plot(*args, **kw)`` queued on ``pool``, and the PNG too when it has
    two or more workers (``n_workers``): the jobs ``(png or None, pdf)``."""
    mine = presentation()
    pdf = pool.apply_async(_save_format, (stem, plot, args, kw, "pdf", mine))
    both = getattr(pool, "n_workers", 1) >= 2
    return (pool.apply_async(_save_format, (stem, plot, args, kw, "png", mine)) if both
            else None), pdf


def _png_of(png_job, stem: Path, plot, args: tuple, kw: dict) -> Path:
    """The PNG of `save_formats_async`'s jobs: its job's, or drawn here when the pool
    had no worker for it (``png_job`` None)."""
    return _save_format(stem, plot, args, kw, "png") if png_job is None else png_job.get()


def _save_format(stem: Path, plot, args: tuple, kw: dict, ext: str,
                 styles: dict | None = None) -> Path:
    """``plot(*args, **kw)`` saved in one format (a worker's share of `save_png_and_pdf`;
    ``styles``: the sender's `presentation`)."""
    _adopt(styles)
    return _save(plot(*args, **kw), stem, (ext,))[0]


# the animations (their module uses this one's drawing of a configuration)
from .animation import animate  # noqa: E402
