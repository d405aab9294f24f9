"""Computed torque in payload coordinates: a model-based, non-adaptive baseline.

The controller knows the whole closed chain (its ``model``, arms and payload)
and inverts its payload-space dynamics, eq. (9): with the commanded
acceleration ``a = xdd_d - K_d (xd - xd_d) - K_p (x - x_d)`` it asks for the
payload wrench ``f = M (a - xdd_0)`` (M the coefficient of ``xdd_e`` in
eq. 9, ``xdd_0`` the acceleration the chain would have under zero torque) and
splits it into joint torques with a distribution rule (eq. 11:
``sum_k A_k^T tau_k = f``; eq. 15 by default). When the model is the plant,
the payload obeys ``xdd = a`` exactly, so the tracking error follows
``e'' + K_d e' + K_p e = 0``: from a start on the reference it stays at zero
to integration precision. Where the adaptive controllers learn the payload,
this one is as good as its model and no better.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import NonPhysicalParameterWarning
from ..model.system import CooperativeSystem
from .adaptive import positive_vector
from .base import CompiledController
from .distribution import LeastSquares, Rule
from .law import Law, LawRecord, law_record

__all__ = ["ComputedTorque", "reference_torques"]


@dataclass(frozen=True)
class ComputedTorque(CompiledController):
    """Computed-torque tracking of the payload with the model's eq. (9).

    Parameters
    ----------
    model : CooperativeSystem
        What the controller knows (any arms, redundant ones included; their
        self-motion is left to the distribution rule's minimum-norm torques).
    kp : array_like, shape (3,)
        Position gains (1/s^2), per payload coordinate.
    kd : array_like, shape (3,)
        Velocity gains (1/s). The defaults, ``kp = lam^2`` and ``kd = 2 lam``
        with ``lam = 5`` rad/s, make the error dynamics critically damped,
        ``(p + 5)^2``, at the paper's control bandwidth.
    distribution : LeastSquares, WeightedLeastSquares or InternalForce

    Notes
    -----
    The controller has no state; `ControlOutput.s` reports
    ``(xd - xd_d) + lam (x - x_d)`` with ``lam = kd / 2`` (averaged over the
    coordinates) so that its logs compare with the adaptive controllers'.
    """

    model: CooperativeSystem
    kp: tuple[float, ...] = (25.0, 25.0, 25.0)
    kd: tuple[float, ...] = (10.0, 10.0, 10.0)
    distribution: Rule = field(default_factory=LeastSquares)
    state_names: tuple[str, ...] = field(default=(), init=False)
    _law: LawRecord = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        kp = positive_vector(self.kp, 3, "kp (position gains, 1/s^2)")
        kd = positive_vector(self.kd, 3, "kd (velocity gains, 1/s)")
        object.__setattr__(self, "kp", tuple(float(v) for v in kp))
        object.__setattr__(self, "kd", tuple(float(v) for v in kd))
        object.__setattr__(self, "_law", law_record(
            Law.COMPUTED_TORQUE, self.model.arrays, self.distribution.pack(self.model),
            lam=float(np.mean(kd)) / 2.0, kp=kp, kd=kd))

    @classmethod
    def with_bandwidth(cls, model: CooperativeSystem, lam: float, **kw) -> ComputedTorque:
        """Critically damped gains at bandwidth ``lam`` (rad/s): ``kp = lam^2``, ``kd = 2 lam``."""
        lam = float(lam)
        return cls(model, kp=(lam * lam,) * 3, kd=(2.0 * lam,) * 3, **kw)

    def compiled_law(self) -> LawRecord:
        """The `LawRecord` of `Law.COMPUTED_TORQUE` (``control.dispatch.computed_torque_law``)."""
        return self._law


#: Reference samples of `reference_torques` by default (besides both sides of every
#: breakpoint of the trajectory).
REFERENCE_SAMPLES = 401


def reference_torques(system: CooperativeSystem, trajectory, times=None, *,
                      seeds: dict | None = None) -> np.ndarray:
    """The joint torques that make ``system`` follow ``trajectory`` exactly.

    At each time the chain is put on the reference (`CooperativeSystem.state`)
    and `ComputedTorque` with the system as its model and the least-squares rule
    (eq. 15) gives the torques: at zero tracking error its wrench is eq. (9)'s
    ``M (xdd_d - xdd_0)``. Torque limits of the system are ignored (the arms are
    taken without them): this is what the task needs, e.g. to set limits as a
    fraction of its peak (scenario ``actuators.torque_limit_fraction``).

    Parameters
    ----------
    system : CooperativeSystem
    trajectory : Trajectory
    times : array_like, shape (n,), optional
        Default: `REFERENCE_SAMPLES` evenly spaced over the trajectory, and both
        sides (1e-9 s off) of each of its breakpoints.
    seeds : dict, optional
        Inverse-kinematics seeds of redundant arms (`CooperativeSystem.state`).

    Returns
    -------
    tau : ndarray, shape (n, N)
    """
    if times is None:
        t0, t1 = trajectory.t_start, trajectory.t_final
        sides = [b + d for b in trajectory.breakpoints for d in (-1e-9, 1e-9)]
        times = np.unique(np.clip(np.concatenate(
            [np.linspace(t0, t1, REFERENCE_SAMPLES), sides]), t0, t1))
    times = np.asarray(times, dtype=float).reshape(-1)
    free = system
    if any(a.torque_limit is not None for a in system.arms):
        with warnings.catch_warnings():  # (the arms were accepted once already)
            warnings.simplefilter("ignore", NonPhysicalParameterWarning)
            free = CooperativeSystem(tuple(dataclasses.replace(a, torque_limit=None)
                                           for a in system.arms), system.payload, system.elbows)
    ct = ComputedTorque(free)
    c = np.zeros(0)
    out = np.empty((times.size, sum(free.n_joints)))
    for i, t in enumerate(times):
        ref = trajectory(float(t))
        out[i] = ct.compute(float(t), free.state(ref.x, ref.xd, seeds=seeds), c, ref).tau
    return out
