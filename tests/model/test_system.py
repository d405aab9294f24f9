"""The cooperative system: eq. (9) against the full-coordinate Lagrange-multiplier
formulation, eqs. (1)-(2) and (7)-(8), states, mobility tensors and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import (
    initial_redundant_state,
    paper,
    random_arm,
    random_reachable_state,
    random_system,
)

import dualarm as da

SYSTEMS = ["paper-distal", "paper-com", "three-arms", "redundant", "single-arm"]


@pytest.fixture(params=SYSTEMS)
def case(request, rng):
    """(system, list of consistent random states)."""
    name = request.param
    if name.startswith("paper"):
        system = paper(name.split("-")[1])
        states = [random_reachable_state(system, rng, da.PAPER_START) for _ in range(5)]
        return system, states
    sizes = {"three-arms": (3, 3, 3), "redundant": (5, 3, 4), "single-arm": (3,)}[name]
    system, _ = random_system(rng, sizes)
    states = []
    for _ in range(5):
        y = np.zeros(system.state_size)
        y[3 + system.n_self_motion:] = rng.normal(0, 0.3, 3 + system.n_self_motion)
        # self-motion coordinates at their values for payload pose 0
        st0 = initial_redundant_state(system, rng) if system.n_self_motion else None
        if st0 is not None:
            y[3:3 + system.n_self_motion] = system.minimal(st0)[3:3 + system.n_self_motion]
        y[:3] = rng.uniform(-0.02, 0.02, 3)
        states.append(system.from_minimal(y))
    return system, states


def test_states_close_the_loop(case):
    system, states = case
    for st in states:
        pos, vel = da.constraint_residual(system, st)
        assert np.abs(pos).max() < 1e-12
        assert np.abs(vel).max() < 1e-12


def test_reduced_dynamics_equals_lagrange_multiplier_solution(case, rng):
    system, states = case
    N = sum(system.n_joints)
    for st in states:
        tau = rng.normal(0, 0.5, N)
        red = system.forward_dynamics(st, tau)
        ref = da.full_coordinate_dynamics(system, st, tau)
        scale = 1 + np.abs(ref.xdd).max()
        np.testing.assert_allclose(red.xdd, ref.xdd, atol=1e-10 * scale)
        np.testing.assert_allclose(red.wrenches, ref.wrenches,
                                   atol=1e-10 * (1 + np.abs(ref.wrenches).max()))
        for a, b in zip(red.qdd, ref.qdd, strict=False):
            np.testing.assert_allclose(a, b, atol=1e-9 * (1 + np.abs(b).max()))


def test_wrenches_satisfy_arm_and_payload_equations(case, rng):
    """Eq. (1) for each arm and eq. (2) for the payload, with the computed f_k."""
    system, states = case
    pay = system.payload
    N = sum(system.n_joints)
    for st in states:
        tau = rng.normal(0, 0.5, N)
        d = system.forward_dynamics(st, tau)
        s = 0
        for k, arm in enumerate(system.arms):
            q, qd = st.q[k], st.qd[k]
            lhs = arm.mass_matrix(q) @ d.qdd[k] + arm.coriolis_force(q, qd)
            rhs = tau[s:s + arm.n] + arm.jacobian(q).T @ d.wrenches[k]
            np.testing.assert_allclose(lhs, rhs, atol=1e-10 * (1 + np.abs(rhs).max()))
            # and the accelerations keep the grasp: J qdd + Jdot qd = Je xdd + Jedot xd
            acc_tip = arm.jacobian(q) @ d.qdd[k] + arm.jdot_qd(q, qd)
            acc_grasp = pay.grasp_jacobian(k, st.x[2]) @ d.xdd + pay.grasp_jdot_xd(
                k, st.x[2], st.xd[2])
            np.testing.assert_allclose(acc_tip, acc_grasp, atol=1e-9 * (1 + np.abs(acc_tip).max()))
            s += arm.n
        lhs = pay.mass_matrix(st.x[2]) @ d.xdd + pay.coriolis_force(st.x[2], st.xd[2])
        rhs = -sum(pay.grasp_jacobian(k, st.x[2]).T @ d.wrenches[k] for k in range(system.n_arms))
        np.testing.assert_allclose(lhs, rhs, atol=1e-10 * (1 + np.abs(rhs).max()))


def test_system_mass_matrix(case):
    system, states = case
    for st in states:
        M = system.mass_matrix(st)
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M)[0] > 0
        Q = system.mobility_tensors(st)
        expected = system.payload.mass_matrix(st.x[2]) + sum(
            system.payload.grasp_jacobian(k, st.x[2]).T @ Q[k]
            @ system.payload.grasp_jacobian(k, st.x[2]) for k in range(system.n_arms))
        np.testing.assert_allclose(M, expected, rtol=1e-10)


def test_square_arms_energy_is_payload_space_quadratic_form(rng):
    """For non-redundant arms T = 1/2 xd^T M_sys xd (the bracket of eq. 9 is the
    payload-space inertia)."""
    system = paper("distal")
    for _ in range(5):
        st = random_reachable_state(system, rng, da.PAPER_START)
        T = 0.5 * st.xd @ system.mass_matrix(st) @ st.xd
        assert system.kinetic_energy(st) == pytest.approx(T, rel=1e-12)


def test_mobility_tensor_square_arm_is_geometric(rng):
    """Q = J^-T M J^-1 when J is square (section 4)."""
    system = paper("com")
    st = random_reachable_state(system, rng, da.PAPER_START)
    Q = system.mobility_tensors(st)
    for k, arm in enumerate(system.arms):
        Jinv = np.linalg.inv(arm.jacobian(st.q[k]))
        np.testing.assert_allclose(Q[k], Jinv.T @ arm.mass_matrix(st.q[k]) @ Jinv, rtol=1e-10)


def test_paper_start_configuration_matches_notes():
    """paper notes item 10: elbows point away from each other, arm A q2 < 0, arm B q2 > 0."""
    system = paper("distal")
    st = system.state(da.PAPER_START)
    assert st.q[0][1] < 0 < st.q[1][1]
    for k in range(2):
        np.testing.assert_allclose(system.arms[k].forward_kinematics(st.q[k]),
                                   system.payload.grasp_pose(k, da.PAPER_START), atol=1e-14)


def test_redundant_default_rates_are_minimum_norm(rng):
    system, _ = random_system(rng, (5, 3))
    st0 = initial_redundant_state(system, rng)
    xd = np.array([0.1, -0.2, 0.3])
    st = system.state(st0.x, xd, z=system.minimal(st0)[3:5])
    J = system.arms[0].jacobian(st.q[0])
    expected = np.linalg.pinv(J) @ system.payload.grasp_jacobian(0, st.x[2]) @ xd
    np.testing.assert_allclose(st.qd[0], expected, atol=1e-12)


# ---------------------------------------------------------------------------
# errors


def test_unreachable_payload_pose_names_the_arm():
    system = paper("com")
    with pytest.raises(da.WorkspaceError) as err:
        system.state((1.6, 0.0, 0.0))
    assert err.value.arm == "A"
    assert "arm 'A' cannot reach" in str(err.value)
    assert "beyond the outer boundary" in str(err.value)


def test_system_construction_errors(rng):
    A, B = da.paper_arms("com")
    pay = da.paper_payload(1.0)
    with pytest.raises(da.ParameterError, match="2 grasp\\(s\\) for 1 arm"):
        da.CooperativeSystem((A,), pay, (1,))
    with pytest.raises(da.ParameterError, match="elbows must be one"):
        da.CooperativeSystem((A, B), pay, (1, 0))
    with pytest.raises(da.ParameterError, match="distinct"):
        da.CooperativeSystem((A, A), pay, (1, 1))
    two_link = random_arm(rng, 2, name="short")
    with pytest.raises(da.ParameterError, match="arm 'short' has 2 link"):
        da.CooperativeSystem((A, two_link), pay, (1, 1))
    far = da.Payload(1.0, 0.2, grasps=(da.Grasp(0, 3.0), da.Grasp(0, -3.0)))
    with pytest.raises(da.ParameterError, match="grasps of arms 'A' and 'B' are 6 m apart"):
        da.CooperativeSystem((A, B), far, (-1, 1))


def test_tau_size_is_checked():
    system = paper("com")
    st = system.state(da.PAPER_START)
    with pytest.raises(ValueError, match="6 joint torques"):
        system.forward_dynamics(st, np.zeros(5))
    d = system.forward_dynamics(st, [np.zeros(3), np.ones(3)])
    assert d.xdd.shape == (3,)
    # every form of the same torques gives the same bits as the flat float array, which
    # the kernel reads as it is (and does not change)
    tau = np.array([0.3, -0.2, 0.1, 0.25, 0.15, -0.05])
    keep = tau.copy()
    ref = system.forward_dynamics(st, tau)
    assert np.array_equal(tau, keep)
    wide = np.zeros(12)
    wide[::2] = tau
    for same in ([tau[:3], tau[3:]], tau.tolist(), wide[::2], tau.reshape(1, 6)[0]):
        d = system.forward_dynamics(st, same)
        assert np.array_equal(d.xdd, ref.xdd) and np.array_equal(d.wrenches, ref.wrenches)
        assert all(np.array_equal(a, b) for a, b in zip(d.qdd, ref.qdd, strict=True))
    assert [q.shape for q in ref.qdd] == [(3,), (3,)] and ref.wrenches.shape == (2, 3)
    with pytest.raises(ValueError, match="6 joint torques"):
        system.forward_dynamics(st, np.zeros(7))


def test_state_keeps_one_vector_its_arrays_view(case):
    """A state made by the system (`state`, `state_from_joints`) hands its one vector to
    the eq. (9) kernel: the same bits as a state built by hand from copies, after writes
    into its arrays too; a deep copy or a pickled state is on its own; the system
    pickles; a state of another system is refused."""
    import copy
    import pickle

    system, states = case
    rng = np.random.default_rng(3)
    st = states[0]
    tau = rng.normal(size=sum(system.n_joints))

    def by_hand(s):
        return da.CoopState(s.x.copy(), s.xd.copy(), tuple(q.copy() for q in s.q),
                            tuple(v.copy() for v in s.qd))

    def same(a, b):
        return (np.array_equal(a.xdd, b.xdd) and np.array_equal(a.wrenches, b.wrenches)
                and all(np.array_equal(u, v) for u, v in zip(a.qdd, b.qdd, strict=True)))

    assert same(system.forward_dynamics(st, tau), system.forward_dynamics(by_hand(st), tau))
    read = system.state_from_joints(st.q, st.qd).state  # (made by the system too)
    assert same(system.forward_dynamics(read, tau), system.forward_dynamics(by_hand(read), tau))
    # a write into the state's arrays is what the kernel reads (a consistent state
    # would need the joints to move too; the dynamics are defined for any values)
    st.xd[:] = st.xd + 0.1
    st.qd[-1][:] = st.qd[-1] - 0.2
    assert same(system.forward_dynamics(st, tau), system.forward_dynamics(by_hand(st), tau))
    shallow = copy.copy(st)  # the same arrays: a write into one is a write into both
    shallow.xd[:] = shallow.xd + 0.3
    assert same(system.forward_dynamics(shallow, tau), system.forward_dynamics(st, tau))
    for other in (copy.deepcopy(st), pickle.loads(pickle.dumps(st))):
        other.xd[:] = other.xd + 0.3  # not seen by st
        assert same(system.forward_dynamics(other, tau),
                    system.forward_dynamics(by_hand(other), tau))
        assert not np.array_equal(system.forward_dynamics(st, tau).xdd,
                                  system.forward_dynamics(other, tau).xdd)
    # the system pickles (to worker processes) with what forward_dynamics keeps
    assert same(pickle.loads(pickle.dumps(system)).forward_dynamics(st, tau),
                system.forward_dynamics(st, tau))
    n = sum(system.n_joints)
    wrong = da.CoopState(st.x, st.xd, (np.zeros(n + 1),), (np.zeros(n + 1),))
    with pytest.raises(ValueError, match=f"{n + 1} joint angles in all, but the system's"):
        system.forward_dynamics(wrong, tau)


def test_workspace_views_are_numpy_reshapes():
    """`plant_views` makes its (a, b) and (a, b, c) views without numpy's reshape: each
    is the reshape of its slice of the buffer (same data, shape and strides), and a
    buffer shorter than `plant_work_size` is refused."""
    import numba

    from dualarm.model import chain
    from dualarm.model.kernels import unpack_system

    @numba.njit
    def views(Si, Sf, buf):
        return chain.plant_views(unpack_system(Si, Sf), buf)

    system = paper("com")
    K, N, nmax = system.n_arms, sum(system.n_joints), max(system.n_joints)
    size = chain.plant_work_size(K, N, nmax)
    buf = np.arange(size, dtype=float)
    offset = 0
    for name, v in zip(chain.PlantWork._fields, views(*system.packed, buf), strict=True):
        want = buf[offset:offset + v.size].reshape(v.shape)
        assert v.strides == want.strides and np.array_equal(v, want), name
        assert np.shares_memory(v, buf), name
        offset += v.size
    assert offset == size
    with pytest.raises(ValueError, match="shorter than plant_work_size"):
        views(*system.packed, buf[:-1])


def test_square_arm_eq9_terms_in_scalars_are_the_matrix_products(rng):
    """`square_wrench_terms_into` and `grasp_terms_into` write eq. (9)'s Q_k = J^-T M J^-1,
    c_k = Q_k (Jdot_e xd - Jdot qd) - J^-T (tau - h), Ms + J_e^T Q_k J_e and
    rhs - J_e^T c_k out in scalars: the same bits as `matmul_into` / `matvec_into` on
    the same inputs, and those products to 1e-13 of numpy's."""
    import numba

    from dualarm.model import chain
    from dualarm.model.linalg import matmul_into, matmul_tn_into, matvec_into

    @numba.njit
    def scalars(Jinv, M, jed, jdqd, r, Je, Ms, rhs):
        Q = np.empty((3, 3))
        c = np.empty(3)
        chain.square_wrench_terms_into(Jinv, M, jed, jdqd, r, Q, c)
        chain.grasp_terms_into(Je, Q, c, Ms, rhs)
        return Q, c

    @numba.njit
    def products(Jinv, M, jed, jdqd, r, Je, Ms, rhs):
        A = np.empty((3, 3))
        Q = np.empty((3, 3))
        c = np.empty(3)
        matmul_tn_into(Jinv, M, A)
        matmul_into(A, Jinv, Q)
        matvec_into(Q, jed - jdqd, c)
        for i in range(3):
            for j in range(3):
                c[i] -= Jinv[j, i] * r[j]
        matmul_tn_into(Je, Q, A)
        B = np.empty((3, 3))
        matmul_into(A, Je, B)
        for i in range(3):
            for j in range(3):
                rhs[i] -= Je[j, i] * c[j]
                Ms[i, j] += B[i, j]
        return Q, c

    for _ in range(50):
        Jinv, M, Je, Ms = (rng.standard_normal((3, 3)) for _ in range(4))
        jed, jdqd, r, rhs = (rng.standard_normal(3) for _ in range(4))
        a = (Ms.copy(), rhs.copy())
        b = (Ms.copy(), rhs.copy())
        got = scalars(Jinv, M, jed, jdqd, r, Je, *a) + a
        want = products(Jinv, M, jed, jdqd, r, Je, *b) + b
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g, w)
        Q = Jinv.T @ M @ Jinv
        np.testing.assert_allclose(got[0], Q, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(got[1], Q @ (jed - jdqd) - Jinv.T @ r, rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(got[2], Ms + Je.T @ Q @ Je, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got[3], rhs - Je.T @ got[1], rtol=1e-12, atol=1e-12)


def test_dynamics_kernels_refuse_sizes_that_are_not_the_systems():
    """The eq. (9) kernels called from Python read and write their arrays unchecked
    inside: a state, torque or output of another size is a ValueError first."""
    from dualarm.model import chain

    system = paper("com")
    st = system.state(da.PAPER_START)
    s = np.concatenate((st.x, st.xd, *st.q, *st.qd))
    chain.reduced_dynamics_to(*system.packed, s, np.zeros(6), np.empty(24))
    for args in ((s[:-1], np.zeros(6), np.empty(24)), (s, np.zeros(5), np.empty(24)),
                 (s, np.zeros(6), np.empty(23))):
        with pytest.raises(ValueError, match="does not match the system"):
            chain.reduced_dynamics_to(*system.packed, *args)
    with pytest.raises(ValueError, match="does not match the system"):
        chain.reduced_dynamics(*system.packed, s[:-2], np.zeros(6))


def test_packed_record_views_the_same_arrays(case):
    """`kernels.unpack_system` (compiled) gives back every array of the record from
    the two flat buffers that the kernels called from Python take."""
    import numba

    from dualarm.model.kernels import unpack_system

    @numba.njit
    def unpack(Si, Sf):
        return unpack_system(Si, Sf)

    system, _ = case
    for name, got in zip(system.arrays._fields, unpack(*system.packed), strict=True):
        want = getattr(system.arrays, name)
        assert got.shape == want.shape and got.dtype == want.dtype, name
        np.testing.assert_array_equal(got, want, err_msg=name)


@pytest.mark.parametrize("sizes", [(3, 3), (3, 4)])
def test_eq9_reports_a_mass_matrix_that_is_not_positive_definite(rng, sizes):
    """Eq. (9)'s kernel checks every arm's M: by its leading minors for a square arm
    (which needs no Cholesky factor), by its Cholesky factor otherwise. Arms are
    checked when they are made, so the record is edited here: arm 1's first link gets
    a large negative inertia."""
    from dualarm.model import chain
    from dualarm.model.kernels import STATUS_NOT_PD, STATUS_OK

    system, _ = random_system(rng, sizes)
    st = initial_redundant_state(system, rng) if system.n_self_motion else \
        random_reachable_state(system, rng, np.zeros(3))
    Si, Sf = system.packed
    args = (np.concatenate([st.x, st.xd, st.q_all, st.qd_all]), np.zeros(sum(sizes)))
    assert chain.reduced_dynamics(Si, Sf, *args)[1] == STATUS_OK
    N = sum(sizes)
    bad = Sf.copy()
    bad[3 * N + sizes[0]] = -100.0  # Ic of arm 1's first link
    _, status, arm = chain.reduced_dynamics(Si, bad, *args)
    assert (status, arm) == (STATUS_NOT_PD, 1)


def test_derivative_is_nan_outside_the_workspace():
    system = paper("com")
    y = np.zeros(6)
    y[:3] = (1.6, 0.0, 0.0)
    ydot, status, arm = system.derivative(y, np.zeros(6))
    assert np.all(np.isnan(ydot)) and status != 0 and arm == 0


def test_elbow_guard_event_equals_the_margins(case):
    """The guard's one-kernel integration event equals its margins from the state
    (redundant arms included: the elbow of each arm's terminal 3-link chain)."""
    system, states = case
    guard = da.SingularityGuard(min_sin_elbow=0.05)
    g = guard.event(system, system.state_size)
    for st in states:
        y = system.minimal(st)
        assert g(0.0, y) == float(np.min(guard.margins(system, st)))
    assert g(0.0, np.full(system.state_size, np.nan)) == -1.0
    far = system.minimal(states[0])
    far[0] += 10.0  # out of every arm's reach
    assert g(0.0, far) == -1.0


def test_compiled_guard_margin_matches_the_joint_angles(case):
    """The compiled guard margin (`dualarm.sim.dop853.margin`, which rebuilds the joint
    angles from the minimal state) equals min_k |sin q_elbow,k| - min_sin_elbow
    computed here from joint angles that forward kinematics confirms close the loop."""
    from dualarm.model.chain import plant_work
    from dualarm.sim import dop853 as ode
    from dualarm.sim.guard import elbow_joints

    system, states = case
    elbows = elbow_joints(system)
    work = plant_work(system.arrays)
    assert [q[-2] for q in states[0].q] == list(states[0].q_all[elbows])
    for st in states:
        for k, arm in enumerate(system.arms):  # the angles close the chain at the grasp
            tip = arm.forward_kinematics(st.q[k])
            grasp = system.payload.grasp_pose(k, st.x)
            np.testing.assert_allclose(tip[:2], grasp[:2], atol=1e-12)
            assert abs(np.angle(np.exp(1j * (tip[2] - grasp[2])))) < 1e-12
        expected = min(abs(math.sin(q[-2])) for q in st.q) - 0.05
        y = system.minimal(st)
        g = ode.margin(system.arrays, work, y, system.state_size, elbows, 0.05)
        assert g == pytest.approx(expected, abs=1e-13)
    bad = np.full(system.state_size, np.nan)
    assert ode.margin(system.arrays, work, bad, system.state_size, elbows, 0.05) == -1.0


# ---------------------------------------------------------------------------
# the state from measured joints (closed-chain forward kinematics)


def test_state_from_joints_inverts_state(case, rng):
    """On consistent readings the payload state comes back to rounding, whatever the
    weights, and the closure residual is zero."""
    system, states = case
    for st in states:
        for weights in (None, rng.uniform(0.1, 3.0, system.n_arms)):
            r = system.state_from_joints(st.q, st.qd_all, weights=weights)
            assert np.allclose(r.state.x, st.x, rtol=0, atol=1e-12)
            assert np.allclose(r.state.xd, st.xd, rtol=0, atol=1e-12)
            assert r.position_error < 1e-12 and r.angle_error < 1e-12
            assert np.abs(r.rate_residual).max() < 1e-12
            for qk, mk in zip(st.q, r.state.q, strict=True):
                assert np.array_equal(qk, mk)  # the measured joints, as given


def test_closure_residual_is_the_demanded_minus_the_measured_tip(rng):
    """An injected grasp slip shows in the residual, which is (independently of the
    kernel) the tip pose the estimate demands minus each arm's forward kinematics."""
    system = paper()
    st = random_reachable_state(system, rng, da.PAPER_START)
    q = [qk.copy() for qk in st.q]
    qd = [qk.copy() for qk in st.qd]
    q[1][0] += 0.01  # arm B's shoulder reads 10 mrad off
    qd[0][2] -= 0.05
    r = system.state_from_joints(q, qd, weights=[1.0, 3.0])
    assert r.position_error > 1e-3 and r.angle_error > 1e-3
    for k, arm in enumerate(system.arms):
        demanded = system.payload.grasp_pose(k, r.state.x)
        assert np.allclose(r.pose_residual[k], demanded - arm.forward_kinematics(q[k]),
                           rtol=0, atol=1e-14)
        twist = system.payload.grasp_jacobian(k, r.state.x[2]) @ r.state.xd
        assert np.allclose(r.rate_residual[k], twist - arm.jacobian(q[k]) @ qd[k],
                           rtol=0, atol=1e-14)
    # the weighted means: the residuals weighted by the arms' weights sum to zero
    assert np.allclose(1.0 * r.pose_residual[0, 2] + 3.0 * r.pose_residual[1, 2], 0, atol=1e-15)
    assert np.allclose(1.0 * r.rate_residual[0] + 3.0 * r.rate_residual[1], 0, atol=1e-14)


def test_state_from_joints_checks_its_input():
    system = paper()
    st = system.state(da.PAPER_START)
    with pytest.raises(ValueError, match="q must hold 6 joint angles"):
        system.state_from_joints(np.zeros(5), st.qd_all)
    with pytest.raises(ValueError, match="qd has a non-finite entry"):
        system.state_from_joints(st.q_all, np.full(6, np.nan))
    with pytest.raises(ValueError, match="weights must be 2 positive numbers"):
        system.state_from_joints(st.q_all, st.qd_all, weights=[1.0, 0.0])


def test_the_payload_angle_is_the_turn_nearest_the_hint():
    system = paper()
    st = system.state(da.PAPER_START)
    q = [qk.copy() for qk in st.q]
    q[0][0] += 2 * math.pi  # the same pose, one encoder turn more on arm A
    for near, turns in ((0.0, 0), (2 * math.pi, 1), (-5.0, -1)):
        r = system.state_from_joints(q, st.qd, near=near)
        assert abs(r.state.x[2] - (st.x[2] + 2 * math.pi * turns)) < 1e-12
        assert r.angle_error < 1e-12
