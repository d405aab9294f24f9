"""The adaptive controllers: the paper's reduced-order tracker and a full-order rival.

Slotine-Li errors in payload coordinates (erratum 5)::

    x~ = x_e - x_ed,  dx_r = dx_ed - lam x~,  ddx_r = ddx_ed - lam (dx_e - dx_ed),
    s = dx_e - dx_r

Both are `CompiledController` s: their laws are compiled kernels
(`dualarm.control.dispatch.reduced_order_law`, ``full_order_law``) described by a
`LawRecord`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SingularityError
from ..model import closed_form
from ..model.presets import PAPER_GAMMA, PAPER_LAMBDA
from ..model.system import CooperativeSystem, CoopState
from . import kernels as ck
from .base import CompiledController
from .distribution import LeastSquares, Rule
from .law import Law, LawRecord, law_record

__all__ = [
    "ReducedOrderAdaptive",
    "FullOrderAdaptive",
    "PAPER_GAMMA",
    "check_lambda",
    "positive_vector",
]



def positive_vector(value, size: int, what: str) -> np.ndarray:
    """``value`` as a float array of ``size`` entries, all finite and > 0, or ValueError."""
    g = np.array(value, dtype=float).reshape(-1)
    if g.shape != (size,):
        raise ValueError(f"{what} must have {size} entries, got {g.size}")
    if not (np.all(np.isfinite(g)) and np.all(g > 0)):
        raise ValueError(f"{what} entries must all be > 0, got {g.tolist()}")
    return g


def check_lambda(lam) -> float:
    """The control bandwidth as a float > 0 (rad/s), or ValueError."""
    lam = float(lam)
    if not (lam > 0 and np.isfinite(lam)):
        raise ValueError(f"lam (control bandwidth) must be > 0 rad/s, got {lam}")
    return lam


@dataclass(frozen=True)
class ReducedOrderAdaptive(CompiledController):
    """The paper's reduced-order adaptive tracker (eqs. 10-13, Appendix B).

    The controller models the whole closed chain as one rigid body with the
    payload's four parameters ``p^ = [m, I, m x_cm, m y_cm]`` (eq. 10),
    commands ``f_ec = M^_e (ddx_r - lam s) + C^_e dx_r`` (eq. 12, erratum 5),
    adapts ``dp^/dt = -Gamma^-1 Y_e^T s`` (eq. 13) and turns ``f_ec`` into
    joint torques with a distribution rule built from the model's arms
    (eqs. 11, 15).

    Parameters
    ----------
    model : CooperativeSystem
        What the controller knows: the arms (used in ``A_k``; the paper
        assumes them known exactly) and the grasp geometry. Its payload gives
        the default ``p_hat0``.
    lam : float
        Control bandwidth lambda (rad/s); the paper uses 5.
    gamma : array_like, shape (4,)
        Diagonal of Gamma; the adaptation rate is Gamma^-1 (paper baseline
        `PAPER_GAMMA`).
    p_hat0 : array_like, shape (4,), optional
        Initial estimate; default the model payload's parameters (the paper:
        "initialised to the payload parameters").
    adapt : bool
        False holds ``p^`` at ``p_hat0``: the paper's non-adaptive baseline.
    regressor : {"definition", "printed"}
        Appendix B regressor: its defining identity (C_e at the payload's
        actual rate, the default) or the printed matrix (erratum 6).
    distribution : LeastSquares, WeightedLeastSquares or InternalForce
    """

    model: CooperativeSystem
    lam: float = PAPER_LAMBDA
    gamma: tuple[float, ...] = PAPER_GAMMA
    p_hat0: tuple[float, ...] | None = None
    adapt: bool = True
    regressor: Literal["definition", "printed"] = "definition"
    distribution: Rule = field(default_factory=LeastSquares)
    state_names: tuple[str, ...] = field(default=("p_hat1", "p_hat2", "p_hat3", "p_hat4"),
                                         init=False)
    _law: LawRecord = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lam", check_lambda(self.lam))
        object.__setattr__(self, "gamma", tuple(positive_vector(self.gamma, 4, "gamma")))
        p0 = self.model.payload.parameters if self.p_hat0 is None else self.p_hat0
        p0 = np.array(p0, dtype=float).reshape(-1)
        if p0.shape != (4,) or not np.all(np.isfinite(p0)):
            raise ValueError(f"p_hat0 must be 4 finite numbers, got {p0.tolist()}")
        object.__setattr__(self, "p_hat0", tuple(float(v) for v in p0))
        if self.regressor not in ("definition", "printed"):
            raise ValueError(f"regressor must be 'definition' or 'printed', got {self.regressor!r}")
        object.__setattr__(self, "_law", law_record(  # validates the rule too
            Law.REDUCED_ORDER, self.model.arrays, self.distribution.pack(self.model),
            n_state=4, lam=self.lam, ginv=1.0 / np.array(self.gamma), adapt=self.adapt,
            printed=self.regressor == "printed"))

    def initial_state(self) -> np.ndarray:
        return np.array(self.p_hat0)

    def payload_estimate(self, c: np.ndarray) -> np.ndarray:
        return np.asarray(c)[:4]

    def payload_estimates(self, cs: np.ndarray) -> np.ndarray:
        if type(self).payload_estimate is not ReducedOrderAdaptive.payload_estimate:
            return super().payload_estimates(cs)  # a subclass redefined the estimate
        return np.array(np.asarray(cs)[:, :4])

    def compiled_law(self) -> LawRecord:
        """The `LawRecord` of `Law.REDUCED_ORDER` (``control.dispatch.reduced_order_law``)."""
        return self._law


def _identical_arms(model: CooperativeSystem) -> bool:
    first = model.arms[0].links
    return all(a.links == first for a in model.arms[1:])


@dataclass(frozen=True)
class FullOrderAdaptive(CompiledController):
    """Slotine-Li adaptive control on the complete payload-space dynamics of eq. (9).

    For square (3-link) arms the closed chain in payload coordinates is
    ``M_x(x) xdd + C_x(x, xd) xd = sum_k J_ek^T J_k^-T tau_k`` with
    ``M_x = M_e + sum_k T_k^T M_k T_k``, ``T_k = J_k^-1 J_ek``, and
    ``dM_x/dt - 2 C_x`` skew-symmetric; it is linear in the arms' Appendix A
    parameters (five per arm, shared by identical arms) and the payload's
    four. The law is ``f = M^_x (ddx_r - lam s) + C^_x dx_r = Y p^``,
    ``dp^/dt = -Gamma^-1 Y^T s``; with an exact model
    ``V = 1/2 s^T M_x s + 1/2 p~^T Gamma p~`` never increases.

    Parameters
    ----------
    model : CooperativeSystem
        Arm geometry (lengths, bases, grasps) and the default initial
        estimates; every arm must have 3 links.
    lam : float
        Control bandwidth (rad/s).
    gamma : array_like, shape (m,)
        Diagonal of Gamma for ``[p_arm..., p_e]`` (m = 9 when shared).
    p_hat0 : array_like, shape (m,), optional
        Default: the model arms' Appendix A parameters and the model payload's.
    shared : bool, optional
        One set of five arm parameters for all arms; default when the model's
        arms have identical links (the paper's nine-parameter model).
    adapt : bool
    distribution : LeastSquares, WeightedLeastSquares or InternalForce
        Uses the current arm and payload estimates.
    """

    model: CooperativeSystem
    lam: float = PAPER_LAMBDA
    gamma: tuple[float, ...] | None = None
    p_hat0: tuple[float, ...] | None = None
    shared: bool | None = None
    adapt: bool = True
    distribution: Rule = field(default_factory=LeastSquares)
    state_names: tuple[str, ...] = field(default=(), init=False)
    _law: LawRecord = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for a in self.model.arms:
            if a.n != 3:
                raise ValueError(f"FullOrderAdaptive needs 3-link arms; arm '{a.name}' has {a.n}")
        shared = _identical_arms(self.model) if self.shared is None else bool(self.shared)
        if shared and not _identical_arms(self.model):
            raise ValueError("shared=True needs identical arm links in the model")
        object.__setattr__(self, "shared", shared)
        object.__setattr__(self, "lam", check_lambda(self.lam))
        arms = self.model.arms[:1] if shared else self.model.arms
        names = []
        for a in arms:
            tag = "" if shared else f"_{a.name.lower()}"
            names += [f"p_arm{tag}{j}" for j in range(1, 6)]
        names += ["p_hat1", "p_hat2", "p_hat3", "p_hat4"]
        object.__setattr__(self, "state_names", tuple(names))
        m = len(names)
        if self.p_hat0 is None:
            p0 = np.concatenate([*(closed_form.arm_parameters(a) for a in arms),
                                 self.model.payload.parameters])
        else:
            p0 = np.array(self.p_hat0, dtype=float).reshape(-1)
        if p0.shape != (m,) or not np.all(np.isfinite(p0)):
            raise ValueError(f"p_hat0 must be {m} finite numbers ({', '.join(names)})")
        object.__setattr__(self, "p_hat0", tuple(float(v) for v in p0))
        if self.gamma is None:
            raise ValueError(f"gamma is required: {m} positive gains for {', '.join(names)}")
        object.__setattr__(self, "gamma", tuple(positive_vector(self.gamma, m, "gamma")))
        object.__setattr__(self, "_law", law_record(
            Law.FULL_ORDER, self.model.arrays, self.distribution.pack(self.model), n_state=m,
            lam=self.lam, ginv=1.0 / np.array(self.gamma), adapt=self.adapt, shared=shared))

    def initial_state(self) -> np.ndarray:
        return np.array(self.p_hat0)

    def payload_estimate(self, c: np.ndarray) -> np.ndarray:
        return np.asarray(c)[-4:]

    def payload_estimates(self, cs: np.ndarray) -> np.ndarray:
        if type(self).payload_estimate is not FullOrderAdaptive.payload_estimate:
            return super().payload_estimates(cs)  # a subclass redefined the estimate
        return np.array(np.asarray(cs)[:, -4:])

    def compiled_law(self) -> LawRecord:
        """The `LawRecord` of `Law.FULL_ORDER` (``control.dispatch.full_order_law``)."""
        return self._law

    def regressor(self, state: CoopState, v: ArrayLike, a: ArrayLike) -> np.ndarray:
        """``Y (3, m)`` with ``Y p = M_x a + C_x(x, xd) v`` at ``state``."""
        Y, ok = ck.full_regressor(self.model.arrays, state.x, state.xd, state.q_all, state.qd_all,
                                  np.asarray(v, dtype=float), np.asarray(a, dtype=float),
                                  self.shared)
        if not ok:
            raise SingularityError("FullOrderAdaptive.regressor: an arm Jacobian is singular at "
                                   f"payload pose {np.round(state.x, 6).tolist()}")
        return Y
