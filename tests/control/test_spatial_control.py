"""Spatial control: the SE(3) bang-bang reference against finite differences, the
6-D least-squares distribution, and computed torque tracking the two-arm box."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms as two_arms  # noqa: E402

from dualarm.control.spatial import (  # noqa: E402
    SE3BangBang,
    SpatialComputedTorque,
    pose_error,
    spatial_least_squares,
)
from dualarm.model.spatial_chain import rotation  # noqa: E402

TRAJ = SE3BangBang((0.5, 0.0, 0.5), rotation(0, 0, 0.2), (0.6, 0.1, 0.6),
                   rotation(0.2, -0.1, -0.1), 1.0)


def vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def test_se3_bang_bang_is_consistent_and_rests_at_both_ends():
    h = 1e-6
    for t in (0.1, 0.3, 0.7, 0.95):
        r, rp, rm = TRAJ(t), TRAJ(t + h), TRAJ(t - h)
        assert np.allclose(r.V[:3], (rp.p - rm.p) / (2 * h), atol=1e-8)
        assert np.allclose(r.V[3:], vee((rp.R - rm.R) / (2 * h) @ r.R.T), atol=1e-8)
        assert np.allclose(r.Vdot, (rp.V - rm.V) / (2 * h), atol=1e-6)
    assert np.allclose(TRAJ(0.0).R, rotation(0, 0, 0.2)) and np.allclose(TRAJ(0.0).V, 0)
    end = TRAJ(1.0)
    assert np.allclose(end.R, rotation(0.2, -0.1, -0.1), atol=1e-12)
    assert np.allclose(end.p, (0.6, 0.1, 0.6)) and np.allclose(end.V, 0)


def test_least_squares_distribution_makes_the_wrench_with_the_least_torque():
    system = two_arms()
    s = system.state(TRAJ(0.0).p, TRAJ(0.0).R)
    E, _, _ = system.torque_map(s)
    w = np.array([1.0, -2.0, 15.0, 0.3, 0.1, -0.2])
    tau = spatial_least_squares(E, w)
    assert np.allclose(E @ tau, w, atol=1e-10)
    assert np.allclose(tau, np.linalg.lstsq(E, w, rcond=None)[0], atol=1e-9)


def _run(system, ct, s0):
    """Half the reference (to its switch at 0.5 s, where its acceleration jumps)."""
    from scipy.integrate import solve_ivp

    def f(t, y):
        return system.derivative(y, ct.torques(t, system.unpack(y), TRAJ(t)), gains=(20, 100))

    sol = solve_ivp(f, (0.0, 0.5), system.pack(s0), method="DOP853", rtol=1e-7, atol=1e-9,
                    t_eval=np.linspace(0.0, 0.5, 6))
    assert sol.success
    return [(t, system.unpack(y)) for t, y in zip(sol.t, sol.y.T, strict=True)]


def test_computed_torque_tracks_the_box_on_the_reference_and_recovers_from_an_error():
    system = two_arms()
    r0 = TRAJ(0.0)
    s0 = system.state(r0.p, r0.R, r0.V)
    ct = SpatialComputedTorque(system, lam=5.0, q_ref=s0.q)
    on = _run(system, ct, s0)
    assert max(np.abs(pose_error(s, TRAJ(t))[0]).max() for t, s in on) < 1e-7
    assert np.abs(on[-1][1].p - r0.p).max() > 0.045  # it carried the box 5 cm
    # the grasps stay closed to the integration error (rtol 1e-7), Baumgarte holding them
    assert max(np.abs(system.closure_residual(s)).max() for _, s in on) < 1e-6
    # from 1 cm and 20 mrad off: critically damped at 5 rad/s, (1 + 5 t) e^(-5 t) = 0.29
    # at 0.5 s
    s1 = system.state(r0.p + np.array([0.01, -0.01, 0.005]), rotation(0.02, 0, 0) @ r0.R)
    off = _run(system, ct, s1)
    e0 = np.abs(pose_error(off[0][1], TRAJ(0.0))[0]).max()
    e1 = np.abs(pose_error(off[-1][1], TRAJ(0.5))[0]).max()
    assert 0.2 * e0 < e1 < 0.32 * e0
