"""Desired payload trajectories: position, velocity and acceleration.

Every trajectory is a piecewise polynomial in time, one polynomial per
payload coordinate ``(x, y, theta)`` on each piece. Its ``breakpoints`` are
the piece boundaries: the reference acceleration may jump there, so the
simulators never let an integration step straddle one. Before the first
breakpoint and after the last, the reference rests at its end poses.

* `BangBang`: the paper's profile (section 5, paper notes item 11): each
  coordinate accelerates at a constant rate for half the duration and
  decelerates at the same rate for the other half, rest to rest.
* `Quintic`: minimum-jerk point-to-point motion, rest to rest with zero
  acceleration at both ends (no jumps).
* `Waypoints`: rest-to-rest pieces of either shape through a list of poses.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..model.checks import vector
from ..model.kernels import hot_kernel, kernel

__all__ = ["Reference", "RefTables", "Trajectory", "BangBang", "Quintic", "Waypoints",
           "trajectory_eval", "trajectory_eval_into"]


#: The compiled form of a trajectory (what `trajectory_eval` and the compiled
#: closed loop take): ``breaks (m + 1,)`` and ``coeffs (m, 3, d + 1)``.
RefTables = namedtuple("RefTables", ["breaks", "coeffs"])


@kernel
def trajectory_eval(breaks, coeffs, t):
    """Position, velocity and acceleration (each (3,)) of a piecewise
    polynomial at time t. ``coeffs[i, j, k]`` multiplies ``(t - breaks[i])**k``.
    Before the first and after the last break the reference rests at its ends;
    at a break the piece that starts there applies (right-continuous).
    """
    x = np.empty(3)
    v = np.empty(3)
    a = np.empty(3)
    trajectory_eval_into(breaks, coeffs, t, x, v, a)
    return x, v, a


@hot_kernel
def trajectory_eval_into(breaks, coeffs, t, x, v, a):
    """`trajectory_eval` into ``x``, ``v``, ``a`` (3,)."""
    m = coeffs.shape[0]
    d = coeffs.shape[2]
    rest = False
    if t < breaks[0]:
        i = 0
        tau = 0.0
        rest = True
    elif t >= breaks[m]:
        i = m - 1
        tau = breaks[m] - breaks[m - 1]
        rest = True
    else:
        i = 0
        while i < m - 1 and t >= breaks[i + 1]:
            i += 1
        tau = t - breaks[i]
    for j in range(3):
        p = 0.0
        dp = 0.0
        ddp = 0.0
        for k in range(d - 1, -1, -1):
            ddp = ddp * tau + 2.0 * dp
            dp = dp * tau + p
            p = p * tau + coeffs[i, j, k]
        x[j] = p
        v[j] = 0.0 if rest else dp
        a[j] = 0.0 if rest else ddp


@kernel
def trajectory_sample(breaks, coeffs, t):
    """`trajectory_eval` at many times ``t`` (S,): ``(x, xd, xdd)``, each (S, 3),
    in one compiled call."""
    n = t.shape[0]
    x = np.empty((n, 3))
    v = np.empty((n, 3))
    a = np.empty((n, 3))
    for i in range(n):
        trajectory_eval_into(breaks, coeffs, t[i], x[i], v[i], a[i])
    return x, v, a


@dataclass(frozen=True)
class Reference:
    """The desired payload motion at one instant.

    Attributes
    ----------
    x, xd, xdd : ndarray, shape (3,)
        Desired pose (m, m, rad), velocity and acceleration.
    """

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray


def _rest_to_rest(shape: str, x0: np.ndarray, x1: np.ndarray, T: float):
    """Local power-basis coefficients (lowest degree first) of one rest-to-rest move.

    Returns a list of ``(duration, coeffs (3, 6))`` pieces.
    """
    d = x1 - x0
    if shape == "quintic":
        c = np.zeros((3, 6))
        c[:, 0] = x0
        c[:, 3] = 10 * d / T**3
        c[:, 4] = -15 * d / T**4
        c[:, 5] = 6 * d / T**5
        return [(T, c)]
    if shape == "bangbang":
        a = 4 * d / T**2  # constant acceleration for T/2, deceleration for T/2
        c1 = np.zeros((3, 6))
        c1[:, 0] = x0
        c1[:, 2] = 0.5 * a
        c2 = np.zeros((3, 6))
        c2[:, 0] = x0 + 0.5 * d
        c2[:, 1] = a * T / 2
        c2[:, 2] = -0.5 * a
        return [(T / 2, c1), (T / 2, c2)]
    raise ValueError(f"trajectory shape must be 'bangbang' or 'quintic', got {shape!r}")


@dataclass(frozen=True)
class Trajectory:
    """A piecewise-polynomial payload trajectory.

    Parameters
    ----------
    breaks : array_like, shape (m + 1,)
        Increasing piece boundaries (s).
    coeffs : array_like, shape (m, 3, d + 1)
        ``coeffs[i, j, k]``: coefficient of ``(t - breaks[i])**k`` of
        coordinate j on piece i.

    Attributes
    ----------
    tables : RefTables
        ``(breaks, coeffs)`` as contiguous float64 arrays, for compiled code.
    """

    breaks: np.ndarray
    coeffs: np.ndarray
    tables: RefTables = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        b = np.array(self.breaks, dtype=float)
        c = np.array(self.coeffs, dtype=float)
        if b.ndim != 1 or b.size < 2 or not np.all(np.diff(b) > 0):
            raise ValueError("trajectory breaks must be an increasing sequence of >= 2 times")
        if c.ndim != 3 or c.shape[0] != b.size - 1 or c.shape[1] != 3:
            raise ValueError(f"trajectory coeffs must have shape ({b.size - 1}, 3, d+1), "
                             f"got {c.shape}")
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c))):
            raise ValueError("trajectory breaks and coefficients must be finite")
        object.__setattr__(self, "breaks", b)
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "tables", RefTables(b.copy(), np.ascontiguousarray(c)))

    @property
    def t_start(self) -> float:
        """Start time (s)."""
        return float(self.breaks[0])

    @property
    def t_final(self) -> float:
        """End time (s)."""
        return float(self.breaks[-1])

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times where the reference acceleration may jump (s)."""
        return tuple(float(t) for t in self.breaks)

    def __call__(self, t: float) -> Reference:
        """The reference at time ``t`` (s)."""
        x, xd, xdd = trajectory_eval(self.tables[0], self.tables[1], float(t))
        return Reference(x, xd, xdd)

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at many times: ``(x, xd, xdd)``, each shape (S, 3)."""
        t = np.ascontiguousarray(np.asarray(t, dtype=float).reshape(-1))
        return trajectory_sample(self.tables[0], self.tables[1], t)


def _assemble(pieces, t0: float) -> tuple[np.ndarray, np.ndarray]:
    breaks = [t0]
    coeffs = []
    for T, c in pieces:
        breaks.append(breaks[-1] + T)
        coeffs.append(c)
    return np.array(breaks), np.array(coeffs)


def _duration(value, what: str) -> float:
    T = float(value)
    if not (T > 0 and math.isfinite(T)):
        raise ValueError(f"{what} must be a positive number of seconds, got {value!r}")
    return T


def _point_to_point(shape: str, start, goal, duration, t0) -> tuple[np.ndarray, np.ndarray]:
    x0 = vector(start, 3, "trajectory start")
    x1 = vector(goal, 3, "trajectory goal")
    return _assemble(_rest_to_rest(shape, x0, x1, _duration(duration, "duration")), float(t0))


class BangBang(Trajectory):
    """The paper's constant-acceleration / constant-deceleration profile.

    Parameters
    ----------
    start, goal : array_like, shape (3,)
        Poses at rest (m, m, rad).
    duration : float
        Total time (s); the acceleration jumps at ``t0``, ``t0 + duration/2``
        and ``t0 + duration``.
    t0 : float
        Start time (s).
    """

    def __init__(self, start: ArrayLike, goal: ArrayLike, duration: float, t0: float = 0.0):
        super().__init__(*_point_to_point("bangbang", start, goal, duration, t0))


class Quintic(Trajectory):
    """Minimum-jerk point-to-point motion ``x0 + (x1 - x0)(10u^3 - 15u^4 + 6u^5)``.

    Parameters
    ----------
    start, goal : array_like, shape (3,)
    duration : float
        Total time (s).
    t0 : float
        Start time (s).
    """

    def __init__(self, start: ArrayLike, goal: ArrayLike, duration: float, t0: float = 0.0):
        super().__init__(*_point_to_point("quintic", start, goal, duration, t0))


class Waypoints(Trajectory):
    """Rest-to-rest pieces through a sequence of poses.

    Parameters
    ----------
    poses : array_like, shape (P, 3)
        Waypoints (m, m, rad), P >= 2; the payload stops at each one.
    times : array_like, shape (P,)
        Increasing arrival times (s); ``times[0]`` is the start.
    shape : {"quintic", "bangbang"}
        Profile of every piece.
    """

    def __init__(self, poses: ArrayLike, times: ArrayLike,
                 shape: Literal["quintic", "bangbang"] = "quintic"):
        P = np.array(poses, dtype=float)
        ts = np.array(times, dtype=float).reshape(-1)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
            raise ValueError(f"waypoints must have shape (P >= 2, 3), got {P.shape}")
        if ts.shape != (P.shape[0],) or not np.all(np.diff(ts) > 0):
            raise ValueError(f"waypoint times must be {P.shape[0]} increasing times")
        pieces = []
        for i in range(P.shape[0] - 1):
            pieces += _rest_to_rest(shape, P[i], P[i + 1], float(ts[i + 1] - ts[i]))
        b, c = _assemble(pieces, float(ts[0]))
        super().__init__(b, c)
