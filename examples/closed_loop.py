"""The paper's reduced-order adaptive tracker at the 1:1 mass ratio.

Tracks the bang-bang payload trajectory of section 5 with and without
adaptation, and with computed torque on the exact model (a model-based
baseline), prints the RMS tracking errors and which code ran each run, and
writes the adaptive run as a tidy CSV (columns: docs/signals.md).

Run:  python examples/closed_loop.py
"""

import warnings

import numpy as np

import dualarm as da

warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)  # Table 1, literal reading

system = da.paper_system(ratio=1.0)
trajectory = da.BangBang(da.PAPER_START, da.PAPER_GOAL, duration=5.0)

controllers = {
    "adaptive": da.ReducedOrderAdaptive(system, lam=5.0, gamma=da.PAPER_GAMMA),
    "fixed": da.ReducedOrderAdaptive(system, lam=5.0, gamma=da.PAPER_GAMMA, adapt=False),
    "computed torque": da.ComputedTorque.with_bandwidth(system, 5.0),
}
for label, controller in controllers.items():
    run = da.simulate_closed_loop(system, controller, trajectory)
    rms = np.sqrt(np.mean(run.error**2, axis=0))
    print(f"{label:15s}: {run.status.code}, RMS error x {rms[0]:.2e} m, y {rms[1]:.2e} m, "
          f"theta {rms[2]:.2e} rad ({run.execution.path})")
    if label == "adaptive":
        print("wrote", run.to_csv("adaptive_1to1.csv"))
