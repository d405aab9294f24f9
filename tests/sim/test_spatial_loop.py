"""The fused spatial closed loop (`dualarm.sim.spatial_loop`): one compiled call gives
what the Python loop composes from the controller's `compute` and the plant's numpy
KKT formulation, for every law it covers, with the arm terms compiled
(`dualarm.model.spatial_rnea`) or Pinocchio's."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms  # noqa: E402

from dualarm.control.spatial import SE3BangBang, SpatialComputedTorque, split_torques  # noqa: E402
from dualarm.control.spatial_adaptive import (  # noqa: E402
    SpatialFullAdaptive,
    SpatialReducedAdaptive,
)
from dualarm.model.spatial_chain import SpatialPayload, SpatialSystem, rotation  # noqa: E402
from dualarm.sim.spatial_loop import SpatialLoop, shares_arms  # noqa: E402

REF = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                  rotation(0.1, -0.05, 0.0), 2.0)
GAINS = (20.0, 100.0)


def controllers(model, q_ref):
    return {
        "computed torque": (SpatialComputedTorque(model, q_ref=q_ref), 1.0),
        "reduced": (SpatialReducedAdaptive(model, q_ref=q_ref), 1.3),
        "reduced, no posture": (SpatialReducedAdaptive(model), 0.7),
        "reduced, arms": (SpatialReducedAdaptive(model, q_ref=q_ref, compensate="arms"), 1.3),
        "fixed": (SpatialReducedAdaptive(model, q_ref=q_ref, adapt=False), 0.5),
        # the estimates at 0.05 of the start: below the floor, so the rates are held
        "projected": (SpatialReducedAdaptive(model, q_ref=q_ref, projection=True), 0.05),
        "computed torque, squeezing": (SpatialComputedTorque(model, q_ref=q_ref, squeeze=4.0),
                                       1.0),
        "reduced, internal rule": (SpatialReducedAdaptive(model, q_ref=q_ref, squeeze=0.0),
                                   1.3),
    }


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7)])
def test_the_fused_loop_is_the_controller_and_the_numpy_plant(n_a, n_b):
    plant = spatial_two_arms(n_a, n_b)
    pl = plant.payload
    # the controller's box is lighter and its c.m. elsewhere; the arms are the plant's
    model = SpatialSystem(plant.arms, SpatialPayload(0.5 * pl.mass, (0.0, 0.01, 0.0),
                                                     0.5 * np.asarray(pl.inertia),
                                                     pl.grasps), plant.gravity)
    assert shares_arms(plant, model)
    N = n_a + n_b
    rng = np.random.default_rng(3)
    s0 = plant.state(REF(0.7).p, REF(0.7).R, np.full(6, 0.05))
    y = plant.pack(s0)
    y[:N] += rng.normal(0, 1e-4, N)  # off the constraint: the Baumgarte terms act
    y[N:2 * N] += rng.normal(0, 1e-2, N)
    limit = np.concatenate([a.tau_max for a in plant.arms])
    for name, (ctl, scale) in controllers(model, s0.q).items():
        c = ctl.initial_state() * scale
        for lim in (None, 0.05 * limit):
            loop = SpatialLoop(plant, ctl.spatial_law(), REF, GAINS, lim)
            d, tau, F = loop.evaluate(0.7, np.concatenate([y, c]))
            out = ctl.compute(0.7, plant.unpack(y), c, REF(0.7))
            want_tau = out.tau if lim is None else np.clip(out.tau, -lim, lim)
            taus = split_torques(plant, want_tau)
            want = np.concatenate([plant.derivative(y, taus, GAINS), out.c_dot])
            scale_d = np.abs(want).max()
            assert np.allclose(tau, want_tau, rtol=0, atol=1e-11 * np.abs(out.tau).max()), name
            assert np.allclose(d, want, rtol=0, atol=1e-10 * scale_d), name
            wrenches = plant.constrained_dynamics(plant.unpack(y), taus, GAINS).wrenches
            assert np.allclose(F, wrenches, rtol=0, atol=1e-10 * np.abs(wrenches).max()), name
        if name == "projected":
            held = np.array([0, 4, 6, 9])
            assert np.all(d[2 * N + 18:][held] >= 0)
            assert np.any(out.c_dot[held] == 0)


def test_laws_without_a_compiled_form_say_so():
    plant = spatial_two_arms()
    assert SpatialComputedTorque(plant, compiled=False).spatial_law() is None
    assert SpatialReducedAdaptive(plant, projection="consistent").spatial_law() is None
    assert SpatialReducedAdaptive(plant, squeeze=5.0).spatial_law().internal
    assert SpatialFullAdaptive(plant, compiled=False).spatial_law() is None
    assert SpatialFullAdaptive(plant, squeeze=5.0).spatial_law() is None
    with pytest.raises(ValueError, match="compiled arm terms only"):
        SpatialLoop(plant, SpatialFullAdaptive(plant).spatial_law(), REF, GAINS,
                    terms="pinocchio")
    other = spatial_two_arms()  # equal arms, but not the plant's objects
    assert not shares_arms(plant, other)


@pytest.mark.parametrize("n_a, n_b", [(7, 7), (6, 7)])
def test_the_full_order_law_fused_is_its_numpy_form_over_pinocchio(n_a, n_b):
    """The full-order law in the fused loop (the links' regressor and the Jacobians'
    rates from the arms' tables) against its numpy form over Pinocchio's regressor
    and Jacobians, with the numpy plant: rates, torques and wrenches, at estimates off
    the model's (scaled link by link)."""
    plant = spatial_two_arms(n_a, n_b)
    N = n_a + n_b
    rng = np.random.default_rng(8)
    s0 = plant.state(REF(0.6).p, REF(0.6).R, np.full(6, 0.05))
    y = plant.pack(s0)
    y[:N] += rng.normal(0, 1e-4, N)
    y[N:2 * N] += rng.normal(0, 1e-2, N)
    for kw in ({}, {"q_ref": s0.q}, {"adapt": False}):
        fused = SpatialFullAdaptive(plant, **kw)
        numpy = SpatialFullAdaptive(plant, compiled=False, **kw)
        c = fused.initial_state() * rng.uniform(0.5, 1.5, fused.initial_state().size)
        d, tau, F = SpatialLoop(plant, fused.spatial_law(), REF, GAINS).evaluate(
            0.6, np.concatenate([y, c]))
        out = numpy.compute(0.6, plant.unpack(y), c, REF(0.6))
        taus = split_torques(plant, out.tau)
        want = np.concatenate([plant.derivative(y, taus, GAINS), out.c_dot])
        assert np.allclose(tau, out.tau, rtol=0, atol=1e-11 * np.abs(out.tau).max()), kw
        assert np.allclose(d, want, rtol=0, atol=1e-10 * np.abs(want).max()), kw
        wrenches = plant.constrained_dynamics(plant.unpack(y), taus, GAINS).wrenches
        assert np.allclose(F, wrenches, rtol=0, atol=1e-10 * np.abs(wrenches).max()), kw
        if kw.get("adapt", True):
            assert np.abs(out.c_dot).max() > 0


@pytest.mark.parametrize("controller", ["computed_torque", "reduced"])
def test_loop_on_compiled_arm_terms_is_the_loop_on_pinocchios(controller):
    system = spatial_two_arms(7, 6)
    rng = np.random.default_rng(3)
    move = REF
    s0 = system.state(move(0).p, move(0).R)
    ctl = (SpatialComputedTorque(system, q_ref=s0.q) if controller == "computed_torque"
           else SpatialReducedAdaptive(system, q_ref=s0.q))
    law = ctl.spatial_law()
    compiled = SpatialLoop(system, law, move, (20.0, 100.0))
    pinocchio = SpatialLoop(system, law, move, (20.0, 100.0), terms="pinocchio")
    for t in (0.3, 1.1):
        s = system.state(move(t).p, move(t).R, np.full(6, 0.05), seeds=s0.q)
        y = np.concatenate([system.pack(s), 1.1 * ctl.initial_state()])
        y[:13] += 1e-3 * rng.standard_normal(13)  # off the constraint: Baumgarte terms
        for got, want in zip(compiled.evaluate(t, y), pinocchio.evaluate(t, y), strict=True):
            assert np.allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    with pytest.raises(ValueError, match="terms must be one of"):
        SpatialLoop(system, law, move, (20.0, 100.0), terms="mujoco")
