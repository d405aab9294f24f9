"""Figures of spatial runs (`dualarm.sim.spatial`): the payload's tracking errors
(position ``|p - p_d|`` in mm, orientation ``|log(R R_d^T)|`` in mrad) of every
controller, and the adaptive controllers' estimates of the payload's mass and its
inertia about the vertical axis against the true values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import ERROR_SCALE, save_png_and_pdf

__all__ = ["plot_spatial", "write_spatial_figure", "SPATIAL_STYLE"]

#: Line style and legend label of each spatial controller.
SPATIAL_STYLE = {
    "computed_torque": {"color": "0.45", "ls": ":", "label": "computed torque"},
    "fixed": {"color": "tab:red", "ls": "--", "label": "fixed parameters"},
    "reduced": {"color": "tab:blue", "ls": "-", "label": "reduced-order adaptive"},
    "reduced_projected": {"color": "tab:cyan", "ls": "-.", "label": "reduced, projected"},
    "reduced_arms": {"color": "tab:purple", "ls": "-", "label": "reduced, arms compensated"},
    "full": {"color": "tab:green", "ls": "-", "label": "full-order adaptive"},
}


def plot_spatial(runs: dict, truth: np.ndarray, title: str = "") -> Figure:
    """Four panels: position error, angle error, mass estimate, ``Izz`` estimate.

    Parameters
    ----------
    runs : dict
        Controller name -> mapping with ``t`` (S,), ``e_pos`` (S,) (m), ``e_angle`` (S,)
        (rad), for adaptive controllers ``p_hat`` (S, 10), and ``stopped`` (bool) if
        the run stopped early.
    truth : (10,) array
        The payload's true parameters.
    """
    fig = Figure(figsize=(10, 6.4), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for name, r in runs.items():
        style = SPATIAL_STYLE.get(name, {"label": name})
        for ax, key in ((axes[0, 0], "e_pos"), (axes[0, 1], "e_angle")):
            y = ERROR_SCALE * np.asarray(r[key])
            (line,) = ax.plot(r["t"], y, **style)
            if r.get("stopped") and len(y):  # where a run stopped early: a cross
                ax.plot(r["t"][-1], y[-1], "x", color=line.get_color(), ms=8)
        p_hat = r.get("p_hat")
        if p_hat is not None and np.ptp(np.asarray(p_hat)[:, 0]) > 0:
            axes[1, 0].plot(r["t"], np.asarray(p_hat)[:, 0], **style)
            axes[1, 1].plot(r["t"], np.asarray(p_hat)[:, 9], **style)
    for ax, value in ((axes[1, 0], truth[0]), (axes[1, 1], truth[9])):
        ax.axhline(value, color="k", lw=0.8, ls="--", label="true value")
    labels = ("position error (mm)", "orientation error (mrad)",
              r"estimated mass $\hat m$ (kg)", r"estimated $\hat I_{zz}$ (kg m$^2$)")
    for ax, label in zip(axes.flat, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    for ax in axes[0]:
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_ylim(bottom=0)
    stopped = any(r.get("stopped") for r in runs.values())
    axes[0, 0].legend(fontsize=8, title="x: stopped early" if stopped else None,
                      title_fontsize=7)
    axes[1, 0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def write_spatial_figure(stem: Path, runs: dict, truth: np.ndarray, title: str = ""
                         ) -> tuple[Path, Path]:
    """`plot_spatial` saved as ``stem.png`` and ``stem.pdf`` (atomically)."""
    return save_png_and_pdf(Path(stem), plot_spatial, (runs, np.asarray(truth), title), {})
