"""Planar serial arms with revolute joints: parameters, kinematics, dynamics.

An arm is a frozen dataclass of `Link` parameters and a base pose; every
kinematic and dynamic quantity is a pure function of the arm and the joint
state ``(q, qd, qdd)``, exposed as methods. Conventions are in
``docs/conventions.md``: angles counter-clockwise (rad), joint angles
relative, the absolute angle of link i is ``phi0 + q1 + ... + qi``; wrenches
``(fx, fy, moment)`` in the world frame; SI units.

Equations: the arm part of eq. (1), ``M(q) qdd + g(q, qd) = tau + J^T f``
with the tip Jacobian J of Appendix A ("constraint equations"); ``g`` is
written ``h = C(q, qd) qd`` here (``coriolis_force``), with ``C`` from
Christoffel symbols so that ``dM/dt - 2 C`` is skew-symmetric.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..errors import NonPhysicalParameterWarning, ParameterError, WorkspaceError
from . import kernels as kern
from .checks import finite_float, positive_float, vector

__all__ = ["Link", "Arm"]

InertiaRef = Literal["com", "proximal", "distal"]
ComRef = Literal["proximal", "distal"]

#: Number of samples per relative joint for the construction-time check that
#: M(q) is positive definite over the whole joint space (M does not depend on
#: q1, so an n-link arm is checked on a grid over q2..qn).
PD_GRID_POINTS = 24
#: Above this many links the positive-definiteness check samples randomly.
PD_GRID_MAX_LINKS = 4
PD_RANDOM_SAMPLES = 4096


@dataclass(frozen=True)
class Link:
    """One rigid link of a planar arm.

    Parameters
    ----------
    length : float
        Distance from the link's proximal joint to its distal joint (m), > 0.
    mass : float
        Mass (kg), > 0.
    com : float
        Position of the centre of mass along the link axis (m), measured from
        the end named by `com_from`; signed, positive towards the distal end.
        The paper's Table 1 gives ``-0.25`` for links 1-2 measured from the
        distal joint, and ``0.10`` for link 3 measured from the wrist.
    inertia : float
        Rotational inertia about the axis through the point named by
        `inertia_about` (kg m^2), >= 0.
    inertia_about : {"com", "proximal", "distal"}
        Reference point of `inertia`: the centre of mass, the proximal joint,
        or the distal joint.
    com_from : {"proximal", "distal"}
        End of the link from which `com` is measured.

    Notes
    -----
    A link's dynamics depend on its mass, its c.m. position and its inertia
    about the c.m. (`inertia_com`); the parallel-axis theorem converts the
    given reference, ``I_ref = I_com + mass * d**2``. Whether `inertia_com` is
    non-negative is checked by `Arm` (where the error can name the arm).
    """

    length: float
    mass: float
    com: float
    inertia: float
    inertia_about: InertiaRef = "com"
    com_from: ComRef = "proximal"

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", positive_float(self.length, "Link length", "m"))
        object.__setattr__(self, "mass", positive_float(self.mass, "Link mass", "kg"))
        object.__setattr__(self, "com", finite_float(self.com, "Link com"))
        inertia = finite_float(self.inertia, "Link inertia")
        if inertia < 0.0:
            raise ParameterError(
                f"Link inertia must be >= 0 kg m^2 about its reference point, got {inertia:g}"
            )
        object.__setattr__(self, "inertia", inertia)
        if self.inertia_about not in ("com", "proximal", "distal"):
            raise ParameterError(
                "Link inertia_about must be 'com', 'proximal' or 'distal', "
                f"got {self.inertia_about!r}"
            )
        if self.com_from not in ("proximal", "distal"):
            raise ParameterError(
                f"Link com_from must be 'proximal' or 'distal', got {self.com_from!r}"
            )

    @property
    def com_proximal(self) -> float:
        """Centre of mass measured from the proximal joint (m)."""
        return self.com if self.com_from == "proximal" else self.length + self.com

    @property
    def inertia_com(self) -> float:
        """Inertia about the centre of mass (kg m^2); may be negative."""
        c = self.com_proximal
        if self.inertia_about == "com":
            return self.inertia
        d = c if self.inertia_about == "proximal" else self.length - c
        return self.inertia - self.mass * d * d

    @property
    def inertia_proximal(self) -> float:
        """Inertia about the proximal joint (kg m^2)."""
        c = self.com_proximal
        return self.inertia_com + self.mass * c * c


def _as_vec(value: ArrayLike, n: int, what: str) -> np.ndarray:
    """Contiguous, writeable float64 copy of shape (n,) (one kernel signature)."""
    a = np.array(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {a.shape}")
    return a


@dataclass(frozen=True)
class Arm:
    """A planar serial arm of revolute joints.

    Parameters
    ----------
    links : sequence of Link
        The links, from the base outwards (at least one).
    base : (3,) array_like
        Base pose ``(x0, y0, phi0)`` (m, m, rad): position of joint 1 and the
        direction from which q1 is measured.
    name : str
        Used in every message about this arm (e.g. ``"A"``).
    allow_nonphysical : bool
        Accept links whose inertia about the centre of mass is negative
        (no physical body has one; the paper's Table 1 read literally does,
        paper notes item 7). A `NonPhysicalParameterWarning` says so. M(q) must
        still be positive definite over the joint space.
    torque_limit : float or sequence of float, optional
        Actuator torque limits (N m, > 0; ``inf``: none): one for every joint or
        one per joint. The plant saturates torques beyond them
        (`dualarm.model.chain.reduced_dynamics_into`), and the force distribution
        keeps within them (`dualarm.control.bounded`). Default: no limits.

    Raises
    ------
    ParameterError
        Naming the arm and link: a negative inertia about the c.m. without
        `allow_nonphysical`, or a mass matrix that is not positive definite
        somewhere in the joint space.
    """

    links: tuple[Link, ...]
    base: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "arm"
    allow_nonphysical: bool = False
    torque_limit: float | tuple[float, ...] | None = None
    _arrays: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        links = tuple(self.links)
        if len(links) < 1:
            raise ParameterError(f"arm '{self.name}': needs at least one link")
        for i, link in enumerate(links):
            if not isinstance(link, Link):
                raise ParameterError(
                    f"arm '{self.name}', link {i + 1}: expected a Link, got {type(link).__name__}"
                )
        object.__setattr__(self, "links", links)
        base = vector(self.base, 3, f"arm '{self.name}': base (x0, y0, phi0)")
        object.__setattr__(self, "base", tuple(float(v) for v in base))
        bad = [(i, lk) for i, lk in enumerate(links) if lk.inertia_com < 0.0]
        if bad:
            details = "; ".join(
                f"link {i + 1}: {lk.inertia:g} kg m^2 about its {lk.inertia_about} "
                f"point gives {lk.inertia_com:.6g} kg m^2 about its centre of mass"
                for i, lk in bad
            )
            if not self.allow_nonphysical:
                raise ParameterError(
                    f"arm '{self.name}': inertia about the centre of mass must be >= 0 "
                    f"({details}). "
                    "Check the inertia's reference point (inertia_about) and the c.m. position, "
                    "or pass allow_nonphysical=True to accept it knowingly"
                )
            warnings.warn(
                f"arm '{self.name}' accepted with non-physical link inertia ({details}); "
                "allow_nonphysical=True",
                NonPhysicalParameterWarning,
                stacklevel=3,
            )
        if self.torque_limit is not None:
            lim = np.array(self.torque_limit, dtype=float).reshape(-1)
            if lim.size == 1:
                lim = np.full(len(links), lim[0])
            if lim.size != len(links) or np.any(np.isnan(lim)) or not np.all(lim > 0):
                raise ParameterError(
                    f"arm '{self.name}': torque_limit must be one positive number (N m) or "
                    f"one per joint ({len(links)}), got {np.asarray(self.torque_limit).tolist()}")
            object.__setattr__(self, "torque_limit",
                               None if np.all(np.isinf(lim)) else tuple(float(v) for v in lim))
        L = np.array([lk.length for lk in links])
        m = np.array([lk.mass for lk in links])
        c = np.array([lk.com_proximal for lk in links])
        Ic = np.array([lk.inertia_com for lk in links])
        object.__setattr__(self, "_arrays", (L, m, c, Ic, base.copy()))
        self._check_positive_definite()

    # ------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of links (and joints)."""
        return len(self.links)

    @property
    def lengths(self) -> np.ndarray:
        """Link lengths, shape (n,) (m)."""
        return self._arrays[0].copy()

    @property
    def torque_limits(self) -> np.ndarray:
        """Actuator torque limits, shape (n,) (N m; ``inf`` where there is none)."""
        if self.torque_limit is None:
            return np.full(self.n, np.inf)
        return np.array(self.torque_limit)

    @property
    def reach(self) -> float:
        """Sum of link lengths (m): no tip point lies farther from the base."""
        return float(self._arrays[0].sum())

    def _check_positive_definite(self) -> None:
        L, m, c, Ic, base = self._arrays
        lam_min, q_worst, scale = _pd_scan(tuple(L), tuple(m), tuple(c), tuple(Ic), tuple(base))
        if not lam_min > 1e-12 * scale:
            q = np.round(q_worst, 4).tolist()
            raise ParameterError(
                f"arm '{self.name}': the mass matrix M(q) is not positive definite "
                f"(smallest eigenvalue {lam_min:.3g} kg m^2 at q = {q} rad). "
                "Its link masses and inertias do not describe a body that can move: "
                "check the inertias and their reference points"
            )

    # ------------------------------------------------------------------
    # kinematics
    def forward_kinematics(self, q: ArrayLike) -> np.ndarray:
        """Tip pose ``(x, y, phi)``, shape (3,) (Appendix A, x_eff)."""
        L, _, _, _, base = self._arrays
        return kern.arm_tip(L, base, _as_vec(q, self.n, "q"))

    def joint_positions(self, q: ArrayLike) -> np.ndarray:
        """Positions of the base, every joint and the tip, shape (n+1, 2)."""
        L, _, _, _, base = self._arrays
        return kern.arm_points(L, base, _as_vec(q, self.n, "q"))[0]

    def com_positions(self, q: ArrayLike) -> np.ndarray:
        """Positions of every link's centre of mass, shape (n, 2)."""
        L, _, c, _, base = self._arrays
        return kern._com_points(L, c, base, _as_vec(q, self.n, "q"))[1]

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """Tip Jacobian ``J = d(x, y, phi)/dq``, shape (3, n) (Appendix A)."""
        L, _, _, _, base = self._arrays
        return kern.arm_jacobian(L, base, _as_vec(q, self.n, "q"))

    def jdot_qd(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Tip bias acceleration ``Jdot(q, qd) qd``, shape (3,)."""
        L, _, _, _, base = self._arrays
        return kern.arm_jdot_qd(L, base, _as_vec(q, self.n, "q"), _as_vec(qd, self.n, "qd"))

    # ------------------------------------------------------------------
    # dynamics
    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """Joint-space mass matrix ``M(q)``, shape (n, n) (eq. 1)."""
        L, m, c, Ic, base = self._arrays
        return kern.arm_mass_matrix(L, m, c, Ic, base, _as_vec(q, self.n, "q"))

    def mass_matrix_derivative(self, q: ArrayLike) -> np.ndarray:
        """Partial derivatives ``D[l] = dM/dq_l``, shape (n, n, n)."""
        L, m, c, Ic, base = self._arrays
        return kern.arm_mass_matrix_derivative(L, m, c, Ic, base, _as_vec(q, self.n, "q"))

    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Coriolis/centripetal matrix ``C(q, qd)``, shape (n, n).

        Christoffel symbols of the first kind: ``C qd`` is the paper's ``g``
        and ``dM/dt - 2 C`` is skew-symmetric.
        """
        L, m, c, Ic, base = self._arrays
        return kern.arm_coriolis_matrix(
            L, m, c, Ic, base, _as_vec(q, self.n, "q"), _as_vec(qd, self.n, "qd")
        )

    def coriolis_force(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Coriolis/centripetal joint force ``h = C(q, qd) qd``, shape (n,).

        The paper's ``g`` in eq. (1) (the motion is horizontal: no gravity).
        """
        L, m, c, Ic, base = self._arrays
        return kern.arm_coriolis_force(
            L, m, c, Ic, base, _as_vec(q, self.n, "q"), _as_vec(qd, self.n, "qd")
        )

    def kinetic_energy(self, q: ArrayLike, qd: ArrayLike) -> float:
        """Kinetic energy ``1/2 qd^T M(q) qd`` (J)."""
        qd = _as_vec(qd, self.n, "qd")
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def forward_dynamics(
        self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, f_tip: ArrayLike | None = None
    ) -> np.ndarray:
        """Joint accelerations of the free arm, eq. (1) solved for ``qdd``.

        Parameters
        ----------
        q, qd, tau : array_like, shape (n,)
            Joint angles (rad), rates (rad/s) and torques (N m).
        f_tip : array_like, shape (3,), optional
            Wrench ``(fx, fy, moment)`` applied to the tip (N, N, N m).

        Returns
        -------
        qdd : ndarray, shape (n,)
        """
        tau = _as_vec(tau, self.n, "tau")
        rhs = tau - self.coriolis_force(q, qd)
        if f_tip is not None:
            rhs = rhs + self.jacobian(q).T @ _as_vec(f_tip, 3, "f_tip")
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def inverse_dynamics(
        self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, f_tip: ArrayLike | None = None
    ) -> np.ndarray:
        """Joint torques for a motion, by recursive Newton-Euler.

        Solves eq. (1) for ``tau = M qdd + g - J^T f_tip``. This is an
        independent algorithm (link-by-link force and moment balance), not a
        product of `mass_matrix` and `coriolis_force`; the tests compare them.

        Parameters
        ----------
        q, qd, qdd : array_like, shape (n,)
        f_tip : array_like, shape (3,), optional
            Wrench ``(fx, fy, moment)`` applied to the tip by the environment.

        Returns
        -------
        tau : ndarray, shape (n,)
        """
        n = self.n
        q = _as_vec(q, n, "q")
        qd = _as_vec(qd, n, "qd")
        qdd = _as_vec(qdd, n, "qdd")
        f = np.zeros(3) if f_tip is None else _as_vec(f_tip, 3, "f_tip")
        L, m, c, Ic, base = self._arrays
        # forward pass: link rates, accelerations, joint and c.m. accelerations
        phi = base[2] + np.cumsum(q)
        w = np.cumsum(qd)
        al = np.cumsum(qdd)
        P = np.empty((n + 1, 2))
        P[0] = base[:2]
        a_joint = np.zeros(2)  # acceleration of the proximal joint of link i
        a_com = np.empty((n, 2))
        for i in range(n):
            e = np.array([math.cos(phi[i]), math.sin(phi[i])])
            en = np.array([-e[1], e[0]])
            P[i + 1] = P[i] + L[i] * e
            a_com[i] = a_joint + c[i] * (al[i] * en - w[i] ** 2 * e)
            a_joint = a_joint + L[i] * (al[i] * en - w[i] ** 2 * e)
        # backward pass: force F and moment N exerted on link i by link i-1
        F_next = -f[:2]  # force link n exerts on "the environment"
        N_next = -f[2]
        tau = np.empty(n)
        for i in range(n - 1, -1, -1):
            e = np.array([math.cos(phi[i]), math.sin(phi[i])])
            G = P[i] + c[i] * e
            F = m[i] * a_com[i] + F_next
            r_in = P[i] - G
            r_out = P[i + 1] - G
            N = (
                Ic[i] * al[i]
                + N_next
                - (r_in[0] * F[1] - r_in[1] * F[0])
                + (r_out[0] * F_next[1] - r_out[1] * F_next[0])
            )
            tau[i] = N
            F_next, N_next = F, N
        return tau

    # ------------------------------------------------------------------
    # inverse kinematics
    def inverse_kinematics(
        self,
        pose: ArrayLike,
        *,
        elbow: int = 1,
        seed: ArrayLike | None = None,
        tol: float = 1e-12,
        max_iter: int = 200,
    ) -> np.ndarray:
        """Joint angles that put the tip at ``pose = (x, y, phi)``.

        Parameters
        ----------
        pose : array_like, shape (3,)
            Tip pose (m, m, rad).
        elbow : {+1, -1}
            3-link arms: the branch, the sign of ``sin q2``. Ignored otherwise.
        seed : array_like, shape (n,), optional
            Arms with more than 3 links: the numerical solution is sought near
            this configuration (damped least squares from the seed). Required
            for them; ignored for 3-link arms.
        tol, max_iter
            Pose residual tolerance and iteration limit of the numerical IK.

        Returns
        -------
        q : ndarray, shape (n,)
            For 3-link arms q1 and q3 are wrapped to (-pi, pi].

        Raises
        ------
        WorkspaceError
            Naming the arm, the pose and how far out of reach it is.
        """
        pose = _as_vec(pose, 3, "pose")
        if elbow not in (1, -1):
            raise ValueError(f"elbow must be +1 or -1, got {elbow!r}")
        L, _, _, _, base = self._arrays
        if self.n < 3:
            raise WorkspaceError(
                f"arm '{self.name}' has {self.n} link(s): a planar pose (x, y, phi) "
                "needs at least 3 joints to be reached in general",
                arm=self.name,
                pose=pose,
            )
        if self.n == 3:
            q, status, excess, _ = kern.ik3(L, base, pose, float(elbow))
            if status != kern.STATUS_OK:
                raise self._reach_error(pose, status, excess)
            return q
        if seed is None:
            raise ValueError(
                f"arm '{self.name}' has {self.n} links (redundant): give a seed "
                "configuration for the numerical inverse kinematics"
            )
        return self._ik_numerical(pose, _as_vec(seed, self.n, "seed"), tol, max_iter)

    def _reach_error(self, pose: np.ndarray, status: int, excess: float) -> WorkspaceError:
        L, _, _, _, base = self._arrays
        where = "beyond the outer" if status == kern.STATUS_OUT_OF_REACH else "inside the inner"
        return WorkspaceError(
            f"arm '{self.name}' cannot reach tip pose (x, y, phi) = "
            f"({pose[0]:.6g} m, {pose[1]:.6g} m, {pose[2]:.6g} rad): its wrist point lies "
            f"{excess:.4g} m {where} boundary of the annulus its links 1-2 reach "
            f"(radii {abs(L[-3] - L[-2]):.4g} m and {L[-3] + L[-2]:.4g} m). "
            "Move the pose (or the base) so that the wrist is within reach",
            arm=self.name,
            pose=pose,
            excess=excess,
        )

    def _ik_numerical(self, pose, seed, tol, max_iter) -> np.ndarray:
        q = seed.copy()
        mu = 1e-3
        err = np.inf
        for _ in range(max_iter):
            r = pose - self.forward_kinematics(q)
            r[2] = math.atan2(math.sin(r[2]), math.cos(r[2]))
            err = float(np.linalg.norm(r))
            if err < tol:
                return q
            J = self.jacobian(q)
            dq = J.T @ np.linalg.solve(J @ J.T + mu**2 * np.eye(3), r)
            q = q + dq
        raise WorkspaceError(
            f"arm '{self.name}': numerical inverse kinematics from the seed "
            f"{np.round(seed, 4).tolist()} did not reach tip pose ({pose[0]:.6g} m, "
            f"{pose[1]:.6g} m, {pose[2]:.6g} rad); residual {err:.3g} after {max_iter} "
            f"iterations (the arm reaches {self.reach:.4g} m from its base). "
            "Try a seed closer to the pose, or a pose within reach",
            arm=self.name,
            pose=pose,
            excess=err,
        )


@functools.lru_cache(maxsize=256)
def _pd_scan(L, m, c, Ic, base) -> tuple[float, tuple, float]:
    """Smallest eigenvalue of M(q) over a joint-space scan, where it occurs, and the
    scale of M (a pure function of the link arrays, memoised: sweeps build the same
    arm many times)."""
    L, m, c, Ic, base = (np.array(v, dtype=float) for v in (L, m, c, Ic, base))
    n = L.size
    rng = np.random.default_rng(0)
    if n == 1:
        samples = np.zeros((1, 1))
    elif n <= PD_GRID_MAX_LINKS:
        axes = [np.linspace(-np.pi, np.pi, PD_GRID_POINTS, endpoint=False)] * (n - 1)
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, n - 1)
        samples = np.hstack([np.zeros((grid.shape[0], 1)), grid])
    else:
        samples = rng.uniform(-np.pi, np.pi, size=(PD_RANDOM_SAMPLES, n))
    Ms = np.stack([kern.arm_mass_matrix(L, m, c, Ic, base, np.ascontiguousarray(q))
                   for q in samples])
    lams = np.linalg.eigvalsh(Ms)[:, 0]
    worst = int(np.argmin(lams))
    # relative threshold: an eigenvalue that is zero to rounding is not PD
    scale = float(np.max(np.abs(np.linalg.eigvalsh(
        kern.arm_mass_matrix(L, m, c, Ic, base, np.zeros(n))))))
    return float(lams[worst]), tuple(samples[worst].tolist()), scale
