"""Spatial closed chain, two 7-joint arms holding a box (issue: spatial cooperative
manipulation): the cost of one reduced-dynamics evaluation (eq. 9 in 6-D), of one
constrained (KKT) evaluation, of Pinocchio's own terms for one arm, and of a
consistent state from a payload pose. Everything here is numpy over Pinocchio
calls from Python; nothing is compiled yet.

Run:  python benchmarks/bench_spatial.py
"""

from __future__ import annotations

import os
import sys
import timeit

import numpy as np

from dualarm.model.spatial_arm import SpatialArm
from dualarm.model.spatial_chain import SpatialPayload, SpatialSystem, rotation


def per_call_us(f, n: int) -> float:
    return min(timeit.repeat(f, number=n, repeat=5)) / n * 1e6


if __name__ == "__main__":
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores")
    a = SpatialArm.generic(7, name="A", base_position=(0, 0.6, 0))
    b = SpatialArm.generic(7, name="B", base_position=(0, -0.6, 0))
    box = SpatialPayload(2.0, (0.0, 0.0, 0.02), np.diag([0.02, 0.012, 0.025]),
                         (((0, 0.2, 0), rotation(np.pi / 2)), ((0, -0.2, 0), rotation(-np.pi / 2))))
    system = SpatialSystem((a, b), box)
    s = system.state((0.5, 0.0, 0.5), rotation(0, 0, 0.2), np.full(6, 0.05))
    tau = (np.ones(7), -np.ones(7))
    q, qd = s.q[0], s.qd[0]
    t_m = per_call_us(lambda: a.mass_matrix(q), 2000)
    t_r = per_call_us(lambda: a.inverse_dynamics(q, qd, qd), 2000)
    t_j = per_call_us(lambda: a.jacobian(q), 2000)
    print(f"one arm, Pinocchio from Python: mass matrix {t_m:6.1f} us, RNEA {t_r:6.1f} us, "
          f"Jacobian {t_j:6.1f} us")
    print(f"reduced dynamics (eq. 9 in 6-D), 7 + 7 joints: "
          f"{per_call_us(lambda: system.reduced_dynamics(s, tau), 300):7.1f} us")
    print(f"constrained (KKT) dynamics, 7 + 7 joints:      "
          f"{per_call_us(lambda: system.constrained_dynamics(s, tau), 300):7.1f} us")
    t_ik = per_call_us(lambda: system.state((0.5, 0.0, 0.5), rotation(0, 0, 0.2)), 20)
    print(f"consistent state from a payload pose (IK):     {t_ik / 1e3:7.2f} ms")
