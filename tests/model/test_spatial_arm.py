"""Spatial arms (Pinocchio models): identities of their dynamics, Jacobians against
finite differences, the regressor, energy, the base pose, a hand-computed gravity
torque, URDF limits, and the errors of bad input."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import robots_installed  # noqa: E402

from dualarm.errors import DualarmError, ParameterError  # noqa: E402
from dualarm.model.spatial_arm import ROBOTS, SpatialArm  # noqa: E402

RNG = np.random.default_rng(7)


ARMS = [pytest.param(lambda: SpatialArm.generic(6), id="generic6"),
        pytest.param(lambda: SpatialArm.generic(7), id="generic7")]
if robots_installed():
    ARMS += [pytest.param(lambda: SpatialArm.named("panda"), id="panda"),
             pytest.param(lambda: SpatialArm.named("ur5"), id="ur5")]


def vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


@pytest.fixture(params=ARMS)
def arm(request) -> SpatialArm:
    return request.param()


def states(arm: SpatialArm, n: int = 4):
    for _ in range(n):
        yield (arm.random_configuration(RNG), RNG.uniform(-1, 1, arm.n),
               RNG.uniform(-2, 2, arm.n))


def test_mass_matrix_is_symmetric_positive_definite_and_dM_minus_2C_skew(arm):
    h = 1e-6
    for q, qd, _ in states(arm):
        M = arm.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        dM = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
        N = dM - 2 * arm.coriolis_matrix(q, qd)
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(M).max())


def test_jacobian_and_its_derivative_against_finite_differences(arm):
    h = 1e-6
    for q, qd, _ in states(arm):
        J = arm.jacobian(q)
        R0, p0 = arm.tool_pose(q)
        for i in range(arm.n):
            dq = np.zeros(arm.n)
            dq[i] = h
            (Rp, pp), (Rm, pm) = arm.tool_pose(q + dq), arm.tool_pose(q - dq)
            assert np.allclose(J[:3, i], (pp - pm) / (2 * h), atol=1e-8)
            w = vee((Rp - Rm) / (2 * h) @ R0.T)
            assert np.allclose(J[3:, i], w, atol=1e-8)
        Jd = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) / (2 * h)
        assert np.allclose(arm.jacobian_dot_qd(q, qd), Jd @ qd, atol=1e-7)


def test_inverse_dynamics_regressor_and_the_equation_of_motion_agree(arm):
    p = arm.parameters()
    assert p.shape == (10 * arm.n,)
    for q, qd, qdd in states(arm):
        tau = arm.inverse_dynamics(q, qd, qdd)
        Y = arm.regressor(q, qd, qdd)
        assert Y.shape == (arm.n, 10 * arm.n)
        scale = max(1.0, np.abs(tau).max())
        assert np.allclose(Y @ p, tau, rtol=0, atol=1e-10 * scale)
        lagrange = (arm.mass_matrix(q) @ qdd + arm.coriolis_matrix(q, qd) @ qd
                    + arm.gravity_torque(q))
        assert np.allclose(lagrange, tau, rtol=0, atol=1e-10 * scale)
        assert np.allclose(arm.forward_dynamics(q, qd, tau), qdd, rtol=0, atol=1e-8)


def test_energy_is_conserved_without_torque():
    from scipy.integrate import solve_ivp

    arm = SpatialArm.generic(7)
    q0 = arm.random_configuration(RNG)
    qd0 = RNG.uniform(-1, 1, arm.n)

    def f(t, y):
        return np.concatenate([y[arm.n:], arm.forward_dynamics(y[:arm.n], y[arm.n:],
                                                               np.zeros(arm.n))])

    sol = solve_ivp(f, (0.0, 1.0), np.concatenate([q0, qd0]), rtol=1e-11, atol=1e-12,
                    method="DOP853")
    energy = [arm.kinetic_energy(y[:arm.n], y[arm.n:]) + arm.potential_energy(y[:arm.n])
              for y in sol.y.T]
    swing = np.ptp([arm.potential_energy(y[:arm.n]) for y in sol.y.T])
    assert swing > 1.0  # the arm falls through a real height
    assert np.ptp(energy) < 1e-7 * swing


def test_gravity_torque_by_hand():
    """The 6-joint arm laid out horizontally by its shoulder (q2 = pi/2): joint 2 holds
    g sum(m_i d_i), the links' masses times their centres' distances from it."""
    arm = SpatialArm.generic(6)
    q = np.zeros(6)
    q[1] = np.pi / 2
    moment = 3.0 * 0.20 + 2.0 * 0.575 + 1.0 * 0.80 + 0.8 * 0.90 + 0.5 * 0.99
    g = arm.gravity_torque(q)
    assert abs(g[1]) == pytest.approx(9.81 * moment, rel=1e-12)
    assert np.allclose(arm.gravity_torque(np.zeros(6)), 0.0, atol=1e-12)  # upright
    free = SpatialArm.generic(6, gravity=(0.0, 0.0, 0.0))
    assert np.allclose(free.gravity_torque(q), 0.0)


def test_base_pose_moves_and_turns_everything():
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # a wall-mounted base
    p = np.array([0.5, -0.2, 1.0])
    home = SpatialArm.generic(7, gravity=R.T @ np.array([0.0, 0.0, -9.81]))
    placed = SpatialArm.generic(7, base_position=p, base_rotation=R)
    for q, qd, qdd in states(home, 3):
        Rh, ph = home.tool_pose(q)
        Rw, pw = placed.tool_pose(q)
        assert np.allclose(pw, R @ ph + p, atol=1e-12)
        assert np.allclose(Rw, R @ Rh, atol=1e-12)
        Jh, Jw = home.jacobian(q), placed.jacobian(q)
        assert np.allclose(Jw[:3], R @ Jh[:3], atol=1e-12)
        assert np.allclose(Jw[3:], R @ Jh[3:], atol=1e-12)
        # the same dynamics, gravity seen from the base
        assert np.allclose(placed.inverse_dynamics(q, qd, qdd),
                           home.inverse_dynamics(q, qd, qdd), atol=1e-10)
    with pytest.raises(ParameterError, match="rotation matrix"):
        SpatialArm.generic(7, base_rotation=2 * np.eye(3))


URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial></link>
  <link name="finger"><inertial><mass value="0.1"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2.0" upper="2.5" effort="40" velocity="1.5"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="1.2" effort="20" velocity="2.5"/></joint>
  <joint name="slide" type="prismatic"><parent link="l2"/><child link="finger"/>
    <origin xyz="0 0 0.3"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/></joint>
</robot>
"""


def test_urdf_limits_and_a_locked_prismatic_joint(tmp_path):
    path = tmp_path / "two.urdf"
    path.write_text(URDF)
    arm = SpatialArm.from_urdf(path, tool="finger", lock=("slide",), name="two")
    assert arm.n == 2 and arm.joint_names == ("j1", "j2")
    assert np.array_equal(arm.q_min, [-2.0, -1.0]) and np.array_equal(arm.q_max, [2.5, 1.2])
    assert np.array_equal(arm.tau_max, [40.0, 20.0])
    assert np.array_equal(arm.qd_max, [1.5, 2.5])
    _, p = arm.tool_pose(np.zeros(2))
    assert np.allclose(p, [0.0, 0.0, 0.7])
    with pytest.raises(ParameterError, match="joint 'slide' is a JointModelP.*lock"):
        SpatialArm.from_urdf(path, tool="finger")
    with pytest.raises(ParameterError, match="no joint 'nope' to lock"):
        SpatialArm.from_urdf(path, lock=("nope",))
    with pytest.raises(ParameterError, match="no frame 'hand'"):
        SpatialArm.from_urdf(path, tool="hand", lock=("slide",))


def test_bad_input_gets_one_clear_line(tmp_path):
    with pytest.raises(DualarmError, match="cannot read URDF .*missing.urdf: no such file"):
        SpatialArm.from_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint></robot>")
    with pytest.raises(DualarmError, match="not a URDF"):
        SpatialArm.from_urdf(bad)
    floating = tmp_path / "floating.urdf"
    floating.write_text(URDF.replace('type="revolute"><parent link="base"/>',
                                     'type="floating"><parent link="base"/>'))
    with pytest.raises(ParameterError, match="floating"):
        SpatialArm.from_urdf(floating, lock=("slide",))
    with pytest.raises(DualarmError, match="no robot 'pr3' .known: panda"):
        SpatialArm.named("pr3")
    with pytest.raises(ParameterError, match="n_joints must be 6 or 7"):
        SpatialArm.generic(5)
    assert set(ROBOTS) >= {"panda", "ur5", "xarm7"}
