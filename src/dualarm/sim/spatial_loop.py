"""The spatial closed loop's right-hand side in one compiled call after Pinocchio's
(docs/conventions.md, "Spatial simulation").

When a controller has a compiled law (`SpatialController.spatial_law`) and its
model's arms are the plant's (the same `SpatialArm` objects: the controller knows
the arms, as in the paper; its payload may differ), the plant and the law need the
same arm terms at the same joints. `SpatialLoop` computes them once per
evaluation and the rest in the same compiled call (`segments_rate` for a move or
waypoints, whose reference it evaluates too; `tables_rate` for another
reference): the arm terms from the arms' Pinocchio models read into tables
(`dualarm.model.spatial_rnea`, the numbers of `SpatialArm.control_terms` to
rounding), then `loop_rate`: the reference's errors, the law
(`dualarm.control.spatial_kernels`), the drives' limits and the plant's
constrained dynamics (`dualarm.model.spatial_kernels.chain_rate`).
``SpatialLoop(..., terms="pinocchio")`` asks Pinocchio for the arm terms instead
(one Python call per arm; the tests compare the two). The plant alone, for a
controller whose law runs in Python, is `dualarm.model.spatial_compiled.CompiledChain`
(re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..control.spatial_full_kernels import full_adaptive_step
from ..control.spatial_kernels import (
    LAW_CT,
    LAW_FULL,
    SpatialLaw,
    computed_torque_step,
    reduced_adaptive_step,
)
from ..control.spatial_trajectory import segments_reference
from ..model.jit import kernel
from ..model.linalg import matmul
from ..model.spatial_chain import SpatialSystem
from ..model.spatial_compiled import CompiledChain, payload_arrays, split_joints, terms_at
from ..model.spatial_compiled import warm_up as compiled_plant_warm_up
from ..model.spatial_kernels import arm_factors, chain_rate_factored, log3_and_jlog3
from ..model.spatial_rnea import made_up_tables, stack_tables

__all__ = ["SpatialLoop", "CompiledChain", "loop_rate", "tables_rate", "segments_rate",
           "segments_dy", "shares_arms", "made_up_args", "warm_up", "TERMS"]

#: Where `SpatialLoop` gets the arm terms.
TERMS = ("compiled", "pinocchio")


def shares_arms(plant: SpatialSystem, model: SpatialSystem) -> bool:
    """Whether ``model``'s arms are ``plant``'s (the same objects, so the same
    Pinocchio terms at the same joints)."""
    return (len(model.arms) == len(plant.arms)
            and all(a is b for a, b in zip(model.arms, plant.arms, strict=True)))


@kernel
def loop_rate(y, Ms, hs, gs, Js, jdqs, tool_p, tool_R, ns, law, grasp_r, q_ref, has_ref, wq,
              mass, com, inertia, gravity, lam, gamma, adapt, mode, floor, internal, squeeze,
              p_d, R_d, V_d, Vdot_d, plant_r, plant_R, plant_mass, plant_com, plant_inertia,
              kv, kp, limit):
    """``(dy/dt (y.size,), tau (N,), F (K, 6))``: the rate of the closed loop's state
    ``y = [plant (2 N + 18); c]``, the torques applied and the plant's grasp wrenches
    (`chain_rate`).

    The arm terms at ``y``'s joints (`dualarm.model.spatial_kernels.chain_rate`'s
    arrays); the law ``law`` with its model's constants (`SpatialLaw`, its
    `StepConstants` spread out) at the reference ``(p_d, R_d, V_d, Vdot_d)``; the
    torques clipped to ``limit`` (N,; ``inf``: none); the plant's payload and grasps
    ``plant_*`` and its Baumgarte gains ``kv``, ``kp``."""
    qs, qds = split_joints(y, ns, Ms.shape[1])
    N = 0
    for k in range(ns.shape[0]):
        N += ns[k]
    n_plant = 2 * N + 18
    p = y[2 * N:2 * N + 3].copy()
    R = y[2 * N + 3:2 * N + 12].copy().reshape(3, 3)
    V = y[2 * N + 12:2 * N + 18].copy()
    E = matmul(R, R_d.T)
    eR, Jlog = log3_and_jlog3(E)
    Ls, Minvs, JMis, Qs = arm_factors(Ms, Js, ns)  # once, for the law and the plant
    if law == LAW_CT:
        e = np.empty(6)
        e[:3] = p - p_d
        e[3:] = eR
        tau, _ = computed_torque_step(Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r,
                                      q_ref, has_ref, wq, mass, com, inertia, gravity, R, V, e,
                                      V - V_d, Vdot_d, lam, internal, squeeze)
        c_dot = np.zeros(y.size - n_plant)
    else:
        c = y[n_plant:].copy()
        tau, c_dot, _, _ = reduced_adaptive_step(
            Minvs, JMis, Qs, hs, gs, Js, jdqs, qs, qds, ns, grasp_r, q_ref, has_ref, wq, mass,
            com, inertia, gravity, p, R, V, p_d, V_d, Vdot_d, E, eR, Jlog, lam, c, gamma, adapt,
            mode, internal, squeeze)
        for i in range(c.size):  # SpatialReducedAdaptive's projection=True
            if c[i] <= floor[i] and c_dot[i] < 0:
                c_dot[i] = 0.0
    return close_loop(y, tau, c_dot, limit, Ls, JMis, Qs, hs, Js, jdqs, tool_p, tool_R, ns,
                      plant_r, plant_R, plant_mass, plant_com, plant_inertia, gravity, kv, kp)


@kernel
def close_loop(y, tau, c_dot, limit, Ls, JMis, Qs, hs, Js, jdqs, tool_p, tool_R, ns, plant_r,
               plant_R, plant_mass, plant_com, plant_inertia, gravity, kv, kp):
    """`loop_rate`'s output from the law's ``tau`` and ``c_dot``: the torques clipped to
    ``limit``, the plant's rate under them (`chain_rate_factored` with the arms'
    factors) and the estimates' rate after it."""
    N = tau.size
    n_plant = 2 * N + 18
    for i in range(N):
        tau[i] = min(max(tau[i], -limit[i]), limit[i])
    plant_rate, F = chain_rate_factored(y[:n_plant], Ls, JMis, Qs, hs, Js, jdqs, tool_p,
                                        tool_R, ns, tau, plant_r, plant_R, plant_mass,
                                        plant_com, plant_inertia, gravity, kv, kp)
    out = np.empty(y.size)
    out[:n_plant] = plant_rate
    out[n_plant:] = c_dot
    return out, tau, F


@kernel
def tables_rate(y, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
                tool_joint, tool_R0, tool_p0, arm_gravity, ns, law, grasp_r, q_ref, has_ref,
                wq, mass, com, inertia, gravity, lam, gamma, adapt, mode, floor, internal,
                squeeze, p_d, R_d, V_d, Vdot_d, plant_r, plant_R, plant_mass, plant_com,
                plant_inertia, kv, kp, limit):
    """`loop_rate` with the arm terms at ``y``'s joints computed first from the arms'
    tables (`dualarm.model.spatial_rnea.stack_tables`: ``parent`` ... ``arm_gravity``),
    all in one compiled call; the full-order law (`LAW_FULL`) from the tables too
    (`dualarm.control.spatial_full_kernels.full_adaptive_step`)."""
    qs, qds, Ms, hs, gs, Js, jdqs, tool_p, tool_R = terms_at(
        y, ns, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature, tool_joint,
        tool_R0, tool_p0, arm_gravity)
    if law == LAW_FULL:
        N = 0
        for k in range(ns.shape[0]):
            N += ns[k]
        p = y[2 * N:2 * N + 3].copy()
        R = y[2 * N + 3:2 * N + 12].copy().reshape(3, 3)
        V = y[2 * N + 12:2 * N + 18].copy()
        E = matmul(R, R_d.T)
        eR, Jlog = log3_and_jlog3(E)
        tau, c_dot, _, _ = full_adaptive_step(
            parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature, tool_joint,
            tool_R0, tool_p0, arm_gravity, qs, qds, ns, grasp_r, q_ref, has_ref, wq, p, R, V,
            p_d, V_d, Vdot_d, E, eR, Jlog, lam, gravity, y[2 * N + 18:].copy(), gamma, adapt)
        Ls, _, JMis, Qs = arm_factors(Ms, Js, ns)
        return close_loop(y, tau, c_dot, limit, Ls, JMis, Qs, hs, Js, jdqs, tool_p, tool_R,
                          ns, plant_r, plant_R, plant_mass, plant_com, plant_inertia, gravity,
                          kv, kp)
    return loop_rate(y, Ms, hs, gs, Js, jdqs, tool_p, tool_R, ns, law, grasp_r, q_ref,
                     has_ref, wq, mass, com, inertia, gravity, lam, gamma, adapt, mode, floor,
                     internal, squeeze, p_d, R_d, V_d, Vdot_d, plant_r, plant_R, plant_mass,
                     plant_com, plant_inertia, kv, kp, limit)


@kernel
def segments_rate(t, y, segs, parent, place_R, place_p, axis, mass_l, lever, inertia_l,
                  armature, tool_joint, tool_R0, tool_p0, arm_gravity, ns, law, grasp_r, q_ref,
                  has_ref, wq, mass, com, inertia, gravity, lam, gamma, adapt, mode, floor,
                  internal, squeeze, plant_r, plant_R, plant_mass, plant_com, plant_inertia,
                  kv, kp, limit):
    """`tables_rate` at time ``t`` of a reference made of moves ``segs``
    (`dualarm.control.spatial_trajectory.segments_reference`), evaluated in the same
    compiled call."""
    p_d, R_d, V_d, Vdot_d = segments_reference(segs, t)
    return tables_rate(y, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
                       tool_joint, tool_R0, tool_p0, arm_gravity, ns, law, grasp_r, q_ref,
                       has_ref, wq, mass, com, inertia, gravity, lam, gamma, adapt, mode,
                       floor, internal, squeeze, p_d, R_d, V_d, Vdot_d, plant_r, plant_R,
                       plant_mass, plant_com, plant_inertia, kv, kp, limit)


@kernel
def segments_dy(t, y, segs, parent, place_R, place_p, axis, mass_l, lever, inertia_l,
                armature, tool_joint, tool_R0, tool_p0, arm_gravity, ns, law, grasp_r, q_ref,
                has_ref, wq, mass, com, inertia, gravity, lam, gamma, adapt, mode, floor,
                internal, squeeze, plant_r, plant_R, plant_mass, plant_com, plant_inertia,
                kv, kp, limit):
    """`segments_rate`'s ``dy/dt`` alone (the integrator's right-hand side)."""
    return segments_rate(t, y, segs, parent, place_R, place_p, axis, mass_l, lever,
                         inertia_l, armature, tool_joint, tool_R0, tool_p0, arm_gravity, ns,
                         law, grasp_r, q_ref, has_ref, wq, mass, com, inertia, gravity, lam,
                         gamma, adapt, mode, floor, internal, squeeze, plant_r, plant_R,
                         plant_mass, plant_com, plant_inertia, kv, kp, limit)[0]


@dataclass(frozen=True, eq=False)
class SpatialLoop:
    """The closed loop's right-hand side ``rate(t, y)`` of a plant, a controller with a
    compiled law whose model shares the plant's arms (`shares_arms`) and a reference
    (module docstring).

    Its arrays are a workspace that every evaluation overwrites (the arm terms at
    the current joints): one loop per integration, not shared between threads.

    Parameters
    ----------
    plant : SpatialSystem
    law : SpatialLaw
        The controller's (`SpatialController.spatial_law`).
    reference : callable
        ``t -> SE3Reference``; a move or waypoints
        (`dualarm.control.spatial_trajectory`, with ``segments()``) is evaluated in
        the compiled call too (with ``terms="compiled"``).
    gains : (k_v, k_p)
        Baumgarte gains on the grasps (`dualarm.sim.spatial.BAUMGARTE`).
    limit : (N,) array, optional
        The drives' torque limits (N m); None: none.
    terms : {"compiled", "pinocchio"}
        Where the arm terms come from (module docstring).
    """

    plant: SpatialSystem
    law: SpatialLaw
    reference: object
    gains: tuple
    limit: np.ndarray | None = None
    terms: str = "compiled"
    _tables: tuple = field(init=False, repr=False)
    _segments: np.ndarray | None = field(init=False, repr=False)
    _args: tuple = field(init=False, repr=False)
    _arrays: tuple = field(init=False, repr=False)
    _views: tuple = field(init=False, repr=False)
    _consts: tuple = field(init=False, repr=False)
    _plant: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        arms = self.plant.arms
        K, n = len(arms), max(a.n for a in arms)
        N = sum(a.n for a in arms)
        Ms, Js = np.zeros((K, n, n)), np.zeros((K, 6, n))
        hs, gs = np.zeros((K, n)), np.zeros((K, n))
        jdqs, tool_p, tool_R = np.zeros((K, 6)), np.zeros((K, 3)), np.zeros((K, 3, 3))
        views, o = [], 0
        for k, a in enumerate(arms):
            m = a.n
            views.append((a, slice(o, o + m), slice(N + o, N + o + m),
                          (Ms[k, :m, :m], hs[k, :m], gs[k, :m], Js[k, :, :m], jdqs[k],
                           tool_p[k], tool_R[k])))
            o += m
        if self.terms not in TERMS:
            raise ValueError(f"terms must be one of {TERMS}, got {self.terms!r}")
        if self.terms == "pinocchio" and self.law.law == LAW_FULL:
            raise ValueError("the full-order law runs on the compiled arm terms only "
                             "(terms='compiled')")
        object.__setattr__(self, "_arrays", (Ms, hs, gs, Js, jdqs, tool_p, tool_R))
        object.__setattr__(self, "_tables", stack_tables(arms))
        segments = getattr(self.reference, "segments", None)
        object.__setattr__(self, "_segments", None if segments is None else np.ascontiguousarray(
            segments(), dtype=float))
        object.__setattr__(self, "_views", tuple(views))
        w, k = self.law, self.law.k
        if not np.array_equal(k.ns, [a.n for a in arms]):
            raise ValueError(f"the law's arms have {k.ns.tolist()} joints, the plant's "
                             f"{[a.n for a in arms]}")
        limit = np.full(N, np.inf) if self.limit is None else np.asarray(self.limit, float)
        object.__setattr__(self, "_consts", (
            k.ns, int(w.law), k.grasp_r, k.q_ref, bool(k.has_ref), float(w.wq), k.mass,
            k.com, k.inertia, k.gravity, float(w.lam), w.gamma, bool(w.adapt), int(w.mode),
            w.floor, bool(w.internal), float(w.squeeze)))
        object.__setattr__(self, "_plant", (
            *payload_arrays(self.plant), float(self.gains[0]), float(self.gains[1]), limit))
        object.__setattr__(self, "_args", (self._segments, *self._tables, *self._consts,
                                           *self._plant))

    @property
    def compiled_rhs(self) -> bool:
        """Whether `rate` is one compiled call, `segments_dy` (a move or waypoints,
        compiled arm terms), which compiled code can call too
        (`dualarm.sim.spatial_dop853`)."""
        return self._segments is not None and self.terms == "compiled"

    def rhs_args(self) -> tuple:
        """`segments_dy`'s arguments after ``(t, y)`` (when `compiled_rhs`)."""
        if not self.compiled_rhs:
            raise ValueError("this loop's right-hand side is not one compiled call (its "
                             "reference is not a move or waypoints, or terms='pinocchio')")
        return self._args

    def arm_terms(self, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """Fill and return the workspace's arm terms at ``y``'s joints: ``(Ms, hs, gs, Js,
        jdqs, tool_p, tool_R)`` (`loop_rate`'s arrays)."""
        for arm, sq, sqd, out in self._views:
            arm.control_terms(y[sq], y[sqd], out)
        return self._arrays

    def evaluate(self, t: float, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(dy/dt, tau, F)`` at ``(t, y)`` (`loop_rate`)."""
        y = np.ascontiguousarray(y, dtype=float)
        if self.compiled_rhs:
            return segments_rate(float(t), y, *self._args)
        r, c = self.reference(t), np.ascontiguousarray
        (ns, law, grasp_r, q_ref, has_ref, wq, mass, com, inertia, gravity, lam, gamma,
         adapt, mode, floor, internal, squeeze) = self._consts
        rest = (ns, law, grasp_r, q_ref, has_ref, wq, mass, com, inertia, gravity, lam, gamma,
                adapt, mode, floor, internal, squeeze, c(r.p, dtype=float), c(r.R, dtype=float),
                c(r.V, dtype=float), c(r.Vdot, dtype=float), *self._plant)
        if self.terms == "compiled":
            return tables_rate(y, *self._tables, *rest)
        return loop_rate(y, *self.arm_terms(y), *rest)

    def rate(self, t: float, y) -> np.ndarray:
        """``dy/dt`` at ``(t, y)``: the integrator's right-hand side."""
        if self.compiled_rhs:  # dy/dt alone: numba
            # boxes each array it returns (about 0.4 us each)
            return segments_dy(float(t), np.ascontiguousarray(y, dtype=float),
                               *self._args)
        return self.evaluate(t, y)[0]


def made_up_args(K: int = 2, n: int = 7) -> tuple:
    """`segments_dy`'s arguments after ``(t, y)`` (`SpatialLoop.rhs_args`) for K made-up
    arms of n joints, of the types a `SpatialLoop` passes (for compiling ahead)."""
    N = K * n
    segs = np.zeros((1, 24))
    segs[0, 1] = 1.0
    segs[0, 15::4] = 1.0  # R0 = I
    e3, I3 = np.zeros(3), np.eye(3)
    return (segs, *made_up_tables(K, n), np.full(K, n, dtype=np.int64), 1, np.zeros((K, 3)),
            np.zeros((K, n)), True, 2.0, 1.0, e3.copy(), I3.copy(), np.array([0.0, 0.0, -9.81]),
            5.0, np.ones(10), True, 2, np.full(10, -np.inf), True, 0.0, np.zeros((K, 3)),
            np.stack([I3] * K), 1.0, e3.copy(), I3.copy(), 20.0, 100.0, np.full(N, np.inf))


def warm_up() -> None:
    """Compile (or load) `loop_rate` and `tables_rate` on made-up arrays of two 7-joint arms
    (no Pinocchio needed: the package's build calls this,
    `dualarm.study.kernel_cache`)."""
    K, n = 2, 7
    rng = np.random.default_rng(0)
    N = K * n
    y = np.zeros(2 * N + 28)
    y[2 * N + 3:2 * N + 12] = np.eye(3).ravel()
    y[2 * N + 18] = 1.0
    Ms = np.stack([np.eye(n)] * K)
    Js = rng.standard_normal((K, 6, n))
    z, e3, e6, I3 = np.zeros((K, n)), np.zeros(3), np.zeros(6), np.eye(3)
    for law in (0, 1):
        loop_rate(y, Ms, z.copy(), z.copy(), Js, np.zeros((K, 6)), np.zeros((K, 3)),
                  np.stack([I3] * K), np.full(K, n, dtype=np.int64), law, np.zeros((K, 3)),
                  z.copy(), True, 2.0, 1.0, e3.copy(), I3.copy(), np.array([0.0, 0.0, -9.81]),
                  5.0, np.ones(10), True, 2, np.full(10, -np.inf), True, 0.0, e3.copy(),
                  I3.copy(), e6.copy(), e6.copy(), np.zeros((K, 3)), np.stack([I3] * K), 1.0,
                  e3.copy(), I3.copy(), 20.0, 100.0, np.full(N, np.inf))
    tables_rate(y, *made_up_tables(K, n), np.full(K, n, dtype=np.int64), 1, np.zeros((K, 3)),
                z.copy(), True, 2.0, 1.0, e3.copy(), I3.copy(), np.array([0.0, 0.0, -9.81]),
                5.0, np.ones(10), True, 2, np.full(10, -np.inf), True, 0.0, e3.copy(),
                I3.copy(), e6.copy(), e6.copy(), np.zeros((K, 3)), np.stack([I3] * K), 1.0,
                e3.copy(), I3.copy(), 20.0, 100.0, np.full(N, np.inf))
    for f in (segments_rate, segments_dy):
        f(0.5, y, *made_up_args(K, n))
    compiled_plant_warm_up()
