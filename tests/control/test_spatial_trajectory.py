"""SE(3) references (`dualarm.control.spatial_trajectory`): twists and their rates
against finite differences of the poses, rest at both ends, waypoints reached at
their times, bad input refused."""

from __future__ import annotations

import numpy as np
import pytest

from dualarm.control.spatial_trajectory import (
    SE3BangBang,
    SE3Move,
    SE3Quintic,
    SE3Waypoints,
    move_reference,
    profile,
)
from dualarm.model.spatial_chain import exp3, log3, rotation

P0, R0 = np.array([0.5, 0.0, 0.4]), rotation(0.1, -0.2, 0.3)
P1, R1 = np.array([0.6, 0.1, 0.5]), rotation(-0.3, 0.4, 0.9)
MOVES = [SE3BangBang(P0, R0, P1, R1, 1.5, t0=0.2), SE3Quintic(P0, R0, P1, R1, 1.5, t0=0.2),
         SE3Waypoints(((P0, R0), (P1, R1), (P0, rotation(0, 0, -0.5))), (0.2, 1.0, 1.7),
                      "bangbang"),
         SE3Waypoints(((P0, R0), (P1, R1), (P0, rotation(0, 0, -0.5))), (0.2, 1.0, 1.7))]


@pytest.mark.parametrize("u", [0.0, 1e-9, 3e-5, 1e-3, 0.37, 1.0, 2.9])
def test_the_compiled_move_is_pinocchios_exp3_and_the_formulas(u):
    """`move_reference` against its numpy statement: ``R0 exp3(u a)`` by Pinocchio, on
    both sides of the small-angle series (``|u a| = 1e-4``) and near pi."""
    rng = np.random.default_rng(1)
    p0, dp, a = rng.standard_normal(3), rng.standard_normal(3), np.array([0.6, -0.5, 0.7])
    R0 = rotation(0.3, -0.1, 0.2)
    axis = R0 @ a
    p, R, V, Vdot = move_reference(p0, R0, dp, a, axis, u, 0.7, -1.3)
    assert np.allclose(R, R0 @ exp3(u * a), rtol=0, atol=2e-16 * 8)
    assert np.allclose(R @ R.T, np.eye(3), rtol=0, atol=1e-15)
    assert np.array_equal(p, p0 + u * dp)
    assert np.array_equal(V, np.concatenate([0.7 * dp, 0.7 * axis]))
    assert np.array_equal(Vdot, np.concatenate([-1.3 * dp, -1.3 * axis]))


@pytest.mark.parametrize("ref", MOVES, ids=["bangbang", "quintic", "wp-bangbang", "wp"])
def test_twist_and_rate_are_the_poses_derivatives(ref):
    h = 1e-6
    cuts = np.asarray(ref.breakpoints)
    for t in np.linspace(0.0, 2.0, 41):
        if np.min(np.abs(cuts - t)) < 2 * h:
            continue
        r, rp, rm = ref(t), ref(t + h), ref(t - h)
        assert np.allclose((rp.p - rm.p) / (2 * h), r.V[:3], atol=1e-7)
        # world angular velocity: dR/dt R^T = [w]x
        w = log3(rp.R @ rm.R.T) / (2 * h)
        assert np.allclose(w, r.V[3:], atol=1e-7)
        assert np.allclose((rp.V - rm.V) / (2 * h), r.Vdot, atol=1e-5)


@pytest.mark.parametrize("ref", MOVES[:2], ids=["bangbang", "quintic"])
def test_a_move_rests_on_its_ends(ref):
    for t, (p, R) in ((0.0, (P0, R0)), (0.2, (P0, R0)), (1.7, (P1, R1)), (3.0, (P1, R1))):
        r = ref(t)
        assert np.allclose(r.p, p) and np.allclose(r.R, R, atol=1e-12)
        assert np.allclose(r.V, 0)
    assert ref.t_final == pytest.approx(1.7)


def test_profiles():
    T = 2.0
    assert profile("bangbang", 0.5, T)[2] == pytest.approx(4 / T**2)
    assert profile("bangbang", 1.5, T)[2] == pytest.approx(-4 / T**2)
    assert profile("quintic", 1.0, T) == pytest.approx((0.5, 15 / 8 / T, 0.0))
    for shape in ("bangbang", "quintic"):
        assert profile(shape, 1.0, T)[0] == pytest.approx(0.5)
    assert SE3Quintic(P0, R0, P1, R1, T).breakpoints == (0.0, T)
    assert SE3BangBang(P0, R0, P1, R1, T).breakpoints == (0.0, T / 2, T)


def test_waypoints_are_reached_at_rest_at_their_times():
    ref = MOVES[3]
    for (p, R), t in zip(ref.poses, ref.times, strict=True):
        r = ref(t)
        assert np.allclose(r.p, p) and np.allclose(r.R, R, atol=1e-12)
        assert np.allclose(r.V, 0) and np.allclose(r.Vdot, 0)
    assert ref.breakpoints == (0.2, 1.0, 1.7) and ref.t_final == 1.7
    assert np.allclose(ref(0.0).p, P0) and np.allclose(ref(9.0).p, P0)


@pytest.mark.parametrize("make, match", [
    (lambda: SE3Move(P0, R0, P1, R1, 0.0), "duration must be > 0"),
    (lambda: SE3Move(P0, R0, P1, R1, 1.0, "cubic"), "shape must be one of"),
    (lambda: SE3Waypoints(((P0, R0),), (0.0,)), "at least 2 poses"),
    (lambda: SE3Waypoints(((P0, R0), (P1, R1)), (1.0, 1.0)), "2 increasing times"),
])
def test_bad_input(make, match):
    with pytest.raises(ValueError, match=match):
        make()
