"""The paper's system (section 5, Table 1; paper notes items 7, 9, 10).

Two identical 3-link arms, bases at (0, +0.5) (arm A) and (0, -0.5) (arm B),
holding a payload at body-frame points (0, +0.5) and (0, -0.5) (l_e = 0.5),
elbows pointing away from each other (arm A q2 < 0, arm B q2 > 0).
"""

from __future__ import annotations

import warnings
from typing import Literal

from ..errors import NonPhysicalParameterWarning
from .arm import Arm, Link
from .payload import Grasp, Payload
from .system import CooperativeSystem

__all__ = [
    "TABLE_1",
    "PAPER_START",
    "PAPER_GOAL",
    "PAPER_GAMMA",
    "paper_links",
    "paper_arms",
    "paper_payload",
    "paper_system",
]

#: Table 1, one row per link: length (m), mass (kg), c.m. (m), inertia (kg m^2).
#: The c.m. of links 1-2 is measured from the distal joint (negative), that of
#: link 3 from the wrist; link 3's inertia is about the wrist.
TABLE_1 = (
    (0.5, 1.0, -0.25, 0.05),
    (0.5, 1.0, -0.25, 0.05),
    (0.1, 0.2, 0.10, 0.01),
)
#: Payload pose at the start and the end of the paper's trajectory (m, m, rad).
PAPER_START = (0.60, 0.20, 0.35)
PAPER_GOAL = (0.80, -0.20, -0.35)
#: Baseline (1:1) payload: mass (kg) and inertia about its centre (kg m^2).
PAPER_PAYLOAD_MASS = 1.0
PAPER_PAYLOAD_INERTIA = 0.2
#: Half-length of the payload l_e and base offset from the x-axis (m).
PAPER_LE = 0.5
PAPER_BASE_Y = 0.5
#: Duration of the trajectory (s), control bandwidth lambda (rad/s) and the
#: payload/arm mass ratios 1:5, 1:1, 5:1 of section 5.
PAPER_DURATION = 5.0
PAPER_LAMBDA = 5.0
PAPER_RATIOS = (0.2, 1.0, 5.0)
#: The baseline (1:1) adaptation gain matrix, diagonal (section 5; the law uses its
#: inverse, paper notes item 8).
PAPER_GAMMA = (0.001, 0.005, 0.001, 0.001)

InertiaReading = Literal["distal", "com"]

_LITERAL_NOTE = (
    "paper preset: Table 1 read literally (inertia of links 1-2 about their distal joint, "
    "the default, paper notes item 7) gives those links an inertia about their centre of mass "
    "of 0.05 - 1.0 * 0.25^2 = -0.0125 kg m^2, which no physical body has. It is accepted "
    "(allow_nonphysical=True) to reproduce the paper: the arm dynamics depend only on the "
    "Appendix A parameters p1..p5, M(q) stays positive definite, and "
    "dualarm.physically_equivalent_arm finds a physical arm with the same dynamics. "
    "Use inertia_about='com' for the physically valid reading"
)


def paper_links(inertia_about: InertiaReading = "distal") -> tuple[Link, Link, Link]:
    """Table 1 links.

    Parameters
    ----------
    inertia_about : {"distal", "com"}
        Reference point of the 0.05 kg m^2 inertia of links 1-2: ``"distal"``
        is the paper's text (literal, non-physical), ``"com"`` the physically
        valid alternative. Link 3's 0.01 kg m^2 is about the wrist in both.
    """
    if inertia_about not in ("distal", "com"):
        raise ValueError(f"inertia_about must be 'distal' or 'com', got {inertia_about!r}")
    (l1, m1, x1, i1), (l2, m2, x2, i2), (l3, m3, x3, i3) = TABLE_1
    return (
        Link(l1, m1, x1, i1, inertia_about=inertia_about, com_from="distal"),
        Link(l2, m2, x2, i2, inertia_about=inertia_about, com_from="distal"),
        Link(l3, m3, x3, i3, inertia_about="proximal", com_from="proximal"),
    )


def _build_arms(inertia_about: InertiaReading) -> tuple[Arm, Arm]:
    links = paper_links(inertia_about)
    literal = inertia_about == "distal"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        return (
            Arm(links, base=(0.0, PAPER_BASE_Y, 0.0), name="A", allow_nonphysical=literal),
            Arm(links, base=(0.0, -PAPER_BASE_Y, 0.0), name="B", allow_nonphysical=literal),
        )


def paper_arms(inertia_about: InertiaReading = "distal") -> tuple[Arm, Arm]:
    """Arms A and B of the paper (bases at (0, +0.5) and (0, -0.5)).

    Under the literal reading a single `NonPhysicalParameterWarning` says what
    was accepted and why.
    """
    arms = _build_arms(inertia_about)
    if inertia_about == "distal":
        warnings.warn(_LITERAL_NOTE, NonPhysicalParameterWarning, stacklevel=2)
    return arms


def paper_payload(ratio: float = 1.0) -> Payload:
    """The payload at a payload/arm mass ratio (paper notes item 9).

    Mass ``ratio * 1.0`` kg and inertia ``ratio * 0.2`` kg m^2 about its
    centre; c.m. at the centre; grasps at (0, +0.5) (arm A) and (0, -0.5)
    (arm B). The paper's cases: ratio 0.2 (1:5), 1 (1:1), 5 (5:1).
    """
    ratio = float(ratio)
    if not ratio > 0:
        raise ValueError(f"ratio must be > 0, got {ratio}")
    return Payload(
        mass=PAPER_PAYLOAD_MASS * ratio,
        inertia=PAPER_PAYLOAD_INERTIA * ratio,
        com=(0.0, 0.0),
        grasps=(Grasp(0.0, PAPER_LE), Grasp(0.0, -PAPER_LE)),
    )


def paper_system(
    ratio: float = 1.0,
    *,
    inertia_about: InertiaReading = "distal",
    elbows: tuple[int, int] = (-1, 1),
) -> CooperativeSystem:
    """The paper's dual-arm system.

    Parameters
    ----------
    ratio : float
        Payload/arm mass (and inertia) ratio; 1 is the baseline.
    inertia_about : {"distal", "com"}
        Reading of Table 1's link 1-2 inertia (paper notes item 7).
    elbows : (int, int)
        Elbow branches of arms A and B (sign of sin q2); the paper's
        configuration is (-1, +1) (paper notes item 10).
    """
    A, B = _build_arms(inertia_about)
    if inertia_about == "distal":
        warnings.warn(_LITERAL_NOTE, NonPhysicalParameterWarning, stacklevel=2)
    return CooperativeSystem((A, B), paper_payload(ratio), elbows)
