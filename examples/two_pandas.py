"""Two Franka Panda arms carry a box they do not know, at the library level: the
reduced-order adaptive controller in SE(3) with the arms' reflected dynamics
compensated, against the full-order adaptive controller.

The box weighs 2 kg (1 kg per arm); every controller's model says 1 kg with half
its inertia, and knows the arms exactly. The box moves 10 cm (and turns 0.2 rad
about z) in 1 s by the paper's bang-bang profile, then rests for 0.5 s. The script
prints each controller's RMS position and orientation errors, its number of
estimates, the cost of one control step, the final estimate of the box's mass and
the peak torque as a fraction of the Panda's limits. The whole comparison (six
controllers, 3 s) is ``dualarm scenario show two-pandas``. Needs Pinocchio and
example-robot-data: pip install "dualarm[robots]".
"""

import time
import warnings

import numpy as np

import dualarm as da
from dualarm.control.spatial import SE3BangBang
from dualarm.control.spatial_adaptive import SpatialFullAdaptive, SpatialReducedAdaptive
from dualarm.model.spatial_chain import rotation
from dualarm.sim.spatial import simulate_spatial


def box(mass, scale=1.0):
    a, b, c = 0.3, 0.3, 0.2  # m
    inertia = scale * mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    grasps = (((0.0, 0.15, 0.0), rotation(np.pi / 2)),  # the tools' z axes into the box
              ((0.0, -0.15, 0.0), rotation(-np.pi / 2)))
    return da.SpatialPayload(mass, (0.0, 0.0, 0.0), inertia, grasps)


arms = (da.SpatialArm.named("panda", name="left", base_position=(0.0, 0.5, 0.0)),
        da.SpatialArm.named("panda", name="right", base_position=(0.0, -0.5, 0.0)))
plant = da.SpatialSystem(arms, box(2.0))
model = da.SpatialSystem(arms, box(1.0, 0.5))  # what the controllers believe
move = SE3BangBang((0.5, 0.0, 0.4), np.eye(3), (0.5, 0.05, 0.48), rotation(0.0, 0.0, 0.2), 1.0)
start = plant.state(move(0.0).p, move(0.0).R)

controllers = {
    "reduced, arms": SpatialReducedAdaptive(model, q_ref=start.q, compensate="arms"),
    "full adaptive": SpatialFullAdaptive(model, q_ref=start.q),
}
print(f"{'controller':19s} {'estimates':>9s} {'step (us)':>9s} {'pos (mm)':>9s} "
      f"{'angle (mrad)':>12s} {'mass (kg)':>9s} {'peak |tau|/limit':>16s}")
for name, ctl in controllers.items():
    c0 = ctl.initial_state()
    t0 = time.perf_counter()
    for _ in range(50):
        ctl.compute(0.5, start, c0, move(0.5))
    step = (time.perf_counter() - t0) / 50 * 1e6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = simulate_spatial(plant, ctl, move, 1.5, s0=start, samples=31)
    pos, ang = run.rms_errors()
    est = ctl.payload_estimate(run.c[-1]) if c0.size else None
    mass = f"{est[0]:9.2f}" if est is not None else f"{'-':>9s}"
    limit = np.concatenate([a.tau_max for a in arms])
    peak = np.abs(run.tau).max(axis=0) / limit
    print(f"{name:19s} {c0.size:9d} {step:9.0f} {pos:9.2f} {ang:12.2f} {mass} "
          f"{peak.max():16.2f}" + ("" if run.completed else f"  ({run.status})"))
