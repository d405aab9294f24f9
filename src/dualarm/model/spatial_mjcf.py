"""MuJoCo's MJCF of a spatial closed chain (`SpatialSystem`), for independent checks.

Every arm is a chain of bodies built from its Pinocchio model (joint placements,
revolute axes, link inertias), the payload a free body with one site per grasp,
and each grasp a ``weld`` equality constraint between arm k's tool site and the
payload's grasp site (as `dualarm.to_mjcf` does in the plane). MuJoCo solves the
chain with its own constraint solver, so agreement with
`SpatialSystem.reduced_dynamics` is a check by an independent engine.

MuJoCo's free joint: ``qpos = [p, quaternion (w, x, y, z)]``,
``qvel = [v (world), R^T w (body axes)]`` (`mujoco_state`).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .spatial_arm import _pin
from .spatial_chain import SpatialState, SpatialSystem

__all__ = ["spatial_mjcf", "mujoco_state"]

_AXES = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}


def _f(v: float) -> str:
    return repr(float(v))


def _vec(v) -> str:
    return " ".join(_f(x) for x in np.ravel(v))


def _wxyz(R: np.ndarray) -> np.ndarray:
    """``R`` as a unit quaternion ``(w, x, y, z)``, MuJoCo's order (Pinocchio's
    conversion, whose coefficients are ``(x, y, z, w)``)."""
    x, y, z, w = _pin().Quaternion(np.asarray(R, dtype=float)).coeffs()
    return np.array([w, x, y, z])


def _quat(R: np.ndarray) -> str:
    return _vec(_wxyz(R))


def _inertial(mass: float, com, I) -> str:
    I = np.asarray(I, dtype=float)
    full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    return (f'<inertial pos="{_vec(com)}" mass="{_f(mass)}" '
            f'fullinertia="{_vec(full)}"/>')


def spatial_mjcf(system: SpatialSystem, *, timestep: float = 1e-4,
                 solref=(2e-4, 1.0), solimp=(0.9999, 0.9999, 0.001, 0.5, 2.0)) -> str:
    """The MJCF text of ``system`` (RK4 at ``timestep``; weld softness ``solref``,
    ``solimp`` as in `dualarm.to_mjcf`)."""
    lines = ['<mujoco model="dualarm-spatial">',
             f'  <option timestep="{_f(timestep)}" gravity="{_vec(system.gravity)}" '
             'integrator="RK4"/>', "  <worldbody>"]
    for arm in system.arms:
        m = arm.model
        depth = 0
        for j in range(1, m.njoints):
            if m.parents[j] != j - 1:
                raise ParameterError(f"arm '{arm.name}': spatial_mjcf needs a serial chain")
            shortname = m.joints[j].shortname()
            if shortname not in _AXES:
                raise ParameterError(f"arm '{arm.name}': joint '{m.names[j]}' "
                                     f"({shortname}) has no MJCF axis here")
            place = m.jointPlacements[j]
            ind = "    " + "  " * depth
            lines.append(f'{ind}<body name="{arm.name}_{m.names[j]}" '
                         f'pos="{_vec(place.translation)}" quat="{_quat(place.rotation)}">')
            lines.append(f'{ind}  <joint name="{arm.name}_{m.names[j]}" type="hinge" '
                         f'axis="{_vec(_AXES[shortname])}" limited="false"/>')
            inertia = m.inertias[j]
            if inertia.mass > 0:
                lines.append(f"{ind}  " + _inertial(inertia.mass, inertia.lever,
                                                    inertia.inertia))
            depth += 1
        tool = m.frames[m.getFrameId(arm.tool)]
        if tool.parentJoint != m.njoints - 1:
            raise ParameterError(f"arm '{arm.name}': its tool frame is not on its last joint")
        ind = "    " + "  " * depth
        lines.append(f'{ind}<site name="{arm.name}_tool" pos="{_vec(tool.placement.translation)}" '
                     f'quat="{_quat(tool.placement.rotation)}"/>')
        for d in range(depth - 1, -1, -1):
            lines.append("    " + "  " * d + "</body>")
    p = system.payload
    lines.append('    <body name="payload">')
    lines.append('      <freejoint name="payload"/>')
    lines.append("      " + _inertial(p.mass, p.com, p.inertia))
    for k, (r, Rg) in enumerate(p.grasps):
        lines.append(f'      <site name="grasp{k}" pos="{_vec(r)}" quat="{_quat(Rg)}"/>')
    lines += ["    </body>", "  </worldbody>", "  <equality>"]
    sr, si = _vec(solref), _vec(solimp)
    for k, arm in enumerate(system.arms):
        lines.append(f'    <weld site1="{arm.name}_tool" site2="grasp{k}" solref="{sr}" '
                     f'solimp="{si}"/>')
    lines += ["  </equality>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def mujoco_state(system: SpatialSystem, s: SpatialState) -> tuple[np.ndarray, np.ndarray]:
    """``(qpos, qvel)`` of `spatial_mjcf`'s model at state ``s``."""
    qpos = np.concatenate([*s.q, s.p, _wxyz(s.R)])
    qvel = np.concatenate([*s.qd, s.V[:3], s.R.T @ s.V[3:]])
    return qpos, qvel
