"""Reference trajectories: derivatives, end conditions, breakpoints."""

from __future__ import annotations

import numpy as np
import pytest

import dualarm as da
from dualarm.control.trajectory import BangBang, Quintic, Trajectory, Waypoints

START, GOAL = np.array(da.PAPER_START), np.array(da.PAPER_GOAL)


def _check_derivatives(traj: Trajectory, times):
    h = 1e-6
    for t in times:
        r, rp, rm = traj(t), traj(t + h), traj(t - h)
        np.testing.assert_allclose(r.xd, (rp.x - rm.x) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(r.xdd, (rp.xd - rm.xd) / (2 * h), atol=1e-7)


@pytest.mark.parametrize("traj", [BangBang(START, GOAL, 5.0), Quintic(START, GOAL, 5.0, t0=1.0),
                                  Waypoints([START, GOAL, START], [0, 2, 5], "quintic"),
                                  Waypoints([START, GOAL, START], [0, 2, 5], "bangbang")])
def test_derivatives_consistent_and_rest_to_rest(traj):
    inner = np.setdiff1d(np.linspace(traj.t_start + 0.01, traj.t_final - 0.01, 37),
                         traj.breakpoints)
    _check_derivatives(traj, inner)
    for t in (traj.t_start - 1.0, traj.t_final, traj.t_final + 1.0):
        assert np.all(traj(t).xd == 0) and np.all(traj(t).xdd == 0)
    np.testing.assert_allclose(traj(traj.t_start).x, traj.coeffs[0, :, 0])


def test_bang_bang_is_the_papers_profile():
    """paper notes item 11: constant acceleration for 2.5 s, the same deceleration for 2.5 s."""
    traj = BangBang(START, GOAL, 5.0)
    assert traj.breakpoints == (0.0, 2.5, 5.0)
    a = 4 * (GOAL - START) / 25.0
    for t in (0.0, 0.3, 2.49):
        np.testing.assert_allclose(traj(t).xdd, a, rtol=1e-12)
    for t in (2.5, 3.7, 4.99):
        np.testing.assert_allclose(traj(t).xdd, -a, rtol=1e-12)
    np.testing.assert_allclose(traj(2.5).x, (START + GOAL) / 2, atol=1e-15)
    np.testing.assert_allclose(traj(2.5).xd, 2 * (GOAL - START) / 5.0, atol=1e-15)
    np.testing.assert_allclose(traj(5.0).x, GOAL, atol=1e-15)


def test_quintic_has_zero_acceleration_at_the_ends():
    traj = Quintic(START, GOAL, 2.0)
    np.testing.assert_allclose(traj(0.0).xdd, 0, atol=1e-14)
    np.testing.assert_allclose(traj(2.0 - 1e-12).xdd, 0, atol=1e-9)
    np.testing.assert_allclose(traj(1.0).x, (START + GOAL) / 2, atol=1e-15)


def test_waypoints_stop_at_every_pose():
    P = [START, GOAL, START]
    traj = Waypoints(P, [0.0, 2.0, 5.0])
    np.testing.assert_allclose(traj(2.0).x, GOAL, atol=1e-14)
    np.testing.assert_allclose(traj(2.0).xd, 0, atol=1e-13)
    x, xd, xdd = traj.sample([0.0, 1.0, 5.0])
    assert x.shape == xd.shape == xdd.shape == (3, 3)


def test_bad_trajectories():
    with pytest.raises(ValueError, match="duration must be a positive"):
        BangBang(START, GOAL, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        Waypoints([START, GOAL], [1.0, 1.0])
    with pytest.raises(da.ParameterError, match="trajectory start must have 3 entries"):
        Quintic((0, 0), GOAL, 1.0)
