"""The scenario format: the built-in paper scenario is the paper's system, and the
controller names come from the registry."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import dualarm as da
from dualarm.control.registry import REGISTRY
from dualarm.errors import NonPhysicalParameterWarning
from dualarm.study import build
from dualarm.study.scenario import SCHEMA, ScenarioError, apply_set, paper_scenario


def _same_system(a: da.CooperativeSystem, b: da.CooperativeSystem) -> None:
    for name in a.arrays._fields:
        np.testing.assert_array_equal(getattr(a.arrays, name), getattr(b.arrays, name),
                                      err_msg=name)
    assert [x.name for x in a.arms] == [x.name for x in b.arms]
    assert a.elbows == b.elbows


@pytest.mark.parametrize("reading", ["distal", "com"])
@pytest.mark.parametrize("ratio", [0.2, 1.0, 5.0, 0.05, 20.0])
def test_the_paper_scenario_builds_the_paper_system(reading, ratio):
    scn = paper_scenario()
    if reading == "com":
        scn = apply_set(scn, "links.inertia_about=com")
        scn = apply_set(scn, "links.allow_nonphysical=false")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        expected = da.paper_system(ratio, inertia_about=reading)
    _same_system(build.build_system(scn, ratio), expected)


def test_the_paper_scenario_holds_the_presets_constants():
    scn = paper_scenario()
    assert tuple(scn["trajectory"]["start"]) == da.PAPER_START
    assert tuple(scn["trajectory"]["goal"]) == da.PAPER_GOAL
    assert tuple(scn["controller"]["gamma"]) == da.PAPER_GAMMA
    rows = [(r["length"], r["mass"], r["com"], r["inertia"]) for r in scn["links"]["table"]]
    assert tuple(rows) == da.TABLE_1


def test_controller_names_come_from_the_registry():
    assert SCHEMA["cases"].fields["controllers"].choices == tuple(REGISTRY)
    scn = apply_set(paper_scenario(), 'cases.controllers=["computed_torque"]')
    assert scn["cases"]["controllers"] == ["computed_torque"]
    with pytest.raises(ScenarioError, match="cases.controllers\\[0\\]: must be one of"):
        apply_set(paper_scenario(), 'cases.controllers=["pid"]')


def test_a_square_arms_only_controller_is_refused_for_redundant_arms():
    scn = paper_scenario()
    scn["arms"][0]["links"] = [dict(r) for r in scn["links"]["table"]] + [
        dict(scn["links"]["table"][0])]
    scn["arms"][0]["links"][-1]["length"] = 0.1
    with pytest.raises(ScenarioError, match="'full' needs 3-link arms"):
        build.check_scenario(scn)


def test_the_typed_view_resolves_the_defaults_in_one_place():
    from dualarm.study.spec import Scenario

    scn = paper_scenario()
    own = [dict(r, inertia_about="com") for r in scn["links"]["table"]]
    own[2].pop("inertia_about")
    own[2].pop("com_from")
    scn = apply_set(scn, "arms[1].links=" + "[" + ", ".join(
        "{" + ", ".join(f"{k} = {v!r}".replace("'", '"') for k, v in r.items()) + "}"
        for r in own) + "]")
    sc = Scenario.of(scn)
    a, b = sc.arms
    assert a.links_path == "links.table" and b.links_path == "arms[1].links"
    assert [lk.inertia_about for lk in a.links] == ["distal", "distal", "proximal"]
    assert [lk.inertia_about for lk in b.links] == ["com", "com", "distal"]  # table default
    assert b.links[2].com_from == "distal" and b.links[2].path == "arms[1].links[2]"
    assert sc.guard.max_condition is None and sc.cases.t_final is None
    assert sc.trajectory.start == da.PAPER_START and sc.raw is scn
    with pytest.raises(AttributeError):
        sc.name = "other"  # frozen


hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies


@hypothesis.settings(max_examples=200, deadline=None)
@hypothesis.given(name=st.text(max_size=40), description=st.text(max_size=200))
def test_a_written_scenario_always_reads_back_the_same(name, description):
    """Every string (newlines, quotes, backslashes, control characters) survives the
    TOML writer: scenario.toml reloads to the same scenario."""
    from dualarm.study.scenario import parse_scenario, to_toml

    scn = paper_scenario()
    scn["scenario"] = {"name": name, "description": description}
    for comments in (True, False):
        text = to_toml(scn, comments=comments, header=f"run of {description}")
        assert parse_scenario(text) == scn


@hypothesis.settings(max_examples=100, deadline=None)
@hypothesis.given(description=st.text(max_size=200))
def test_a_written_sweep_file_always_reads_back_the_same(description):
    from dualarm.study import sweepfile

    sweep = sweepfile.parse_sweep(
        '[sweep]\nname = "s"\nbase = "paper"\n[[axis]]\nkey = "controller.lam"\n'
        'values = [3.0, 6.0]\n', "s")
    import dataclasses

    sweep = dataclasses.replace(sweep, description=description)
    back = sweepfile.parse_sweep(sweep.to_toml(), "s")
    assert back.description == description and back.axes == sweep.axes


def test_a_byte_order_mark_is_accepted(tmp_path):
    from dualarm.study.scenario import load_scenario, to_toml

    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + to_toml(paper_scenario()).encode())
    assert load_scenario(f) == paper_scenario()


def test_the_sweep_preset_sets_the_tolerances_and_refuses_a_conflicting_one():
    from dualarm.study.scenario import parse_scenario, to_toml

    assert "preset" not in paper_scenario()["integrator"]  # absent unless set: ids unchanged
    scn = apply_set(paper_scenario(), 'integrator.preset="sweep"')
    assert (scn["integrator"]["rtol"], scn["integrator"]["atol"]) == (1e-6, 1e-8)
    assert parse_scenario(to_toml(scn)) == scn
    back = apply_set(scn, 'integrator.preset="paper"')
    assert (back["integrator"]["rtol"], back["integrator"]["atol"]) == (1e-9, 1e-11)
    with pytest.raises(ScenarioError, match="integrator.rtol: 1e-07 conflicts with "
                       "integrator.preset = 'sweep'"):
        apply_set(scn, "integrator.rtol=1e-7")
    text = to_toml(paper_scenario()).replace("rtol = 1e-09\n", "").replace(
        "atol = 1e-11\n", "").replace('method = "DOP853"', 'method = "DOP853"\npreset = "sweep"')
    assert parse_scenario(text)["integrator"]["rtol"] == 1e-6  # a file giving the preset only


@pytest.mark.parametrize("sets, where, says", [
    (["controller.period=-0.001"], "controller.period", r"must be in \[0, 10\] s"),
    (["controller.delay=2"], "controller.delay", "set controller.period"),
    (["controller.update=bounded"], "controller.update", "set controller.period"),
    (["sensors.q_noise=1e-4"], "sensors", "set controller.period"),
    (["controller.period=0.3"], "controller.period", "does not divide the run's span"),
    (["controller.period=0.001", "controller.delay=-1"], "controller.delay", "must be"),
    (["controller.period=0.001", "controller.update=rk4"], "controller.update", "one of"),
    (["controller.period=0.001", "sensors.velocity=kalman"], "sensors.velocity", "one of"),
    (["controller.period=0.001", "sensors.encoder_resolution=-1"],
     "sensors.encoder_resolution", "must be"),
])
def test_a_digital_controllers_bad_options_name_the_field(sets, where, says):
    scn = paper_scenario()
    with pytest.raises(ScenarioError, match=says) as err:
        for s in sets:
            scn = apply_set(scn, s)
    assert err.value.path == where


def test_a_digital_controller_builds_its_sampling():
    scn = paper_scenario()
    assert build.build_sampling(scn) is None
    for s in ("controller.period=0.002", "controller.delay=1", "controller.update=bounded",
              "sensors.qd_noise=0.01", "sensors.seed=9", "sensors.velocity=difference"):
        scn = apply_set(scn, s)
    samp = build.build_sampling(scn)
    assert (samp.period, samp.delay, samp.update, samp.qd_noise, samp.seed, samp.velocity) == (
        0.002, 1, "bounded", 0.01, 9, "difference")
    assert "sensors" not in paper_scenario()  # absent unless given: case ids do not move


def test_torque_limits_of_a_scenario():
    scn = apply_set(paper_scenario(), "actuators.torque_limit=0.05")
    system = build.build_system(scn)
    np.testing.assert_array_equal(system.arrays.tau_max, np.full(6, 0.05))
    scn = apply_set(paper_scenario(), "actuators.torque_limit=[1, 2, 3, 4, 5, 6]")
    assert build.build_system(scn).arms[1].torque_limit == (4.0, 5.0, 6.0)
    with pytest.raises(ScenarioError, match="needs one number or 6") as err:
        apply_set(paper_scenario(), "actuators.torque_limit=[1, 2]")
    assert err.value.path == "actuators.torque_limit"
    with pytest.raises(ScenarioError, match="must be > 0") as err:
        apply_set(paper_scenario(), "actuators.torque_limit=-1")
    assert err.value.path == "actuators.torque_limit[0]"
