"""Animations of runs: a GIF of the arms and payload moving (`animate`), written
atomically."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from ..files import FILE_MODE
from . import _DESIRED, _needs, arm_points, configuration_legend, plot_configuration

if TYPE_CHECKING:
    from ..sim.closedloop import ClosedLoopResult

__all__ = ["animate", "animation_frames", "save_gif"]


def animate(result: ClosedLoopResult, path: str | os.PathLike, *, fps: int = 20,
            speed: float = 1.0) -> Path:
    """Write a GIF of a run: arms and payload moving, the desired payload pose dashed
    over it, the paths of the payload's reference point (actual so far, desired
    whole), and a legend of every mark.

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
    from matplotlib.animation import FuncAnimation

    if result.t.size == 0:
        raise ValueError("the run has no samples to animate")
    frames = animation_frames(result.t, fps, speed)
    geo, q = _needs(result, "geometry", "q")
    every = np.vstack([arm_points(geo, k, q[i, result.arm_slice(k)])
                       for i in frames for k in range(len(result.arm_names))])
    pad = 0.15
    xlim = (every[:, 0].min() - pad, every[:, 0].max() + pad)
    ylim = (every[:, 1].min() - pad, every[:, 1].max() + pad)
    height = 5.0
    width = max(2.0, min(6.0, (height - 1.0) * (xlim[1] - xlim[0]) / (ylim[1] - ylim[0])))
    fig = Figure(figsize=(width + 2.6, height), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    handles, labels = configuration_legend(result.arm_names)
    from matplotlib.lines import Line2D

    handles += [Line2D([], [], color="0.35", lw=1), Line2D([], [], **{**_DESIRED, "lw": 1})]
    labels += ["payload path", "desired path"]
    fig.legend(handles, labels, loc="outside right center", fontsize=8, frameon=False)
    ref_path = result.x_ref[:, :2] if result.x_ref is not None else None

    def draw(i):
        ax.clear()
        # the path of the payload reference point so far, and the whole desired path
        if ref_path is not None:
            ax.plot(ref_path[:, 0], ref_path[:, 1], color=_DESIRED["color"], lw=1, ls="--",
                    alpha=0.7)
        ax.plot(result.x[: i + 1, 0], result.x[: i + 1, 1], color="0.35", lw=1)
        plot_configuration(result, i, ax=ax)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_title(f"t = {result.t[i]:.2f} s   ({result.status.code})", fontsize=10)
        return []

    return save_gif(FuncAnimation(fig, draw, frames=frames, blit=False), path, fps)


def animation_frames(t: np.ndarray, fps: int, speed: float) -> list[int]:
    """The sample indices a GIF at ``fps`` frames per second and ``speed`` times real
    time shows of samples at times ``t`` (S,): every k-th, and the last."""
    step = max(1, int(round(speed / fps / max(np.median(np.diff(t)) if t.size > 1 else 1.0,
                                               1e-9))))
    frames = list(range(0, t.size, step))
    if frames[-1] != t.size - 1:
        frames.append(t.size - 1)
    return frames


def save_gif(anim, path: str | os.PathLike, fps: int) -> Path:
    """Write a matplotlib animation as a GIF, atomically (a temporary file in the
    same folder, then renamed)."""
    from matplotlib.animation import PillowWriter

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
