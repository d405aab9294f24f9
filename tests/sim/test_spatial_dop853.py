"""DOP853 in compiled code around the fused spatial closed loop
(`dualarm.sim.spatial_dop853`) against scipy's ``solve_ivp`` on the same right-hand
side: the same evaluations and the same samples, piece by piece and over whole
runs with waypoints; a step that cannot be taken stops it with scipy's message;
the options it refuses."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from dualarm.control.spatial import SE3BangBang, SpatialComputedTorque  # noqa: E402
from dualarm.control.spatial_adaptive import SpatialReducedAdaptive  # noqa: E402
from dualarm.control.spatial_trajectory import SE3Waypoints  # noqa: E402
from dualarm.model.spatial_chain import rotation  # noqa: E402
from dualarm.sim.spatial import simulate_spatial  # noqa: E402
from dualarm.sim.spatial_dop853 import TOO_SMALL_STEP, integrate_piece  # noqa: E402
from dualarm.sim.spatial_loop import SpatialLoop  # noqa: E402

REF = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                  rotation(0.1, -0.05, 0.0), 1.0)


@pytest.fixture(scope="module")
def chain():
    system = spatial_two_arms()
    return system, system.state(REF(0).p, REF(0).R)


@pytest.mark.parametrize("law", ["computed torque", "reduced"])
def test_a_piece_is_scipys_dop853_step_for_step(chain, law):
    system, s0 = chain
    ctl = (SpatialComputedTorque(system, q_ref=s0.q) if law == "computed torque"
           else SpatialReducedAdaptive(system, q_ref=s0.q))
    loop = SpatialLoop(system, ctl.spatial_law(), REF, (20.0, 100.0))
    y0 = np.concatenate([system.pack(s0), ctl.initial_state()])
    y0[:7] += 1e-3  # off the reference: the law works, steps are rejected at first
    t_eval = np.linspace(0.05, 0.5, 10)  # the first sample after the start
    want = solve_ivp(loop.rate, (0.0, 0.5), y0, method="DOP853", t_eval=t_eval, rtol=1e-8,
                     atol=1e-10)
    got = integrate_piece(loop, 0.0, 0.5, y0, t_eval, 1e-8, 1e-10)
    assert got.success and got.t_end == 0.5
    assert got.nfev == want.nfev
    assert np.array_equal(got.t, want.t)
    assert np.allclose(got.y, want.y, rtol=0, atol=1e-12 * np.abs(want.y).max())


def test_whole_runs_equal_scipys_and_bad_options_are_refused(chain):
    system, s0 = chain
    path = SE3Waypoints([(REF(t).p, REF(t).R) for t in (0.0, 0.5, 1.0)], (0.0, 0.4, 0.8))
    ctl = SpatialReducedAdaptive(system, q_ref=s0.q)
    runs = [simulate_spatial(system, ctl, path, 0.8, s0=s0, samples=17, integrator=i)
            for i in ("scipy", "compiled")]
    assert runs[0].status == runs[1].status == "completed"
    for name in ("t", "p", "R", "V", "tau", "c", "wrenches"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert np.allclose(a, b, rtol=0, atol=1e-12 * max(np.abs(a).max(), 1.0)), name
    with pytest.raises(ValueError, match="integrator must be one of"):
        simulate_spatial(system, ctl, path, 0.8, s0=s0, integrator="rk4")
    with pytest.raises(ValueError, match="integrator='compiled' needs the compiled"):
        simulate_spatial(system, ctl, path, 0.8, s0=s0, engine="kkt", integrator="compiled")


def test_a_step_that_cannot_be_taken_stops_the_piece_with_scipys_message(chain):
    system, s0 = chain
    ctl = SpatialComputedTorque(system, q_ref=s0.q)
    loop = SpatialLoop(system, ctl.spatial_law(), REF, (20.0, 100.0))
    y0 = system.pack(s0)
    y0[3] = np.nan  # every evaluation gives NaN: no step is accepted
    got = integrate_piece(loop, 0.0, 0.5, y0, np.array([0.1, 0.5]), 1e-7, 1e-9)
    assert not got.success and got.message == TOO_SMALL_STEP
    assert got.t.size == 0 and got.t_end == 0.0
    with pytest.warns(UserWarning, match="rtol 1e-17 is too small"):
        assert integrate_piece(loop, 0.0, 0.01, system.pack(s0), np.array([0.01]), 1e-17,
                               1e-9).success
    with pytest.raises(ValueError, match="atol must be >= 0"):
        integrate_piece(loop, 0.0, 0.01, system.pack(s0), np.array([0.01]), 1e-7, -1.0)
