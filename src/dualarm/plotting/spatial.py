"""Figures of spatial runs (`dualarm.sim.spatial`): the payload's tracking errors
(position ``|p - p_d|`` in mm, orientation ``|log(R R_d^T)|`` in mrad) of every
controller, the adaptive controllers' estimates of the payload's mass and its
inertia about the vertical axis against the true values, and a 3-D animation of
one run (`animate_spatial`: the arms as stick figures, the box and where it
should be), and a spatial sweep's metrics against one swept key
(`plot_spatial_sweep`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import ERROR_SCALE, _save_format, save_png_and_pdf
from .animation import animation_frames, save_gif

__all__ = ["plot_spatial", "write_spatial_figure", "save_spatial_format", "SPATIAL_STYLE",
           "animate_spatial", "box_sides", "plot_spatial_sweep", "write_spatial_sweep_figure",
           "SPATIAL_SWEEP_METRICS"]

#: The metrics a spatial sweep's figure can draw (`sweep.csv`'s columns) and their
#: axis labels; the first two are the default panels.
SPATIAL_SWEEP_METRICS = {
    "rms_position_mm": "RMS position error (mm)",
    "rms_angle_mrad": "RMS orientation error (mrad)",
    "max_position_mm": "largest position error (mm)",
    "max_angle_mrad": "largest orientation error (mrad)",
    "peak_torque_fraction": "peak torque / limit",
    "mass_estimate_kg": "final mass estimate (kg)",
    "max_internal_force_N": "largest internal force (N)",
}

#: Line style and legend label of each spatial controller.
SPATIAL_STYLE = {
    "computed_torque": {"color": "0.45", "ls": ":", "label": "computed torque"},
    "fixed": {"color": "tab:red", "ls": "--", "label": "fixed parameters"},
    "reduced": {"color": "tab:blue", "ls": "-", "label": "reduced-order adaptive"},
    "reduced_projected": {"color": "tab:cyan", "ls": "-.", "label": "reduced, projected"},
    "reduced_consistent": {"color": "tab:olive", "ls": "-.",
                           "label": "reduced, a rigid body kept"},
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


def save_spatial_format(stem: Path, runs: dict, truth: np.ndarray, title: str, ext: str
                        ) -> Path:
    """`write_spatial_figure`'s figure in one format, ``ext`` ("png" or "pdf"): a figure
    process's job, sent by name (`dualarm.study.executors.call_named`)."""
    return _save_format(Path(stem), plot_spatial, (runs, np.asarray(truth), title), {}, ext)


def box_sides(mass: float, inertia) -> np.ndarray:
    """The sides (3,) (m) of the solid box with this mass and (body-axes) inertia's
    diagonal about its c.m.: ``a^2 = 6 (I_yy + I_zz - I_xx) / m`` and so on (the box
    drawn for a payload given by its inertia)."""
    Ixx, Iyy, Izz = np.diag(np.asarray(inertia, dtype=float))
    sq = 6 / mass * np.array([Iyy + Izz - Ixx, Ixx + Izz - Iyy, Ixx + Iyy - Izz])
    return np.sqrt(np.maximum(sq, 1e-6))


_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
_EDGES = ((0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5),
          (2, 6), (3, 7))


def _corners(p, R, sides, com) -> np.ndarray:
    return p + (np.asarray(com) + _CORNERS * sides) @ np.asarray(R).T


def animate_spatial(arms, run: dict, path, *, sides, com=(0.0, 0.0, 0.0), fps: int = 20,
                    speed: float = 1.0, title: str = "") -> Path:
    """Write a GIF of a spatial run: every arm as a stick figure through its joints
    (`SpatialArm.joint_points`), the payload as a box, the reference pose as a dashed
    box, and the paths of the payload's reference point (so far, and desired whole).

    Parameters
    ----------
    arms : sequence of SpatialArm
    run : dict
        ``t`` (S,), ``p``, ``p_d`` (S, 3), ``R``, ``R_d`` (S, 3, 3), ``q`` (a (S, n_k)
        array per arm), ``status`` (str).
    path : path-like
        The ``.gif`` (written atomically).
    sides : (3,) array_like
        The box's sides (m, body axes; `box_sides`), centred on ``com`` (body frame).
    fps, speed : the frames per second, and the playback speed against real time.
    """
    from matplotlib.animation import FuncAnimation
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    t = np.asarray(run["t"])
    if t.size == 0:
        raise ValueError("the run has no samples to animate")
    frames = animation_frames(t, fps, speed)
    sides = np.asarray(sides, dtype=float)
    sticks = [[arm.joint_points(q[i]) for i in frames]
              for arm, q in zip(arms, run["q"], strict=True)]
    every = np.vstack([np.vstack(a) for a in sticks]
                      + [_corners(run["p"][i], run["R"][i], sides, com) for i in frames])
    lo, hi = every.min(axis=0) - 0.05, every.max(axis=0) + 0.05
    fig = Figure(figsize=(6.4, 5.4), layout="constrained")
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    colours = [("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink")[k % 5]
               for k in range(len(arms))]  # no orange: the box's

    def draw(j):
        i = frames[j]
        ax.clear()
        ax.plot(*np.asarray(run["p_d"]).T, color="0.5", lw=1, ls="--", label="desired path")
        ax.plot(*np.asarray(run["p"])[:i + 1].T, color="k", lw=1, label="payload path")
        for arm, stick, c in zip(arms, sticks, colours, strict=True):
            pts = stick[j]
            ax.plot(*pts.T, "-o", color=c, lw=3, ms=3, label=f"arm {arm.name}")
        box = _corners(run["p"][i], run["R"][i], sides, com)
        ax.add_collection3d(Poly3DCollection([box[list(f)] for f in _FACES], alpha=0.35,
                                             facecolor="tab:orange", edgecolor="k", lw=0.5))
        want = _corners(run["p_d"][i], run["R_d"][i], sides, com)
        for a, b in _EDGES:
            ax.plot(*want[[a, b]].T, color="0.35", lw=0.8, ls=":")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.view_init(elev=22, azim=-120)
        ax.legend(loc="upper left", fontsize=7, frameon=False)
        ax.set_title(f"{title}  t = {t[i]:.2f} s" + ("" if run.get("status", "completed")
                                                     == "completed" else "  (stopped)"),
                     fontsize=9)
        return []

    return save_gif(FuncAnimation(fig, draw, frames=range(len(frames)), blit=False), path, fps)


#: One marker per payload ratio and value of the other swept keys (the colour is the
#: controller's).
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _number(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def plot_spatial_sweep(rows: list[dict], x: str, keys: list[str], metric: str | None = None,
                       title: str = "") -> Figure:
    """A spatial sweep's metrics against the swept key ``x``: one panel per metric (RMS
    position and orientation errors, or ``metric`` of `SPATIAL_SWEEP_METRICS`), one
    line per controller (its colour), payload ratio and value of the other swept
    ``keys`` (a marker each); a run that stopped early is an open marker (its
    metrics are up to the stop).

    Parameters
    ----------
    rows : list of dict
        ``sweep.csv``'s rows (strings or numbers; `dualarm.study.spatial_sweep`).
    x : str
        The key path on the horizontal axis (one of ``keys``); values that are not
        numbers are drawn in order, labelled.
    keys : list of str
        Every swept key path.
    """
    metrics = [metric] if metric else list(SPATIAL_SWEEP_METRICS)[:2]
    others = [k for k in keys if k != x]
    xs = [r[x] for r in rows]
    numeric = all(_number(v) is not None for v in xs)
    ticks = list(dict.fromkeys(xs))
    fig = Figure(figsize=(5 * len(metrics), 3.8), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(metrics)))
    lines: dict[tuple, list[dict]] = {}
    for r in rows:
        lines.setdefault((r["controller"], r["ratio"], *(r[k] for k in others)), []).append(r)
    groups = list(dict.fromkeys(k[1:] for k in lines))  # ratio and other keys' values
    stopped = False
    for ax, m in zip(axs, metrics, strict=True):
        for (name, ratio, *rest), rs in lines.items():
            mark = _MARKERS[groups.index((ratio, *rest)) % len(_MARKERS)]
            style = dict(SPATIAL_STYLE.get(name, {"label": name}))
            label = style.pop("label")
            tags = [f"ratio {ratio}"] if len({r["ratio"] for r in rows}) > 1 else []
            tags += [f"{k} = {v}" for k, v in zip(others, rest, strict=True)]
            if tags:
                label += " (" + ", ".join(tags) + ")"
            pos = [(_number(r[x]) if numeric else ticks.index(r[x])) for r in rs]
            val = [_number(r[m]) for r in rs]
            order = np.argsort(pos)
            px = np.array(pos, dtype=float)[order]
            py = np.array([np.nan if v is None else v for v in val], dtype=float)[order]
            done = np.array([rs[i]["status"] == "completed" for i in order])
            (line,) = ax.plot(px, py, marker=mark, ms=5, label=label,
                              **{k: v for k, v in style.items() if k != "color"},
                              color=style.get("color"))
            if not done.all():
                stopped = True
                ax.plot(px[~done], py[~done], mark, ms=8, mfc="white",
                        color=line.get_color())
        ax.set_xlabel(x)
        ax.set_ylabel(SPATIAL_SWEEP_METRICS[m])
        if m in ("rms_position_mm", "rms_angle_mrad", "max_position_mm", "max_angle_mrad"):
            ax.set_yscale("log")
        if not numeric:
            ax.set_xticks(range(len(ticks)), [str(t) for t in ticks])
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, title="open: stopped early" if stopped else None,
                  title_fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


def write_spatial_sweep_figure(stem: Path, rows: list[dict], x: str, keys: list[str],
                               metric: str | None = None, title: str = ""
                               ) -> tuple[Path, Path]:
    """`plot_spatial_sweep` saved as ``stem.png`` and ``stem.pdf`` (atomically)."""
    return save_png_and_pdf(Path(stem), plot_spatial_sweep, (rows, x, list(keys)),
                            {"metric": metric, "title": title})
