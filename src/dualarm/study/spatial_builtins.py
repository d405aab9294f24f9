"""The built-in spatial scenarios (``dualarm scenario show NAME``), as the TOML
text a user starts from (docs/spatial.md)."""

__all__ = ["SPATIAL_BUILTINS"]

_TWO_PANDAS = '''\
# Two Franka Panda arms carry a 2-kg box (1 kg per arm, well within the Panda's 3-kg
# rating) 10 cm sideways and 10 cm up while turning it 0.3 rad about z, in 2 s by
# the paper's bang-bang profile, then hold it for 1 s. Every controller's model of
# the box is half its mass and inertia (model.payload_error = -0.5); the arms are
# known exactly. Needs: pip install "dualarm[robots]".
# Run it with: dualarm run FILE.toml (every field: docs/spatial.md)
[scenario]
name = "two-pandas"
gravity = [0.0, 0.0, -9.81]  # m/s^2, world frame, z up

[[arms]]
name = "left"
robot = "panda"              # example-robot-data's Panda, its fingers locked
base_position = [0.0, 0.4, 0.0]   # m
base_rotation = [0.0, 0.0, 0.0]   # rotation vector (rad)

[[arms]]
name = "right"
robot = "panda"
base_position = [0.0, -0.4, 0.0]
base_rotation = [0.0, 0.0, 0.0]

[payload]
mass = 2.0                   # kg
com = [0.0, 0.0, 0.0]        # m, body frame
box = [0.3, 0.3, 0.2]        # m: a solid box's inertia (or inertia = 3 x 3, kg m^2)
grasps = [                   # one per arm: origin (m) and axes (rotation vector, rad)
    { position = [0.0, 0.15, 0.0], rotation = [1.5707963267948966, 0.0, 0.0] },
    { position = [0.0, -0.15, 0.0], rotation = [-1.5707963267948966, 0.0, 0.0] },
]

[model]
payload_error = -0.5         # the controllers' payload: mass and inertia x (1 + this)

[trajectory]
kind = "bangbang"            # the paper's profile between two poses
start = { position = [0.5, 0.0, 0.4], rotation = [0.0, 0.0, 0.0] }
end = { position = [0.5, 0.1, 0.5], rotation = [0.0, 0.0, 0.3] }
duration = 2.0               # s

[controllers]
# computed_torque, fixed (the reduced model, not adapting), reduced (the paper's
# reduced-order adaptive law in SE(3)), reduced_projected (its mass and inertia kept
# positive), reduced_arms (the arms' reflected dynamics compensated from their
# model), full (every link's 10 parameters and the payload's: 150 estimates)
run = ["computed_torque", "fixed", "reduced", "reduced_projected", "reduced_arms", "full"]
lam = 5.0                    # rad/s, the bandwidth
wq = 2.0                     # rad/s, the redundant arms' posture

[run]
t_final = 3.0                # s
samples = 301
rtol = 1e-7
'''

_TWO_GENERIC = '''\
# Two 7-joint arms defined in code (no URDF, no extra package beyond Pinocchio)
# carry a box 5 cm and turn it 0.1 rad in 1 s, then hold it for 1 s, at the
# paper's three payload ratios (1:5, 1:1, 5:1: a 0.12-, 0.6- and 3-kg box); the
# controllers' model of the box is half its mass and inertia.
# Run it with: dualarm run FILE.toml (every field: docs/spatial.md)
[scenario]
name = "two-generic"
gravity = [0.0, 0.0, -9.81]

[[arms]]
name = "A"
generic = 7                  # dualarm's small 7-joint arm (SpatialArm.generic)
base_position = [0.0, 0.6, 0.0]

[[arms]]
name = "B"
generic = 7
base_position = [0.0, -0.6, 0.0]

[payload]
mass = 0.6                   # kg at ratio 1; at 5:1 (3 kg) holding it takes 0.95 of a wrist's limit
com = [0.01, -0.02, 0.03]
inertia = [[0.006, 0.0, 0.0], [0.0, 0.0036, 0.0], [0.0, 0.0, 0.0075]]
grasps = [
    { position = [0.0, 0.2, 0.0], rotation = [1.5707963267948966, 0.0, 0.0] },
    { position = [0.0, -0.2, 0.0], rotation = [-1.5707963267948966, 0.0, 0.0] },
]

[model]
payload_error = -0.5

[trajectory]
kind = "bangbang"
start = { position = [0.45, 0.0, 0.45], rotation = [0.0, 0.0, 0.1] }
end = { position = [0.5, 0.05, 0.5], rotation = [0.1, -0.05, 0.0] }
duration = 1.0

[controllers]
run = ["computed_torque", "fixed", "reduced", "reduced_arms", "full"]
lam = 5.0
wq = 2.0

[run]
t_final = 2.0
samples = 41
rtol = 1e-7

[cases]
ratios = [0.2, 1.0, 5.0]     # the payload's mass and inertia times each (paper notes item 9)
'''

#: Built-in spatial scenarios (``dualarm scenario show NAME``).
SPATIAL_BUILTINS = {"two-pandas": _TWO_PANDAS, "two-generic": _TWO_GENERIC}
