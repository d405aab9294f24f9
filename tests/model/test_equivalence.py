"""Base parameters and physically equivalent arms."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper, random_arm

import dualarm as da
from dualarm.model import closed_form as cf


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_equal_base_parameters_give_equal_dynamics(rng, n):
    arm = random_arm(rng, n)
    eq = da.physically_equivalent_arm(arm, seed=1)
    np.testing.assert_allclose(da.base_parameters(eq), da.base_parameters(arm), rtol=1e-10,
                               atol=1e-14)
    assert len(da.base_parameters(arm)) == 2 * n - 1
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
        np.testing.assert_allclose(eq.mass_matrix(q), arm.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(eq.coriolis_force(q, qd), arm.coriolis_force(q, qd), atol=1e-12)


def test_literal_table1_has_a_physical_equivalent():
    A = paper("distal").arms[0]
    E = da.physically_equivalent_arm(A)
    assert all(lk.inertia_com > 0 for lk in E.links)
    assert all(lk.mass > 0 for lk in E.links)
    np.testing.assert_allclose(cf.arm_parameters(E), cf.arm_parameters(A), atol=1e-12)
    assert E.name == A.name and E.base == A.base


def test_base_parameters_map_to_appendix_a(rng):
    arm = random_arm(rng, 3)
    b = da.base_parameters(arm)  # [I1, I2, h2, I3, h3]
    p = cf.arm_parameters(arm)
    np.testing.assert_allclose(p, [b[0] + b[1] + b[3], b[1] + b[3], b[3], b[2], b[4]],
                               atol=1e-14)
