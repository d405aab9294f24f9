"""Figures and animations of runs (matplotlib, object-oriented: no pyplot state).

Plot functions take ``ax=None`` (a new figure is made) and return what they
drew; nothing here shows a window. The study figures are the paper's
Figures 3-7: the initial and final configurations drawn to scale, the
normalised parameters rho, and the x, y, theta tracking errors, adaptive
against fixed parameters (and the full-order controller), per mass ratio.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .control.registry import IMPROVEMENT_PAIR, REGISTRY
from .errors import DualarmError
from .files import FILE_MODE, atomic_write
from .sim.closedloop import ClosedLoopResult
from .sim.result import SimulationResult

__all__ = [
    "arm_points",
    "plot_configuration",
    "plot_errors",
    "plot_rho",
    "ratio_label",
    "write_study_figures",
    "plot_sweep",
    "write_sweep_figure",
    "animate",
]

#: Line style and legend label of each built-in controller (from the registry).
STYLE = {e.name: {**e.style, "label": e.label} for e in REGISTRY.values()}
COORDS = (("x", "x_e error (mm)", "fig5_error_x"), ("y", "y_e error (mm)", "fig6_error_y"),
          ("theta", "theta_e error (mrad)", "fig7_error_theta"))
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


def plot_configuration(result: ClosedLoopResult, index: int = 0, *, ax=None, ghost: bool = True):
    """The arms and payload at one sample, to scale; the desired payload pose ghosted.

    Returns the list of artists.
    """
    ax = _new_ax(ax)
    geo, q = _needs(result, "geometry", "q")
    artists = []
    if ghost and result.x_ref is not None:
        ref = _payload_points(geo, result.x_ref[index])
        for p in ref[1:]:
            artists += ax.plot([ref[0, 0], p[0]], [ref[0, 1], p[1]], color="0.75", lw=9,
                               solid_capstyle="round")
    pay = _payload_points(geo, result.x[index])
    for j, p in enumerate(pay[1:]):
        artists += ax.plot([pay[0, 0], p[0]], [pay[0, 1], p[1]], color="0.2", lw=5,
                           solid_capstyle="round", label="payload" if j == 0 else None)
    artists += ax.plot(*pay[0], marker="+", color="w", ms=8, mew=2)
    for k, name in enumerate(result.arm_names):
        pts = arm_points(geo, k, q[index, result.arm_slice(k)])
        artists += ax.plot(pts[:, 0], pts[:, 1], "-o", color=f"C{k}", lw=2, ms=4,
                           label=f"arm {name}")
        artists += ax.plot(*pts[0], marker="^", color=f"C{k}", ms=10)
        artists += ax.plot(*pts[-1], marker="s", color=f"C{k}", ms=6, mfc="none")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    return artists


def plot_errors(runs: dict[str, ClosedLoopResult], coord: str, *, ax=None):
    """Tracking error of one coordinate (``"x"``, ``"y"``, ``"theta"``) versus time,
    one line per controller (``runs``: controller name -> result)."""
    ax = _new_ax(ax)
    j = ("x", "y", "theta").index(coord)
    artists = []
    for name, res in runs.items():
        st = STYLE.get(name, {"label": name})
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
    for j, (lab, ls) in enumerate((("rho1 = p1/M11", "-"), ("rho2 = p1/M22", "--"),
                                   ("rho3 = p2/M33", ":"))):
        artists += ax.plot(result.t, result.rho[:, j], ls, label=lab)
    ax.axhline(1.0, color="0.5", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("normalised parameter (1)")
    ax.grid(True, alpha=0.3)
    return artists


def _save(fig: Figure, stem: Path) -> list[Path]:
    paths = []
    for ext in ("png", "pdf"):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=150)
        paths.append(atomic_write(stem.parent / f"{stem.name}.{ext}", buf.getvalue()))
    return paths


def _panel_title(ax, letter: str, ratio: float) -> None:
    ax.set_title(f"({letter}) payload/arm {ratio_label(ratio)}", fontsize=10)


def write_study_figures(fig_dir: Path, outcomes, scn: dict) -> list[str]:
    """Figures 3-7 of a study as PNG and PDF; returns their paths relative to the
    study folder."""
    fig_dir = Path(fig_dir)
    by: dict[float, dict[str, ClosedLoopResult]] = {}
    for o in outcomes:
        if o.result is not None:
            by.setdefault(o.case.ratio, {})[o.case.controller] = o.result
    ratios = sorted(by)
    if not ratios:
        return []
    written: list[Path] = []
    letters = "abcdefghijklmnopqrstuvwxyz"
    ncol = len(ratios)
    # Fig. 3: initial and final configurations (the middle ratio's first controller)
    mid = ratios[len(ratios) // 2]
    ctrl = next(iter(by[mid]))
    res = by[mid][ctrl]
    fig = Figure(figsize=(10, 4.6), layout="constrained")
    axs = fig.subplots(1, 2, sharex=True, sharey=True)
    plot_configuration(res, 0, ax=axs[0])
    axs[0].set_title("(a) initial configuration", fontsize=10)
    plot_configuration(res, res.t.size - 1, ax=axs[1])
    axs[1].set_title(f"(b) final configuration, t = {res.t[-1]:.2f} s", fontsize=10)
    axs[1].legend(loc="best", fontsize=8)
    fig.suptitle(f"Configurations ({ratio_label(mid)}, {ctrl}; grey: desired payload pose)",
                 fontsize=11)
    written += _save(fig, fig_dir / "fig3_configurations")
    # Fig. 4: normalised parameters of the adaptive runs
    with_rho = [r for r in ratios if any(v.rho is not None for v in by[r].values())]
    if with_rho:
        fig = Figure(figsize=(4 * len(with_rho), 3.6), layout="constrained")
        axs = np.atleast_1d(fig.subplots(1, len(with_rho), sharey=True))
        for i, r in enumerate(with_rho):
            adapt_c = IMPROVEMENT_PAIR[1]  # the paper's Fig. 4 shows the adaptive runs
            name = adapt_c if adapt_c in by[r] else next(
                k for k, v in by[r].items() if v.rho is not None)
            plot_rho(by[r][name], ax=axs[i])
            _panel_title(axs[i], letters[i], r)
        axs[0].legend(fontsize=8)
        fig.suptitle("Normalised parameters rho (adaptive, reduced order)", fontsize=11)
        written += _save(fig, fig_dir / "fig4_rho")
    # Figs. 5-7: tracking errors
    for coord, _, stem in COORDS:
        fig = Figure(figsize=(4 * ncol, 3.6), layout="constrained")
        axs = np.atleast_1d(fig.subplots(1, ncol))
        for i, r in enumerate(ratios):
            plot_errors(by[r], coord, ax=axs[i])
            _panel_title(axs[i], letters[i], r)
        axs[0].legend(fontsize=8)
        fig.suptitle(f"{coord} tracking error, adaptation on and off", fontsize=11)
        written += _save(fig, fig_dir / stem)
    base = fig_dir.parent
    return [str(p.relative_to(base)) for p in written]


# ---------------------------------------------------------------------------
# sweeps

SWEEP_METRICS = {"rms_x": "RMS x_e error (m)", "rms_y": "RMS y_e error (m)",
                 "rms_theta": "RMS theta_e error (rad)", "max_x": "max |x_e error| (m)",
                 "max_y": "max |y_e error| (m)", "max_theta": "max |theta_e error| (rad)",
                 "t_end": "end time (s)", "wall_time": "wall time per run (s)"}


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
    order = [c for c in STYLE if c in set(col)]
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

    Runs that stopped early (status other than completed) are drawn with
    open markers. Logarithmic axes are drawn on log scales.
    """
    mask, x, y, scales = _sweep_selection(table, axes, x, y, where)
    if metric is not None and metric not in SWEEP_METRICS:
        raise DualarmError(f"--metric {metric}: one of {', '.join(SWEEP_METRICS)}")
    ctrls = _controllers(table["controller"][mask])
    if y is not None:
        return _sweep_heatmaps(table, mask, x, y, metric or "rms_x", scales, ctrls)
    metrics = [metric] if metric else ["rms_x", "rms_y", "rms_theta"]
    base_c, adapt_c = IMPROVEMENT_PAIR
    pair = metric is None and {base_c, adapt_c} <= set(ctrls)
    n_panels = len(metrics) + pair
    fig = Figure(figsize=(6.4, 2.3 * n_panels + 0.6), layout="constrained")
    axs = fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0]
    xs = table[x]
    stopped_any = False
    for ax, m in zip(axs, metrics, strict=False):
        for c in ctrls:
            sel = mask & (table["controller"] == c)
            order = np.argsort(xs[sel])
            xv, yv = xs[sel][order], table[m][sel][order]
            ok = (table["status"][sel][order] == "completed")
            st = STYLE.get(c, {"label": c})
            (line,) = ax.plot(xv, yv, color=st.get("color"), linestyle=st.get("linestyle", "-"),
                              marker="o", markersize=3, label=st["label"])
            if (~ok).any():
                stopped_any = True
                ax.plot(xv[~ok], yv[~ok], linestyle="none", marker="o", markersize=6,
                        markerfacecolor="white", color=line.get_color())
        vals = table[m][mask]
        if np.all(vals[np.isfinite(vals)] > 0):
            ax.set_yscale("log")
        ax.set_ylabel(SWEEP_METRICS[m])
        ax.grid(True, alpha=0.3, which="both")
    if pair:
        ax = axs[-1]
        by = {}
        for c in IMPROVEMENT_PAIR:
            sel = mask & (table["controller"] == c)
            by[c] = {float(v): i for v, i in zip(xs[sel], np.flatnonzero(sel), strict=True)}
        common = sorted(set(by[base_c]) & set(by[adapt_c]))
        for m, color in zip(("rms_x", "rms_y", "rms_theta"), ("tab:purple", "tab:orange",
                                                            "tab:brown"), strict=True):
            f = np.array([table[m][by[base_c][v]] for v in common])
            a = np.array([table[m][by[adapt_c][v]] for v in common])
            ax.plot(common, f / a, marker="o", markersize=3, color=color,
                    label=m.replace("rms_", ""))
        ax.axhline(1.0, color="0.5", linewidth=0.8)
        ax.set_yscale("log")
        ax.set_ylabel("RMS fixed / adaptive (1)")
        ax.legend(fontsize=8, ncol=3, title="improvement factor", title_fontsize=8)
        ax.grid(True, alpha=0.3, which="both")
    axs[0].legend(fontsize=8, loc="best")
    if stopped_any:
        axs[0].set_title("open markers: the run stopped early (an arm near a singularity)",
                         fontsize=8)
    for ax in axs:
        if scales.get(x) == "log":
            ax.set_xscale("log")
    axs[-1].set_xlabel(_axis_label(x))
    return fig


def _axis_label(key: str) -> str:
    return "payload/arm mass ratio" if key == "cases.ratios" else key


def _sweep_heatmaps(table, mask, x, y, metric, scales, ctrls) -> Figure:
    from matplotlib.colors import LogNorm

    xu = np.unique(table[x][mask])
    yu = np.unique(table[y][mask])
    fig = Figure(figsize=(4.0 * len(ctrls) + 0.8, 3.6), layout="constrained")
    axs = fig.subplots(1, len(ctrls), squeeze=False)[0]
    vals = table[metric][mask]
    fin = vals[np.isfinite(vals)]
    norm = LogNorm(fin.min(), fin.max()) if fin.size and np.all(fin > 0) else None
    mesh = None
    for ax, c in zip(axs, ctrls, strict=True):
        grid = np.full((yu.size, xu.size), np.nan)
        sel = np.flatnonzero(mask & (table["controller"] == c))
        for i in sel:
            jx = int(np.searchsorted(xu, table[x][i]))
            jy = int(np.searchsorted(yu, table[y][i]))
            if not math.isnan(grid[jy, jx]):
                raise DualarmError(f"two rows of controller {c} at {x} = {table[x][i]:g}, "
                                   f"{y} = {table[y][i]:g}: choose with --where")
            grid[jy, jx] = table[metric][i]
        mesh = ax.pcolormesh(_edges(xu, scales.get(x)), _edges(yu, scales.get(y)), grid,
                             norm=norm, shading="flat")
        ax.set_title(STYLE.get(c, {"label": c})["label"], fontsize=9)
        ax.set_xlabel(_axis_label(x))
        if scales.get(x) == "log":
            ax.set_xscale("log")
        if scales.get(y) == "log":
            ax.set_yscale("log")
    axs[0].set_ylabel(_axis_label(y))
    if mesh is not None:
        fig.colorbar(mesh, ax=list(axs), label=SWEEP_METRICS[metric])
    return fig


def _edges(v: np.ndarray, scale: str | None) -> np.ndarray:
    """Cell edges around sorted centres (geometric midpoints on a log axis)."""
    if v.size == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if scale == "log" else v[0] + np.array([-.5, .5])
    u = np.log(v) if scale == "log" else v
    mid = 0.5 * (u[1:] + u[:-1])
    e = np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])
    return np.exp(e) if scale == "log" else e


def write_sweep_figure(stem: str | os.PathLike, table: dict, axes: list[dict], **kw) -> list[str]:
    """`plot_sweep` saved as ``stem.png`` and ``stem.pdf``; returns the paths."""
    fig = plot_sweep(table, axes, **kw)
    return [str(p) for p in _save(fig, Path(stem))]


def animate(result: ClosedLoopResult, path: str | os.PathLike, *, fps: int = 20,
            speed: float = 1.0) -> Path:
    """Write a GIF of a run: arms and payload moving, the desired payload pose ghosted.

    Parameters
    ----------
    result : ClosedLoopResult
    path : path-like
        Output file (``.gif``); written atomically.
    fps : int
        Frames per second of the animation.
    speed : float
        Playback speed relative to real time.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    if result.t.size == 0:
        raise ValueError("the run has no samples to animate")
    step = max(1, int(round(speed / fps / max(np.median(np.diff(result.t)), 1e-9))))
    frames = list(range(0, result.t.size, step))
    if frames[-1] != result.t.size - 1:
        frames.append(result.t.size - 1)
    geo, q = _needs(result, "geometry", "q")
    every = np.vstack([arm_points(geo, k, q[i, result.arm_slice(k)])
                       for i in frames for k in range(len(result.arm_names))])
    pad = 0.15
    fig = Figure(figsize=(6, 5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    xlim = (every[:, 0].min() - pad, every[:, 0].max() + pad)
    ylim = (every[:, 1].min() - pad, every[:, 1].max() + pad)

    def draw(i):
        ax.clear()
        plot_configuration(result, i, ax=ax)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_title(f"t = {result.t[i]:.2f} s   ({result.status.code})", fontsize=10)
        return []

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps))
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
