"""Appendix A closed forms (erratum 1) against the general algorithm."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper, random_arm

from dualarm.model import closed_form as cf


def _arms(rng):
    """Paper arms under both readings plus random physical 3-link arms."""
    arms = [paper("distal").arms[0], paper("com").arms[1]]
    arms += [random_arm(rng, 3, name=f"R{i}") for i in range(4)]
    return arms


def test_table1_parameters_by_hand():
    """p_arm from Table 1 evaluated by hand from the printed formulas:
    p1 = 0.11 + 0.25*2.2 - 0.25 + 0.25*1.2 - 0.25, p2 = 0.06 + 0.3 - 0.25,
    p3 = 0.01, p4 = -0.25 + 0.5*1.2, p5 = 0.2*0.1."""
    p = cf.arm_parameters(paper("distal").arms[0])
    np.testing.assert_allclose(p, [0.46, 0.11, 0.01, 0.35, 0.02], atol=1e-15)
    # the c.m. reading adds m x_cm^2 = 0.0625 to i1 and i2 about the distal joints
    p_com = cf.arm_parameters(paper("com").arms[0])
    np.testing.assert_allclose(p_com, [0.46 + 0.125, 0.11 + 0.0625, 0.01, 0.35, 0.02],
                               atol=1e-15)


def test_closed_form_mass_matrix_equals_general_algorithm(rng):
    for arm in _arms(rng):
        p, L = cf.arm_parameters(arm), arm.lengths
        for _ in range(20):
            q = rng.uniform(-np.pi, np.pi, 3)
            np.testing.assert_allclose(cf.mass_matrix(p, L, q), arm.mass_matrix(q),
                                       rtol=0, atol=1e-14)


def test_erratum_1_printed_m11_is_wrong(rng):
    """With the printed c3 (instead of c23) in M11 the closed form disagrees."""
    arm = paper("distal").arms[0]
    p, L = cf.arm_parameters(arm), arm.lengths
    q = np.array([0.1, 0.7, -0.9])
    printed = cf.mass_matrix(p, L, q)[0, 0] - 2 * L[0] * p[4] * (np.cos(q[1] + q[2]) - np.cos(q[2]))
    assert abs(printed - arm.mass_matrix(q)[0, 0]) > 1e-3


def test_closed_form_coriolis_equals_general_algorithm(rng):
    for arm in _arms(rng):
        p, L = cf.arm_parameters(arm), arm.lengths
        for _ in range(20):
            q, qd = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
            g = cf.coriolis_force(p, L, q, qd)  # paper's C_A times squared absolute rates
            np.testing.assert_allclose(g, arm.coriolis_force(q, qd), atol=1e-13)
            np.testing.assert_allclose(cf.coriolis_matrix(p, L, q, qd), arm.coriolis_matrix(q, qd),
                                       atol=1e-13)
            np.testing.assert_allclose(cf.mass_matrix_derivative(p, L, q),
                                       arm.mass_matrix_derivative(q), atol=1e-13)


def test_closed_form_inverse_dynamics_equals_newton_euler(rng):
    for arm in _arms(rng):
        p, L = cf.arm_parameters(arm), arm.lengths
        q, qd, qdd = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3), rng.normal(size=3)
        tau = cf.mass_matrix(p, L, q) @ qdd + cf.coriolis_force(p, L, q, qd)
        np.testing.assert_allclose(tau, arm.inverse_dynamics(q, qd, qdd), atol=1e-13)


def test_regressor_identity(rng):
    """Y(q, qd, v, a) p = M(q) a + C(q, qd) v for arbitrary p and arguments, with M, C
    from the general algorithm (the arm built from that p's physical parameters)."""
    for arm in _arms(rng):
        p, L = cf.arm_parameters(arm), arm.lengths
        for _ in range(10):
            q, qd, v, a = (rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3),
                           rng.normal(size=3), rng.normal(size=3))
            Y = cf.regressor(L, q, qd, v, a)
            assert Y.shape == (3, 5)
            expected = arm.mass_matrix(q) @ a + arm.coriolis_matrix(q, qd) @ v
            np.testing.assert_allclose(Y @ p, expected, atol=1e-13)
        # and with v = qd, a = qdd it is the inverse dynamics
        np.testing.assert_allclose(cf.regressor(L, q, qd, qd, a) @ p,
                                   arm.inverse_dynamics(q, qd, a), atol=1e-13)


def test_closed_forms_require_three_links(rng):
    with pytest.raises(ValueError, match="need 3 links"):
        cf.arm_parameters(random_arm(rng, 4))
