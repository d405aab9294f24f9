"""The payload: a planar rigid body grasped rigidly by every arm.

Payload coordinates are ``x_e = (x, y, theta)``: the position of the
payload's reference point (the paper's geometric centre) and its angle. The
body frame is parallel to the world frame when ``theta = 0``.

Equations (Appendix A, "payload equations of motion"):
``M_e(theta) xdd_e + g_e = f_e`` with ``g_e = C_e(theta, thetadot) xd_e`` and
parameters ``p_e = [m_e, I_e, m_e x_cme, m_e y_cme]``. Grasp maps: arm k's
tip frame is the payload frame composed with grasp k, so its pose is
``(x + R(theta) g_k, theta + alpha_k)`` and ``J_ek = d(tip_k)/d(x_e)``
(erratum 2: derived from the geometry; the printed J_ea, J_eb have the
opposite sign in their third column).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..errors import NonPhysicalParameterWarning, ParameterError
from . import kernels as kern
from .checks import finite_float, positive_float, vector

__all__ = ["Grasp", "Payload"]


@dataclass(frozen=True)
class Grasp:
    """Where and how an arm holds the payload, in the payload's body frame.

    Parameters
    ----------
    x, y : float
        Grasp point in the payload body frame (m). The paper: arm A at
        ``(0, +l_e)``, arm B at ``(0, -l_e)``, ``l_e = 0.5``.
    angle : float
        Tip orientation relative to the payload (rad): the arm's tip angle is
        ``theta + angle``. The paper uses 0 for both arms.
    """

    x: float
    y: float
    angle: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "angle"):
            object.__setattr__(self, name, finite_float(getattr(self, name), f"Grasp {name}"))

    def as_array(self) -> np.ndarray:
        """``(x, y, angle)``, shape (3,)."""
        return np.array([self.x, self.y, self.angle])


def _theta(value) -> float:
    return finite_float(value, "theta")


@dataclass(frozen=True)
class Payload:
    """A rigid planar payload.

    Parameters
    ----------
    mass : float
        Mass m_e (kg), > 0.
    inertia : float
        Rotational inertia about the payload's reference point (kg m^2),
        the point whose position is (x, y). The paper: about the geometric
        centre.
    com : (2,) array_like
        Centre of mass ``(x_cme, y_cme)`` in the body frame (m).
    grasps : sequence of Grasp
        One grasp frame per arm, in the order of the system's arms.
    allow_nonphysical : bool
        Accept an inertia about the centre of mass below zero
        (``inertia - mass * |com|^2 < 0``), with a warning.
    """

    mass: float
    inertia: float
    com: tuple[float, float] = (0.0, 0.0)
    grasps: tuple[Grasp, ...] = ()
    allow_nonphysical: bool = False
    _pe: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", positive_float(self.mass, "payload mass", "kg"))
        inertia = finite_float(self.inertia, "payload inertia")
        com = vector(self.com, 2, "payload com (x_cme, y_cme)")
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "com", (float(com[0]), float(com[1])))
        grasps = tuple(self.grasps)
        for k, g in enumerate(grasps):
            if not isinstance(g, Grasp):
                raise ParameterError(
                    f"payload grasp {k + 1}: expected a Grasp, got {type(g).__name__}"
                )
        object.__setattr__(self, "grasps", grasps)
        i_com = self.inertia_com
        if i_com < 0.0:
            msg = (
                f"payload: inertia about the centre of mass is {i_com:.6g} kg m^2 "
                f"(inertia {inertia:g} kg m^2 about the reference point minus mass * |com|^2 "
                f"= {self.mass * float(com @ com):.6g})"
            )
            if not self.allow_nonphysical:
                raise ParameterError(
                    msg + "; it must be >= 0. Check the inertia's reference point and the "
                    "c.m. offset, or pass allow_nonphysical=True to accept it knowingly"
                )
            warnings.warn(msg + "; allow_nonphysical=True", NonPhysicalParameterWarning,
                          stacklevel=3)
        pe = np.array([self.mass, inertia, self.mass * com[0], self.mass * com[1]])
        object.__setattr__(self, "_pe", pe)

    @property
    def inertia_com(self) -> float:
        """Inertia about the centre of mass (kg m^2)."""
        cx, cy = self.com
        return self.inertia - self.mass * (cx * cx + cy * cy)

    @property
    def parameters(self) -> np.ndarray:
        """``p_e = [m_e, I_e, m_e x_cme, m_e y_cme]``, shape (4,) (Appendix A)."""
        return self._pe.copy()

    # ------------------------------------------------------------------
    def mass_matrix(self, theta: float) -> np.ndarray:
        """``M_e(theta)``, shape (3, 3) (Appendix A)."""
        return kern.payload_mass_matrix(self._pe, _theta(theta))

    def coriolis_matrix(self, theta: float, thetadot: float) -> np.ndarray:
        """``C_e(theta, thetadot)``, shape (3, 3) (Appendix A).

        Only its third column is non-zero; ``dM_e/dt - 2 C_e`` is
        skew-symmetric.
        """
        return coriolis_matrix_e(self._pe, _theta(theta), finite_float(thetadot, "thetadot"))

    def coriolis_force(self, theta: float, thetadot: float) -> np.ndarray:
        """``g_e = C_e xd_e``, shape (3,) (Appendix A)."""
        return kern.payload_coriolis_force(
            self._pe, _theta(theta), finite_float(thetadot, "thetadot"))

    # ------------------------------------------------------------------
    def grasp_pose(self, k: int, x_e: ArrayLike) -> np.ndarray:
        """Tip pose ``(x, y, phi)`` that grasp ``k`` demands at payload pose ``x_e``."""
        return kern.grasp_pose(self.grasps[k].as_array(), vector(x_e, 3, "x_e"))

    def grasp_jacobian(self, k: int, theta: float) -> np.ndarray:
        """``J_ek = d(tip_k)/d(x_e)``, shape (3, 3) (erratum 2)."""
        return kern.grasp_jacobian(self.grasps[k].as_array(), _theta(theta))

    def grasp_jdot_xd(self, k: int, theta: float, thetadot: float) -> np.ndarray:
        """Grasp bias acceleration ``Jdot_ek xd_e``, shape (3,)."""
        return kern.grasp_jdot_xd(
            self.grasps[k].as_array(), _theta(theta), finite_float(thetadot, "thetadot")
        )


def mass_matrix_e(p_e: ArrayLike, theta: float) -> np.ndarray:
    """``M_e`` as a function of any parameter vector ``p_e`` (4,) (Appendix A)."""
    return kern.payload_mass_matrix(np.asarray(p_e, dtype=float), float(theta))


def coriolis_matrix_e(p_e: ArrayLike, theta: float, thetadot: float) -> np.ndarray:
    """``C_e`` as a function of any parameter vector ``p_e`` (4,) (Appendix A)."""
    p = np.asarray(p_e, dtype=float)
    s, c = math.sin(theta), math.cos(theta)
    C = np.zeros((3, 3))
    C[0, 2] = (-p[2] * c + p[3] * s) * thetadot
    C[1, 2] = (-p[2] * s - p[3] * c) * thetadot
    return C
