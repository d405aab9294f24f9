"""The planar case embedded in 3-D (`dualarm.model.planar_pin`): the paper's arms
and payload as one Pinocchio model in space, moving in the horizontal plane with
gravity normal to it, against dualarm's planar eq. (9) at single states and over
the paper's closed-loop runs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from scipy.integrate import solve_ivp  # noqa: E402

from dualarm.model.planar_pin import planar_pinocchio_chain  # noqa: E402
from dualarm.model.presets import paper_system  # noqa: E402
from dualarm.model.system import CoopState  # noqa: E402
from dualarm.sim.closedloop import simulate_closed_loop  # noqa: E402
from dualarm.study import build  # noqa: E402
from dualarm.study.scenario import paper_scenario  # noqa: E402


def _states(system, rng, n=5):
    for _ in range(n):
        x = np.array([0.7, 0.0, 0.0]) + rng.normal(size=3) * [0.05, 0.1, 0.2]
        yield system.state(x, rng.normal(size=3) * 0.3), rng.normal(size=6) * 2


@pytest.mark.parametrize("about", ["distal", "com"])
@pytest.mark.parametrize("ratio", [0.2, 1.0, 5.0])
def test_pinocchio_in_3d_gives_the_planar_accelerations(ratio, about):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the literal Table 1 reading's note
        system = paper_system(ratio, inertia_about=about)
        chain = planar_pinocchio_chain(system)
    for state, tau in _states(system, np.random.default_rng(7)):
        d = system.forward_dynamics(state, tau)
        xdd, qdd = chain.accelerations(state, tau)
        scale = max(1.0, np.abs(d.xdd).max())
        assert np.allclose(xdd, d.xdd, rtol=0, atol=1e-12 * scale)
        for a, b in zip(qdd, d.qdd, strict=True):
            assert np.allclose(a, b, rtol=0, atol=1e-11 * scale)


def test_gravity_in_the_plane_would_show():
    """The agreement is not by chance: with gravity in the plane (the arms and the
    payload then fall along -y) the 3-D model departs from the planar one."""
    system = paper_system(1.0, inertia_about="com")
    chain = planar_pinocchio_chain(system, gravity=(0.0, -9.81, 0.0))
    state, tau = next(_states(system, np.random.default_rng(7)))
    xdd, _ = chain.accelerations(state, tau)
    assert np.abs(xdd - system.forward_dynamics(state, tau).xdd).max() > 0.1


@pytest.mark.parametrize("ratio, controller", [(1.0, "adaptive"), (5.0, "fixed"),
                                               (0.2, "adaptive")])
def test_the_paper_runs_on_the_3d_plant(ratio, controller):
    """The paper's case as `dualarm reproduce` builds it, its controller driving the
    Pinocchio plant (DOP853 at rtol 1e-10, Baumgarte gains on the grasps): the RMS
    tracking errors of every coordinate match dualarm's own run to 1e-8."""
    scn = paper_scenario()
    case = build.Case(ratio, controller)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        system = build.build_system(scn, ratio)
        chain = planar_pinocchio_chain(system, baumgarte=(20.0, 100.0))
    ctl = build.build_controller(scn, case, system)
    traj = build.build_trajectory(scn)
    s0 = build.initial_state(scn, system, traj)
    ours = simulate_closed_loop(system, ctl, traj, state0=s0)
    N = sum(system.n_joints)
    split = np.cumsum(system.n_joints)[:-1]

    def rhs(t, y):
        q, qd, x, xd = y[:N], y[N:2 * N], y[2 * N:2 * N + 3], y[2 * N + 3:2 * N + 6]
        state = CoopState(x, xd, tuple(np.split(q, split)), tuple(np.split(qd, split)))
        out = ctl.compute(t, state, y[2 * N + 6:], traj(t))
        return np.concatenate([chain.derivative(y[:2 * N + 6], out.tau), out.c_dot])

    y = np.concatenate([s0.q_all, s0.qd_all, s0.x, s0.xd, ctl.initial_state()])
    ts, xs = [], []
    cuts = traj.breakpoints
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-10, atol=1e-12,
                        t_eval=ours.t[(ours.t >= a) & (ours.t <= b)])
        assert sol.success
        ts.append(sol.t)
        xs.append(sol.y[2 * N:2 * N + 3].T)
        y = sol.y[:, -1]
    t, keep = np.unique(np.concatenate(ts), return_index=True)
    x = np.concatenate(xs)[keep]
    assert np.array_equal(t, ours.t)
    rms_3d = np.sqrt(np.mean((x - np.array([traj(ti).x for ti in t])) ** 2, axis=0))
    rms = np.sqrt(np.mean((ours.x - ours.x_ref) ** 2, axis=0))
    assert np.allclose(rms_3d, rms, rtol=1e-8, atol=0)
