"""MuJoCo as a second plant: dualarm's digital controller drives MuJoCo's model of the
closed chain, and the runs agree with dualarm's own sampled-data runs."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import paper

import dualarm as da
from dualarm.errors import DualarmError
from dualarm.sim import mujoco_plant
from dualarm.study import build
from dualarm.study.build import gamma_factor
from dualarm.study.scenario import ScenarioError, apply_set, paper_scenario

TRAJ = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


@pytest.mark.parametrize("ratio, adapt", [(5.0, True), (1.0, False)])
def test_mujoco_plant_agrees_with_the_native_one(ratio, adapt):
    """At 1 kHz every RMS tracking error within 1% of dualarm's sampled-data run (the
    welds' compliance is what remains: 0.7% at most over the paper's six cases)."""
    pytest.importorskip("mujoco")
    system = paper(ratio=ratio)
    gamma = tuple(np.array(da.PAPER_GAMMA) * gamma_factor(ratio, "faster"))
    c = da.ReducedOrderAdaptive(system, gamma=gamma, adapt=adapt)
    samp = da.Sampling(1e-3)
    native = da.simulate_closed_loop(system, c, TRAJ, sampling=samp,
                                     integrator=da.Adaptive(rtol=1e-11, atol=1e-13))
    mj = mujoco_plant.simulate_mujoco(system, c, TRAJ, samp)
    assert mj.execution.path == "mujoco" and mj.status.code == da.RunStatus.COMPLETED
    np.testing.assert_allclose(mj.t, native.t)
    np.testing.assert_allclose(rms(mj.error), rms(native.error), rtol=0.01)
    np.testing.assert_allclose(mj.estimates[-1], native.estimates[-1], rtol=0.01)
    assert np.abs(mj.x - native.x).max() < 1e-4


def test_the_mujoco_export_has_motors_limits_and_sensors():
    xml = da.to_mjcf(paper("com"), actuators=True)
    assert xml.count("<motor ") == 6 and xml.count("<jointpos ") == 6
    assert xml.count("<jointvel ") == 6 and "ctrlrange" not in xml
    arms = tuple(da.Arm(a.links, a.base, a.name, torque_limit=0.1) for a in paper("com").arms)
    limited = da.CooperativeSystem(arms, paper("com").payload, paper("com").elbows)
    assert da.to_mjcf(limited, actuators=True).count('ctrlrange="-0.1 0.1"') == 6


def test_a_mujoco_plant_needs_a_period_and_the_extra(monkeypatch):
    with pytest.raises(ScenarioError, match="set controller.period") as err:
        apply_set(paper_scenario(), "plant.engine=mujoco")
    assert err.value.path == "plant.engine"
    scn = apply_set(apply_set(paper_scenario(), "controller.period=0.001"), "plant.engine=mujoco")
    with pytest.raises(ScenarioError, match="does not divide"):
        apply_set(scn, "plant.timestep=3e-4")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "mujoco" else real(name, *a))
    with pytest.raises(ScenarioError, match=r"pip install 'dualarm\[mujoco\]'"):
        build.check_scenario(scn)
    with pytest.raises(DualarmError, match="needs mujoco"):
        mujoco_plant.simulate_mujoco(paper(), da.ReducedOrderAdaptive(paper()), TRAJ,
                                     da.Sampling(1e-3))
