"""The robustness study's pieces: one-at-a-time sweeps with linked keys, torque limits
from the reference's peak, the controller's model error, the robust registry variants,
the estimate-bound metric and the study's figures."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import dualarm as da
from dualarm import cli
from dualarm.control.computed_torque import reference_torques
from dualarm.control.registry import BOX_FACTOR, REGISTRY, ControllerSettings, robust_preset
from dualarm.errors import NonPhysicalParameterWarning
from dualarm.study import sweep as swp
from dualarm.study.build import Case, build_controller, build_system, controller_model
from dualarm.study.runner import run_case
from dualarm.study.scenario import ScenarioError, assign, paper_scenario, validate

EACH = """\
[sweep]
name = "each"
base = "paper"
combine = "each"

[sweep.set]
"cases.controllers" = ["fixed", "adaptive"]
"cases.ratios" = [1.0]
"cases.t_final" = 0.5
"controller.period" = 0.01

[[axis]]
key = "controller.period"
values = [0.01, 0.05]
scale = "log"

[[axis]]
key = "sensors.q_noise"
values = [1e-4, 1e-3]
with = { "sensors.qd_noise" = [1e-3, 1e-2] }
scale = "log"
"""


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        yield


def scenario(**fields) -> dict:
    scn = paper_scenario()
    for k, v in fields.items():
        assign(scn, k.replace("__", "."), v)
    return validate(scn)


# ---------------------------------------------------------------------------
# one-at-a-time sweeps


def test_each_runs_the_base_then_one_group_at_a_time_with_its_linked_keys():
    sw = swp.parse_sweep(EACH, "each")
    assert [a.key for a in sw.axes] == ["controller.period", "sensors.q_noise",
                                        "sensors.qd_noise"]
    assert [a.group for a in sw.axes] == [0, 1, 1]
    # the base (period 0.01 from [sweep.set], no noise); 0.01 again is the base: skipped
    assert list(sw.points()) == [(0.01, None, None), (0.05, None, None),
                                 (0.01, 1e-4, 1e-3), (0.01, 1e-3, 1e-2)]
    assert sw.n_points == 4
    scn = sw.point_scenario((0.01, 1e-3, 1e-2))
    assert scn["sensors"]["q_noise"] == 1e-3 and scn["sensors"]["qd_noise"] == 1e-2
    assert "sensors" not in sw.point_scenario((0.05, None, None))
    cases = swp.expand_sweep(sw)
    assert len(cases) == 8 and len({c.id for c in cases}) == 8
    # the written sweep file is the one that ran
    assert swp.parse_sweep(sw.to_toml()).points().__next__() == (0.01, None, None)
    assert list(swp.parse_sweep(sw.to_toml()).points()) == list(sw.points())


def test_grid_takes_linked_keys_together():
    text = EACH.replace('combine = "each"', 'combine = "grid"').replace(
        'key = "controller.period"\nvalues = [0.01, 0.05]', 'key = "controller.lam"\n'
        'values = [3.0, 6.0]')
    sw = swp.parse_sweep(text, "grid")
    assert list(sw.points()) == [(3.0, 1e-4, 1e-3), (3.0, 1e-3, 1e-2),
                                 (6.0, 1e-4, 1e-3), (6.0, 1e-3, 1e-2)]


@pytest.mark.parametrize("edit, message", [
    ('with = { "sensors.qd_noise" = [1e-3, 1e-2] }', 'with = { "sensors.qd_noise" = [1e-3] }'),
    ('with = { "sensors.qd_noise" = [1e-3, 1e-2] }', 'with = { "sensors.q_noise" = [1, 2] }'),
    ('with = { "sensors.qd_noise" = [1e-3, 1e-2] }', 'with = { "sensors.bogus" = [1, 2] }'),
    ('with = { "sensors.qd_noise" = [1e-3, 1e-2] }', 'with = { "sensors.qd_noise" = [1, -1] }'),
    ('with = { "sensors.qd_noise" = [1e-3, 1e-2] }', 'with = 3'),
])
def test_bad_linked_keys_name_the_axis(edit, message):
    with pytest.raises(swp.SweepError, match=r"axis\[1\] 'sensors.q_noise'"):
        swp.parse_sweep(EACH.replace(edit, message), "each")


def test_each_sweep_table_and_figures(tmp_path):
    from dualarm.plotting.each import write_each_figures
    from dualarm.study.labels import labelled_axes

    out = tmp_path / "each"
    res = swp.run_sweep(swp.parse_sweep(EACH, "each"), out, jobs=1)
    assert res.complete and res.n_run == 8
    table = swp.read_table(out / swp.TABLE)
    # the fields the base does not give are empty cells (NaN), the others the base's
    assert np.isnan(table["sensors.q_noise"][:4]).all()
    assert table["sensors.qd_noise"][-1] == 1e-2
    manifest = swp.read_manifest(out)
    assert manifest["combine"] == "each" and manifest["axes"][0]["base"] == 0.01
    paths = write_each_figures(out / "figures", table, labelled_axes(manifest["axes"]))
    assert [p.rsplit("/", 1)[1] for p in paths] == ["sweep-r1.png", "sweep-r1.pdf"]
    assert open(paths[0], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    # drawn by the figure processes `dualarm sweep` starts (PNG and PDF both there)
    from dualarm.study.executors import figure_workers

    with figure_workers(2) as workers:
        again = write_each_figures(tmp_path / "again", table, labelled_axes(manifest["axes"]),
                                   pool=workers)
    assert open(again[0], "rb").read() == open(paths[0], "rb").read()
    assert open(again[1], "rb").read(5) == b"%PDF-"
    (out / "figures" / "sweep-r1.png").unlink()
    assert cli.main(["sweep", "plot", str(out)]) == 0  # the same figures, by default
    assert (out / "figures" / "sweep-r1.png").exists()


# ---------------------------------------------------------------------------
# torque limits from the reference, model error


def test_reference_torques_make_the_plant_follow_the_reference():
    s = da.paper_system(5.0)
    traj = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
    times = np.array([0.1, 1.3, 2.4, 2.6, 4.9])
    tau = reference_torques(s, traj, times)
    for t, tau_t in zip(times, tau, strict=True):
        ref = traj(float(t))
        dyn = s.forward_dynamics(s.state(ref.x, ref.xd), tau_t)
        assert np.allclose(dyn.xdd, ref.xdd, rtol=0, atol=1e-9)


def test_torque_limit_fraction_is_a_fraction_of_the_reference_peak():
    scn = scenario(actuators__torque_limit_fraction=0.8)
    plant = build_system(scenario(), 5.0)
    peak = np.abs(reference_torques(plant, da.BangBang(da.PAPER_START, da.PAPER_GOAL,
                                                       5.0))).max(axis=0)
    limited = build_system(scn, 5.0)
    lim = np.concatenate([a.torque_limits for a in limited.arms])
    assert np.allclose(lim, 0.8 * peak, rtol=1e-12)
    with pytest.raises(ScenarioError, match="actuators.torque_limit_fraction.*one of them"):
        scenario(actuators__torque_limit_fraction=0.8, actuators__torque_limit=[1.0])
    with pytest.raises(ScenarioError, match="actuators.torque_limit_fraction"):
        scenario(actuators__torque_limit_fraction=-1.0)


def test_model_error_scales_the_controllers_inertia_and_its_initial_estimate():
    plant = build_system(scenario(), 1.0)
    model = controller_model(plant, 0.25)
    for a, b in zip(plant.arms, model.arms, strict=True):
        for la, lb in zip(a.links, b.links, strict=True):
            assert lb.mass == 1.25 * la.mass and lb.inertia == 1.25 * la.inertia
            assert lb.length == la.length and lb.com == la.com
    assert np.allclose(model.payload.parameters, 1.25 * plant.payload.parameters)
    scn = scenario(controller__model_error=0.25)
    fixed = build_controller(scn, Case(1.0, "fixed"), plant)
    assert np.allclose(fixed.initial_state(), 1.25 * plant.payload.parameters)
    out = run_case(scn, Case(1.0, "fixed"), series=False)
    assert out.metrics["estimate_bound"] == pytest.approx(0.25, rel=1e-12)
    assert controller_model(plant, 0.0) is plant


def test_estimate_bound_is_the_largest_relative_estimate_error():
    scn = scenario(cases__t_final=1.0)
    out = run_case(scn, Case(1.0, "adaptive"))
    p = build_system(scn, 1.0).payload.parameters
    est = out.result.estimates
    assert out.metrics["estimate_bound"] == pytest.approx(
        np.max(np.abs(est - p)) / np.max(np.abs(p)), rel=1e-12)
    fast = run_case(scn, Case(1.0, "adaptive"), series=False)  # the sweeps' fast path
    assert fast.metrics == out.metrics
    ct = run_case(scn, Case(1.0, "computed_torque"), series=False)
    assert np.isnan(ct.metrics["estimate_bound"])


# ---------------------------------------------------------------------------
# the robust variants


def test_robust_presets():
    plant = build_system(scenario(), 5.0)
    s = ControllerSettings(gamma=(1e-4, 5e-4, 1e-4, 1e-4))
    a = robust_preset(plant, s, projection=True, leakage=True, anti_windup=True)
    p0 = plant.payload.parameters
    assert a.projection and a.anti_windup == "compensated"
    assert a.p_min[:2] == pytest.approx(tuple(p0[:2] / BOX_FACTOR))
    assert a.p_max[2] == pytest.approx(BOX_FACTOR * p0[0] * 0.5)  # grasps 0.5 m out
    assert a.leakage > 0
    plain = robust_preset(plant, s)
    assert not plain.projection and plain.leakage == 0 and plain.anti_windup == "none"
    for name in ("adaptive-projection", "adaptive-leakage", "adaptive-antiwindup",
                 "adaptive-robust"):
        assert name in REGISTRY


@pytest.mark.parametrize("controller", ["adaptive-projection", "adaptive-robust"])
def test_projection_keeps_the_estimates_in_their_box_in_every_case_of_the_study(controller):
    sw = swp.builtin_sweep("robustness")
    for p, values in enumerate(sw.points()):
        scn = sw.point_scenario(values)
        for ratio in scn["cases"]["ratios"]:
            out = run_case(scn, Case(ratio, controller))
            assert out.result is not None, (p, ratio, out.message)
            law = out.result  # the box the controller was built with
            ctrl = build_controller(scn, Case(ratio, controller), build_system(scn, ratio))
            rec = ctrl.compiled_law()
            est = law.estimates
            assert np.all(est >= rec.p_lo - 1e-12 * np.abs(rec.p_lo)), (p, ratio)
            assert np.all(est <= rec.p_hi + 1e-12 * np.abs(rec.p_hi)), (p, ratio)


def test_plain_and_robust_variants_agree_when_nothing_acts():
    """Projection and anti-windup act only at a bound or a saturation: in the paper's
    unlimited 1:1 case on the study's digital controller they leave the run as the
    plain law's, bit for bit; in continuous time the anti-windup's filter state (zero
    throughout) enters the integrator's error norm, so its run agrees to the
    tolerance."""
    scn = scenario(cases__t_final=1.0, controller__period=0.001, controller__update="bounded")
    plain = run_case(scn, Case(1.0, "adaptive"), series=False).metrics
    for name in ("adaptive-projection", "adaptive-antiwindup"):
        assert run_case(scn, Case(1.0, name), series=False).metrics == plain
    assert run_case(scn, Case(1.0, "adaptive-leakage"), series=False).metrics != plain
    cont = scenario(cases__t_final=1.0)
    plain = run_case(cont, Case(1.0, "adaptive"), series=False).metrics
    assert run_case(cont, Case(1.0, "adaptive-projection"), series=False).metrics == plain
    aw = run_case(cont, Case(1.0, "adaptive-antiwindup"), series=False).metrics
    for k in ("rms_x", "rms_y", "rms_theta", "estimate_bound"):
        assert aw[k] == pytest.approx(plain[k], rel=1e-6), k


@pytest.mark.parametrize("ratio", [5.0, 1.0])
def test_robust_adaptation_tracks_no_worse_than_fixed_parameters_under_torque_limits(ratio):
    """Torque limits at 0.8 of the reference's peak on the study's digital controller:
    plain adaptation winds up and tracks worse than fixed parameters (which start at
    the true payload); the compensated anti-windup of adaptive-robust does not."""
    scn = scenario(controller__period=0.001, controller__update="bounded",
                   actuators__torque_limit_fraction=0.8)
    out = {c: run_case(scn, Case(ratio, c), series=False)
           for c in ("fixed", "adaptive", "adaptive-robust")}
    m = {c: o.metrics for c, o in out.items()}

    def position(c):
        return np.hypot(m[c]["rms_x"], m[c]["rms_y"])

    assert position("adaptive") > position("fixed")  # the windup this is about
    assert m["adaptive"]["estimate_bound"] > 100
    assert position("adaptive-robust") <= position("fixed")
    assert m["adaptive-robust"]["rms_theta"] <= m["fixed"]["rms_theta"]
    assert m["adaptive-robust"]["estimate_bound"] < 1.0
    assert out["adaptive-robust"].t_end >= out["fixed"].t_end
