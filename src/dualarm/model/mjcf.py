"""Export a cooperative system as a MuJoCo MJCF model (an XML string).

The model is planar in MuJoCo's 3-D world: every arm joint is a hinge about
z; the payload has two slides (x, y) and a hinge (theta), so MuJoCo's
``qpos`` is ``[q_arm1, ..., q_armK, x, y, theta]``, the same coordinates as
dualarm's. Each grasp is a ``weld`` equality constraint between a site at the
arm's tip and a site at the grasp frame on the payload: the closed loop is
MuJoCo's, solved by its own constraint solver. Gravity and contacts are off.

MuJoCo needs positive inertias about the centre of mass: build the
physically equivalent arm first (`dualarm.physically_equivalent_arm`) for
parameters such as the paper's literal Table 1. Generating the XML needs no
MuJoCo; loading it does (``pip install dualarm[test]``).
"""

from __future__ import annotations

import math

from ..errors import ParameterError
from .arm import Arm
from .system import CooperativeSystem

__all__ = ["to_mjcf"]

def _f(v: float) -> str:
    return repr(float(v))


def _arm_xml(arm: Arm, indent: str) -> list[str]:
    lines = []
    x0, y0, phi0 = arm.base
    pad = indent
    for i, link in enumerate(arm.links):
        if i == 0:
            pos = f"{_f(x0)} {_f(y0)} 0"
            rot = f' euler="0 0 {_f(phi0)}"'
        else:
            pos = f"{_f(arm.links[i - 1].length)} 0 0"
            rot = ""
        # every motion is a rotation about z: the x and y moments never enter the
        # dynamics; MuJoCo only needs a valid 3-D inertia, so all three are I_zz
        izz = link.inertia_com
        if not izz > 0:
            raise ParameterError(
                f"arm '{arm.name}', link {i + 1}: MuJoCo needs a positive inertia about the "
                f"centre of mass, got {izz:.6g} kg m^2; export "
                "dualarm.physically_equivalent_arm(arm) instead"
            )
        lines += [
            f'{pad}<body name="{arm.name}_link{i + 1}" pos="{pos}"{rot}>',
            f'{pad}  <joint name="{arm.name}_q{i + 1}" type="hinge" axis="0 0 1"/>',
            f'{pad}  <inertial pos="{_f(link.com_proximal)} 0 0" mass="{_f(link.mass)}" '
            f'diaginertia="{_f(izz)} {_f(izz)} {_f(izz)}"/>',
        ]
        pad += "  "
    lines.append(f'{pad}<site name="{arm.name}_tip" pos="{_f(arm.links[-1].length)} 0 0"/>')
    for _ in arm.links:
        pad = pad[:-2]
        lines.append(f"{pad}</body>")
    return lines


def to_mjcf(
    system: CooperativeSystem,
    *,
    timestep: float = 1e-4,
    solref: tuple[float, float] = (2e-4, 1.0),
    solimp: tuple[float, float, float, float, float] = (0.9999, 0.9999, 0.001, 0.5, 2.0),
    actuators: bool = False,
) -> str:
    """MJCF text of the closed chain.

    Parameters
    ----------
    system : CooperativeSystem
        Every link and the payload must have positive inertia about the c.m.
    timestep : float
        MuJoCo's ``option/timestep`` (s).
    solref, solimp
        Softness of the weld constraints (MuJoCo's constraint model): the
        defaults make them as stiff as MuJoCo allows at this time step.
    actuators : bool
        Also a torque motor on every arm joint (``<arm>_q<i>_motor``, gear 1,
        its control range the arm's `Arm.torque_limit` where it has one), and a
        position and a velocity sensor (``<arm>_q<i>_pos``, ``<arm>_q<i>_vel``):
        what a controller drives (`dualarm.sim.mujoco_plant`).

    Returns
    -------
    str
        The XML. Joint names are ``<arm>_q<i>`` and ``payload_x``,
        ``payload_y``, ``payload_theta``.
    """
    pay = system.payload
    i_com = pay.inertia_com
    if not i_com > 0:
        raise ParameterError(
            f"payload: MuJoCo needs a positive inertia about the centre of mass, got {i_com:.6g}"
        )
    lines = [
        '<mujoco model="dualarm">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_f(timestep)}" gravity="0 0 0" integrator="RK4" '
        'solver="Newton" iterations="200" tolerance="1e-15">',
        '    <flag contact="disable" gravity="disable" warmstart="enable"/>',
        "  </option>",
        "  <worldbody>",
    ]
    for arm in system.arms:
        lines += _arm_xml(arm, "    ")
    cx, cy = pay.com
    lines += [
        '    <body name="payload" pos="0 0 0">',
        '      <joint name="payload_x" type="slide" axis="1 0 0"/>',
        '      <joint name="payload_y" type="slide" axis="0 1 0"/>',
        '      <joint name="payload_theta" type="hinge" axis="0 0 1"/>',
        f'      <inertial pos="{_f(cx)} {_f(cy)} 0" mass="{_f(pay.mass)}" '
        f'diaginertia="{_f(i_com)} {_f(i_com)} {_f(i_com)}"/>',
    ]
    for arm, g in zip(system.arms, pay.grasps, strict=False):
        q = f"{_f(math.cos(g.angle / 2))} 0 0 {_f(math.sin(g.angle / 2))}"
        lines.append(
            f'      <site name="{arm.name}_grasp" pos="{_f(g.x)} {_f(g.y)} 0" quat="{q}"/>')
    lines += ["    </body>", "  </worldbody>", "  <equality>"]
    sr = " ".join(_f(v) for v in solref)
    si = " ".join(_f(v) for v in solimp)
    for arm in system.arms:
        lines.append(
            f'    <weld site1="{arm.name}_tip" site2="{arm.name}_grasp" '
            f'solref="{sr}" solimp="{si}"/>'
        )
    lines.append("  </equality>")
    if actuators:
        lines.append("  <actuator>")
        for arm in system.arms:
            for i, u in enumerate(arm.torque_limits):
                rng = f' ctrllimited="true" ctrlrange="{_f(-u)} {_f(u)}"' if math.isfinite(u) \
                    else ""
                lines.append(f'    <motor name="{arm.name}_q{i + 1}_motor" '
                             f'joint="{arm.name}_q{i + 1}" gear="1"{rng}/>')
        lines += ["  </actuator>", "  <sensor>"]
        for arm in system.arms:
            for i in range(arm.n):
                lines.append(f'    <jointpos name="{arm.name}_q{i + 1}_pos" '
                             f'joint="{arm.name}_q{i + 1}"/>')
        for arm in system.arms:
            for i in range(arm.n):
                lines.append(f'    <jointvel name="{arm.name}_q{i + 1}_vel" '
                             f'joint="{arm.name}_q{i + 1}"/>')
        lines.append("  </sensor>")
    lines += ["</mujoco>", ""]
    return "\n".join(lines)
