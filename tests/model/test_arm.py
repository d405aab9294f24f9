"""Planar arm kinematics and dynamics: identities and independent algorithms."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from conftest import fd_jacobian, random_arm

import dualarm as da
from dualarm.errors import NonPhysicalParameterWarning

N_LINKS = [1, 2, 3, 4, 6]


@pytest.mark.parametrize("n", N_LINKS)
def test_jacobian_matches_finite_differences(rng, n):
    arm = random_arm(rng, n)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        J_fd = fd_jacobian(arm.forward_kinematics, q)
        np.testing.assert_allclose(arm.jacobian(q), J_fd, atol=1e-8)


@pytest.mark.parametrize("n", N_LINKS)
def test_jdot_qd_matches_second_derivative_of_fk(rng, n):
    arm = random_arm(rng, n)
    q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
    h = 1e-4
    # d^2/dt^2 fk(q + t qd) at t = 0 (with qdd = 0) is Jdot qd
    acc = (arm.forward_kinematics(q + h * qd) - 2 * arm.forward_kinematics(q)
           + arm.forward_kinematics(q - h * qd)) / h**2
    np.testing.assert_allclose(arm.jdot_qd(q, qd), acc, atol=1e-6)


def test_joint_positions_chain(rng):
    arm = random_arm(rng, 4)
    q = rng.uniform(-np.pi, np.pi, 4)
    P = arm.joint_positions(q)
    assert P.shape == (5, 2)
    np.testing.assert_allclose(P[0], arm.base[:2])
    np.testing.assert_allclose(P[-1], arm.forward_kinematics(q)[:2], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(np.diff(P, axis=0), axis=1), arm.lengths)


@pytest.mark.parametrize("n", N_LINKS)
def test_mass_matrix_symmetric_positive_definite(rng, n):
    arm = random_arm(rng, n)
    for _ in range(10):
        M = arm.mass_matrix(rng.uniform(-np.pi, np.pi, n))
        np.testing.assert_allclose(M, M.T, atol=1e-15)
        assert np.linalg.eigvalsh(M)[0] > 0


@pytest.mark.parametrize("n", N_LINKS)
def test_mass_matrix_derivative_matches_finite_differences(rng, n):
    arm = random_arm(rng, n)
    q = rng.uniform(-np.pi, np.pi, n)
    D = arm.mass_matrix_derivative(q)
    for l in range(n):
        e = np.zeros(n)
        e[l] = 1e-6
        fd = (arm.mass_matrix(q + e) - arm.mass_matrix(q - e)) / 2e-6
        np.testing.assert_allclose(D[l], fd, atol=1e-8)


@pytest.mark.parametrize("n", N_LINKS)
def test_dMdt_minus_2C_is_skew_symmetric_along_a_motion(rng, n):
    arm = random_arm(rng, n)
    q0, qd0, qdd0 = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n)

    def q_of(t):
        return q0 + qd0 * t + 0.5 * qdd0 * t * t

    h = 1e-6
    dMdt = (arm.mass_matrix(q_of(h)) - arm.mass_matrix(q_of(-h))) / (2 * h)
    S = dMdt - 2 * arm.coriolis_matrix(q0, qd0)
    np.testing.assert_allclose(S, -S.T, atol=1e-8)


@pytest.mark.parametrize("n", N_LINKS)
def test_coriolis_matrix_times_rate_is_coriolis_force(rng, n):
    arm = random_arm(rng, n)
    q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
    np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, arm.coriolis_force(q, qd),
                               atol=1e-13)


@pytest.mark.parametrize("n", N_LINKS)
def test_recursive_newton_euler_agrees_with_mass_matrix_form(rng, n):
    arm = random_arm(rng, n)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n)
        f = rng.normal(size=3)
        tau = arm.inverse_dynamics(q, qd, qdd, f)
        expected = (arm.mass_matrix(q) @ qdd + arm.coriolis_force(q, qd)
                    - arm.jacobian(q).T @ f)
        np.testing.assert_allclose(tau, expected, atol=1e-12)
        np.testing.assert_allclose(arm.forward_dynamics(q, qd, tau, f), qdd, atol=1e-9)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_lagrange_equation_from_kinetic_energy(rng, n):
    """d/dt dT/dqd - dT/dq = M qdd + C qd, from finite differences of T alone."""
    arm = random_arm(rng, n)
    q0, qd0, qdd0 = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n)
    h = 1e-5

    def dT_dqd(q, qd):
        return arm.mass_matrix(q) @ qd

    def dT_dq(q, qd):
        return fd_jacobian(lambda qq: np.array([arm.kinetic_energy(qq, qd)]), q, 1e-6)[0]

    def path(t):
        return q0 + qd0 * t + 0.5 * qdd0 * t * t, qd0 + qdd0 * t

    ddt = (dT_dqd(*path(h)) - dT_dqd(*path(-h))) / (2 * h)
    lhs = ddt - dT_dq(q0, qd0)
    rhs = arm.mass_matrix(q0) @ qdd0 + arm.coriolis_force(q0, qd0)
    np.testing.assert_allclose(lhs, rhs, atol=1e-7)


def test_paper_arm_mass_matrix_positive_definite_over_joint_space():
    """paper notes item 7: the literal reading keeps M(q) PD (smallest eigenvalue ~0.0019)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        A, _ = da.paper_arms("distal")
    grid = np.linspace(-np.pi, np.pi, 61)
    lam = min(np.linalg.eigvalsh(A.mass_matrix([0.0, a, b]))[0] for a in grid for b in grid)
    assert 0.0015 < lam < 0.0025


# ---------------------------------------------------------------------------
# inverse kinematics


def test_three_link_arm_terms_in_scalars_are_the_general_loops(rng):
    """`arm_dynamics_into` writes a 3-link arm's M and h out in scalars: the same bits as
    its general loops (`_arm_mass_coriolis_into`) on the same c.m. positions and bias
    accelerations, and the same M and h as `arm_terms` to 1e-12."""
    import numba

    from dualarm.model import kernels as kern

    @numba.njit
    def both(m, Ic, G, Px, Py):
        M3, h3 = np.empty((3, 3)), np.empty(3)
        M, h = np.empty((3, 3)), np.empty(3)
        kern._arm3_mass_coriolis_into(m, Ic, G[0], G[1], G[2], G[3], Px, Py, M3, h3)
        kern._arm_mass_coriolis_into(3, m, Ic, G[0], G[1], G[2], G[3], Px, Py, M, h)
        return M3, h3, M, h

    for _ in range(50):
        m, Ic = rng.uniform(0.2, 2.0, 3), rng.uniform(-0.1, 0.5, 3)
        G, Px, Py = rng.standard_normal((4, 3)), rng.standard_normal(4), rng.standard_normal(4)
        M3, h3, M, h = both(m, Ic, G, Px, Py)
        np.testing.assert_array_equal(M3, M)
        np.testing.assert_array_equal(h3, h)
    arm = random_arm(rng, 3)
    q, qd = rng.uniform(-np.pi, np.pi, 3), rng.standard_normal(3)
    M, h, _, _ = kern.arm_terms(*arm._arrays, q, qd)
    np.testing.assert_allclose(M, arm.mass_matrix(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(h, arm.coriolis_force(q, qd), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("elbow", [1, -1])
def test_ik3_round_trip_both_branches(rng, elbow):
    arm = random_arm(rng, 3)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 3)
        q[1] = elbow * abs(q[1]) if abs(math.sin(q[1])) > 0.05 else elbow * 1.0
        pose = arm.forward_kinematics(q)
        q_ik = arm.inverse_kinematics(pose, elbow=elbow)
        np.testing.assert_allclose(arm.forward_kinematics(q_ik)[:2], pose[:2], atol=1e-12)
        dphi = arm.forward_kinematics(q_ik)[2] - pose[2]
        assert abs(math.remainder(dphi, 2 * math.pi)) < 1e-12
        assert np.sign(math.sin(q_ik[1])) == elbow


@pytest.mark.parametrize("elbow", [1, -1])
def test_trig_free_ik3_equals_the_angle_ik_and_the_links_trigonometry(rng, elbow):
    """`ik3_trig_into` (the hot path's IK: the base and tip angles by their cosines and
    sines, the links' cosines and sines by algebra) gives `ik3_into`'s angles, and the
    cosines and sines of the absolute link angles those angles make; and the same
    statuses out of reach."""
    from dualarm.model.kernels import STATUS_OUT_OF_REACH, ik3_into, ik3_trig_into

    for _ in range(50):
        L = rng.uniform(0.2, 1.0, 3)
        base = np.array([*rng.normal(0, 0.5, 2), rng.uniform(-np.pi, np.pi)])
        q = rng.uniform(-np.pi, np.pi, 3)
        q[1] = elbow * max(abs(q[1]), 0.1)
        phi = base[2] + np.cumsum(q)
        tip = np.array([base[0] + L @ np.cos(phi), base[1] + L @ np.sin(phi), phi[2]])
        q_ref = np.empty(3)
        st_ref, _, s2_ref = ik3_into(L, base, tip, elbow, q_ref)
        q_new, cs, sn = np.empty(3), np.empty(3), np.empty(3)
        st, s2 = ik3_trig_into(L, base[0], base[1], math.cos(base[2]), math.sin(base[2]),
                               tip[0], tip[1], math.cos(tip[2]), math.sin(tip[2]), elbow,
                               q_new, cs, sn, True)
        assert st == st_ref == 0 and s2 == pytest.approx(s2_ref, abs=1e-14)
        np.testing.assert_allclose(q_new, q_ref, atol=1e-12)
        np.testing.assert_allclose(q_new, [math.remainder(v, 2 * np.pi) for v in q], atol=1e-9)
        phi_new = base[2] + np.cumsum(q_new)
        np.testing.assert_allclose(cs, np.cos(phi_new), atol=1e-13)
        np.testing.assert_allclose(sn, np.sin(phi_new), atol=1e-13)
        q_none, cs2, sn2 = np.zeros(3), np.empty(3), np.empty(3)  # without the angles
        assert ik3_trig_into(L, base[0], base[1], math.cos(base[2]), math.sin(base[2]),
                             tip[0], tip[1], math.cos(tip[2]), math.sin(tip[2]), elbow,
                             q_none, cs2, sn2, False) == (st, s2)
        assert np.isnan(q_none).all()
        np.testing.assert_array_equal(cs2, cs)
        np.testing.assert_array_equal(sn2, sn)
    far = np.array([base[0] + 3.0, base[1], 0.0])
    st, _ = ik3_trig_into(L, base[0], base[1], 1.0, 0.0, far[0], far[1], 1.0, 0.0, elbow,
                          q_new, cs, sn, True)
    assert st == STATUS_OUT_OF_REACH and np.isnan(q_new).all()


def test_ik_redundant_arm_near_seed(rng):
    arm = random_arm(rng, 5)
    q_true = rng.uniform(-np.pi, np.pi, 5)
    pose = arm.forward_kinematics(q_true)
    seed = q_true + rng.normal(0, 0.05, 5)
    q = arm.inverse_kinematics(pose, seed=seed)
    r = arm.forward_kinematics(q) - pose
    r[2] = math.remainder(r[2], 2 * math.pi)
    assert np.linalg.norm(r) < 1e-12
    assert np.linalg.norm(q - seed) < 0.2  # it stayed near the seed


def test_ik_unreachable_names_arm_pose_and_distance():
    arm = da.Arm(da.paper_links("com"), base=(0.0, 0.5, 0.0), name="A")
    pose = (2.0, 0.5, 0.0)  # wrist at 1.9 m from the base, reach of links 1-2 is 1.0 m
    with pytest.raises(da.WorkspaceError) as err:
        arm.inverse_kinematics(pose, elbow=1)
    msg = str(err.value)
    assert "arm 'A'" in msg and "(2 m, 0.5 m, 0 rad)" in msg
    assert "0.9 m beyond" in msg
    assert err.value.arm == "A"
    assert err.value.excess == pytest.approx(0.9)


def test_ik_too_close_is_reported():
    arm = da.Arm((da.Link(0.5, 1, 0.25, 0.01), da.Link(0.3, 1, 0.15, 0.01),
                  da.Link(0.1, 0.2, 0.05, 0.001)), name="C")
    with pytest.raises(da.WorkspaceError, match="inside the inner"):
        arm.inverse_kinematics((0.1, 0.0, 0.0))


def test_ik_needs_seed_for_redundant_and_three_links_for_pose(rng):
    with pytest.raises(ValueError, match="seed"):
        random_arm(rng, 4).inverse_kinematics((0.5, 0.5, 0.0))
    with pytest.raises(da.WorkspaceError, match="at least 3 joints"):
        random_arm(rng, 2).inverse_kinematics((0.5, 0.5, 0.0))


# ---------------------------------------------------------------------------
# parameter validation


def test_link_rejects_nonpositive_length_and_mass():
    with pytest.raises(da.ParameterError, match="length must be > 0"):
        da.Link(0.0, 1.0, 0.1, 0.01)
    with pytest.raises(da.ParameterError, match="mass must be > 0 kg, got -1"):
        da.Link(0.5, -1.0, 0.1, 0.01)
    with pytest.raises(da.ParameterError, match="inertia_about"):
        da.Link(0.5, 1.0, 0.1, 0.01, inertia_about="tip")
    with pytest.raises(da.ParameterError, match="must be a number"):
        da.Link("long", 1.0, 0.1, 0.01)


def test_inertia_references_convert_by_parallel_axis():
    com = da.Link(0.5, 2.0, 0.2, 0.03, inertia_about="com")
    prox = da.Link(0.5, 2.0, 0.2, 0.03 + 2.0 * 0.2**2, inertia_about="proximal")
    dist = da.Link(0.5, 2.0, -0.3, 0.03 + 2.0 * 0.3**2, inertia_about="distal", com_from="distal")
    for lk in (prox, dist):
        assert lk.com_proximal == pytest.approx(0.2)
        assert lk.inertia_com == pytest.approx(com.inertia_com)


def test_negative_com_inertia_is_an_error_naming_arm_and_link():
    links = da.paper_links("distal")  # Table 1 read literally
    with pytest.raises(da.ParameterError) as err:
        da.Arm(links, name="A")
    msg = str(err.value)
    assert "arm 'A'" in msg and "link 1" in msg and "link 2" in msg and "link 3" not in msg
    assert "-0.0125" in msg and "allow_nonphysical=True" in msg


def test_nonphysical_opt_in_warns():
    with pytest.warns(NonPhysicalParameterWarning, match="arm 'A'.*link 1"):
        da.Arm(da.paper_links("distal"), name="A", allow_nonphysical=True)


def test_paper_preset_opts_in_and_says_so_once():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        da.paper_system(1.0)
    notes = [w for w in caught if issubclass(w.category, NonPhysicalParameterWarning)]
    assert len(notes) == 1
    assert "-0.0125" in str(notes[0].message) and "paper notes item 7" in str(notes[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        da.paper_system(1.0, inertia_about="com")  # the physical reading is silent


def test_non_positive_definite_mass_matrix_is_rejected():
    # link 2: c.m. 0.4 m from its distal joint, zero inertia about that joint, so
    # -0.16 kg m^2 about the c.m. and -0.15 about its own joint: M22 < 0
    bad = (da.Link(0.5, 1.0, 0.25, 0.05),
           da.Link(0.5, 1.0, -0.4, 0.0, inertia_about="distal", com_from="distal"))
    with pytest.warns(NonPhysicalParameterWarning), pytest.raises(
        da.ParameterError, match=r"arm 'X': the mass matrix M\(q\) is not positive definite"
    ):
        da.Arm(bad, name="X", allow_nonphysical=True)
