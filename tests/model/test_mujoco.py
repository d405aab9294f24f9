"""Independent engine: the same closed chain in MuJoCo (weld equality constraints,
its own constraint solver), driven by the same torques from the same state.

MuJoCo is a test-only extra (``pip install .[test]``); without it these tests skip.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper

import dualarm as da

mujoco = pytest.importorskip("mujoco")

DT = 1e-4  # MuJoCo step (s); RK4 on qpos/qvel with qacc from mj_forward at every stage
T_END = 1.0


def torque(t, state=None):
    """A smooth torque profile for both arms (N m)."""
    return 0.05 * np.sin(np.arange(1, 7) * t + 0.3) + 0.02 * np.cos(3.0 * t)


def run_mujoco(system: da.CooperativeSystem, state0: da.CoopState) -> np.ndarray:
    """Payload pose after T_END s, integrated by classical RK4 in MuJoCo's own
    generalised coordinates; the joint torques are applied at every stage."""
    model = mujoco.MjModel.from_xml_string(da.to_mjcf(system, timestep=DT))
    data = mujoco.MjData(model)
    n_arm = sum(system.n_joints)

    def acc(t, qpos, qvel):
        data.qpos[:] = qpos
        data.qvel[:] = qvel
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[:n_arm] = torque(t)
        mujoco.mj_forward(model, data)
        return data.qacc.copy()

    qpos = np.concatenate([state0.q_all, state0.x])
    qvel = np.concatenate([state0.qd_all, state0.xd])
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    assert np.abs(data.efc_pos).max() < 1e-12  # the welds hold at the start
    t = 0.0
    for _ in range(int(round(T_END / DT))):
        v1, a1 = qvel, acc(t, qpos, qvel)
        v2 = qvel + 0.5 * DT * a1
        a2 = acc(t + 0.5 * DT, qpos + 0.5 * DT * v1, v2)
        v3 = qvel + 0.5 * DT * a2
        a3 = acc(t + 0.5 * DT, qpos + 0.5 * DT * v2, v3)
        v4 = qvel + DT * a3
        a4 = acc(t + DT, qpos + DT * v3, v4)
        qpos = qpos + DT / 6 * (v1 + 2 * v2 + 2 * v3 + v4)
        qvel = qvel + DT / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        t += DT
    return qpos[n_arm:]


def run_dualarm(system, state0):
    res = da.simulate(system, torque, state0, T_END, integrator=da.Adaptive(rtol=1e-12, atol=1e-14))
    assert res.status.ok
    return res.x[-1]


def test_mujoco_agrees_com_reading():
    system = paper("com")
    st = system.state(da.PAPER_START, (0.05, -0.05, 0.1))
    ours, theirs = run_dualarm(system, st), run_mujoco(system, st)
    assert np.abs(ours - st.x).max() > 0.05  # the payload really moved
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


def test_mujoco_agrees_literal_reading_through_equivalent_physical_arms():
    """MuJoCo cannot hold negative inertia; the physically equivalent arms have the
    same base parameters, hence the same dynamics as the paper's literal Table 1."""
    literal = paper("distal")
    equivalent = da.CooperativeSystem(
        tuple(da.physically_equivalent_arm(a) for a in literal.arms), literal.payload,
        literal.elbows)
    st = literal.state(da.PAPER_START, (0.05, -0.05, 0.1))
    ours = run_dualarm(literal, st)
    theirs = run_mujoco(equivalent, equivalent.state(st.x, st.xd))
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


def test_mjcf_refuses_nonphysical_links():
    with pytest.raises(da.ParameterError, match="physically_equivalent_arm"):
        da.to_mjcf(paper("distal"))
