"""Building a study's objects from a scenario: its cases, each case's plant,
trajectory, controller (from the registry), integrator and guard, and the check of
every case before anything runs.

Every builder takes the typed view (`dualarm.study.spec.Scenario`) or a validated
scenario dict.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.adaptive import Adaptation
from ..control.base import Controller
from ..control.computed_torque import reference_torques
from ..control.distribution import InternalForce, LeastSquares, WeightedLeastSquares
from ..control.registry import ControllerSettings, controller_entry
from ..control.trajectory import BangBang, Quintic, Trajectory, Waypoints
from ..errors import DualarmError, NonPhysicalParameterWarning, WorkspaceError
from ..model import chain
from ..model import kernels as kern
from ..model.arm import Arm, Link
from ..model.payload import Grasp, Payload
from ..model.system import CooperativeSystem, CoopState
from ..sim.guard import SingularityGuard
from ..sim.integrate import MAX_EVALUATIONS, Adaptive, FixedStep
from ..sim.mujoco_plant import NO_MUJOCO
from ..sim.sampled import Sampling
from .scenario import ScenarioError
from .spec import LinkSpec, Scenario, as_scenario

__all__ = [
    "GAMMA_EXPONENT",
    "Case",
    "expand_cases",
    "gamma_factor",
    "build_system",
    "build_trajectory",
    "build_integrator",
    "build_guard",
    "build_sampling",
    "build_distribution",
    "build_controller",
    "controller_model",
    "initial_state",
    "check_scenario",
    "nonphysical_note",
]

#: The paper multiplies the adaptation rate by 10 at 5:1 and divides it by 10 at
#: 1:5 (section 5). `gamma_factor` interpolates that rule smoothly in the ratio:
#: rate factor r**GAMMA_EXPONENT, equal to 10 at r = 5 and 1/10 at r = 0.2.
GAMMA_EXPONENT = math.log(10.0) / math.log(5.0)


@dataclass(frozen=True)
class Case:
    """One run of a study: a payload/arm mass ratio and a controller."""

    ratio: float
    controller: str

    @property
    def id(self) -> str:
        """File-name-safe identifier, e.g. ``r0.2_adaptive``."""
        return f"r{self.ratio:g}_{self.controller}"


def expand_cases(scn: Scenario | dict) -> list[Case]:
    """Cases of a scenario: every ratio with every controller, ratio-major."""
    cs = as_scenario(scn).cases
    return [Case(float(r), c) for r in cs.ratios for c in cs.controllers]


def gamma_factor(ratio: float, scaling: str) -> float:
    """Factor applied to Gamma at a payload/arm mass ratio (paper notes item 8).

    ``"faster"``: ``r**-GAMMA_EXPONENT`` (Gamma/10 at 5:1, x10 at 1:5: faster
    adaptation for the heavier payload, as the paper explains);
    ``"literal"``: the inverse (the text's literal reading); ``"none"``: 1.
    """
    k = float(ratio) ** GAMMA_EXPONENT
    return {"faster": 1.0 / k, "literal": k, "none": 1.0}[scaling]


def _link(spec: LinkSpec) -> Link:
    try:
        return Link(spec.length, spec.mass, spec.com, spec.inertia,
                    inertia_about=spec.inertia_about,  # type: ignore[arg-type]
                    com_from=spec.com_from)  # type: ignore[arg-type]
    except DualarmError as exc:
        raise ScenarioError(spec.path, str(exc)) from None


def build_system(scn: Scenario | dict, ratio: float = 1.0) -> CooperativeSystem:
    """The plant of a case: the scenario's arms and its payload scaled by ``ratio``."""
    sc = as_scenario(scn)
    arms = []
    lim = sc.torque_limit
    s0 = 0
    for i, a in enumerate(sc.arms):
        lks = tuple(_link(lk) for lk in a.links)
        limit = None if lim is None else (lim[0] if len(lim) == 1 else lim[s0:s0 + len(lks)])
        s0 += len(lks)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", NonPhysicalParameterWarning)
                arms.append(Arm(lks, base=(a.base[0], a.base[1], a.base[2]), name=a.name,
                                allow_nonphysical=sc.allow_nonphysical, torque_limit=limit))
        except DualarmError as exc:
            raise ScenarioError(f"arms[{i}] ({a.links_path})", str(exc)) from None
    p = sc.payload
    scale_i = ratio if sc.cases.scale_inertia else 1.0
    try:
        payload = Payload(p.mass * ratio, p.inertia * scale_i, (p.com[0], p.com[1]),
                          tuple(Grasp(*g) for g in p.grasps))
    except DualarmError as exc:
        raise ScenarioError(f"payload (at ratio {ratio:g})", str(exc)) from None
    try:
        system = CooperativeSystem(tuple(arms), payload, tuple(a.elbow for a in sc.arms))
    except DualarmError as exc:
        raise ScenarioError("arms", str(exc)) from None
    if sc.torque_limit_fraction is not None:
        system = _limits_from_reference(sc, system)
    return system


#: Peak torques along the reference by plant, trajectory and seeds: the cases of one
#: sweep point differ only in their controller, and each process computes a peak once
#: (20 ms) instead of once per case and once more in the check.
_REFERENCE_PEAKS: dict[tuple, np.ndarray] = {}


def _limits_from_reference(sc: Scenario, system: CooperativeSystem) -> CooperativeSystem:
    """``system`` with torque limits at ``actuators.torque_limit_fraction`` of each
    joint's peak torque along the reference (`reference_torques`)."""
    Si, Sf = system.packed
    key = (Si.tobytes(), Sf.tobytes(), json.dumps([sc.raw["trajectory"], _seeds(sc)],
                                                  sort_keys=True, default=list))
    peak = _REFERENCE_PEAKS.get(key)
    if peak is None:
        try:
            tau = reference_torques(system, build_trajectory(sc), seeds=_seeds(sc))
        except DualarmError as exc:
            raise ScenarioError("actuators.torque_limit_fraction", f"needs the torques along "
                                f"the reference, which failed: {exc}") from None
        peak = np.abs(tau).max(axis=0)
        if len(_REFERENCE_PEAKS) >= 256:
            _REFERENCE_PEAKS.clear()
        _REFERENCE_PEAKS[key] = peak
    limit = sc.torque_limit_fraction * peak
    if not np.all(limit > 0):
        j = int(np.argmin(limit))
        raise ScenarioError("actuators.torque_limit_fraction", f"joint {j} needs no torque "
                            "along the reference, so a fraction of its peak is no limit: give "
                            "actuators.torque_limit instead")
    arms, j0 = [], 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        for a in system.arms:
            arms.append(dataclasses.replace(a, torque_limit=tuple(limit[j0:j0 + a.n])))
            j0 += a.n
    return CooperativeSystem(tuple(arms), system.payload, system.elbows)


def controller_model(system: CooperativeSystem, error: float) -> CooperativeSystem:
    """What a controller with a relative model error ``error`` knows of ``system``: every
    link's mass and inertia, and the payload's, times ``1 + error`` (the kinematics, the
    grasps and the actuators' limits exact). ``error = 0`` is ``system`` itself."""
    if error == 0.0:
        return system
    f = 1.0 + error
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        arms = tuple(dataclasses.replace(a, links=tuple(
            dataclasses.replace(lk, mass=lk.mass * f, inertia=lk.inertia * f) for lk in a.links))
            for a in system.arms)
        payload = dataclasses.replace(system.payload, mass=system.payload.mass * f,
                                      inertia=system.payload.inertia * f)
    return CooperativeSystem(arms, payload, system.elbows)


def build_trajectory(scn: Scenario | dict) -> Trajectory:
    """The scenario's reference trajectory."""
    tr = as_scenario(scn).trajectory
    if tr.kind == "bangbang":
        return BangBang(tr.start, tr.goal, tr.duration)  # type: ignore[arg-type]
    if tr.kind == "quintic":
        return Quintic(tr.start, tr.goal, tr.duration)  # type: ignore[arg-type]
    return Waypoints(tr.poses, tr.times, tr.shape)  # type: ignore[arg-type]


def build_integrator(scn: Scenario | dict) -> Adaptive | FixedStep:
    """The scenario's integration strategy."""
    it = as_scenario(scn).integrator
    budget = MAX_EVALUATIONS if it.max_evaluations is None else it.max_evaluations
    if it.method == "RK4":
        return FixedStep(it.dt, budget)
    return Adaptive(it.method, it.rtol, it.atol, it.max_step, budget)  # type: ignore[arg-type]


def build_sampling(scn: Scenario | dict) -> Sampling | None:
    """The scenario's digital controller (`controller.period`, `sensors`), or None for
    the continuous-time one."""
    sc = as_scenario(scn)
    c, se = sc.controller, sc.sensors
    if c.period == 0.0:
        return None
    return Sampling(c.period, c.delay, c.update, se.q_noise, se.qd_noise, se.seed,
                    se.encoder_resolution, se.velocity, se.velocity_filter)


def build_guard(scn: Scenario | dict) -> SingularityGuard:
    """The scenario's singularity guard."""
    g = as_scenario(scn).guard
    return SingularityGuard(g.min_sin_elbow, g.max_condition)


def build_distribution(scn: Scenario | dict):
    """The scenario's force distribution rule."""
    d = as_scenario(scn).distribution
    if d.rule == "weighted":
        return WeightedLeastSquares(d.weights)  # type: ignore[arg-type]
    if d.rule == "internal":
        return InternalForce(d.target)  # type: ignore[arg-type]
    return LeastSquares()


def build_controller(scn: Scenario | dict, case: Case, system: CooperativeSystem) -> Controller:
    """The controller of a case, from the registry (`dualarm.control.registry`); its
    model is the plant itself (the paper: "the arm parameters and configuration
    geometry were all assumed to be known precisely"), or with ``controller.model_error``
    the plant's inertial parameters off by that fraction (`controller_model`)."""
    sc = as_scenario(scn)
    c = sc.controller
    gamma = np.array(c.gamma) * gamma_factor(case.ratio, c.gamma_scaling)
    ad = c.adaptation
    adaptation = Adaptation() if ad is None else Adaptation(
        ad["projection"], ad.get("p_min"), ad.get("p_max"), ad["leakage"], ad["dead_zone"],
        ad["anti_windup"])
    settings = ControllerSettings(
        lam=c.lam, gamma=tuple(float(g) for g in gamma), p_hat0=c.p_hat0,
        regressor=c.regressor, full_gamma_arm=c.full_gamma_arm,
        distribution=build_distribution(sc), adaptation=adaptation)
    try:
        return controller_entry(case.controller).build(
            controller_model(system, c.model_error), settings)
    except ValueError as exc:
        if ad is None or "Adaptation" not in str(exc):
            raise
        raise ScenarioError("controller.adaptation", str(exc)) from None


def initial_state(scn: Scenario | dict, system: CooperativeSystem, traj: Trajectory) -> CoopState:
    """The plant at rest (or moving) on the reference's start, with the arms' IK seeds."""
    ref0 = traj(traj.t_start)
    return system.state(ref0.x, ref0.xd, seeds=_seeds(as_scenario(scn)))


def _seeds(sc: Scenario) -> dict[str, Any]:
    """The IK seeds of the redundant arms that give one (``arms[i].seed``)."""
    return {a.name: a.seed for a in sc.arms if a.seed is not None}


def check_scenario(scn: Scenario | dict) -> list[Case]:
    """Build every case and its initial state; raise `ScenarioError` on the first
    problem (nothing is run or written). Returns the cases."""
    sc = as_scenario(scn)
    cases = expand_cases(sc)
    if sc.engine == "mujoco" and importlib.util.find_spec("mujoco") is None:
        raise ScenarioError("plant.engine", NO_MUJOCO)
    try:
        traj = build_trajectory(sc)
    except (DualarmError, ValueError) as exc:
        raise ScenarioError("trajectory", str(exc)) from None
    t_final = traj.t_final if sc.cases.t_final is None else sc.cases.t_final
    if not t_final > traj.t_start:
        raise ScenarioError("cases.t_final", f"must be after the trajectory start "
                            f"({traj.t_start:g} s), got {t_final:g}")
    _check_memory(sc, t_final - traj.t_start)
    guard = build_guard(sc)
    for name in sc.cases.controllers:
        if not controller_entry(name).square_arms_only:
            continue
        for i, a in enumerate(sc.arms):
            if len(a.links) != 3:
                raise ScenarioError("cases.controllers", f"'{name}' needs 3-link arms; arms[{i}] "
                                    f"('{a.name}') has {len(a.links)} links")
    for ratio in sorted({c.ratio for c in cases}):
        system = build_system(sc, ratio)
        try:
            state0 = initial_state(sc, system, traj)
        except DualarmError as exc:
            raise ScenarioError(sc.trajectory.start_key, str(exc)) from None
        if ratio == min(c.ratio for c in cases):  # the geometry is the same at every ratio
            _check_reach(sc, system, traj, t_final)
        margins = guard.margins(system, state0)
        if np.any(margins <= 0):
            k = int(np.argmin(margins))
            raise ScenarioError("trajectory.start", "the start is singular: "
                                + guard.describe(system, state0, k)
                                + " (guard.min_sin_elbow); start where the elbows are bent")
        for case in cases:
            if case.ratio == ratio:
                try:
                    build_controller(sc, case, system)
                except (DualarmError, ValueError) as exc:
                    raise ScenarioError("controller", f"case {case.id}: {exc}") from None
    return cases


#: Copies of a run's samples held at once (the integrator's states, the result's
#: arrays, the CSV text), for the memory estimate of `_check_memory`.
SAMPLE_COPIES = 3


def _memory() -> float | None:
    """Bytes of physical memory of this machine (None where it cannot be read)."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _check_memory(sc: Scenario, span: float) -> None:
    """Refuse a run whose samples (samples x columns of a run CSV) would need more
    than half of this machine's memory."""
    n = sum(len(a.links) for a in sc.arms)
    k = len(sc.arms)
    columns = 1 + 8 * 3 + 3 * n + 6 * k + 3 + 9  # docs/signals.md; at most 9 estimates
    samples = span * sc.output_rate + 1
    need = samples * columns * 8.0 * SAMPLE_COPIES
    have = _memory()
    if have is not None and need > have / 2:
        raise ScenarioError("output.rate", f"a run would hold about {need / 2**30:.1f} GiB of "
                            f"samples ({samples:.3g} samples x {columns} columns, "
                            f"{span:g} s x {sc.output_rate:g} Hz); this machine has "
                            f"{have / 2**30:.1f} GiB: lower output.rate or the duration")


#: Reference poses sampled along a trajectory to check that the arms can reach them.
REACH_SAMPLES = 64


def _check_reach(sc: Scenario, system: CooperativeSystem, traj: Trajectory,
                 t_final: float) -> None:
    """Every arm reaches the reference along the whole run (sampled), or the run
    would stop there: a `ScenarioError` naming the arm, the time and the pose."""
    seeds = _seeds(sc)
    times = np.unique(np.concatenate([
        np.linspace(traj.t_start, min(t_final, traj.t_final), REACH_SAMPLES),
        [b for b in traj.breakpoints if traj.t_start <= b <= t_final]]))
    xs = traj.sample(times)[0]
    if system.n_self_motion == 0:
        # the compiled IK's statuses, all samples in one call (fast enough for sweeps);
        # only the samples from the first failure on need the detailed check below
        i, status, _ = chain.reach_status(*system.packed, np.ascontiguousarray(xs))
        if i < 0:
            return
        times, xs = times[i:], xs[i:]
    for t, x in zip(times, xs, strict=True):
        ref = traj(float(t))
        if system.n_self_motion == 0:
            _, _, status, _, _ = chain.joint_state(*system.packed, x, np.zeros(0), np.zeros(3),
                                                   np.zeros(0))
            if status not in (kern.STATUS_OUT_OF_REACH, kern.STATUS_TOO_CLOSE):
                continue
        try:
            system.state(ref.x, seeds=seeds)  # (also the detailed message)
        except DualarmError as exc:
            if not isinstance(exc, WorkspaceError):
                continue  # a singular pose is the guard's business
            raise ScenarioError("trajectory", f"the reference leaves the arms' reach at t = "
                                f"{t:.4g} s (pose {np.round(ref.x, 4).tolist()}): {exc}; every "
                                "run would stop there, so move the goal or the bases") from None


def nonphysical_note(scn: Scenario | dict) -> str | None:
    """One sentence when the scenario accepts links with negative c.m. inertia."""
    sc = as_scenario(scn)
    if not sc.allow_nonphysical:
        return None
    bad = []
    for a in sc.arms:
        for j, spec in enumerate(a.links):
            try:
                lk = _link(spec)
            except ScenarioError:
                continue
            if lk.inertia_com < 0:
                bad.append((a.name, j + 1, lk.inertia_com))
    if not bad:
        return None
    where = ", ".join(sorted({f"link {j}" for _, j, _ in bad}))
    values = sorted({round(v, 6) for _, _, v in bad})
    return (f"the scenario's {where} of arms {', '.join(sorted({n for n, _, _ in bad}))} have an "
            f"inertia about the centre of mass of {', '.join(f'{v:g}' for v in values)} kg m^2, "
            "which no physical body has (for the paper: Table 1 read literally, paper notes "
            "item 7, docs/paper-notes.md); "
            "accepted because links.allow_nonphysical = true (M(q) stays positive definite). "
            "--set links.inertia_about=com runs the physically valid reading")
