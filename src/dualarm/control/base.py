"""The controller interface.

A controller has its own state ``c`` (adaptive estimates; dimension
``len(state_names)``, initial value `Controller.initial_state`) and one
method, `Controller.compute`, that returns the joint torques of every arm and
``dc/dt`` from the time, the measured plant state, ``c`` and the reference.
The simulator integrates ``c`` together with the plant; ``compute`` must be a
pure function (adaptive integrators call it many times per step and reject
steps), and ``c`` is handed to it read-only.

A controller whose law is compiled also returns its `LawRecord` from
`Controller.compiled_law` (``docs/extending.md``); the simulator then runs
the whole closed loop in compiled code. `CompiledController` implements
`compute` from that record, so the Python and the compiled paths evaluate the
same kernel.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from ..errors import SingularityError
from ..model.system import CoopState
from . import dispatch
from .law import LawRecord
from .trajectory import Reference

__all__ = ["ControlOutput", "Controller", "CompiledController"]


@dataclass(frozen=True)
class ControlOutput:
    """What a controller computed at one instant.

    Attributes
    ----------
    tau : ndarray, shape (N,)
        Joint torques of every arm, concatenated arm by arm (N m).
    c_dot : ndarray, shape (m,)
        Time derivative of the controller state.
    f_ec : ndarray, shape (3,), optional
        Commanded payload wrench (N, N, N m), for logging.
    s : ndarray, shape (3,), optional
        Sliding variable ``s = dx_e - dx_r``, for logging.
    """

    tau: np.ndarray
    c_dot: np.ndarray
    f_ec: np.ndarray | None = None
    s: np.ndarray | None = None


class Controller(abc.ABC):
    """Interface of a controller (subclass it; see `ControlOutput`)."""

    #: Names of the controller's state components, e.g. ``("p_hat1", ...)``.
    state_names: tuple[str, ...] = ()

    def initial_state(self) -> np.ndarray:
        """Initial controller state, shape (m,) (default: zeros)."""
        return np.zeros(len(self.state_names))

    @abc.abstractmethod
    def compute(self, t: float, state: CoopState, c: np.ndarray, ref: Reference) -> ControlOutput:
        """Torques and ``dc/dt`` at time ``t`` (a pure function; do not modify ``c``)."""

    def payload_estimate(self, c: np.ndarray) -> np.ndarray | None:
        """The payload-model estimate ``p^_e`` (4,) within ``c``, if the controller has one."""
        return None

    def payload_estimates(self, cs: np.ndarray) -> np.ndarray | None:
        """`payload_estimate` of every row of ``cs`` (S, m): shape (S, 4), or None.

        The default calls `payload_estimate` row by row; a controller whose estimate
        is a slice of its state may override it with the slice.
        """
        cs = np.asarray(cs)
        if cs.shape[0] == 0 or self.payload_estimate(cs[0]) is None:
            return None
        return np.array([self.payload_estimate(c) for c in cs]).reshape(-1, 4)

    def compiled_law(self) -> LawRecord | None:
        """The compiled form of this controller's law, or None (the default: the
        simulator then calls `compute` from Python)."""
        return None


class CompiledController(Controller):
    """A controller whose law is a compiled kernel: `compute` evaluates
    `dualarm.control.dispatch.control_law` on `compiled_law()`."""

    @abc.abstractmethod
    def compiled_law(self) -> LawRecord:
        """The law's parameter record (`dualarm.control.law.law_record`)."""

    def compute(self, t: float, state: CoopState, c: np.ndarray, ref: Reference) -> ControlOutput:
        """Torques and ``dc/dt`` from the compiled law.

        Raises
        ------
        SingularityError
            Where the law's model is singular at ``state`` (an arm Jacobian or a
            mobility tensor cannot be inverted).
        """
        tau, c_dot, f, s, status = dispatch.control_law(
            self.compiled_law(), state.x, state.xd, state.q_all, state.qd_all, ref.x, ref.xd,
            ref.xdd, np.array(c, dtype=float))
        if status != 0:
            raise SingularityError(
                f"t = {t:.6g} s: {type(self).__name__}: the controller's model is singular at "
                f"payload pose {np.round(state.x, 6).tolist()} (an arm's Jacobian or mobility "
                "tensor cannot be inverted); keep the arms away from straight elbows")
        return ControlOutput(tau, c_dot, f, s)
