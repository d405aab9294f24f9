"""dualarm: simulation and control of planar cooperative manipulation.

Several planar serial arms rigidly hold one payload; the closed-chain
dynamics are reduced to payload coordinates (eq. 9 of the reproduced paper,
"Adaptive tracking for complex systems using reduced-order models").

Quick tour::

    import numpy as np
    import dualarm as da

    system = da.paper_system(ratio=1.0)          # Table 1 arms, 1 kg payload
    state0 = system.state(da.PAPER_START)        # consistent state at rest
    result = da.simulate(system, lambda t, s: np.full(6, 0.05), state0, 1.0)
    result.x[-1], result.status

    # the paper's reduced-order adaptive tracker on its bang-bang trajectory
    traj = da.BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
    run = da.simulate_closed_loop(system, da.ReducedOrderAdaptive(system), traj)
    run.to_csv("run.csv")

Symbols, frames, units and the equation map: ``docs/conventions.md``.
"""

from typing import TYPE_CHECKING

from ._version import __version__ as __version__
from .errors import (
    DualarmError,
    NonPhysicalParameterWarning,
    ParameterError,
    SingularityError,
    WorkspaceError,
)

if TYPE_CHECKING:  # what the names below are, for type checkers and editors
    from .control import distribution
    from .control.adaptive import PAPER_GAMMA, Adaptation, FullOrderAdaptive, ReducedOrderAdaptive
    from .control.base import CompiledController, Controller, ControlOutput
    from .control.computed_torque import ComputedTorque
    from .control.distribution import InternalForce, LeastSquares, WeightedLeastSquares
    from .control.law import Law, LawRecord, law_record
    from .control.runtime import ControllerRuntime
    from .control.trajectory import BangBang, Quintic, Reference, Trajectory, Waypoints
    from .model import closed_form
    from .model.arm import Arm, Link
    from .model.equivalence import base_parameters, physically_equivalent_arm
    from .model.lagrange import constraint_residual, full_coordinate_dynamics
    from .model.mjcf import to_mjcf
    from .model.payload import Grasp, Payload
    from .model.presets import (
        PAPER_GOAL,
        PAPER_START,
        TABLE_1,
        paper_arms,
        paper_links,
        paper_payload,
        paper_system,
    )
    from .model.spatial_arm import SpatialArm
    from .model.spatial_chain import SpatialPayload, SpatialState, SpatialSystem
    from .model.system import CoopDynamics, CooperativeSystem, CoopState, JointReading
    from .sim.closedloop import ClosedLoopResult, simulate_closed_loop
    from .sim.guard import RunStatus, SingularityGuard, Status
    from .sim.integrate import Adaptive, FixedStep, StopFlag
    from .sim.openloop import simulate
    from .sim.result import Execution, SimulationResult
    from .sim.sampled import Sampling
    from .study import (
        builtin_sweep,
        load_scenario,
        load_sweep,
        paper_scenario,
        parse_scenario,
        parse_sweep,
        read_table,
        run_study,
        run_sweep,
    )

#: Every public name, and the submodule it lives in: loaded when first used (PEP 562),
#: so that ``import dualarm`` and the command line start in milliseconds, and a
#: Ctrl-C while a command starts is the command's to handle.
_EXPORTS = {
    "distribution": ("control.distribution", None),
    "PAPER_GAMMA": ("control.adaptive", "PAPER_GAMMA"),
    "Adaptation": ("control.adaptive", "Adaptation"),
    "FullOrderAdaptive": ("control.adaptive", "FullOrderAdaptive"),
    "ReducedOrderAdaptive": ("control.adaptive", "ReducedOrderAdaptive"),
    "CompiledController": ("control.base", "CompiledController"),
    "Controller": ("control.base", "Controller"),
    "ControlOutput": ("control.base", "ControlOutput"),
    "ComputedTorque": ("control.computed_torque", "ComputedTorque"),
    "InternalForce": ("control.distribution", "InternalForce"),
    "LeastSquares": ("control.distribution", "LeastSquares"),
    "WeightedLeastSquares": ("control.distribution", "WeightedLeastSquares"),
    "Law": ("control.law", "Law"),
    "LawRecord": ("control.law", "LawRecord"),
    "law_record": ("control.law", "law_record"),
    "ControllerRuntime": ("control.runtime", "ControllerRuntime"),
    "BangBang": ("control.trajectory", "BangBang"),
    "Quintic": ("control.trajectory", "Quintic"),
    "Reference": ("control.trajectory", "Reference"),
    "Trajectory": ("control.trajectory", "Trajectory"),
    "Waypoints": ("control.trajectory", "Waypoints"),
    "closed_form": ("model.closed_form", None),
    "Arm": ("model.arm", "Arm"),
    "SpatialArm": ("model.spatial_arm", "SpatialArm"),
    "SpatialPayload": ("model.spatial_chain", "SpatialPayload"),
    "SpatialSystem": ("model.spatial_chain", "SpatialSystem"),
    "SpatialState": ("model.spatial_chain", "SpatialState"),
    "Link": ("model.arm", "Link"),
    "base_parameters": ("model.equivalence", "base_parameters"),
    "physically_equivalent_arm": ("model.equivalence", "physically_equivalent_arm"),
    "constraint_residual": ("model.lagrange", "constraint_residual"),
    "full_coordinate_dynamics": ("model.lagrange", "full_coordinate_dynamics"),
    "to_mjcf": ("model.mjcf", "to_mjcf"),
    "Grasp": ("model.payload", "Grasp"),
    "Payload": ("model.payload", "Payload"),
    "PAPER_GOAL": ("model.presets", "PAPER_GOAL"),
    "PAPER_START": ("model.presets", "PAPER_START"),
    "TABLE_1": ("model.presets", "TABLE_1"),
    "paper_arms": ("model.presets", "paper_arms"),
    "paper_links": ("model.presets", "paper_links"),
    "paper_payload": ("model.presets", "paper_payload"),
    "paper_system": ("model.presets", "paper_system"),
    "CoopDynamics": ("model.system", "CoopDynamics"),
    "CooperativeSystem": ("model.system", "CooperativeSystem"),
    "CoopState": ("model.system", "CoopState"),
    "JointReading": ("model.system", "JointReading"),
    "ClosedLoopResult": ("sim.closedloop", "ClosedLoopResult"),
    "simulate_closed_loop": ("sim.closedloop", "simulate_closed_loop"),
    "RunStatus": ("sim.guard", "RunStatus"),
    "SingularityGuard": ("sim.guard", "SingularityGuard"),
    "Status": ("sim.guard", "Status"),
    "Adaptive": ("sim.integrate", "Adaptive"),
    "FixedStep": ("sim.integrate", "FixedStep"),
    "StopFlag": ("sim.integrate", "StopFlag"),
    "simulate": ("sim.openloop", "simulate"),
    "Execution": ("sim.result", "Execution"),
    "SimulationResult": ("sim.result", "SimulationResult"),
    "Sampling": ("sim.sampled", "Sampling"),
    "builtin_sweep": ("study", "builtin_sweep"),
    "load_scenario": ("study", "load_scenario"),
    "load_sweep": ("study", "load_sweep"),
    "paper_scenario": ("study", "paper_scenario"),
    "parse_scenario": ("study", "parse_scenario"),
    "parse_sweep": ("study", "parse_sweep"),
    "read_table": ("study", "read_table"),
    "run_study": ("study", "run_study"),
    "run_sweep": ("study", "run_sweep"),
}


def __getattr__(name: str):
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'dualarm' has no attribute {name!r}") from None
    import importlib

    mod = importlib.import_module(f".{module}", __name__)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "Adaptation",
    "Adaptive",
    "Arm",
    "SpatialArm",
    "SpatialPayload",
    "SpatialState",
    "SpatialSystem",
    "BangBang",
    "ClosedLoopResult",
    "CompiledController",
    "ComputedTorque",
    "ControlOutput",
    "Controller",
    "ControllerRuntime",
    "FullOrderAdaptive",
    "Execution",
    "InternalForce",
    "JointReading",
    "Law",
    "LawRecord",
    "LeastSquares",
    "PAPER_GAMMA",
    "Quintic",
    "ReducedOrderAdaptive",
    "Reference",
    "RunStatus",
    "Trajectory",
    "Waypoints",
    "WeightedLeastSquares",
    "distribution",
    "simulate_closed_loop",
    "CoopDynamics",
    "CoopState",
    "CooperativeSystem",
    "DualarmError",
    "FixedStep",
    "Grasp",
    "Link",
    "NonPhysicalParameterWarning",
    "PAPER_GOAL",
    "PAPER_START",
    "ParameterError",
    "Payload",
    "Sampling",
    "SimulationResult",
    "StopFlag",
    "SingularityError",
    "SingularityGuard",
    "Status",
    "TABLE_1",
    "WorkspaceError",
    "base_parameters",
    "builtin_sweep",
    "load_scenario",
    "load_sweep",
    "paper_scenario",
    "parse_scenario",
    "parse_sweep",
    "read_table",
    "run_study",
    "run_sweep",
    "closed_form",
    "constraint_residual",
    "full_coordinate_dynamics",
    "law_record",
    "paper_arms",
    "paper_links",
    "paper_payload",
    "paper_system",
    "physically_equivalent_arm",
    "simulate",
    "to_mjcf",
]
