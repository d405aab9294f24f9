"""Desired payload motions in SE(3): rest-to-rest moves between two poses (the
paper's bang-bang profile or minimum jerk) and rest-to-rest pieces through
waypoints, the spatial counterparts of `dualarm.control.trajectory`'s
`BangBang`, `Quintic` and `Waypoints` (docs/conventions.md, "Spatial control").

Every move runs on the straight line between the positions and about the fixed
axis of ``R_0^T R_1``: ``p = p_0 + u (p_1 - p_0)``, ``R = R_0 exp(u [a]x)`` with
``a = log(R_0^T R_1)`` and the profile ``u(t)`` rising from 0 to 1 at rest at both
ends. So the twist is ``V = du/dt [p_1 - p_0; R_0 a]`` (world axes: ``R_0 a`` is
the rotation axis, fixed in the world) and ``Vdot = d2u/dt2`` times the same.
A move's pose, twist and rate at one time come from one compiled call
(`move_reference`: it is evaluated at every stage of a spatial run's integrator).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.jit import kernel
from ..model.spatial_chain import log3

__all__ = ["SE3Reference", "SE3Move", "SE3BangBang", "SE3Quintic", "SE3Waypoints",
           "SHAPES", "SEGMENT_COLUMNS", "move_reference", "profile_values",
           "segments_reference", "warm_up"]

#: The rest-to-rest profiles ``u(t)`` of a move.
SHAPES = ("bangbang", "quintic")


@dataclass(frozen=True)
class SE3Reference:
    """The desired payload motion at one time: pose ``(p, R)``, twist ``V`` (6,) and
    its rate ``Vdot`` (6,), world axes."""

    p: np.ndarray
    R: np.ndarray
    V: np.ndarray
    Vdot: np.ndarray


def profile(shape: str, t: float, T: float) -> tuple[float, float, float]:
    """``(u, du/dt, d2u/dt2)`` of a rest-to-rest profile of duration ``T`` at ``t``
    (0 before the start, 1 after the end).

    ``"bangbang"``: the paper's constant acceleration ``4/T^2`` for ``T/2``, then its
    opposite (paper notes item 11); ``"quintic"``: minimum jerk,
    ``u = 10 s^3 - 15 s^4 + 6 s^5`` with ``s = t/T``. Computed by `profile_values`, so
    that a move called from Python and inside the fused loop give the same bits."""
    return profile_values(SHAPES.index(shape), float(t), float(T))


@kernel
def move_reference(p0, R0, dp, a, axis, u, ud, udd):
    """A move's ``(p (3,), R (3, 3), V (6,), Vdot (6,))`` at profile values ``(u, du/dt,
    d2u/dt2)`` (module docstring): ``p = p0 + u dp``, ``R = R0 exp(u [a]x)``, ``V = du/dt
    [dp; axis]``, ``Vdot = d2u/dt2 [dp; axis]`` with ``axis = R0 a``.

    ``exp`` is Rodrigues' formula ``I + sin(t)/t [w]x + (1 - cos(t))/t^2 [w]x^2``
    (``t = |w|``; below ``t = 1e-4`` its series to ``t^4``, exact to rounding), the
    same rotation as Pinocchio's ``exp3`` to rounding."""
    w0, w1, w2 = u * a[0], u * a[1], u * a[2]
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    if t2 < 1e-8:
        sa = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        sb = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = np.sqrt(t2)
        sa = np.sin(t) / t
        sb = (1.0 - np.cos(t)) / t2
    W = np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])
    X = np.eye(3) + sa * W + sb * (W @ W)
    R = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = R0[i, 0] * X[0, j] + R0[i, 1] * X[1, j] + R0[i, 2] * X[2, j]
    p = p0 + u * dp
    V = np.empty(6)
    Vdot = np.empty(6)
    V[:3], V[3:] = ud * dp, ud * axis
    Vdot[:3], Vdot[3:] = udd * dp, udd * axis
    return p, R, V, Vdot


#: `segments`' columns: ``t0, duration, shape (0 bang-bang, 1 quintic), p0 (3), dp
#: (3), a (3), axis (3), R0 (9, row by row)``.
SEGMENT_COLUMNS = 24


@kernel
def profile_values(shape, t, T):
    """`profile`, ``shape`` the index in `SHAPES` (0 ``"bangbang"``, 1 ``"quintic"``)."""
    if t <= 0 or t >= T:
        return (0.0 if t <= 0 else 1.0), 0.0, 0.0
    s = t / T
    if shape == 1:
        return (s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2 / T,
                60 * s * (1 - s) * (1 - 2 * s) / T**2)
    if s < 0.5:
        return 2 * s * s, 4 * s / T, 4 / T**2
    return 1 - 2 * (1 - s) ** 2, 4 * (1 - s) / T, -4 / T**2


@kernel
def segments_reference(segs, t):
    """``(p, R, V, Vdot)`` at ``t`` of the moves in ``segs`` (S, `SEGMENT_COLUMNS`),
    ordered by start (`SE3Move.segments`, `SE3Waypoints.segments`): the last move
    started by ``t`` (the first before it), as `SE3Waypoints` picks it."""
    i = 0
    while i + 1 < segs.shape[0] and segs[i + 1, 0] <= t:
        i += 1
    u, ud, udd = profile_values(int(segs[i, 2]), t - segs[i, 0], segs[i, 1])
    R0 = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R0[r, c] = segs[i, 15 + 3 * r + c]
    return move_reference(segs[i, 3:6], R0, segs[i, 6:9], segs[i, 9:12], segs[i, 12:15], u,
                          ud, udd)


def warm_up() -> None:
    """Compile (or load) `move_reference` and `segments_reference` (the package's build
    calls this, `dualarm.study.kernel_cache`)."""
    z, e = np.zeros(3), np.eye(3)
    move_reference(z, e, z, z, z, 0.5, 0.0, 0.0)
    segments_reference(np.zeros((1, SEGMENT_COLUMNS)) + 1.0, 0.5)


@dataclass(frozen=True)
class SE3Move:
    """Rest to rest from pose ``(p0, R0)`` to ``(p1, R1)`` in ``duration`` s from
    ``t0`` (module docstring), at rest on ``(p0, R0)`` before and on ``(p1, R1)``
    after.

    Parameters
    ----------
    p0, p1 : (3,) positions (m); R0, R1 : (3, 3) rotation matrices
    duration : float
        s, > 0.
    shape : {"bangbang", "quintic"}
        The profile (`profile`).
    t0 : float
        The start time (s).
    """

    p0: tuple
    R0: tuple
    p1: tuple
    R1: tuple
    duration: float
    shape: str = "bangbang"
    t0: float = 0.0
    _a: np.ndarray = field(init=False, repr=False)
    _dp: np.ndarray = field(init=False, repr=False)
    _axis: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for k in ("p0", "p1"):
            object.__setattr__(self, k, np.ascontiguousarray(getattr(self, k),
                                                          dtype=float).reshape(3))
        for k in ("R0", "R1"):
            object.__setattr__(self, k, np.ascontiguousarray(getattr(self, k),
                                                          dtype=float).reshape(3, 3))
        if not self.duration > 0:
            raise ValueError(f"duration must be > 0 (s), got {self.duration!r}")
        if self.shape not in SHAPES:
            raise ValueError(f"shape must be one of {SHAPES}, got {self.shape!r}")
        a = log3(self.R0.T @ self.R1)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_dp", self.p1 - self.p0)
        object.__setattr__(self, "_axis", self.R0 @ a)  # the rotation axis, world axes

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times where the reference acceleration may jump (s): the start, the end
        and, for the bang-bang profile, the middle."""
        T = self.duration
        mid = (self.t0 + T / 2,) if self.shape == "bangbang" else ()
        return (self.t0, *mid, self.t0 + T)

    @property
    def t_final(self) -> float:
        """The end of the motion (s)."""
        return self.t0 + self.duration

    def segments(self) -> np.ndarray:
        """The move as one row of `segments_reference`'s table (1, `SEGMENT_COLUMNS`)."""
        return np.concatenate([[self.t0, self.duration, SHAPES.index(self.shape)],
                               self.p0, self._dp, self._a, self._axis, self.R0.ravel()]
                              ).reshape(1, SEGMENT_COLUMNS)

    def __call__(self, t: float) -> SE3Reference:
        u, ud, udd = profile(self.shape, float(t) - self.t0, self.duration)
        return SE3Reference(*move_reference(self.p0, self.R0, self._dp, self._a, self._axis,
                                            u, ud, udd))


@dataclass(frozen=True)
class SE3BangBang(SE3Move):
    """`SE3Move` with the paper's bang-bang profile (its acceleration constant for
    the first half, then its opposite, paper notes item 11)."""

    shape: str = "bangbang"


@dataclass(frozen=True)
class SE3Quintic(SE3Move):
    """`SE3Move` with the minimum-jerk profile ``u = 10 s^3 - 15 s^4 + 6 s^5``."""

    shape: str = "quintic"


@dataclass(frozen=True)
class SE3Waypoints:
    """Rest-to-rest moves (`SE3Move`) through a sequence of poses: the payload stops
    at each one.

    Parameters
    ----------
    poses : sequence of ``(p (3,), R (3, 3))``
        P >= 2 waypoints.
    times : sequence of P floats
        Increasing arrival times (s); ``times[0]`` is the start (the payload rests on
        the first pose before it).
    shape : {"quintic", "bangbang"}
        The profile of every move.
    """

    poses: tuple
    times: tuple
    shape: str = "quintic"
    moves: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        poses = tuple((np.asarray(p, dtype=float).reshape(3),
                       np.asarray(R, dtype=float).reshape(3, 3)) for p, R in self.poses)
        times = np.asarray(self.times, dtype=float).reshape(-1)
        if len(poses) < 2:
            raise ValueError(f"waypoints need at least 2 poses, got {len(poses)}")
        if times.shape != (len(poses),) or not np.all(np.diff(times) > 0):
            raise ValueError(f"waypoint times must be {len(poses)} increasing times (s), "
                             f"got {self.times!r}")
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "times", tuple(float(t) for t in times))
        object.__setattr__(self, "moves", tuple(
            SE3Move(*poses[i], *poses[i + 1], times[i + 1] - times[i], self.shape, times[i])
            for i in range(len(poses) - 1)))

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times where the reference acceleration may jump (s)."""
        return tuple(sorted({b for m in self.moves for b in m.breakpoints}))

    @property
    def t_final(self) -> float:
        """The arrival at the last pose (s)."""
        return self.times[-1]

    def segments(self) -> np.ndarray:
        """Every move as a row of `segments_reference`'s table (P - 1,
        `SEGMENT_COLUMNS`)."""
        return np.concatenate([m.segments() for m in self.moves])

    def __call__(self, t: float) -> SE3Reference:
        i = int(np.searchsorted(self.times, float(t), side="right")) - 1
        return self.moves[min(max(i, 0), len(self.moves) - 1)](t)
