"""Payload mass matrix, Coriolis terms and grasp maps (Appendix A, erratum 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import fd_jacobian

import dualarm as da
from dualarm.model.payload import coriolis_matrix_e, mass_matrix_e


def _payload(rng):
    m = rng.uniform(0.2, 5)
    com = rng.uniform(-0.3, 0.3, 2)
    i_com = rng.uniform(0.01, 0.5)
    grasps = tuple(da.Grasp(*rng.uniform(-0.6, 0.6, 2), rng.uniform(-1, 1)) for _ in range(3))
    return da.Payload(m, i_com + m * float(com @ com), tuple(com), grasps)


def test_parameters_vector(rng):
    pay = _payload(rng)
    np.testing.assert_allclose(
        pay.parameters, [pay.mass, pay.inertia, pay.mass * pay.com[0], pay.mass * pay.com[1]])


def test_mass_matrix_is_rigid_body_kinetic_energy(rng):
    """1/2 xd^T M_e xd = 1/2 m |v_com|^2 + 1/2 I_com thd^2 (independent of Appendix A)."""
    pay = _payload(rng)
    for _ in range(10):
        th, xd = rng.uniform(-np.pi, np.pi), rng.normal(size=3)
        c, s = math.cos(th), math.sin(th)
        cx, cy = pay.com
        v_com = xd[:2] + xd[2] * np.array([-s * cx - c * cy, c * cx - s * cy])
        T = 0.5 * pay.mass * v_com @ v_com + 0.5 * pay.inertia_com * xd[2] ** 2
        assert 0.5 * xd @ pay.mass_matrix(th) @ xd == pytest.approx(T, rel=1e-13)


def test_payload_coriolis_skew_and_lagrange(rng):
    pay = _payload(rng)
    th, thd = rng.uniform(-np.pi, np.pi), rng.normal()
    h = 1e-6
    dMdt = (pay.mass_matrix(th + h * thd) - pay.mass_matrix(th - h * thd)) / (2 * h)
    S = dMdt - 2 * pay.coriolis_matrix(th, thd)
    np.testing.assert_allclose(S, -S.T, atol=1e-8)
    xd = np.array([0.3, -0.2, thd])
    np.testing.assert_allclose(pay.coriolis_matrix(th, thd) @ xd, pay.coriolis_force(th, thd),
                               atol=1e-15)
    # Lagrange: C xd = dM/dt xd - dT/dx (T depends on theta only)
    dT = (xd @ pay.mass_matrix(th + h) @ xd - xd @ pay.mass_matrix(th - h) @ xd) / (4 * h)
    np.testing.assert_allclose(dMdt @ xd - np.array([0, 0, dT]), pay.coriolis_force(th, thd),
                               atol=1e-7)


def test_functions_of_parameter_vector_are_linear(rng):
    pay = _payload(rng)
    th, thd = 0.4, -0.7
    np.testing.assert_allclose(mass_matrix_e(pay.parameters, th), pay.mass_matrix(th))
    np.testing.assert_allclose(coriolis_matrix_e(pay.parameters, th, thd),
                               pay.coriolis_matrix(th, thd))
    p1, p2 = rng.normal(size=4), rng.normal(size=4)
    np.testing.assert_allclose(mass_matrix_e(p1 + p2, th),
                               mass_matrix_e(p1, th) + mass_matrix_e(p2, th), atol=1e-15)


def test_grasp_jacobian_and_bias_match_finite_differences(rng):
    pay = _payload(rng)
    for k in range(3):
        x = rng.normal(size=3)
        J_fd = fd_jacobian(lambda xx, k=k: pay.grasp_pose(k, xx), x)
        np.testing.assert_allclose(pay.grasp_jacobian(k, x[2]), J_fd, atol=1e-9)
        xd = rng.normal(size=3)
        h = 1e-4
        acc = (pay.grasp_pose(k, x + h * xd) - 2 * pay.grasp_pose(k, x)
               + pay.grasp_pose(k, x - h * xd)) / h**2
        np.testing.assert_allclose(pay.grasp_jdot_xd(k, x[2], xd[2]), acc, atol=1e-6)


def test_erratum_2_paper_grasp_jacobians():
    """erratum 2 (paper notes): tip_A = (x - l_e sin th, y + l_e cos th, th), so
    J_ea = [[1,0,-l_e cos th],[0,1,-l_e sin th],[0,0,1]] and J_eb has the opposite
    third column (the printed ones carry the opposite sign)."""
    pay = da.paper_payload(1.0)
    th, le = 0.35, 0.5
    np.testing.assert_allclose(pay.grasp_pose(0, (0.6, 0.2, th)),
                               [0.6 - le * math.sin(th), 0.2 + le * math.cos(th), th])
    np.testing.assert_allclose(pay.grasp_jacobian(0, th),
                               [[1, 0, -le * math.cos(th)], [0, 1, -le * math.sin(th)], [0, 0, 1]])
    np.testing.assert_allclose(pay.grasp_jacobian(1, th),
                               [[1, 0, le * math.cos(th)], [0, 1, le * math.sin(th)], [0, 0, 1]])


def test_payload_validation():
    with pytest.raises(da.ParameterError, match="payload mass must be > 0"):
        da.Payload(0.0, 0.1)
    with pytest.raises(da.ParameterError, match="centre of mass is -0.1"):
        da.Payload(1.0, 0.0, com=(0.1, 0.3))
    with pytest.warns(da.NonPhysicalParameterWarning):
        da.Payload(1.0, 0.0, com=(0.1, 0.3), allow_nonphysical=True)
    with pytest.raises(da.ParameterError, match="grasp 1: expected a Grasp"):
        da.Payload(1.0, 0.1, grasps=((0, 0.5),))
