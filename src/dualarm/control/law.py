"""The compiled-controller contract: a law identifier and one typed parameter record.

A controller whose law has a compiled kernel says so by returning a
`LawRecord` from `Controller.compiled_law`. The record is to a controller what
`dualarm.model.kernels.SystemArrays` is to the plant: every parameter of the
law, by name, as float64/int64 arrays and scalars that compiled code can take.
The compiled dispatcher `dualarm.control.dispatch.control_law_into` selects the law
kernel by ``record.law`` (one of `Law`); an identifier it does not know gives
``STATUS_UNKNOWN_LAW``, never another law, and `law_record` refuses one at
construction. The compiled closed loop (`dualarm.sim`) integrates any record
with the plant's, with no knowledge of the individual laws.

Adding a built-in compiled controller (``docs/extending.md``): its kernel, its
`Law` value (``control/kernels.py``) and its line in `control_law_into`
(``control/dispatch.py``), its class, and its registry entry
(``control/registry.py``). A law that needs a
parameter no law had before adds a field to `LawRecord` and its default to
`law_record`.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..model.jit import inline_kernel
from ..model.kernels import SystemArrays, pack_system, unpack_system
from .kernels import Law

__all__ = ["Law", "LawRecord", "law_record", "pack_law", "unpack_law"]


LawRecord = namedtuple(
    "LawRecord",
    [
        "law",  # int64: a `Law` value
        "model",  # SystemArrays: the controller's model of the plant (arms, grasps, payload)
        "n_state",  # int64: size m of the controller state c (its estimates)
        "lam",  # float64: bandwidth lambda of the Slotine-Li errors (rad/s)
        "ginv",  # float64 (m,): diagonal of Gamma^-1, the adaptation rate (eq. 13)
        "adapt",  # bool: integrate the estimates (False holds them: the fixed baseline)
        "printed",  # bool: reduced order: the printed Appendix B regressor (erratum 6)
        "shared",  # bool: full order: one set of five arm parameters for all arms
        "kp",  # float64 (3,): computed torque: position gains (1/s^2)
        "kd",  # float64 (3,): computed torque: velocity gains (1/s)
        "dist_rule",  # int64: force distribution rule (`control.kernels.DIST_*`)
        "dist_weights",  # float64 (N,): weighted least squares: one weight per joint
        "dist_target",  # float64 (K, 3): internal rule: commanded internal wrenches
        "adapt_opts",  # float64 (5,): robust adaptation: leakage sigma, dead zone (3,),
        #               anti-windup (0 none, 1 scale) (`control.adaptive.Adaptation`)
        "p_lo", "p_hi",  # float64 (m,): projection bounds of the estimates (-inf, inf: none)
        "p_ref",  # float64 (m,): what leakage pulls the estimates towards
    ],
)
LawRecord.__doc__ = """Parameters of one compiled control law (see the module docstring).

Build it with `law_record`, which checks the identifier and fills the fields a
law does not use with neutral values of the right type (so that every law has
the same record type and the compiled code one specialisation).
"""


def law_record(law: Law | int, model: SystemArrays, distribution: tuple, *,
               n_state: int = 0, lam: float = 0.0, ginv=None, adapt: bool = False,
               printed: bool = False, shared: bool = False, kp=None, kd=None,
               adaptation: tuple | None = None) -> LawRecord:
    """A checked `LawRecord`.

    Parameters
    ----------
    law : Law or int
        Which compiled law; anything that is not a `Law` raises ValueError.
    model : SystemArrays
        The controller's model (``CooperativeSystem.arrays``).
    distribution : tuple
        ``(rule code, weights (N,), target (K, 3))`` of a distribution rule
        (``rule.pack(model_system)``).
    n_state, lam, ginv, adapt, printed, shared, kp, kd
        As documented on `LawRecord`; unused ones keep their neutral defaults.
    adaptation : tuple, optional
        ``(adapt_opts (5,), p_lo (m,), p_hi (m,), p_ref (m,))``
        (`dualarm.control.adaptive.Adaptation.pack`); default: the plain law.
    """
    try:
        law = Law(law)
    except ValueError:
        known = ", ".join(f"{m.name} = {m.value}" for m in Law)
        raise ValueError(f"unknown compiled law {law!r} (known: {known})") from None
    if not isinstance(model, SystemArrays):
        raise TypeError(f"law_record: model must be a SystemArrays record, got "
                        f"{type(model).__name__}")
    rule, weights, target = distribution
    g = np.zeros(int(n_state)) if ginv is None else np.ascontiguousarray(ginv, dtype=np.float64)
    if g.shape != (int(n_state),):
        raise ValueError(f"law_record: ginv must have {n_state} entries, got {g.size}")

    def gains(v, what):
        a = np.zeros(3) if v is None else np.ascontiguousarray(v, dtype=np.float64).reshape(-1)
        if a.shape != (3,):
            raise ValueError(f"law_record: {what} must have 3 entries, got {a.size}")
        return a

    m = int(n_state)
    if adaptation is None:
        adaptation = (np.zeros(5), np.full(m, -np.inf), np.full(m, np.inf), np.zeros(m))
    opts, lo, hi, ref = (np.ascontiguousarray(a, dtype=np.float64) for a in adaptation)
    if opts.shape != (5,) or lo.shape != (m,) or hi.shape != (m,) or ref.shape != (m,):
        raise ValueError(f"law_record: adaptation needs (5,), ({m},), ({m},), ({m},) arrays")
    return LawRecord(
        np.int64(law.value), model, np.int64(n_state), float(lam), g, bool(adapt),
        bool(printed), bool(shared), gains(kp, "kp"), gains(kd, "kd"), np.int64(rule),
        np.ascontiguousarray(weights, dtype=np.float64),
        np.ascontiguousarray(target, dtype=np.float64), opts, lo, hi, ref)


def pack_law(P: LawRecord) -> tuple[np.ndarray, np.ndarray]:
    """The record ``P`` in two flat buffers ``(Pi, Pf)``, what `unpack_law` reads (as
    `dualarm.model.kernels.pack_system` packs a plant: a kernel called from Python
    takes two plain arrays, which numba checks in C, instead of a record of 25).

    ``Pi`` (6 + 3K,) int64: ``law``, ``n_state``, ``adapt``, ``printed``, ``shared``,
    ``dist_rule``, then the model's ``Si``. ``Pf`` float64: ``lam``, ``ginv`` (m,),
    ``kp``, ``kd``, ``dist_weights`` (N,), ``dist_target`` (K, 3) row by row,
    ``adapt_opts`` (5,), ``p_lo``, ``p_hi``, ``p_ref`` (m,), then the model's ``Sf``.
    """
    Si, Sf = pack_system(P.model)
    Pi = np.concatenate([np.array([P.law, P.n_state, P.adapt, P.printed, P.shared,
                                   P.dist_rule], dtype=np.int64), Si])
    Pf = np.concatenate([[P.lam], P.ginv, P.kp, P.kd, P.dist_weights, P.dist_target.ravel(),
                         P.adapt_opts, P.p_lo, P.p_hi, P.p_ref, Sf]).astype(np.float64)
    return Pi, Pf


@inline_kernel
def unpack_law(Pi, Pf):
    """The `LawRecord` as views of its buffers (`pack_law`), in compiled code: no copy."""
    K = (Pi.shape[0] - 6) // 3
    m = Pi[1]
    N = (Pf.shape[0] - 16 - 4 * m - 14 * K) // 6  # Sf holds 5 N of them (`pack_system`)
    o = 1 + m
    d = o + 6 + N + 3 * K
    e = d + 5 + 3 * m
    return LawRecord(
        Pi[0], unpack_system(Pi[6:], Pf[e:]), Pi[1], Pf[0], Pf[1:o], Pi[2] != 0, Pi[3] != 0,
        Pi[4] != 0, Pf[o:o + 3], Pf[o + 3:o + 6], Pi[5], Pf[o + 6:o + 6 + N],
        Pf[o + 6 + N:d].reshape((K, 3)), Pf[d:d + 5], Pf[d + 5:d + 5 + m],
        Pf[d + 5 + m:d + 5 + 2 * m], Pf[d + 5 + 2 * m:e])
