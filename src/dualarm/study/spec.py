"""The typed view of a validated scenario: frozen dataclasses the builders consume.

`dualarm.study.scenario.validate` checks a scenario file against its schema
and returns the normalised dict that sweeps edit by key path, hash and write
back as TOML. `Scenario.of` turns that dict into this typed, frozen view,
resolving the defaults that depend on other fields in one place: an arm's
links are its own ``arms[i].links`` or else ``links.table``; a link's
``inertia_about`` and ``com_from`` are its own or else the table's; an
infinite ``guard.max_condition`` means no condition-number test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .scenario import arm_links

__all__ = [
    "LinkSpec",
    "ArmSpec",
    "PayloadSpec",
    "TrajectorySpec",
    "ControllerSpec",
    "DistributionSpec",
    "IntegratorSpec",
    "GuardSpec",
    "SensorsSpec",
    "CasesSpec",
    "Scenario",
    "as_scenario",
]

Vec = tuple[float, ...]


@dataclass(frozen=True)
class LinkSpec:
    """One link: length (m), mass (kg), c.m. (m, from ``com_from``), inertia
    (kg m^2, about ``inertia_about``); ``path`` is its key path for messages."""

    length: float
    mass: float
    com: float
    inertia: float
    inertia_about: str
    com_from: str
    path: str


@dataclass(frozen=True)
class ArmSpec:
    """An arm: name, base pose (x0, y0, phi0), elbow branch (+1/-1), links from the
    base out (resolved), IK seed of a redundant arm, and where its links came from."""

    name: str
    base: Vec
    elbow: int
    links: tuple[LinkSpec, ...]
    seed: Vec | None
    links_path: str


@dataclass(frozen=True)
class PayloadSpec:
    """The 1:1 payload: mass (kg), inertia (kg m^2), c.m. (m), one grasp
    ``(x, y, angle)`` per arm in the payload frame."""

    mass: float
    inertia: float
    com: Vec
    grasps: tuple[Vec, ...]


@dataclass(frozen=True)
class TrajectorySpec:
    """The reference: ``kind`` and the fields it uses (the others are None)."""

    kind: str
    start: Vec | None
    goal: Vec | None
    duration: float | None
    poses: tuple[Vec, ...] | None
    times: Vec | None
    shape: str

    @property
    def start_key(self) -> str:
        """Key path of the start pose, for messages."""
        return "trajectory.poses[0]" if self.kind == "waypoints" else "trajectory.start"


@dataclass(frozen=True)
class ControllerSpec:
    """The ``[controller]`` section (Gamma at the 1:1 ratio, paper notes item 8)."""

    lam: float
    gamma: Vec
    gamma_scaling: str
    regressor: str
    p_hat0: Vec | None
    full_gamma_arm: Vec
    period: float = 0.0
    delay: int = 0
    update: str = "euler"
    adaptation: dict | None = None  # ``controller.adaptation`` as given (defaults filled)
    model_error: float = 0.0


@dataclass(frozen=True)
class SensorsSpec:
    """The ``[sensors]`` of a digital controller (`dualarm.sim.sampled.Sampling`)."""

    q_noise: float = 0.0
    qd_noise: float = 0.0
    seed: int = 0
    encoder_resolution: float = 0.0
    velocity: str = "measured"
    velocity_filter: float = 0.0


@dataclass(frozen=True)
class DistributionSpec:
    """Force distribution rule and its weights (N,) or internal target (K, 3)."""

    rule: str
    weights: Vec | None
    target: tuple[Vec, ...] | None


@dataclass(frozen=True)
class IntegratorSpec:
    """Integration method, tolerances, largest step (s), the RK4 step (s) and the
    evaluation budget of a run (None: the default)."""

    method: str
    rtol: float
    atol: float
    max_step: float
    dt: float
    max_evaluations: int | None


@dataclass(frozen=True)
class GuardSpec:
    """Singularity guard: the elbow threshold and the optional condition-number cap."""

    min_sin_elbow: float
    max_condition: float | None


@dataclass(frozen=True)
class CasesSpec:
    """The runs: mass ratios, whether the inertia scales too, the controllers (names
    of `dualarm.control.registry`), and an end time (None: the trajectory's end)."""

    ratios: Vec
    scale_inertia: bool
    controllers: tuple[str, ...]
    t_final: float | None


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, typed; ``raw`` is the normalised dict it was made from."""

    name: str
    description: str
    allow_nonphysical: bool
    arms: tuple[ArmSpec, ...]
    payload: PayloadSpec
    trajectory: TrajectorySpec
    controller: ControllerSpec
    distribution: DistributionSpec
    integrator: IntegratorSpec
    guard: GuardSpec
    output_rate: float
    cases: CasesSpec
    raw: dict
    sensors: SensorsSpec = SensorsSpec()
    torque_limit: Vec | None = None  # (1,) or (N,): ``actuators.torque_limit``
    torque_limit_fraction: float | None = None  # ``actuators.torque_limit_fraction``
    engine: str = "dualarm"  # ``plant.engine``
    timestep: float = 2.5e-5  # ``plant.timestep`` (MuJoCo)

    @classmethod
    def of(cls, scn: dict) -> Scenario:
        """The typed view of a validated scenario dict (`scenario.validate`)."""
        lk = scn["links"]
        arms = []
        for i, a in enumerate(scn["arms"]):
            rows, where = arm_links(scn, i)
            links = tuple(LinkSpec(r["length"], r["mass"], r["com"], r["inertia"],
                                   r.get("inertia_about", lk["inertia_about"]),
                                   r.get("com_from", lk["com_from"]), f"{where}[{j}]")
                          for j, r in enumerate(rows))
            arms.append(ArmSpec(a["name"], _vec(a["base"]), int(a["elbow"]), links,
                                _vec(a["seed"]) if "seed" in a else None, where))
        p = scn["payload"]
        tr = scn["trajectory"]
        c = scn["controller"]
        d = scn["distribution"]
        it = scn["integrator"]
        g = scn["guard"]
        cs = scn["cases"]
        return cls(
            name=scn["scenario"]["name"], description=scn["scenario"]["description"],
            allow_nonphysical=lk["allow_nonphysical"], arms=tuple(arms),
            payload=PayloadSpec(p["mass"], p["inertia"], _vec(p["com"]),
                                tuple((gr["x"], gr["y"], gr["angle"]) for gr in p["grasps"])),
            trajectory=TrajectorySpec(
                tr["kind"], _opt(tr, "start"), _opt(tr, "goal"), tr.get("duration"),
                tuple(_vec(r) for r in tr["poses"]) if "poses" in tr else None,
                _opt(tr, "times"), tr["shape"]),
            controller=ControllerSpec(c["lam"], _vec(c["gamma"]), c["gamma_scaling"],
                                      c["regressor"], _opt(c, "p_hat0"),
                                      _vec(c["full_gamma_arm"]), float(c.get("period") or 0.0),
                                      int(c.get("delay") or 0), c.get("update") or "euler",
                                      c.get("adaptation"), float(c.get("model_error") or 0.0)),
            distribution=DistributionSpec(
                d["rule"], _opt(d, "weights"),
                tuple(_vec(r) for r in d["target"]) if "target" in d else None),
            integrator=IntegratorSpec(it["method"], it["rtol"], it["atol"], it["max_step"],
                                      it["dt"], it.get("max_evaluations")),
            guard=GuardSpec(g["min_sin_elbow"],
                            None if math.isinf(g["max_condition"]) else g["max_condition"]),
            output_rate=scn["output"]["rate"],
            cases=CasesSpec(_vec(cs["ratios"]), cs["scale_inertia"], tuple(cs["controllers"]),
                            cs.get("t_final")),
            raw=scn,
            sensors=SensorsSpec(**scn["sensors"]) if "sensors" in scn else SensorsSpec(),
            torque_limit=_opt(scn.get("actuators", {}), "torque_limit"),
            torque_limit_fraction=scn.get("actuators", {}).get("torque_limit_fraction"),
            engine=scn.get("plant", {}).get("engine", "dualarm"),
            timestep=scn.get("plant", {}).get("timestep", 2.5e-5),
        )


def as_scenario(scn: Scenario | dict) -> Scenario:
    """``scn`` itself, or the typed view of a validated scenario dict."""
    return scn if isinstance(scn, Scenario) else Scenario.of(scn)


def _vec(v) -> Vec:
    return tuple(float(x) for x in v)


def _opt(table: dict, key: str) -> Vec | None:
    return _vec(table[key]) if key in table else None
