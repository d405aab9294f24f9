"""The scenario schema: every field of a scenario file, with its type, unit,
default, plausible range and meaning (`SCHEMA`).

`dualarm.study.scenario` validates against it, writes commented TOML from it
and ``docs/scenario.md`` is generated from it (`dualarm.study.schema_doc`).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any

from ..control.registry import FULL_GAMMA_ARM, REGISTRY
from ..model import presets

__all__ = ["F", "REQUIRED", "SCHEMA", "RANGES", "PRESETS", "MAX_SAMPLES", "POSE", "CONTROLLERS"]


REQUIRED = object()


@dataclass(frozen=True)
class F:
    """One scenario field.

    ``kind``: "float", "int", "bool", "str", "choice", "choices" (a list of
    choices), "floats" (a list of numbers; ``size`` fixes its length),
    "matrix" (a list of lists of numbers), "table" (``fields``), "tables"
    (an array of tables with ``fields``).
    """

    kind: str
    default: Any = REQUIRED
    doc: str = ""
    unit: str = ""
    choices: tuple = ()
    size: int | None = None
    low: float | None = None  # inclusive lower bound
    high: float | None = None  # inclusive upper bound (a plausible range, `RANGES`)
    positive: bool = False  # strictly > 0
    fields: dict | None = None
    note: str = ""  # the item of docs/paper-notes.md this field encodes
    inf_ok: bool = False  # +inf is a meaningful value ("no limit")
    scalar_ok: bool = False  # "floats": a single number stands for a one-entry array


POSE = "m, m, rad"
#: Named tolerances (rtol, atol) of ``integrator.preset``: the paper's defaults, and a
#: looser pair for large sweeps (its effect measured on the built-in mass-ratio sweep).
PRESETS = {"paper": (1e-9, 1e-11), "sweep": (1e-6, 1e-8)}
_ARM_NAME = re.compile(r"^[A-Za-z0-9_-]{1,32}$")
CONTROLLERS = tuple(REGISTRY)

LINK_FIELDS = {
    "length": F("float", doc="distance from the link's proximal to its distal joint", unit="m",
                positive=True),
    "mass": F("float", doc="link mass", unit="kg", positive=True),
    "com": F("float", doc="centre of mass along the link, measured from the end named by "
             "com_from (signed, positive towards the distal end)", unit="m"),
    "inertia": F("float", doc="rotational inertia about the point named by inertia_about",
                 unit="kg m^2", low=0.0),
    "inertia_about": F("choice", None, doc="reference point of this link's inertia "
                       "(default: links.inertia_about)", choices=("com", "proximal", "distal")),
    "com_from": F("choice", None, doc="end from which this link's com is measured "
                  "(default: links.com_from)", choices=("proximal", "distal")),
}

GRASP_FIELDS = {
    "x": F("float", doc="grasp point in the payload body frame", unit="m"),
    "y": F("float", doc="grasp point in the payload body frame", unit="m"),
    "angle": F("float", 0.0, doc="tip angle relative to the payload", unit="rad"),
}

ARM_FIELDS = {
    "name": F("str", doc="arm name (used in messages and column names)"),
    "base": F("floats", [0.0, 0.0, 0.0], doc="base pose (x0, y0, phi0)", unit=POSE, size=3),
    "elbow": F("choice", 1, doc="elbow branch: sign of sin of the second-to-last joint angle",
               choices=(1, -1), note="10"),
    "links": F("tables", None, doc="this arm's links from the base out (default: links.table)",
               fields=LINK_FIELDS),
    "seed": F("floats", None, doc="redundant arms (> 3 links): joint angles near which the "
              "initial inverse kinematics is solved (default: zeros)", unit="rad"),
}

SCHEMA: dict[str, F] = {
    "scenario": F("table", {}, doc="what this scenario is", fields={
        "name": F("str", "scenario", doc="short name, used in the manifest"),
        "description": F("str", "", doc="free text"),
    }),
    "links": F("table", {}, doc="default link table of every arm", fields={
        "inertia_about": F("choice", "com", doc="reference point of the link inertias: the "
                           "centre of mass, the proximal or the distal joint",
                           choices=("com", "proximal", "distal"), note="7"),
        "com_from": F("choice", "proximal", doc="end from which the c.m. positions are measured",
                      choices=("proximal", "distal"), note="7"),
        "allow_nonphysical": F("bool", False, doc="accept links whose inertia about the c.m. "
                               "is negative (with a warning)", note="7"),
        "table": F("tables", [], doc="links from the base out, used by arms without links",
                   fields=LINK_FIELDS),
    }),
    "arms": F("tables", doc="the arms, in grasp order", fields=ARM_FIELDS),
    "payload": F("table", doc="the payload at the baseline (1:1) mass ratio", fields={
        "mass": F("float", doc="mass", unit="kg", positive=True),
        "inertia": F("float", doc="inertia about the reference point (x, y)", unit="kg m^2"),
        "com": F("floats", [0.0, 0.0], doc="centre of mass in the body frame", unit="m",
                 size=2),
        "grasps": F("tables", doc="one grasp frame per arm, in the order of the arms",
                    fields=GRASP_FIELDS, note="10"),
    }),
    "trajectory": F("table", doc="desired payload motion", fields={
        "kind": F("choice", "bangbang", doc="bangbang: constant acceleration then deceleration "
                  "(the paper); quintic: minimum jerk; waypoints: rest-to-rest pieces",
                  choices=("bangbang", "quintic", "waypoints"), note="11"),
        "start": F("floats", None, doc="start pose, at rest (bangbang, quintic)", unit=POSE,
                   size=3),
        "goal": F("floats", None, doc="goal pose, at rest (bangbang, quintic)", unit=POSE, size=3),
        "duration": F("float", None, doc="duration (bangbang, quintic)", unit="s", positive=True),
        "poses": F("matrix", None, doc="waypoint poses (waypoints)", unit=POSE),
        "times": F("floats", None, doc="waypoint arrival times, the first is the start "
                   "(waypoints)", unit="s"),
        "shape": F("choice", "quintic", doc="profile of every waypoint piece",
                   choices=("quintic", "bangbang")),
    }),
    "controller": F("table", {}, doc="the adaptive controllers", fields={
        "lam": F("float", presets.PAPER_LAMBDA, doc="control bandwidth lambda", unit="rad/s",
                 positive=True),
        "gamma": F("floats", list(presets.PAPER_GAMMA), doc="diagonal of Gamma at the 1:1 "
                   "ratio; the adaptation rate is Gamma^-1", size=4, positive=True, note="8"),
        "gamma_scaling": F("choice", "faster", doc="how Gamma changes with the mass ratio r: "
                           "'faster' divides it by r^(ln 10 / ln 5) (x10 faster adaptation at "
                           "5:1, x10 slower at 1:5), 'literal' multiplies it by that factor, "
                           "'none' keeps it", choices=("faster", "literal", "none"), note="8"),
        "regressor": F("choice", "definition", doc="Appendix B regressor: its defining identity "
                       "or the printed matrix", choices=("definition", "printed"), note="6"),
        "p_hat0": F("floats", None, doc="initial payload estimate [m, I, m x_cm, m y_cm] "
                    "(default: the case's payload parameters)", size=4, note="9"),
        "full_gamma_arm": F("floats", list(FULL_GAMMA_ARM), doc="full-order "
                            "controller: Gamma of the five shared arm parameters (its payload "
                            "part is the scaled gamma)", size=5, positive=True),
        "period": F("float", None, unit="s", low=0.0, doc="period of a digital controller: "
                    "it reads the sensors every period, the torques are held between samples "
                    "(absent or 0: continuous time); the span must be whole periods"),
        "delay": F("int", None, low=0, doc="periods from a sample to its torques (default 0)"),
        "model_error": F("float", None, doc="relative error of the controller's model: "
                         "its arms' link masses and inertias and its payload's mass and "
                         "inertia are (1 + model_error) times the plant's (the kinematics are "
                         "exact; the initial estimate follows unless p_hat0 is given)"),
        "update": F("choice", None, choices=("euler", "bounded"), doc="a digital controller's "
                    "estimate update: 'euler' (default), 'bounded' (docs/runtime.md)"),
        "adaptation": F("table", None, doc="robust modifications of the adaptation law "
                        "(eq. 13; all off by default; docs/runtime.md)", fields={
            "projection": F("bool", False, doc="keep the payload estimates in [p_min, p_max]"),
            "p_min": F("floats", None, size=4, inf_ok=True, doc="lower bounds of [m, I, m "
                       "x_cm, m y_cm] (default: mass and inertia >= 1e-3 of their start)"),
            "p_max": F("floats", None, size=4, inf_ok=True, doc="upper bounds (default: none)"),
            "leakage": F("float", 0.0, low=0.0, doc="sigma of the sigma-modification: the "
                         "estimates leak towards their initial values"),
            "dead_zone": F("floats", [0.0, 0.0, 0.0], size=3, low=0.0, unit="m/s, m/s, rad/s",
                           doc="no adaptation on the part of s within this of zero"),
            "anti_windup": F("choice", "none", choices=("none", "scale", "compensated"),
                             doc="'compensated' (reduced order): adapt on s - chi, chi the "
                             "error the torque limits' wrench deficit causes in the "
                             "controller's model; 'scale': adapt alpha times as fast while "
                             "the limits scale the wrench down to alpha f"),
        }),
    }),
    "plant": F("table", None, doc="what simulates the arms and payload", fields={
        "engine": F("choice", "dualarm", choices=("dualarm", "mujoco"), doc="dualarm's eq. (9), "
                    "or MuJoCo driven by the digital controller (needs controller.period and "
                    "the mujoco extra: pip install 'dualarm[mujoco]')"),
        "timestep": F("float", 2.5e-5, unit="s", positive=True, doc="MuJoCo's time step (a "
                      "whole number of them per control period)"),
    }),
    "actuators": F("table", None, doc="the arms' actuators", fields={
        "torque_limit": F("floats", None, unit="N m", positive=True, inf_ok=True,
                          scalar_ok=True, doc="torque limits: one for every joint, or one per "
                          "joint, arm by arm; the plant saturates there and the least-squares "
                          "distribution keeps within them (docs/runtime.md)"),
        "torque_limit_fraction": F("float", None, positive=True, doc="torque limits at this "
                                   "fraction of each joint's peak torque along the reference "
                                   "(the least-squares torques that follow it exactly on the "
                                   "case's plant); instead of torque_limit"),
    }),
    "sensors": F("table", None, doc="what a digital controller reads", fields={
        "q_noise": F("float", 0.0, unit="rad", low=0.0, doc="joint-angle noise (std. dev.)"),
        "qd_noise": F("float", 0.0, unit="rad/s", low=0.0, doc="joint-rate noise (std. dev.)"),
        "seed": F("int", 0, low=0, high=2**32 - 1, doc="seed of the noise"),
        "encoder_resolution": F("float", 0.0, unit="rad", low=0.0, doc="angle quantum (0: none)"),
        "velocity": F("choice", "measured", choices=("measured", "difference"), doc="joint "
                      "rates measured, or differenced from the encoder angles"),
        "velocity_filter": F("float", 0.0, unit="s", low=0.0, doc="time constant of the "
                             "low-pass filter on differenced rates (0: none)"),
    }),
    "distribution": F("table", {}, doc="force distribution (section 4)", fields={
        "rule": F("choice", "least_squares", doc="least_squares (eq. 15), weighted, or internal "
                  "(regulates the internal wrench)",
                  choices=("least_squares", "weighted", "internal")),
        "weights": F("floats", None, doc="weighted: one positive weight per joint, arm by arm",
                     positive=True),
        "target": F("matrix", None, doc="internal: commanded arm-on-payload wrenches, one "
                    "[fx, fy, moment] per arm (default zeros)", unit="N, N, N m"),
    }),
    "integrator": F("table", {}, doc="time integration", fields={
        "method": F("choice", "DOP853", doc="DOP853 or RK45 (adaptive, scipy solve_ivp), RK4 "
                    "(fixed step); a sampled run (controller.period) integrates the plant "
                    "between samples by it, RK45 with about half DOP853's evaluations at "
                    "1 kHz (docs/runtime.md)", choices=("DOP853", "RK45", "RK4")),
        "preset": F("choice", None, doc="tolerances by name, setting rtol and atol: 'paper' "
                    "(1e-9, 1e-11, the defaults) or 'sweep' (1e-6, 1e-8: 2.5x less time; on "
                    "the mass-ratio sweep the RMS errors move by at most 4e-7 relative, the "
                    "maxima by 7e-5, no status changes)", choices=tuple(PRESETS)),
        "rtol": F("float", 1e-9, doc="relative tolerance (adaptive)", positive=True),
        "atol": F("float", 1e-11, doc="absolute tolerance (adaptive)", positive=True),
        "max_step": F("float", math.inf, doc="largest step (adaptive)", unit="s", positive=True,
                      inf_ok=True),
        "dt": F("float", 1e-3, doc="step (RK4)", unit="s", positive=True),
        "max_evaluations": F("int", None, doc="stop a run (status timed_out, NaN metrics) "
                             "after this many right-hand-side evaluations (default 10 000 000, "
                             "about two minutes)"),
    }),
    "guard": F("table", {}, doc="when a run stops near a singular arm", fields={
        "min_sin_elbow": F("float", 0.05, doc="stop when |sin| of an elbow angle falls to this",
                           low=0.0),
        "max_condition": F("float", math.inf, doc="also stop when a tip Jacobian's condition "
                           "number exceeds this (inf: off)", positive=True, inf_ok=True),
    }),
    "output": F("table", {}, doc="what is recorded", fields={
        "rate": F("float", 100.0, doc="samples per second", unit="Hz", positive=True),
    }),
    "cases": F("table", {}, doc="the runs of the study", fields={
        "ratios": F("floats", [1.0], doc="payload/arm mass ratios: the payload's mass (and "
                    "inertia) are multiplied by each", positive=True, note="9"),
        "scale_inertia": F("bool", True, doc="multiply the payload inertia by the mass ratio "
                           "too, not only the mass (the c.m. position is kept)", note="9"),
        "controllers": F("choices", ["adaptive", "fixed", "full"], choices=CONTROLLERS,
                         doc="controllers to run: " + "; ".join(
                             f"{e.name} ({e.description})" for e in REGISTRY.values())),
        "t_final": F("float", None, doc="end time (default: the trajectory's end)", unit="s",
                     positive=True),
    }),
}

#: Plausible ranges (inclusive) of the numeric fields, by key path ("[]": every entry
#: of an array of tables). A value outside is a typo or a unit slip (or would run for
#: ever, or not fit in memory); the error names the field and its range.
RANGES = {
    "links.table[].length": (None, 100.0), "links.table[].mass": (None, 1e6),
    "links.table[].com": (-100.0, 100.0), "links.table[].inertia": (0.0, 1e6),
    "arms[].base": (-1e3, 1e3), "arms[].seed": (-1e3, 1e3),
    "payload.mass": (None, 1e6), "payload.inertia": (0.0, 1e6), "payload.com": (-100.0, 100.0),
    "payload.grasps[].x": (-100.0, 100.0), "payload.grasps[].y": (-100.0, 100.0),
    "payload.grasps[].angle": (-100.0, 100.0),
    "trajectory.start": (-1e3, 1e3), "trajectory.goal": (-1e3, 1e3),
    "trajectory.duration": (1e-3, 1e5), "trajectory.poses": (-1e3, 1e3),
    "trajectory.times": (-1e5, 1e5),
    "controller.lam": (None, 1e4), "controller.gamma": (1e-12, 1e12),
    "controller.p_hat0": (-1e9, 1e9), "controller.full_gamma_arm": (1e-12, 1e12),
    "controller.model_error": (-0.9, 10.0), "actuators.torque_limit_fraction": (1e-3, 1e3),
    "controller.period": (0.0, 10.0), "controller.delay": (0, 1000),
    "plant.timestep": (1e-7, 0.1),
    "sensors.q_noise": (0.0, 10.0), "sensors.qd_noise": (0.0, 100.0),
    "sensors.encoder_resolution": (0.0, 1.0), "sensors.velocity_filter": (0.0, 100.0),
    "distribution.weights": (1e-12, 1e12), "distribution.target": (-1e9, 1e9),
    "integrator.rtol": (1e-14, 0.1), "integrator.atol": (1e-30, 1.0),
    "integrator.max_step": (1e-6, None), "integrator.dt": (1e-6, 1.0),
    "integrator.max_evaluations": (1000, 1_000_000_000),
    "guard.min_sin_elbow": (0.0, 0.99), "guard.max_condition": (1.0, None),
    "output.rate": (None, 1e5),
    "cases.ratios": (1e-6, 1e6), "cases.t_final": (1e-3, 1e5),
}
#: The most output samples one run may record (duration x output.rate).
MAX_SAMPLES = 10_000_000


def _apply_ranges() -> None:
    for path, (lo, hi) in RANGES.items():
        *parents, key = path.replace("[]", "").split(".")
        fields = SCHEMA
        for seg in parents:
            fields = fields[seg].fields  # type: ignore[assignment]
        fields[key] = dataclasses.replace(fields[key], low=lo, high=hi)


_apply_ranges()
