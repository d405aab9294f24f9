"""The registry of built-in controllers: one entry per name a scenario can use.

Everything outside this file that needs to know about the built-in
controllers reads it: the scenario's allowed ``cases.controllers``, the
checks of a study (which arms a controller supports), the kernels' warm-up,
the plot styles and the summary labels. Adding a controller is one
`ControllerEntry` here (see ``docs/extending.md``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..model import closed_form
from ..model.presets import PAPER_GAMMA, PAPER_LAMBDA
from ..model.system import CooperativeSystem
from .adaptive import Adaptation, FullOrderAdaptive, ReducedOrderAdaptive
from .base import Controller
from .computed_torque import ComputedTorque
from .distribution import LeastSquares, Rule

__all__ = ["ControllerSettings", "ControllerEntry", "REGISTRY", "controller_entry",
           "presentation", "IMPROVEMENT_PAIR", "FULL_GAMMA_ARM", "robust_preset", "BOX_FACTOR",
           "LEAKAGE_TIME"]

#: Default Gamma of the full-order controller's five arm parameters (beyond the paper).
FULL_GAMMA_ARM = (0.01,) * 5


@dataclass(frozen=True)
class ControllerSettings:
    """What a study gives a controller builder (the scenario's ``[controller]`` of one case).

    Attributes
    ----------
    lam : float
        Control bandwidth (rad/s).
    gamma : tuple of 4 float
        Diagonal of Gamma for the payload parameters, already scaled for the
        case's mass ratio.
    p_hat0 : tuple of 4 float
        Initial payload estimate (the case's payload parameters by default).
    regressor : {"definition", "printed"}
        Appendix B regressor form (erratum 6).
    full_gamma_arm : tuple of 5 float
        Gamma of the full-order controller's five arm parameters.
    distribution : LeastSquares, WeightedLeastSquares or InternalForce
    adaptation : Adaptation
        Robust modifications of the adaptive controllers' laws (default: none).
    """

    lam: float = PAPER_LAMBDA
    gamma: tuple[float, ...] = PAPER_GAMMA
    p_hat0: tuple[float, ...] | None = None
    regressor: str = "definition"
    full_gamma_arm: tuple[float, ...] = FULL_GAMMA_ARM
    distribution: Rule = field(default_factory=LeastSquares)
    adaptation: Adaptation = field(default_factory=Adaptation)


@dataclass(frozen=True)
class ControllerEntry:
    """One built-in controller.

    Attributes
    ----------
    name : str
        Its name in scenarios (``cases.controllers``), case ids and plots.
    label : str
        Legend and summary label.
    style : dict
        matplotlib line style (color, linestyle).
    build : callable
        ``build(model, settings) -> Controller``; the model is the case's plant
        (the paper: arms and geometry known precisely).
    description : str
        One line for ``docs/scenario.md``.
    square_arms_only : bool
        The controller needs 3-link arms (checked before a study runs).
    """

    name: str
    label: str
    style: dict
    build: Callable[[CooperativeSystem, ControllerSettings], Controller]
    description: str
    square_arms_only: bool = False


def _reduced(adapt: bool):
    def build(model: CooperativeSystem, s: ControllerSettings) -> Controller:
        return ReducedOrderAdaptive(model, lam=s.lam, gamma=s.gamma, p_hat0=s.p_hat0,
                                    adapt=adapt, regressor=s.regressor,  # type: ignore[arg-type]
                                    distribution=s.distribution,
                                    adaptation=s.adaptation if adapt else Adaptation())
    return build


def _full(model: CooperativeSystem, s: ControllerSettings) -> Controller:
    identical = all(a.links == model.arms[0].links for a in model.arms)
    arms = model.arms[:1] if identical else model.arms
    p_arm = np.concatenate([closed_form.arm_parameters(a) for a in arms])
    p_e = model.payload.parameters if s.p_hat0 is None else np.asarray(s.p_hat0, dtype=float)
    return FullOrderAdaptive(model, lam=s.lam,
                             gamma=(*list(s.full_gamma_arm) * len(arms), *s.gamma),
                             p_hat0=tuple(np.concatenate([p_arm, p_e])), shared=identical,
                             distribution=s.distribution, adaptation=_full_adaptation(s, p_arm))


def _full_adaptation(s: ControllerSettings, p_arm: np.ndarray) -> Adaptation:
    """The scenario's adaptation options for the full-order law, whose estimates are the
    arms' parameters (unbounded) and then the payload's (the options' four bounds)."""
    a = s.adaptation
    pad = [(-np.inf,) * p_arm.size, (np.inf,) * p_arm.size]
    return Adaptation(a.projection,
                      None if a.p_min is None else (*pad[0], *a.p_min),
                      None if a.p_max is None else (*pad[1], *a.p_max),
                      a.leakage, a.dead_zone, a.anti_windup)


#: The robust variants' presets (``adaptive-*``; ``docs/runtime.md``): the projection
#: box's factor around the initial estimate, and the leakage time (s).
BOX_FACTOR = 10.0
LEAKAGE_TIME = 1.0


def robust_preset(model: CooperativeSystem, s: ControllerSettings, *, projection: bool = False,
                  leakage: bool = False, anti_windup: bool = False) -> Adaptation:
    """The adaptation options of a robust variant of the reduced-order controller.

    * projection onto a box around the initial estimate ``p^_0 = [m, I, m x, m y]``:
      mass and inertia within a factor `BOX_FACTOR` of it, ``|m x_cm|`` and
      ``|m y_cm|`` at most ``BOX_FACTOR m R`` with R the farthest grasp from the
      payload's reference point (a centre of mass among the grasps); the
      scenario's ``[controller.adaptation]`` ``p_min``/``p_max`` replace it;
    * leakage ``sigma = min(Gamma) / LEAKAGE_TIME``: the fastest-adapting estimate
      leaks back to ``p^_0`` with the time constant `LEAKAGE_TIME`;
    * anti-windup ``"compensated"``: adapt on the part of ``s`` that the torque limits'
      wrench deficit does not explain (`dualarm.control.adaptive.Adaptation`).
    """
    p0 = model.payload.parameters if s.p_hat0 is None else np.asarray(s.p_hat0, dtype=float)
    a = s.adaptation
    lo, hi = a.p_min, a.p_max
    if projection and lo is None and hi is None:
        m, inertia = abs(p0[0]), abs(p0[1])
        r = max((float(np.hypot(g.x, g.y)) for g in model.payload.grasps), default=1.0)
        lo = (m / BOX_FACTOR, inertia / BOX_FACTOR, -BOX_FACTOR * m * r, -BOX_FACTOR * m * r)
        hi = (m * BOX_FACTOR, inertia * BOX_FACTOR, BOX_FACTOR * m * r, BOX_FACTOR * m * r)
    sigma = float(np.min(s.gamma)) / LEAKAGE_TIME if leakage else a.leakage
    return Adaptation(projection or a.projection, lo, hi, sigma, a.dead_zone,
                      "compensated" if anti_windup else a.anti_windup)


def _robust(**preset):
    def build(model: CooperativeSystem, s: ControllerSettings) -> Controller:
        return ReducedOrderAdaptive(model, lam=s.lam, gamma=s.gamma, p_hat0=s.p_hat0,
                                    regressor=s.regressor,  # type: ignore[arg-type]
                                    distribution=s.distribution,
                                    adaptation=robust_preset(model, s, **preset))
    return build


def _computed_torque(model: CooperativeSystem, s: ControllerSettings) -> Controller:
    return ComputedTorque.with_bandwidth(model, s.lam, distribution=s.distribution)


REGISTRY: dict[str, ControllerEntry] = {e.name: e for e in (
    ControllerEntry("adaptive", "adaptive (reduced order)",
                    {"color": "tab:blue", "linestyle": "-"}, _reduced(True),
                    "reduced-order adaptive, eqs. 10-13"),
    ControllerEntry("fixed", "fixed parameters", {"color": "tab:red", "linestyle": "--"},
                    _reduced(False), "its non-adaptive baseline"),
    ControllerEntry("full", "full-order adaptive", {"color": "tab:green", "linestyle": ":"},
                    _full, "full-order adaptive, beyond the paper", square_arms_only=True),
    ControllerEntry("adaptive-projection", "adaptive, projection",
                    {"color": "tab:orange", "linestyle": "-"}, _robust(projection=True),
                    "reduced-order adaptive with projection onto a box around p_hat0"),
    ControllerEntry("adaptive-leakage", "adaptive, leakage",
                    {"color": "tab:brown", "linestyle": "-"}, _robust(leakage=True),
                    "reduced-order adaptive with sigma-modification (min Gamma / 1 s)"),
    ControllerEntry("adaptive-antiwindup", "adaptive, anti-windup",
                    {"color": "tab:cyan", "linestyle": "-"}, _robust(anti_windup=True),
                    "reduced-order adaptive adapting on the error the saturation does not explain"),
    ControllerEntry("adaptive-robust", "adaptive, all three",
                    {"color": "tab:olive", "linestyle": "-"},
                    _robust(projection=True, leakage=True, anti_windup=True),
                    "reduced-order adaptive with projection, leakage and anti-windup"),
    ControllerEntry("computed_torque", "computed torque (known model)",
                    {"color": "tab:purple", "linestyle": "-."}, _computed_torque,
                    "computed torque on eq. 9 with the exact model, gains lam^2 and 2 lam"),
)}

#: The paper's comparison: RMS error of the first divided by the second's.
IMPROVEMENT_PAIR = ("fixed", "adaptive")


def presentation() -> dict:
    """How the figures show the built-in controllers: ``{"styles": {name: {"color",
    "linestyle", "label"}}, "pair": IMPROVEMENT_PAIR}`` (`dualarm.plotting.presentation`;
    plain data, which a figure job carries to a process without this module)."""
    return {"styles": {e.name: {**e.style, "label": e.label} for e in REGISTRY.values()},
            "pair": IMPROVEMENT_PAIR}


def controller_entry(name: str) -> ControllerEntry:
    """The registry entry of a built-in controller; ValueError naming the known ones."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"no built-in controller {name!r} (built-in: "
                         f"{', '.join(REGISTRY)})") from None
