"""The spatial closed chain: the reduced payload-space dynamics (eq. 9 in 6-D) against
the constrained (KKT) formulation, consistent states from a payload pose, holding a
payload still, energy conservation and constraint drift, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms  # noqa: E402

from dualarm.errors import ParameterError, WorkspaceError  # noqa: E402
from dualarm.model.spatial_arm import SpatialArm  # noqa: E402
from dualarm.model.spatial_chain import (  # noqa: E402
    SpatialPayload,
    SpatialSystem,
    rotation,
    skew,
)

RNG = np.random.default_rng(11)


def two_arms(n_a: int = 7, n_b: int = 7, gravity=(0.0, 0.0, -9.81)) -> SpatialSystem:
    return spatial_two_arms(n_a, n_b, gravity)


def moving_state(system: SpatialSystem):
    V = RNG.uniform(-0.2, 0.2, 6)
    return system.state((0.5, 0.0, 0.5), rotation(0.1, -0.05, 0.2), V)


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7), (6, 6)])
def test_reduced_and_constrained_dynamics_agree(n_a, n_b):
    system = two_arms(n_a, n_b)
    s = moving_state(system)
    assert np.abs(system.closure_residual(s)).max() < 1e-12
    for _ in range(3):
        tau = tuple(RNG.uniform(-5, 5, a.n) for a in system.arms)
        r = system.reduced_dynamics(s, tau)
        c = system.constrained_dynamics(s, tau)
        assert np.allclose(r.Vdot, c.Vdot, rtol=0, atol=1e-10 * max(1, np.abs(c.Vdot).max()))
        assert np.allclose(r.wrenches, c.wrenches, rtol=0,
                           atol=1e-10 * max(1, np.abs(c.wrenches).max()))
        for a, b in zip(r.qdd, c.qdd, strict=True):
            assert np.allclose(a, b, rtol=0, atol=1e-9 * max(1, np.abs(b).max()))
        # the accelerations keep the grasps closed: J_k qdd_k + Jdot_k qd_k = grasp's
        for k, arm in enumerate(system.arms):
            acc = arm.jacobian(s.q[k]) @ r.qdd[k] + arm.jacobian_dot_qd(s.q[k], s.qd[k])
            rho = s.R @ system.payload.grasps[k][0]
            w = s.V[3:]
            want = system.grasp_jacobian(k, s.R) @ r.Vdot
            want[:3] += np.cross(w, np.cross(w, rho))
            assert np.allclose(acc, want, atol=1e-9 * max(1, np.abs(want).max()))


def test_state_from_a_payload_pose_closes_the_chain():
    system = two_arms()
    s = moving_state(system)
    for k, arm in enumerate(system.arms):
        R, p = arm.tool_pose(s.q[k])
        pg, Rg = system.grasp_pose(k, s.p, s.R)
        assert np.allclose(p, pg, atol=1e-12) and np.allclose(R, Rg, atol=1e-12)
        assert np.all(s.q[k] >= arm.q_min) and np.all(s.q[k] <= arm.q_max)
        assert np.allclose(arm.jacobian(s.q[k]) @ s.qd[k],
                           system.grasp_jacobian(k, s.R) @ s.V, atol=1e-12)
    with pytest.raises(WorkspaceError, match="arm 'A' does not reach grasp 0"):
        system.state((3.0, 0.0, 0.5), np.eye(3))


def test_arms_hold_the_payload_still_against_gravity():
    """Torques from the payload's weight split by least squares over the grasps
    (eq. 15 with 6-D wrenches) plus each arm's own gravity: nothing accelerates."""
    system = two_arms()
    s = system.state((0.5, 0.0, 0.5), rotation(0.0, 0.0, 0.2))
    _, be = system.payload_terms(s.R, s.V)  # at rest: minus the weight's wrench
    E = np.hstack([system.grasp_jacobian(k, s.R).T for k in range(2)])  # (6, 12)
    F = np.linalg.pinv(E) @ be
    tau = tuple(arm.gravity_torque(s.q[k]) + arm.jacobian(s.q[k]).T @ F[6 * k:6 * k + 6]
                for k, arm in enumerate(system.arms))
    d = system.reduced_dynamics(s, tau)
    assert np.abs(d.Vdot).max() < 1e-10
    assert max(np.abs(qdd).max() for qdd in d.qdd) < 1e-9
    assert np.allclose(d.wrenches.ravel(), F, atol=1e-9)
    # with no torque at all it falls
    assert system.reduced_dynamics(s, (np.zeros(7), np.zeros(7))).Vdot[2] < -1.0


def test_energy_is_conserved_and_the_drift_stays_small_without_torque():
    from scipy.integrate import solve_ivp

    system = two_arms()
    s0 = system.state((0.5, 0.0, 0.5), rotation(0.0, 0.0, 0.2), np.array(
        [0.05, 0.0, 0.0, 0.0, 0.0, 0.3]))
    zero = (np.zeros(7), np.zeros(7))
    gains = (20.0, 100.0)
    sol = solve_ivp(lambda t, y: system.derivative(y, zero, gains), (0.0, 0.3),
                    system.pack(s0), method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=np.linspace(0, 0.3, 7))
    assert sol.success
    states = [system.unpack(y) for y in sol.y.T]
    energy = np.array([system.energy(s) for s in states])
    fall = system.payload.mass * 9.81 * (states[0].p[2] - states[-1].p[2])
    assert fall > 0.1  # it falls through a real height
    assert np.ptp(energy) < 1e-6 * fall
    drift = max(np.abs(system.closure_residual(s)).max() for s in states)
    assert drift < 1e-8
    assert max(np.abs(s.R.T @ s.R - np.eye(3)).max() for s in states) < 1e-8


def test_payload_terms_are_newton_euler_about_the_reference_point():
    """``M_e V`` is the payload's momentum: linear ``m v_c`` and angular about the
    reference point ``I_c w + c x m v_c`` (``v_c = v + w x c``); at rest ``b_e`` is
    minus the weight's wrench about that point."""
    system = two_arms()
    R = rotation(0.3, -0.2, 0.5)
    V = RNG.uniform(-1, 1, 6)
    M, b = system.payload_terms(R, V)
    assert np.allclose(M, M.T) and np.linalg.eigvalsh(M).min() > 0
    m, c = system.payload.mass, R @ system.payload.com
    v, w = V[:3], V[3:]
    vc = v + np.cross(w, c)
    Ic = R @ system.payload.inertia @ R.T
    assert np.allclose(M @ V, np.concatenate([m * vc, Ic @ w + np.cross(c, m * vc)]))
    _, b0 = system.payload_terms(R, np.zeros(6))
    weight = m * np.array([0.0, 0.0, -9.81])
    assert np.allclose(b0, -np.concatenate([weight, np.cross(c, weight)]))
    assert np.allclose(skew(c) @ v, np.cross(c, v))
    # the parameters about the reference point, Pinocchio's order
    p = system.payload.parameters()
    assert p[0] == m and np.allclose(p[1:4], m * system.payload.com)


def test_bad_input_names_what_is_wrong():
    arm = SpatialArm.generic(7)
    with pytest.raises(ParameterError, match="2 grasps for 1 arms"):
        SpatialSystem((arm,), SpatialPayload(1.0, (0, 0, 0), np.eye(3) * 0.01,
                                             (((0, 0, 0), np.eye(3)), ((0, 0, 0), np.eye(3)))))
    with pytest.raises(ParameterError, match="no rigid body has them"):
        SpatialPayload(1.0, (0, 0, 0), np.diag([0.01, 0.01, 0.05]), (((0, 0, 0), np.eye(3)),))
    with pytest.raises(ParameterError, match="mass must be > 0"):
        SpatialPayload(0.0, (0, 0, 0), np.eye(3) * 0.01, (((0, 0, 0), np.eye(3)),))
    with pytest.raises(ParameterError, match="same"):
        SpatialSystem((SpatialArm.generic(7, gravity=(0, 0, 0)),),
                      SpatialPayload(1.0, (0, 0, 0), np.eye(3) * 0.01, (((0, 0, 0), np.eye(3)),)))


def test_mujoco_agrees_on_the_open_loop():
    """The same two arms and box in MuJoCo (weld constraints, its own solver and RK4),
    driven by the same torques from the same state: after 0.3 s and a 0.4 m motion
    the poses agree to 1e-6."""
    mujoco = pytest.importorskip("mujoco")
    from scipy.integrate import solve_ivp

    from dualarm.model.spatial_mjcf import mujoco_state, spatial_mjcf

    system = two_arms()
    s0 = system.state((0.5, 0.0, 0.5), rotation(0.0, 0.0, 0.2),
                      np.array([0.05, 0.0, 0.02, 0.0, 0.1, 0.3]))
    tau = (np.linspace(20, 2, 7), np.linspace(20, 2, 7) * np.array([1, -1, 1, -1, 1, -1, 1]))
    T, DT = 0.3, 1e-4
    model = mujoco.MjModel.from_xml_string(spatial_mjcf(system, timestep=DT))
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = mujoco_state(system, s0)
    mujoco.mj_forward(model, data)
    assert np.abs(data.efc_pos).max() < 1e-12  # the welds hold at the start
    data.qfrc_applied[:14] = np.concatenate(tau)
    for _ in range(int(round(T / DT))):
        mujoco.mj_step(model, data)
    sol = solve_ivp(lambda t, y: system.derivative(y, tau), (0, T), system.pack(s0),
                    method="DOP853", rtol=1e-11, atol=1e-13)
    end = system.unpack(sol.y[:, -1])
    assert np.abs(end.p - s0.p).max() > 0.3  # it really moved
    qpos, _ = mujoco_state(system, end)
    assert np.allclose(data.qpos[14:17], end.p, atol=1e-6)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, data.qpos[17:21])
    assert np.allclose(R.reshape(3, 3), end.R, atol=1e-6)
    assert np.allclose(data.qpos[:14], qpos[:14], atol=2e-6)


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7)])
def test_pinocchio_constraint_dynamics_agrees_along_a_smooth_torque_profile(n_a, n_b):
    """Pinocchio's own closed chain (one model, 6-D rigid constraints, its
    ``constraintDynamics``) against ours at every sample of a run under smooth
    torques."""
    from scipy.integrate import solve_ivp

    from dualarm.model.spatial_pin import pinocchio_chain

    system = two_arms(n_a, n_b)
    chain = pinocchio_chain(system)
    s0 = system.state((0.5, 0.0, 0.5), rotation(0.1, -0.05, 0.2))
    hold = [arm.gravity_torque(q) for arm, q in zip(system.arms, s0.q, strict=True)]

    def tau(t):
        return tuple(h * (0.8 + 0.1 * np.sin(3 * t + k)) for k, h in enumerate(hold))

    sol = solve_ivp(lambda t, y: system.derivative(y, tau(t), gains=(20.0, 100.0)), (0, 0.3),
                    system.pack(s0), method="DOP853", rtol=1e-9, atol=1e-11,
                    t_eval=np.linspace(0, 0.3, 7))
    assert sol.success
    moved = 0.0
    for t, y in zip(sol.t, sol.y.T, strict=True):
        s = system.unpack(y)
        ours, theirs = system.constrained_dynamics(s, tau(t)), chain.dynamics(s, tau(t))
        scale = max(1.0, np.abs(ours.Vdot).max())
        assert np.abs(ours.Vdot - theirs.Vdot).max() < 1e-9 * scale
        for a, b in zip(ours.qdd, theirs.qdd, strict=True):
            assert np.abs(a - b).max() < 1e-8 * max(1.0, np.abs(a).max())
        # the plant's compiled conversions (derivative) against their numpy form
        d = chain.derivative(y, tau(t))
        assert np.abs(d - system.rate(s, theirs)).max() < 1e-12 * max(1.0, np.abs(d).max())
        moved = max(moved, float(np.linalg.norm(s.p - s0.p)))
    assert moved > 0.01  # the box moved: the states were not all the start


def test_the_compiled_quaternion_is_pinocchios_in_every_branch():
    import pinocchio as pin

    from dualarm.model.spatial_pin import _quaternion

    # a trace > 0, and each diagonal entry the largest with a negative trace
    for R in (rotation(0.1, -0.2, 0.3), rotation(3.0, 0, 0), rotation(0, 3.0, 0),
              rotation(0, 0, 3.0), rotation(2.0, 2.0, 0.5)):
        want = pin.Quaternion(R)
        want.normalize()
        got = _quaternion(np.ascontiguousarray(R))
        assert np.allclose(got, want.coeffs(), atol=1e-15, rtol=0)
