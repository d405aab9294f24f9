"""Figures of spatial runs (`dualarm.sim.spatial`): the payload's tracking errors
(position ``|p - p_d|`` in mm, orientation ``|log(R R_d^T)|`` in mrad) of every
controller, the adaptive controllers' estimates of the payload's mass and its
inertia about the vertical axis against the true values, and a 3-D animation of
one run (`animate_spatial`: the arms as stick figures, the box and where it
should be)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import ERROR_SCALE, animation_frames, save_gif, save_png_and_pdf

__all__ = ["plot_spatial", "write_spatial_figure", "SPATIAL_STYLE", "animate_spatial",
           "box_sides"]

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
