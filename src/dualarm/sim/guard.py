"""The singularity guard and the one vocabulary of how a run ended.

`RunStatus` is shared by the integrators (`IntegrationOutcome.reason`), the
open and closed loops (`Status.code`) and the rows of studies and sweeps
(``status`` columns, where a case that raised is ``error``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import SingularityError
from ..model.system import CooperativeSystem, CoopState
from . import dop853 as ode
from .integrate import IntegrationOutcome, RunStatus, Status

# Status lives beside RunStatus in .integrate (a figure process reads it without numba)
__all__ = ["RunStatus", "SingularityGuard", "Status", "DEFAULT_GUARD", "elbow_joints",
           "run_status"]


@dataclass(frozen=True)
class SingularityGuard:
    """When a run stops because an arm is too close to a singularity.

    Parameters
    ----------
    min_sin_elbow : float
        Stop when ``|sin|`` of any arm's elbow angle (the second-to-last joint,
        q2 for a 3-link arm) falls to this value: the elbow straightening
        (or folding) is where a 3-link arm's Jacobian, and the minimal
        coordinates of a redundant arm, become singular. 0.05 is about 2.9
        degrees from straight. Must be in [0, 1).
    max_condition : float or None
        Also stop when the condition number of any arm's tip Jacobian, with
        its orientation row scaled by the arm's reach to make the rows
        commensurate, exceeds this value. ``None`` disables the test.
    """

    min_sin_elbow: float = 0.05
    max_condition: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_sin_elbow < 1.0:
            raise ValueError(
                f"SingularityGuard.min_sin_elbow must be in [0, 1), got {self.min_sin_elbow}"
            )
        if self.max_condition is not None and not self.max_condition > 1.0:
            raise ValueError(
                f"SingularityGuard.max_condition must be > 1 or None, got {self.max_condition}"
            )

    def margins(self, system: CooperativeSystem, state: CoopState) -> np.ndarray:
        """Per-arm margin, (K,): positive while the arm may go on moving."""
        out = system.elbow_margins(state) - self.min_sin_elbow
        if self.max_condition is not None:
            for k, arm in enumerate(system.arms):
                J = arm.jacobian(state.q[k]).copy()
                J[2] *= arm.reach
                cond = np.linalg.cond(J)
                out[k] = min(out[k], (self.max_condition - cond) / self.max_condition)
        return out

    def check_start(self, system: CooperativeSystem, state: CoopState) -> None:
        """Raise SingularityError if ``state`` already violates the guard."""
        margins = self.margins(system, state)
        if np.any(margins <= 0):
            k = int(np.argmin(margins))
            raise SingularityError(
                "initial state: " + self.describe(system, state, k)
                + "; start from a pose where the elbow is bent", arm=system.arms[k].name)

    def event(self, system: CooperativeSystem, ny: int) -> Callable[[float, np.ndarray], float]:
        """``g(t, y)``: the smallest margin of the plant state ``y[:ny]`` (an
        integration event; -1 outside the workspace)."""
        if self.max_condition is None:  # the elbow test alone: the compiled integrator's
            S, elbows, lo = system.arrays, elbow_joints(system), self.min_sin_elbow

            def g_elbow(t, y):
                return float(ode.elbow_margin(S, y, ny, elbows, lo))

            return g_elbow

        def g(t, y):
            try:
                state = system.from_minimal(y[:ny])
            except ValueError:
                return -1.0
            return float(np.min(self.margins(system, state)))

        return g

    def describe(self, system: CooperativeSystem, state: CoopState, k: int) -> str:
        """Why arm k tripped the guard, in words."""
        arm = system.arms[k]
        s = abs(math.sin(state.q[k][-2]))
        text = (f"arm '{arm.name}' is near a singular configuration: |sin q{arm.n - 1}| = "
                f"{s:.4g} (elbow angle {state.q[k][-2]:.4g} rad), guard min_sin_elbow = "
                f"{self.min_sin_elbow:g}")
        if self.max_condition is not None:
            J = arm.jacobian(state.q[k]).copy()
            J[2] *= arm.reach
            text += (f"; Jacobian condition number {np.linalg.cond(J):.4g} "
                     f"(max {self.max_condition:g})")
        return text


def elbow_joints(system: CooperativeSystem) -> np.ndarray:
    """Index of each arm's elbow (its second-to-last joint) in the joint vector, (K,)."""
    starts = np.cumsum((0, *system.n_joints[:-1]))
    return np.array([s + n - 2 for s, n in zip(starts, system.n_joints, strict=True)])


DEFAULT_GUARD = SingularityGuard()


def run_status(system: CooperativeSystem, guard: SingularityGuard, out: IntegrationOutcome,
               last_good_t: float) -> Status:
    """The `Status` of a run from its integration outcome (the plant part of ``y_end``):
    completed, stopped by the guard (which arm, how close), left the workspace, or
    the integrator gave up (``last_good_t``: the last time the plant state was valid)."""
    if out.reason == RunStatus.COMPLETED:
        return Status(RunStatus.COMPLETED, f"reached t = {out.t_end:.6g} s", out.t_end)
    if out.reason == RunStatus.SINGULAR:
        state = system.from_minimal(out.y_end)
        k = int(np.argmin(guard.margins(system, state)))
        return Status(
            RunStatus.SINGULAR,
            f"stopped at t = {out.t_end:.6g} s: " + guard.describe(system, state, k)
            + "; samples up to then are kept",
            out.t_end, system.arms[k].name)
    if out.reason in (RunStatus.TIMED_OUT, RunStatus.INTERRUPTED):
        t_stop = max(out.t_end, last_good_t)
        return Status(out.reason, f"stopped near t = {t_stop:.6g} s: {out.message}; "
                      "samples up to then are kept", t_stop)
    # the integrator gave up: find out whether the payload left the workspace
    t_fail = max(out.t_end, last_good_t)
    try:
        state = system.from_minimal(out.y_end)
        margins = system.elbow_margins(state)
        k = int(np.argmin(margins))
        where = (f"; arm '{system.arms[k].name}' |sin elbow| = {margins[k]:.3g} at the last "
                 "kept sample")
    except ValueError as exc:
        return Status(RunStatus.WORKSPACE, f"stopped near t = {t_fail:.6g} s: {exc}", t_fail,
                      getattr(exc, "arm", None) or None)
    return Status(RunStatus.FAILED, f"the integrator stopped near t = {t_fail:.6g} s: {out.message}"
                  + where, t_fail, None)
