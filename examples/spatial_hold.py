"""Two 7-joint arms hold a 2 kg box in space, then let it sink.

The arms' torques hold the box still: its weight split between the grasps by
least squares (eq. 15 with 6-D wrenches), plus each arm's own gravity. Then the
holding torques are scaled down to 90% and the chain is simulated for 0.5 s in
the constrained formulation; the script prints how far the box sank and how well
the grasps stayed closed.
"""

import numpy as np
from scipy.integrate import solve_ivp

import dualarm as da
from dualarm.model.spatial_chain import rotation

arms = (da.SpatialArm.generic(7, name="A", base_position=(0.0, 0.6, 0.0)),
        da.SpatialArm.generic(7, name="B", base_position=(0.0, -0.6, 0.0)))
box = da.SpatialPayload(mass=2.0, com=(0.0, 0.0, 0.0), inertia=np.diag([0.02, 0.012, 0.025]),
                        grasps=(((0.0, 0.2, 0.0), rotation(np.pi / 2)),    # tool z into the box
                                ((0.0, -0.2, 0.0), rotation(-np.pi / 2))))
system = da.SpatialSystem(arms, box)
start = system.state((0.5, 0.0, 0.5), rotation(0.0, 0.0, 0.2))

# holding torques: the box's weight by least squares over the grasps, each arm's gravity
_, weight = system.payload_terms(start.R, start.V)
E = np.hstack([system.grasp_jacobian(k, start.R).T for k in range(2)])
F = np.linalg.pinv(E) @ weight
hold = [arm.gravity_torque(start.q[k]) + arm.jacobian(start.q[k]).T @ F[6 * k:6 * k + 6]
        for k, arm in enumerate(arms)]
still = system.reduced_dynamics(start, hold)
print(f"holding: payload acceleration {np.abs(still.Vdot).max():.1e} (m/s^2, rad/s^2)")

weak = tuple(0.9 * t for t in hold)
sol = solve_ivp(lambda t, y: system.derivative(y, weak, gains=(20.0, 100.0)), (0.0, 0.5),
                system.pack(start), method="DOP853", rtol=1e-9, atol=1e-11)
end = system.unpack(sol.y[:, -1])
drift = np.abs(system.closure_residual(end)).max()
print(f"at 90% of the holding torques the box sank {1e3 * (start.p[2] - end.p[2]):.1f} mm in "
      f"0.5 s; the grasps stayed closed to {drift:.1e}")
