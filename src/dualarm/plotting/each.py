"""Figures of one-at-a-time sweeps (``combine = "each"``, e.g. the built-in
``robustness`` study): per mass ratio, one column per swept group and one row per
metric (RMS position error, RMS angle error, the estimate bound), one line per
controller against the swept value, the others at the base scenario's.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..errors import DualarmError
from . import ERROR_SCALE, _png_of, _style, ratio_label, save_formats_async, save_png_and_pdf

__all__ = ["plot_each", "write_each_figures"]

#: The rows of `plot_each`: a label and the metric from a table's columns.
ROWS = (
    ("RMS position error (mm)", lambda t: ERROR_SCALE * np.hypot(t["rms_x"], t["rms_y"])),
    (r"RMS $\theta_e$ error (mrad)", lambda t: ERROR_SCALE * t["rms_theta"]),
    (r"estimate bound $|\hat p - p|_\infty / |p|_\infty$", lambda t: t["estimate_bound"]),
)


def _at_base(col: np.ndarray, base) -> np.ndarray:
    """Which entries of a table column hold the base scenario's value."""
    if col.dtype.kind == "f":
        if base is None:
            return np.isnan(col)
        if isinstance(base, bool | int | float):
            return np.isclose(col, float(base), rtol=1e-12, atol=0.0)
        return np.zeros(col.shape, dtype=bool)
    return col == ("" if base is None else str(base))


def _groups(axes: list[dict]) -> list[list[dict]]:
    out: dict[int, list[dict]] = {}
    for a in axes:
        out.setdefault(int(a.get("group", len(out))), []).append(a)
    return list(out.values())


def plot_each(table: dict, axes: list[dict], ratio: float) -> Figure:
    """One ratio's figure of a one-at-a-time sweep.

    Parameters
    ----------
    table : dict of ndarray
        The results table (`dualarm.study.sweep.read_table`).
    axes : list of dict
        The manifest's axes (``key``, ``scale``, ``group``, ``base``, ``label``).
    ratio : float
        The payload/arm mass ratio of the rows drawn.

    Notes
    -----
    A run that stopped early (its arms near a singularity, say) is drawn with a
    hollow marker: its metrics cover only the time it ran. A failed run has none.
    The base scenario's point is on every column's line where its value can be
    drawn, otherwise it is a dotted horizontal line.
    """
    groups = _groups(axes)
    if not groups:
        raise DualarmError("a one-at-a-time sweep without axes has no figure")
    rows = [r for r in ROWS if r[0].startswith("estimate") is False
            or np.any(np.isfinite(table["estimate_bound"]))]
    fig = Figure(figsize=(3.2 * len(groups) + 1.6, 2.4 * len(rows) + 0.6),
                 layout="constrained")
    grid = fig.subplots(len(rows), len(groups), squeeze=False, sharey="row")
    at_ratio = np.isclose(table["ratio"], ratio, rtol=1e-12, atol=0.0)
    base_rows = at_ratio.copy()
    for a in axes:
        base_rows &= _at_base(table[a["key"]], a.get("base"))
    ctrls = list(dict.fromkeys(table["controller"][at_ratio]))
    done = table["status"] == "completed"
    for j, g in enumerate(groups):
        lead = g[0]
        others = at_ratio.copy()
        for a in axes:
            if a not in g:
                others &= _at_base(table[a["key"]], a.get("base"))
        x = table[lead["key"]]
        if x.dtype.kind != "f":
            raise DualarmError(f"axis '{lead['key']}' is not numeric: the one-at-a-time "
                               "figure needs numbers")
        log = lead.get("scale") == "log"
        drawable = np.isfinite(x) & ((x > 0) if log else True)
        for i, (label, metric) in enumerate(rows):
            ax = grid[i, j]
            y = metric(table)
            for c in ctrls:
                st = _style(c)
                sel = others & (table["controller"] == c) & drawable
                order = np.argsort(x[sel])
                xs, ys, ok = x[sel][order], y[sel][order], done[sel][order]
                line = ax.plot(xs, ys, color=st.get("color"), linestyle=st.get("linestyle", "-"),
                               label=st["label"], lw=1.2)[0]
                ax.plot(xs[ok], ys[ok], ls="none", marker="o", ms=3.5, color=line.get_color())
                ax.plot(xs[~ok], ys[~ok], ls="none", marker="o", ms=5, mfc="none",
                        color=line.get_color())
                base = base_rows & (table["controller"] == c)
                if np.any(base) and not np.any(base & drawable):
                    ax.axhline(float(y[base][0]), color=line.get_color(), ls=":", lw=0.9)
            if log:
                ax.set_xscale("log")
            if label.startswith("estimate"):  # (a held, exact estimate is 0)
                ax.set_yscale("symlog", linthresh=1e-2)
            else:
                ax.set_yscale("log")
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == len(rows) - 1:
                extra = "".join(f"\nwith {a['key']}" for a in g[1:])
                ax.set_xlabel(lead.get("label", lead["key"]) + extra, fontsize=8)
            ax.tick_params(labelsize=7)
    handles, labels = grid[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, frameon=False,
               ncol=min(len(labels), 3))
    fig.suptitle(f"payload/arm {ratio_label(ratio)}: one field at a time, the others at the "
                 "base scenario's\n(dotted: the base, where its value is off the axis; "
                 "hollow marker: the run stopped early)", fontsize=8)
    return fig


def write_each_figures(folder: str | os.PathLike, table: dict, axes: list[dict], *,
                       pool=None) -> list[str]:
    """`plot_each` for every ratio of the table, as ``folder/sweep-r<ratio>.png`` and
    ``.pdf``; returns the paths (PNG first). ``pool``: a process pool that draws the
    PDFs (`dualarm.study.executors.figure_pool`)."""
    folder = Path(folder)
    ratios = sorted({float(r) for r in table["ratio"] if math.isfinite(r)})
    if pool is None:
        saved = [save_png_and_pdf(folder / f"sweep-r{r:g}", plot_each, (table, axes, r), {})
                 for r in ratios]
    else:  # every ratio's figures queued on the pool first, then the rest drawn here
        figs = [(folder / f"sweep-r{r:g}", (table, axes, r)) for r in ratios]
        jobs = [save_formats_async(pool, stem, plot_each, a, {}) for stem, a in figs]
        saved = [(_png_of(png, stem, plot_each, a, {}), pdf)
                 for (stem, a), (png, pdf) in zip(figs, jobs, strict=True)]
        saved = [(png, pdf.get()) for png, pdf in saved]
    return [str(png) for png, _ in saved] + [str(pdf) for _, pdf in saved]
