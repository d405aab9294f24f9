"""The spatial closed-loop simulator (`dualarm.sim.spatial`): torque saturation, and
the guard that stops a run keeping its samples."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import spatial_two_arms as two_arms  # noqa: E402

from dualarm.control.base import ControlOutput  # noqa: E402
from dualarm.control.spatial import SE3BangBang, SpatialController  # noqa: E402
from dualarm.model.spatial_chain import rotation  # noqa: E402
from dualarm.sim.spatial import simulate_spatial  # noqa: E402

REF = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                  rotation(0.1, -0.05, 0.0), 1.0)


@dataclass(frozen=True)
class Constant(SpatialController):
    """Torques ``scale * tau_max * sign`` whatever the state."""

    tau: np.ndarray

    def compute(self, t, s, c, ref):
        return ControlOutput(self.tau, np.zeros(0), np.zeros(6), np.zeros(6))


@pytest.fixture(scope="module")
def system():
    return two_arms(7, 7)


def test_saturation_applies_the_limits_and_keeps_the_command(system):
    limit = np.concatenate([a.tau_max for a in system.arms])
    sign = np.where(np.arange(limit.size) % 2, 1.0, -1.0)
    big = simulate_spatial(system, Constant(3 * limit * sign), REF, 0.02, samples=3,
                           saturate=True)
    held = simulate_spatial(system, Constant(limit * sign), REF, 0.02, samples=3)
    assert np.allclose(big.tau, limit * sign) and np.allclose(big.tau_cmd, 3 * limit * sign)
    # saturated: the run is the run under the limits themselves
    assert np.allclose(big.p, held.p, atol=1e-12) and np.allclose(big.V, held.V, atol=1e-10)
    loose = simulate_spatial(system, Constant(3 * limit * sign), REF, 0.02, samples=3)
    assert np.abs(loose.V - held.V).max() > 1e-3
    assert np.allclose(loose.tau, loose.tau_cmd)


def test_a_run_past_a_joint_limit_stops_and_keeps_its_samples(system):
    limit = np.concatenate([a.tau_max for a in system.arms])
    res = simulate_spatial(system, Constant(0.5 * limit), REF, 2.0, samples=201)
    assert not res.completed and "past its limits" in res.status
    assert "arm '" in res.status and "joint '" in res.status
    assert 0 < res.t[-1] < 2.0 and len(res.t) == res.tau.shape[0] == res.p.shape[0]
    k = 0 if "arm 'A'" in res.status else 1
    assert np.all(res.q[k] >= system.arms[k].q_min) and np.all(res.q[k] <= system.arms[k].q_max)


def test_the_four_plants_give_the_same_run(system):
    """Pinocchio's constraintDynamics, dualarm's KKT formulation in numpy, compiled alone
    and compiled with the law (the default for this controller), under the same
    controller from the same start: the same motion, torques and grasp wrenches."""
    from dualarm.control.spatial import SpatialComputedTorque

    s0 = system.state(REF(0).p, rotation(0.02, 0.0, 0.0) @ REF(0).R)
    ctl = SpatialComputedTorque(system, q_ref=s0.q)
    runs = [simulate_spatial(system, ctl, REF, 0.3, s0=s0, samples=7, rtol=1e-10,
                             atol=1e-12, engine=e) for e in ("pinocchio", "dualarm", "kkt",
                                                             "auto")]
    assert all(r.completed for r in runs)
    for other in runs[1:]:
        assert np.abs(runs[0].p - other.p).max() < 1e-9
        assert np.abs(runs[0].V - other.V).max() < 1e-8
        assert np.abs(runs[0].tau - other.tau).max() < 1e-6 * np.abs(runs[0].tau).max()
        assert np.abs(runs[0].wrenches - other.wrenches).max() < 1e-6 * np.abs(
            runs[0].wrenches).max()
    # it tracks: computed torque's critically damped error (1 + lam t) e^(-lam t)
    assert runs[0].angle_error()[-1] == pytest.approx(0.02 * 2.5 * np.exp(-1.5), rel=1e-3)
    with pytest.raises(ValueError, match="engine must be"):
        simulate_spatial(system, ctl, REF, 0.1, engine="bullet")


def test_the_reduced_law_runs_the_same_on_the_fused_loop_and_pinocchios_plant(system):
    """The reduced-order law with a wrong box and the arms compensated, adapting, over
    a run: the fused compiled loop (the default) against Pinocchio's plant with the
    law's Python call."""
    from dualarm.control.spatial_adaptive import SpatialReducedAdaptive
    from dualarm.model.spatial_chain import SpatialPayload, SpatialSystem

    pl = system.payload
    model = SpatialSystem(system.arms, SpatialPayload(0.5 * pl.mass, pl.com,
                                                      0.5 * np.asarray(pl.inertia), pl.grasps))
    s0 = system.state(REF(0).p, REF(0).R)
    ctl = SpatialReducedAdaptive(model, q_ref=s0.q, compensate="arms")
    runs = [simulate_spatial(system, ctl, REF, 0.4, s0=s0, samples=5, rtol=1e-10,
                             atol=1e-12, engine=e) for e in ("pinocchio", "auto")]
    assert all(r.completed for r in runs)
    assert np.abs(runs[0].c[-1] - runs[0].c[0]).max() > 1e-3  # it adapted
    assert np.abs(runs[0].p - runs[1].p).max() < 1e-9
    assert np.abs(runs[0].c - runs[1].c).max() < 1e-7 * np.abs(runs[0].c).max()


def test_the_compiled_plant_saturates_as_the_others(system):
    """With ``saturate`` the fused loop clips the law's torques as the Python loop
    does: a run whose torques hit the limits agrees with the numpy plant's."""
    from dualarm.control.spatial import SpatialComputedTorque

    s0 = system.state(REF(0).p + 0.02, rotation(0.05, 0.0, 0.0) @ REF(0).R)
    ctl = SpatialComputedTorque(system, lam=20.0, q_ref=s0.q)
    runs = [simulate_spatial(system, ctl, REF, 0.05, s0=s0, samples=6, rtol=1e-10,
                             atol=1e-12, saturate=True, engine=e) for e in ("dualarm", "compiled")]
    limit = np.concatenate([a.tau_max for a in system.arms])
    assert all(r.completed for r in runs)
    assert np.all(np.abs(runs[1].tau) <= limit)
    assert np.any(np.abs(runs[1].tau_cmd) > limit)  # the limits bind
    assert np.abs(runs[0].p - runs[1].p).max() < 1e-9
    assert np.abs(runs[0].tau - runs[1].tau).max() < 1e-6 * limit.max()


def test_the_compiled_engine_needs_a_compiled_law_on_the_plants_arms(system):
    from dualarm.control.spatial import SpatialComputedTorque
    from dualarm.model.spatial_arm import SpatialArm
    from dualarm.model.spatial_chain import SpatialSystem

    limit = np.concatenate([a.tau_max for a in system.arms])
    with pytest.raises(ValueError, match="compiled law"):
        simulate_spatial(system, Constant(0.0 * limit), REF, 0.1, engine="compiled")
    other = SpatialSystem(tuple(SpatialArm.generic(a.n, name=a.name, base_position=bp)
                                for a, bp in zip(system.arms, ((0, 0.6, 0), (0, -0.6, 0)),
                                                 strict=True)), system.payload)
    with pytest.raises(ValueError, match="plant's arms"):
        simulate_spatial(system, SpatialComputedTorque(other), REF, 0.1, engine="compiled")
