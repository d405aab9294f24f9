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
    "Adaptation",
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


ANTI_WINDUP = tuple(ck.ANTI_WINDUP_CODES)
#: The compensated anti-windup's filter state (`Adaptation`), in the controller state.
CHI_NAMES = ("chi_x", "chi_y", "chi_theta")


@dataclass(frozen=True)
class Adaptation:
    """Robust modifications of the adaptation law ``dp^/dt = -Gamma^-1 Y^T s`` (eq. 13).

    The classical repertoire (Ioannou & Sun, *Robust Adaptive Control*, 1996,
    ch. 8; Slotine & Li, *Applied Nonlinear Control*, 1991, section 8.5); every one
    is off by default, which is eq. (13) itself.

    Parameters
    ----------
    projection : bool
        Keep the estimates in the box ``[p_min, p_max]``: a rate that would take
        an estimate out of it at its boundary is set to zero (continuous time),
        the updated estimate is the box's nearest point (a digital controller).
    p_min, p_max : sequence of float, optional
        The box, one bound per estimate (``-inf``/``inf``: none). Default: the
        payload mass and inertia at least 1e-3 of their initial estimates (they
        stay positive: physical), every other bound open.
    leakage : float
        sigma >= 0 of the sigma-modification ``dp^/dt = -Gamma^-1 (Y^T s +
        sigma (p^ - p^_0))``: the estimates leak towards their initial values,
        which bounds them when the regressor does not excite them (units of
        ``Y^T s`` per unit of estimate).
    dead_zone : sequence of 3 float
        ``(m/s, m/s, rad/s)``: each component of ``s`` moves towards 0 by this
        much before it drives the adaptation (0 inside the zone), so that noise
        and small residual errors do not make the estimates drift.
    anti_windup : {"none", "scale", "compensated"}
        While the torque limits scale the commanded wrench down to ``alpha f``
        (`dualarm.control.bounded`, ``alpha < 1``), the tracking error comes
        partly from the saturation, which the adaptation law would read as a
        parameter error and wind up on.

        ``"compensated"`` (reduced-order law only) adapts on what was actually
        applied (Karason & Annaswamy, "Adaptive control in the presence of input
        constraints", IEEE TAC 39(11), 1994): a filter ``chi`` (3,) of the wrench
        deficit ``Delta = (alpha - 1) f`` through the controller's own model of the
        loop, ``M_e chi' + C_e chi + lam M_e chi = Delta`` (eqs. 10, 12, with the
        model's nominal payload), and ``dp^/dt = -Gamma^-1 Y^T (s - chi)``. The
        controller state gains ``chi_x, chi_y, chi_theta`` after the estimates
        (starting at 0); with no saturation chi stays 0 and the law is eq. (13)
        to the bit.

        ``"scale"``: adapt ``alpha`` times as fast. (Holding the estimates outright
        switches the law on and off with the state, and an adaptive integrator
        chatters on the switch; the scaling is continuous and holds them as the
        wrench's feasible part vanishes.)
    """

    projection: bool = False
    p_min: tuple[float, ...] | None = None
    p_max: tuple[float, ...] | None = None
    leakage: float = 0.0
    dead_zone: tuple[float, ...] = (0.0, 0.0, 0.0)
    anti_windup: str = "none"

    def __post_init__(self) -> None:
        leak = float(self.leakage)
        if not (leak >= 0 and np.isfinite(leak)):
            raise ValueError(f"Adaptation: leakage must be a finite number >= 0, got "
                             f"{self.leakage!r}")
        object.__setattr__(self, "leakage", leak)
        dz = np.array(self.dead_zone, dtype=float).reshape(-1)
        if dz.shape != (3,) or not np.all(np.isfinite(dz)) or np.any(dz < 0):
            raise ValueError(f"Adaptation: dead_zone must be 3 finite numbers >= 0 (m/s, m/s, "
                             f"rad/s), got {np.asarray(self.dead_zone).tolist()}")
        object.__setattr__(self, "dead_zone", tuple(float(v) for v in dz))
        if self.anti_windup not in ANTI_WINDUP:
            raise ValueError(f"Adaptation: anti_windup must be one of {', '.join(ANTI_WINDUP)}, "
                             f"got {self.anti_windup!r}")
        for name in ("p_min", "p_max"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, tuple(float(x) for x in np.ravel(v)))

    def pack(self, p0: np.ndarray, payload: slice) -> tuple:
        """``(adapt_opts (5,), p_lo, p_hi, p_ref (m,))`` of the `LawRecord` for the
        initial estimates ``p0`` (m,), whose payload part is ``p0[payload]``."""
        m = p0.size
        lo = np.full(m, -np.inf)
        hi = np.full(m, np.inf)
        if self.projection:
            if self.p_min is None:
                pe = np.arange(m)[payload]
                lo[pe[:2]] = 1e-3 * np.abs(p0[pe[:2]])
            else:
                lo = self._bound(self.p_min, m, "p_min")
            if self.p_max is not None:
                hi = self._bound(self.p_max, m, "p_max")
            if np.any(lo > hi) or np.any(p0 < lo) or np.any(p0 > hi):
                raise ValueError(f"Adaptation: the initial estimates {p0.tolist()} must lie in "
                                 f"the box [p_min, p_max] = [{lo.tolist()}, {hi.tolist()}]")
        opts = np.array([self.leakage, *self.dead_zone, ck.ANTI_WINDUP_CODES[self.anti_windup]])
        return opts, lo, hi, p0.astype(float).copy()

    @staticmethod
    def _bound(v, m: int, name: str) -> np.ndarray:
        b = np.array(v, dtype=float).reshape(-1)
        if b.shape != (m,) or np.any(np.isnan(b)):
            raise ValueError(f"Adaptation: {name} needs {m} numbers (one per estimate), got "
                             f"{np.asarray(v).tolist()}")
        return b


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
    adaptation : Adaptation
        Robust modifications of eq. (13) (default: none). With the compensated
        anti-windup the controller state is ``(p^, chi)``, shape (7,).
    """

    model: CooperativeSystem
    lam: float = PAPER_LAMBDA
    gamma: tuple[float, ...] = PAPER_GAMMA
    p_hat0: tuple[float, ...] | None = None
    adapt: bool = True
    regressor: Literal["definition", "printed"] = "definition"
    distribution: Rule = field(default_factory=LeastSquares)
    adaptation: Adaptation = field(default_factory=Adaptation)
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
        ginv = 1.0 / np.array(self.gamma)
        packed = self.adaptation.pack(p0, slice(0, 4))
        if self.compensated:  # the filter state chi follows the estimates
            object.__setattr__(self, "state_names", self.state_names + CHI_NAMES)
            ginv = np.concatenate([ginv, np.zeros(3)])
            packed = (packed[0], *(np.concatenate([a, np.full(3, v)]) for a, v in
                                   zip(packed[1:], (-np.inf, np.inf, 0.0), strict=True)))
        elif self.adaptation.anti_windup == "compensated":  # held estimates: no filter
            packed[0][4] = 0.0
        object.__setattr__(self, "_law", law_record(  # validates the rule too
            Law.REDUCED_ORDER, self.model.arrays, self.distribution.pack(self.model),
            n_state=len(self.state_names), lam=self.lam, ginv=ginv, adapt=self.adapt,
            printed=self.regressor == "printed", adaptation=packed))

    @property
    def compensated(self) -> bool:
        """Whether the controller state carries the compensated anti-windup's filter
        state chi (`Adaptation`) after the four estimates."""
        return self.adapt and self.adaptation.anti_windup == "compensated"

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.p_hat0, np.zeros(3)]) if self.compensated else \
            np.array(self.p_hat0)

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
    adaptation : Adaptation
        Robust modifications of the adaptation law (default: none).
    """

    model: CooperativeSystem
    lam: float = PAPER_LAMBDA
    gamma: tuple[float, ...] | None = None
    p_hat0: tuple[float, ...] | None = None
    shared: bool | None = None
    adapt: bool = True
    distribution: Rule = field(default_factory=LeastSquares)
    adaptation: Adaptation = field(default_factory=Adaptation)
    state_names: tuple[str, ...] = field(default=(), init=False)
    _law: LawRecord = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for a in self.model.arms:
            if a.n != 3:
                raise ValueError(f"FullOrderAdaptive needs 3-link arms; arm '{a.name}' has {a.n}")
        if self.adaptation.anti_windup == "compensated":
            raise ValueError("Adaptation: anti_windup 'compensated' is built on the reduced-order "
                             "law's payload model (ReducedOrderAdaptive); for the full-order law "
                             "use 'none' or 'scale' (in a scenario: or leave 'full' out of "
                             "cases.controllers)")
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
            lam=self.lam, ginv=1.0 / np.array(self.gamma), adapt=self.adapt, shared=shared,
            adaptation=self.adaptation.pack(p0, slice(m - 4, m))))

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
