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

from ._version import __version__ as __version__
from .control import distribution
from .control.adaptive import PAPER_GAMMA, FullOrderAdaptive, ReducedOrderAdaptive
from .control.base import CompiledController, Controller, ControlOutput
from .control.computed_torque import ComputedTorque
from .control.distribution import InternalForce, LeastSquares, WeightedLeastSquares
from .control.law import Law, LawRecord, law_record
from .control.trajectory import BangBang, Quintic, Reference, Trajectory, Waypoints
from .errors import (
    DualarmError,
    NonPhysicalParameterWarning,
    ParameterError,
    SingularityError,
    WorkspaceError,
)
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
from .model.system import CoopDynamics, CooperativeSystem, CoopState
from .sim.closedloop import ClosedLoopResult, simulate_closed_loop
from .sim.guard import RunStatus, SingularityGuard, Status
from .sim.integrate import Adaptive, FixedStep, StopFlag
from .sim.openloop import simulate
from .sim.result import Execution, SimulationResult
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

__all__ = [
    "Adaptive",
    "Arm",
    "BangBang",
    "ClosedLoopResult",
    "CompiledController",
    "ComputedTorque",
    "ControlOutput",
    "Controller",
    "FullOrderAdaptive",
    "Execution",
    "InternalForce",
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
