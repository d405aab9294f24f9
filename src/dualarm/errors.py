"""Exceptions and warnings raised by dualarm.

Every error names what is wrong, where (arm, link, pose, time) and, where
there is one, what to do about it. All errors derive from `DualarmError` and
from `ValueError`, so callers that only know the standard library can still
catch them.
"""

from __future__ import annotations

__all__ = [
    "DualarmError",
    "ParameterError",
    "WorkspaceError",
    "SingularityError",
    "NonPhysicalParameterWarning",
]


class DualarmError(ValueError):
    """Base class of every error raised by dualarm."""


class ParameterError(DualarmError):
    """A physical parameter is invalid (negative mass, negative inertia, ...)."""


class WorkspaceError(DualarmError):
    """A requested pose cannot be reached by an arm.

    Attributes
    ----------
    arm : str
        Name of the arm that cannot reach the pose.
    pose : tuple of float
        The tip pose ``(x, y, phi)`` that was requested (m, m, rad).
    excess : float
        How far out of reach the wrist point is (m): positive distance beyond
        the outer workspace boundary, or inside the inner one.
    """

    def __init__(self, message: str, *, arm: str = "", pose=(), excess: float = float("nan")):
        super().__init__(message)
        self.arm = arm
        self.pose = tuple(float(v) for v in pose)
        self.excess = float(excess)


class SingularityError(DualarmError):
    """An arm is at (or too close to) a singular configuration."""

    def __init__(self, message: str, *, arm: str = ""):
        super().__init__(message)
        self.arm = arm


class NonPhysicalParameterWarning(UserWarning):
    """Parameters were accepted although no physical body has them.

    Raised (as a warning) when a caller opts in with ``allow_nonphysical=True``,
    for example the paper's Table 1 under its literal reading (paper notes item 7).
    """
