"""What the figures of a closed-loop run read of it, in a module that imports only
numpy: a figure process started before numba and the kernels were imported
receives it (pickled) without importing them (`dualarm.study.executors.FigureWorkers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .integrate import Status

__all__ = ["FigureRun", "figure_run", "arm_columns"]


@dataclass(frozen=True)
class FigureRun:
    """The signals of a run that `dualarm.plotting` draws; the same attributes as a
    `dualarm.sim.closedloop.ClosedLoopResult` (see there), the rest left out.

    Attributes
    ----------
    t : ndarray, shape (S,)
    x, x_ref, error : ndarray, shape (S, 3)
        Payload pose, desired pose, and the tracking error (``x_ref``, ``error``:
        None for an open-loop run).
    q : ndarray, shape (S, N) or None
        Joint angles of all arms, arm by arm.
    rho : ndarray, shape (S, 3) or None
        Normalised parameters of an adaptive run.
    geometry : dict or None
        Bases, link lengths and grasps (`dualarm.sim.openloop.geometry`).
    status : Status
    arm_names : tuple of str
    n_joints : tuple of int
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray | None
    error: np.ndarray | None
    q: np.ndarray | None
    rho: np.ndarray | None
    geometry: dict | None
    status: Status
    arm_names: tuple[str, ...]
    n_joints: tuple[int, ...]

    def arm_slice(self, arm: str | int) -> slice:
        """Columns of `q` that belong to one arm (by name or index)."""
        return arm_columns(self.arm_names, self.n_joints, arm)


def arm_columns(arm_names, n_joints, arm: str | int) -> slice:
    """The columns of one arm (by name or index) in signals that stack the arms' joints,
    arm by arm (``arm_slice`` of a result and of a `FigureRun`)."""
    k = arm_names.index(arm) if isinstance(arm, str) else int(arm)
    s = sum(n_joints[:k])
    return slice(s, s + n_joints[k])


def figure_run(result) -> FigureRun:
    """The `FigureRun` of a `dualarm.sim.result.SimulationResult`: its arrays, not copies."""
    return FigureRun(result.t, result.x, result.x_ref, result.error, result.q, result.rho,
                     result.geometry, result.status, tuple(result.arm_names),
                     tuple(result.n_joints))
