"""A spatial chain's dynamics in one compiled call (docs/conventions.md, "Compiled
arm terms"): every arm's terms from its tables (`dualarm.model.spatial_rnea`,
Featherstone's algorithms over the arm's Pinocchio model read once), then the
constrained dynamics solved through the Schur complement of the KKT system, which
is eq. (9) in 6-D (`dualarm.model.spatial_kernels.chain_rate`). `CompiledChain`
wraps it for a `SpatialSystem` (`SpatialSystem.compiled`); the simulator's fused
closed loop (`dualarm.sim.spatial_loop`) calls the same kernels with the law.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .jit import kernel
from .linalg import matmul, matvec
from .spatial_chain import SpatialDynamics, SpatialState, SpatialSystem
from .spatial_kernels import arm_factors, chain_rate_factored, log3_and_jlog3
from .spatial_rnea import made_up_tables, stack_tables, stacked_terms

__all__ = ["CompiledChain", "plant_rate", "closure_at", "terms_at", "split_joints",
           "payload_arrays", "warm_up"]


@kernel
def split_joints(y, ns, nmax):
    """``(qs, qds)`` (K, nmax, zero-padded): every arm's joints and rates in the state
    ``y`` (`SpatialSystem.pack`'s layout: all angles, all rates, then the payload)."""
    K = ns.shape[0]
    N = 0
    for k in range(K):
        N += ns[k]
    qs = np.zeros((K, nmax))
    qds = np.zeros((K, nmax))
    o = 0
    for k in range(K):
        qs[k, :ns[k]] = y[o:o + ns[k]]
        qds[k, :ns[k]] = y[N + o:N + o + ns[k]]
        o += ns[k]
    return qs, qds


def payload_arrays(plant: SpatialSystem) -> tuple:
    """The plant payload's arrays the compiled plant takes: ``(grasp_r (K, 3), grasp_R
    (K, 3, 3), mass, com (3,), inertia (3, 3))``."""
    pl = plant.payload
    return (np.array([r for r, _ in pl.grasps], dtype=float),
            np.array([Rg for _, Rg in pl.grasps], dtype=float), float(pl.mass),
            np.array(pl.com, dtype=float), np.array(pl.inertia, dtype=float))


@kernel
def terms_at(y, ns, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
             tool_joint, tool_R0, tool_p0, arm_gravity):
    """``(qs, qds, Ms, hs, gs, Js, jdqs, tool_p, tool_R)``: the joints of the plant state
    ``y`` per arm (K, n, padded) and the arm terms there from the arms' tables
    (`dualarm.model.spatial_rnea.chain_arm_terms`)."""
    qs, qds = split_joints(y, ns, parent.shape[1])
    Ms, hs, gs, Js, jdqs, tool_p, tool_R = stacked_terms(
        qs, qds, ns, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
        tool_joint, tool_R0, tool_p0, arm_gravity)
    return qs, qds, Ms, hs, gs, Js, jdqs, tool_p, tool_R


@kernel
def plant_rate(y, tau, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
               tool_joint, tool_R0, tool_p0, arm_gravity, ns, plant_r, plant_R, plant_mass,
               plant_com, plant_inertia, gravity, kv, kp):
    """``(dy/dt, F)`` of the plant state ``y`` under the torques ``tau`` (N,): the arm
    terms from the tables, then `dualarm.model.spatial_kernels.chain_rate`'s
    constrained dynamics with Baumgarte gains ``kv``, ``kp``, in one compiled call."""
    _, _, Ms, hs, gs, Js, jdqs, tool_p, tool_R = terms_at(
        y, ns, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature, tool_joint,
        tool_R0, tool_p0, arm_gravity)
    Ls, _, JMis, Qs = arm_factors(Ms, Js, ns)
    return chain_rate_factored(y, Ls, JMis, Qs, hs, Js, jdqs, tool_p, tool_R, ns, tau, plant_r,
                               plant_R, plant_mass, plant_com, plant_inertia, gravity, kv, kp)


@kernel
def closure_at(y, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature,
               tool_joint, tool_R0, tool_p0, arm_gravity, ns, grasp_r, grasp_R):
    """``(res (K, 12), sigma (K,))`` at the plant state ``y``: per arm, the tool's
    position and rotation-vector errors against its grasp and its twist minus the
    grasp's (`SpatialSystem.closure_residual`), and the smallest singular value of
    its Jacobian (the simulator's singularity guard), from the arms' tables."""
    qs, qds, Ms, hs, gs, Js, jdqs, tool_p, tool_R = terms_at(
        y, ns, parent, place_R, place_p, axis, mass_l, lever, inertia_l, armature, tool_joint,
        tool_R0, tool_p0, arm_gravity)
    K = ns.shape[0]
    N = 0
    for k in range(K):
        N += ns[k]
    p = y[2 * N:2 * N + 3]
    R = y[2 * N + 3:2 * N + 12].copy().reshape(3, 3)
    V = y[2 * N + 12:2 * N + 18]
    res = np.empty((K, 12))
    sigma = np.empty(K)
    for k in range(K):
        n = ns[k]
        rho = matvec(R, grasp_r[k])
        Rt = matmul(R, grasp_R[k])
        r, _ = log3_and_jlog3(matmul(tool_R[k], Rt.T))
        J = Js[k, :, :n].copy()
        tw = matvec(J, qds[k, :n])
        gv = np.empty(6)  # G V = (v + w x rho, w)
        gv[0] = V[0] + V[4] * rho[2] - V[5] * rho[1]
        gv[1] = V[1] + V[5] * rho[0] - V[3] * rho[2]
        gv[2] = V[2] + V[3] * rho[1] - V[4] * rho[0]
        gv[3:] = V[3:]
        for i in range(3):
            res[k, i] = tool_p[k, i] - p[i] - rho[i]
            res[k, 3 + i] = r[i]
        for i in range(6):
            res[k, 6 + i] = tw[i] - gv[i]
        sigma[k] = np.linalg.svd(J)[1][-1]
    return res, sigma


@dataclass(frozen=True, eq=False)
class CompiledChain:
    """A `SpatialSystem`'s dynamics in one compiled call (`plant_rate`; module
    docstring): `dynamics` is `SpatialSystem.reduced_dynamics` (eq. 9 in 6-D) and
    `derivative` the integrator's ``dy/dt`` (`SpatialSystem.derivative`, the
    simulator's ``engine="kkt"`` plant, as
    `dualarm.model.spatial_pin.PinocchioChain.derivative`). Build it once per
    system (`SpatialSystem.compiled`): it reads the arms' tables when built.

    Parameters
    ----------
    plant : SpatialSystem
    gains : (k_v, k_p), optional
        Baumgarte gains on the grasps' velocity and pose errors (1/s, 1/s^2); the
        default (0, 0) is the dynamics as they are.
    """

    plant: SpatialSystem
    gains: tuple = (0.0, 0.0)
    _args: tuple = field(init=False, repr=False)
    _sizes: list = field(init=False, repr=False)
    _N: int = field(init=False, repr=False)
    _spans: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sizes = [a.n for a in self.plant.arms]
        ends = np.cumsum([0, *sizes]).tolist()
        object.__setattr__(self, "_sizes", sizes)
        object.__setattr__(self, "_N", int(ends[-1]))
        object.__setattr__(self, "_spans", tuple(zip(ends[:-1], ends[1:], strict=True)))
        object.__setattr__(self, "_args", (
            *stack_tables(self.plant.arms), np.array(sizes, dtype=np.int64),
            *payload_arrays(self.plant), np.array(self.plant.gravity, dtype=float),
            float(self.gains[0]), float(self.gains[1])))

    def _torques(self, taus) -> np.ndarray:
        """Every arm's torques (one array per arm) as one float array (N,)."""
        try:
            tau = np.concatenate(taus, dtype=float)
        except ValueError as exc:
            raise ValueError(f"tau must be one 1-D array per arm ({self._sizes} joints): "
                             f"{exc}") from None
        if tau.size != self._N or len(taus) != len(self._sizes):
            raise ValueError(f"tau must give {self._N} torques in all, one array per arm "
                             f"of {self._sizes} joints; got {[np.size(t) for t in taus]}")
        return tau

    def derivative(self, y, taus) -> np.ndarray:
        """``dy/dt`` of `SpatialSystem.pack`'s vector ``y`` under ``taus`` (one array
        per arm)."""
        return plant_rate(np.ascontiguousarray(y, dtype=float), self._torques(taus),
                          *self._args)[0]

    def closure(self, y) -> tuple[np.ndarray, np.ndarray]:
        """`closure_at` at `SpatialSystem.pack`'s vector ``y``: the grasps' residuals
        (K, 12) and each arm's smallest singular value of ``J`` (K,)."""
        a = self._args
        return closure_at(np.ascontiguousarray(y, dtype=float), *a[:13], a[13], a[14])

    def dynamics(self, s: SpatialState, tau) -> SpatialDynamics:
        """The accelerations and grasp wrenches at state ``s`` under ``tau`` (one array
        per arm): `SpatialSystem.reduced_dynamics`'s numbers to rounding (with the
        Baumgarte terms of ``gains``, if any, as `SpatialSystem.constrained_dynamics`)."""
        N = self._N
        dy, F = plant_rate(self.plant.pack(s), self._torques(tau), *self._args)
        return SpatialDynamics(dy[2 * N + 12:2 * N + 18],
                               tuple(dy[N + a:N + b] for a, b in self._spans), F)


def warm_up() -> None:
    """Compile (or load) `plant_rate` and `closure_at` on made-up tables of two 7-joint
    arms (no Pinocchio needed)."""
    K, n = 2, 7
    N = K * n
    y = np.zeros(2 * N + 18)
    y[2 * N + 3:2 * N + 12] = np.eye(3).ravel()
    I3, e3 = np.eye(3), np.zeros(3)
    plant_rate(y, np.ones(N), *made_up_tables(K, n), np.full(K, n, dtype=np.int64),
               np.zeros((K, 3)), np.stack([I3] * K), 1.0, e3.copy(), I3.copy(),
               np.array([0.0, 0.0, -9.81]), 20.0, 100.0)
    closure_at(y, *made_up_tables(K, n), np.full(K, n, dtype=np.int64), np.zeros((K, 3)),
               np.stack([I3] * K))
