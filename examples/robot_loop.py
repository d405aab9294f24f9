"""The paper's adaptive controller in a robot's control loop.

A real two-arm cell gives joint readings and takes joint torques at a fixed
rate. `dualarm.ControllerRuntime` is the piece that goes into that loop (a
1 kHz thread, a ROS 2 node's timer callback): ``tau = runtime.step(t, q, qd)``
rebuilds the payload state from the joints, evaluates the controller and
advances its estimate by one period.

Here the "robot" is dualarm's own plant, stepped by this script between samples
with the torques held (RK4 on eq. 9): the 5:1 payload, which the controller
starts out believing to weigh 1 kg. The loop prints the tracking error, the
final estimate and what one step costs.

Run:  python examples/robot_loop.py
"""

import time
import warnings

import numpy as np

import dualarm as da

warnings.simplefilter("ignore", da.NonPhysicalParameterWarning)  # Table 1, literal reading

PERIOD = 1e-3  # s: a 1 kHz loop
robot = da.paper_system(ratio=5.0)  # what is really there: a 5 kg payload
trajectory = da.BangBang(da.PAPER_START, da.PAPER_GOAL, duration=5.0)
controller = da.ReducedOrderAdaptive(robot, p_hat0=da.paper_payload(1.0).parameters)
runtime = da.ControllerRuntime(controller, trajectory, PERIOD, update="bounded")
print(f"warm-up (compile or load the step): {runtime.warm_up():.2f} s")


def hold(y, tau, h, substeps=2):
    """The robot over one period with the torques held: RK4 on the minimal state."""
    h /= substeps
    for _ in range(substeps):
        k1 = robot.derivative(y, tau)[0]
        k2 = robot.derivative(y + h / 2 * k1, tau)[0]
        k3 = robot.derivative(y + h / 2 * k2, tau)[0]
        k4 = robot.derivative(y + h * k3, tau)[0]
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


y = robot.minimal(robot.state(trajectory(0.0).x))  # at rest at the start pose
errors, step_time = [], 0.0
for k in range(int(round(trajectory.t_final / PERIOD))):
    t = k * PERIOD
    encoders = robot.from_minimal(y)  # what the joint sensors read
    t0 = time.perf_counter()
    tau = runtime.step(t, encoders.q_all, encoders.qd_all)
    step_time += time.perf_counter() - t0
    errors.append(encoders.x - trajectory(t).x)
    y = hold(y, tau, PERIOD)

rms = np.sqrt(np.mean(np.square(errors), axis=0))
steps = len(errors)
print(f"{steps} steps at {1 / PERIOD:.0f} Hz: RMS error x {rms[0]:.2e} m, y {rms[1]:.2e} m, "
      f"theta {rms[2]:.2e} rad")
print(f"payload estimate [m, I, m x_cm, m y_cm]: {np.round(runtime.estimate, 3).tolist()} "
      f"(true {robot.payload.parameters.round(3).tolist()})")
print(f"one step (payload state + law + update): {step_time / steps * 1e6:.1f} us on average")
