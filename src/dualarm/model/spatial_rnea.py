"""A spatial arm's terms in compiled code, from the tables of its Pinocchio model
(docs/conventions.md, "Spatial arms").

`SpatialArm.control_terms` asks Pinocchio for ``M``, ``h = C qd + g``, ``g``, the
tool's ``J`` and ``Jdot qd`` and its pose, one Python call per arm and evaluation.
`arm_terms` computes the same numbers in a compiled kernel, so that the fused
closed loop (`dualarm.sim.spatial_loop`) is one compiled call, Pinocchio's calls
included. The model stays Pinocchio's: `arm_tables` reads its joint placements,
axes, link inertias, armature, tool frame and gravity; Pinocchio remains the
oracle the tests hold this to (to 1e-12).

The algorithms (Featherstone, "Rigid Body Dynamics Algorithms", 2008, ch. 5 and 6),
written in world axes with spatial vectors at the world origin, angular part first
(motion ``(w, v_O)``, force ``(n_O, f)``):

* forward: ``T_i = T_parent X_i exp([a_i] q_i)``; joint ``i``'s motion subspace
  ``S_i = (a_i, p_i x a_i)`` (``a_i`` its axis, ``p_i`` its origin, world axes);
  velocity ``v_i = v_parent + S_i qd_i``; acceleration at ``qdd = 0``
  ``a_i = a_parent + v_i x S_i qd_i``;
* RNEA (Newton-Euler) backward: ``f_i = I_i a_i + v_i x* I_i v_i`` summed over the
  subtree, ``h_i = S_i . (f + f_g)`` with the gravity forces ``f_g = I_i (0, -g)``,
  ``g_i = S_i . f_g`` (Pinocchio's ``nle`` and ``computeGeneralizedGravity``);
* CRBA: composite inertias ``I^c_j`` of each subtree, ``M_ij = S_i . I^c_j S_j``
  for ``i`` an ancestor of ``j`` (or ``j``), plus the armature on the diagonal
  (Pinocchio's ``crba``);
* the tool frame ``T_t = T_j X_t`` on joint ``j``: ``J``'s column of each ancestor
  ``i`` of ``j`` is ``(a_i x (p_t - p_i), a_i)`` (linear first, Pinocchio's
  ``LOCAL_WORLD_ALIGNED``), and ``Jdot qd`` is its classical acceleration at
  ``qdd = 0``: ``(a_O + alpha x p_t + w x (v_O + w x p_t), alpha)`` from joint
  ``j``'s spatial acceleration ``(alpha, a_O)`` and velocity ``(w, v_O)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import kernel

__all__ = ["ArmTables", "arm_tables", "stack_tables", "arm_terms", "chain_arm_terms",
           "made_up_tables", "warm_up"]


class ArmTables(NamedTuple):
    """One arm's model as arrays (`arm_tables`), joints ``0 .. n - 1``.

    Attributes
    ----------
    parent : (n,) int
        Each joint's parent joint, -1 for the base.
    place_R : (n, 3, 3), place_p : (n, 3)
        Each joint's placement in its parent's frame (the base's: in the world).
    axis : (n, 3)
        Each joint's unit axis in its own frame.
    mass : (n,), lever : (n, 3), inertia : (n, 3, 3)
        The link on each joint: mass (kg), centre of mass (m) and rotational inertia
        about it (kg m^2), in the joint's frame.
    armature : (n,)
        Added to ``M``'s diagonal (kg m^2), as Pinocchio's ``crba`` adds it.
    tool_joint : int
        The joint the tool frame is on.
    tool_R : (3, 3), tool_p : (3,)
        The tool frame's placement on that joint.
    gravity : (3,)
        m/s^2, world axes.
    """

    parent: np.ndarray
    place_R: np.ndarray
    place_p: np.ndarray
    axis: np.ndarray
    mass: np.ndarray
    lever: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    tool_joint: int
    tool_R: np.ndarray
    tool_p: np.ndarray
    gravity: np.ndarray


_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
         "JointModelRZ": (0.0, 0.0, 1.0)}


def arm_tables(arm) -> ArmTables:
    """The tables of ``arm``'s Pinocchio model (a `SpatialArm`: revolute joints, one
    angle each, in the model's joint order)."""
    m = arm.model
    n = m.nv
    axis = np.empty((n, 3))
    for j in range(1, m.njoints):
        name = m.joints[j].shortname()
        if name in _AXES:
            axis[j - 1] = _AXES[name]
        else:  # JointModelRevoluteUnaligned (SpatialArm admits no other)
            a = np.array(m.joints[j].extract().axis, dtype=float)
            axis[j - 1] = a / np.linalg.norm(a)
    frame = m.frames[arm._tool_id]
    return ArmTables(
        parent=np.array([m.parents[j] - 1 for j in range(1, m.njoints)], dtype=np.int64),
        place_R=np.array([m.jointPlacements[j].rotation for j in range(1, m.njoints)]),
        place_p=np.array([m.jointPlacements[j].translation for j in range(1, m.njoints)]),
        axis=axis,
        mass=np.array([m.inertias[j].mass for j in range(1, m.njoints)]),
        lever=np.array([m.inertias[j].lever for j in range(1, m.njoints)]),
        inertia=np.array([m.inertias[j].inertia for j in range(1, m.njoints)]),
        armature=np.array(m.armature, dtype=float),
        tool_joint=int(frame.parentJoint) - 1,
        tool_R=np.array(frame.placement.rotation),
        tool_p=np.array(frame.placement.translation),
        gravity=np.array(m.gravity.linear, dtype=float))


def stack_tables(arms) -> tuple[np.ndarray, ...]:
    """`arm_tables` of every arm, padded to the largest and stacked: the arguments
    of `chain_arm_terms` after ``qs, qds`` (``parent`` (K, n), ``place_R`` (K, n, 3,
    3), ..., ``tool_joint`` (K,), ``tool_R`` (K, 3, 3), ``tool_p`` (K, 3),
    ``gravity`` (K, 3))."""
    tabs = [arm_tables(a) for a in arms]
    K, n = len(tabs), max(t.mass.size for t in tabs)
    out = []
    for name in ArmTables._fields:
        first = getattr(tabs[0], name)
        if name in ("tool_joint",):
            out.append(np.array([t.tool_joint for t in tabs], dtype=np.int64))
        elif name in ("tool_R", "tool_p", "gravity"):
            out.append(np.array([getattr(t, name) for t in tabs], dtype=float))
        else:
            arr = np.zeros((K, n, *np.shape(first)[1:]), dtype=np.asarray(first).dtype)
            if name == "parent":
                arr[...] = -1
            for k, t in enumerate(tabs):
                arr[k, :t.mass.size] = getattr(t, name)
            out.append(arr)
    return tuple(out)


@kernel
def arm_terms(q, qd, n, parent, place_R, place_p, axis, mass, lever, inertia, armature,
              tool_joint, tool_R, tool_p, gravity, M, h, g, J, jdq, p_t, R_t):
    """Fill ``M`` (n, n), ``h = C qd + g`` (n,), ``g`` (n,), the tool's ``J`` (6, n)
    and ``Jdot qd`` (6,) (linear first, world axes) and its origin ``p_t`` (3,) and
    axes ``R_t`` (3, 3) at ``(q, qd)`` (n,) from the arm's tables (`ArmTables`; the
    module docstring's algorithms: `SpatialArm.control_terms`'s numbers)."""
    oR = np.empty((n, 3, 3))
    vec = np.zeros((14, n, 3))  # one allocation for the 3-vectors per joint
    op, ax, sx = vec[0], vec[1], vec[2]  # S_i = (ax, sx)
    w, v, aw, av = vec[3], vec[4], vec[5], vec[6]
    fn, ff = vec[7], vec[8]  # the subtree's Newton-Euler force (moment at O, force) ...
    gn, gf = vec[9], vec[10]  # ... and its gravity force
    ch = vec[11]  # the subtree's composite inertia: first moment, mass, inertia at O
    cc = vec[12, 0]  # the link's c.m.
    cm = vec[13, :, 0]
    cI = np.zeros((n, 3, 3))
    mats = np.empty((3, 3, 3))
    Rq, A, Ic = mats[0], mats[1], mats[2]
    for i in range(n):
        # exp([u] q): Rodrigues
        u0, u1, u2 = axis[i, 0], axis[i, 1], axis[i, 2]
        c, s = np.cos(q[i]), np.sin(q[i])
        t = 1.0 - c
        Rq[0, 0] = c + t * u0 * u0
        Rq[0, 1] = t * u0 * u1 - s * u2
        Rq[0, 2] = t * u0 * u2 + s * u1
        Rq[1, 0] = t * u1 * u0 + s * u2
        Rq[1, 1] = c + t * u1 * u1
        Rq[1, 2] = t * u1 * u2 - s * u0
        Rq[2, 0] = t * u2 * u0 - s * u1
        Rq[2, 1] = t * u2 * u1 + s * u0
        Rq[2, 2] = c + t * u2 * u2
        j = parent[i]
        if j < 0:
            for r in range(3):
                op[i, r] = place_p[i, r]
                for col in range(3):
                    A[r, col] = place_R[i, r, col]
        else:
            for r in range(3):
                acc = oR[j, r, 0] * place_p[i, 0] + oR[j, r, 1] * place_p[i, 1] \
                    + oR[j, r, 2] * place_p[i, 2]
                op[i, r] = acc + op[j, r]
                for col in range(3):
                    A[r, col] = oR[j, r, 0] * place_R[i, 0, col] \
                        + oR[j, r, 1] * place_R[i, 1, col] + oR[j, r, 2] * place_R[i, 2, col]
        for r in range(3):
            ax[i, r] = A[r, 0] * u0 + A[r, 1] * u1 + A[r, 2] * u2
            for col in range(3):
                oR[i, r, col] = A[r, 0] * Rq[0, col] + A[r, 1] * Rq[1, col] \
                    + A[r, 2] * Rq[2, col]
        p0, p1, p2 = op[i, 0], op[i, 1], op[i, 2]
        a0, a1, a2 = ax[i, 0], ax[i, 1], ax[i, 2]
        sx[i, 0] = p1 * a2 - p2 * a1
        sx[i, 1] = p2 * a0 - p0 * a2
        sx[i, 2] = p0 * a1 - p1 * a0
        qdi = qd[i]
        for r in range(3):
            w[i, r] = (0.0 if j < 0 else w[j, r]) + ax[i, r] * qdi
            v[i, r] = (0.0 if j < 0 else v[j, r]) + sx[i, r] * qdi
        # a_i = a_parent + v_i x S_i qd_i: (w x a, w x s + v x a)
        wi0, wi1, wi2 = w[i, 0], w[i, 1], w[i, 2]
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
        s0, s1, s2 = sx[i, 0], sx[i, 1], sx[i, 2]
        d0 = (wi1 * a2 - wi2 * a1) * qdi
        d1 = (wi2 * a0 - wi0 * a2) * qdi
        d2 = (wi0 * a1 - wi1 * a0) * qdi
        e0 = (wi1 * s2 - wi2 * s1 + vi1 * a2 - vi2 * a1) * qdi
        e1 = (wi2 * s0 - wi0 * s2 + vi2 * a0 - vi0 * a2) * qdi
        e2 = (wi0 * s1 - wi1 * s0 + vi0 * a1 - vi1 * a0) * qdi
        if j < 0:
            aw[i, 0], aw[i, 1], aw[i, 2] = d0, d1, d2
            av[i, 0], av[i, 1], av[i, 2] = e0, e1, e2
        else:
            aw[i, 0], aw[i, 1], aw[i, 2] = aw[j, 0] + d0, aw[j, 1] + d1, aw[j, 2] + d2
            av[i, 0], av[i, 1], av[i, 2] = av[j, 0] + e0, av[j, 1] + e1, av[j, 2] + e2
        # the link: c.m. c and inertia Ic about it, world axes
        m = mass[i]
        for r in range(3):
            cc[r] = oR[i, r, 0] * lever[i, 0] + oR[i, r, 1] * lever[i, 1] \
                + oR[i, r, 2] * lever[i, 2] + op[i, r]
        for r in range(3):
            for col in range(3):
                A[r, col] = oR[i, r, 0] * inertia[i, 0, col] + oR[i, r, 1] * inertia[i, 1, col] \
                    + oR[i, r, 2] * inertia[i, 2, col]
        for r in range(3):
            for col in range(3):
                Ic[r, col] = A[r, 0] * oR[i, col, 0] + A[r, 1] * oR[i, col, 1] \
                    + A[r, 2] * oR[i, col, 2]
        c0, c1, c2 = cc[0], cc[1], cc[2]
        # momentum of v_i: L = m (v_O + w x c), H = Ic w + c x L
        L0 = m * (vi0 + wi1 * c2 - wi2 * c1)
        L1 = m * (vi1 + wi2 * c0 - wi0 * c2)
        L2 = m * (vi2 + wi0 * c1 - wi1 * c0)
        H0 = Ic[0, 0] * wi0 + Ic[0, 1] * wi1 + Ic[0, 2] * wi2 + c1 * L2 - c2 * L1
        H1 = Ic[1, 0] * wi0 + Ic[1, 1] * wi1 + Ic[1, 2] * wi2 + c2 * L0 - c0 * L2
        H2 = Ic[2, 0] * wi0 + Ic[2, 1] * wi1 + Ic[2, 2] * wi2 + c0 * L1 - c1 * L0
        # I a_i, the same with (alpha, a_O)
        x0, x1, x2 = aw[i, 0], aw[i, 1], aw[i, 2]
        y0 = m * (av[i, 0] + x1 * c2 - x2 * c1)
        y1 = m * (av[i, 1] + x2 * c0 - x0 * c2)
        y2 = m * (av[i, 2] + x0 * c1 - x1 * c0)
        z0 = Ic[0, 0] * x0 + Ic[0, 1] * x1 + Ic[0, 2] * x2 + c1 * y2 - c2 * y1
        z1 = Ic[1, 0] * x0 + Ic[1, 1] * x1 + Ic[1, 2] * x2 + c2 * y0 - c0 * y2
        z2 = Ic[2, 0] * x0 + Ic[2, 1] * x1 + Ic[2, 2] * x2 + c0 * y1 - c1 * y0
        # f = I a + v x* (I v): (z + w x H + v_O x L, y + w x L)
        fn[i, 0] += z0 + wi1 * H2 - wi2 * H1 + vi1 * L2 - vi2 * L1
        fn[i, 1] += z1 + wi2 * H0 - wi0 * H2 + vi2 * L0 - vi0 * L2
        fn[i, 2] += z2 + wi0 * H1 - wi1 * H0 + vi0 * L1 - vi1 * L0
        ff[i, 0] += y0 + wi1 * L2 - wi2 * L1
        ff[i, 1] += y1 + wi2 * L0 - wi0 * L2
        ff[i, 2] += y2 + wi0 * L1 - wi1 * L0
        # gravity: I (0, -g) = (c x (-m g), -m g)
        G0, G1, G2 = -m * gravity[0], -m * gravity[1], -m * gravity[2]
        gn[i, 0] += c1 * G2 - c2 * G1
        gn[i, 1] += c2 * G0 - c0 * G2
        gn[i, 2] += c0 * G1 - c1 * G0
        gf[i, 0] += G0
        gf[i, 1] += G1
        gf[i, 2] += G2
        # the link's inertia at O: Ic + m (|c|^2 I - c c^T)
        cm[i] += m
        cs = c0 * c0 + c1 * c1 + c2 * c2
        for r in range(3):
            ch[i, r] += m * cc[r]
            for col in range(3):
                cI[i, r, col] += Ic[r, col] - m * cc[r] * cc[col] + (m * cs if r == col else 0.0)
    for i in range(n):
        for j in range(n):
            M[i, j] = 0.0
    for i in range(n - 1, -1, -1):  # backward: the subtrees are complete at i
        h[i] = 0.0
        g[i] = 0.0
        for r in range(3):
            g[i] += ax[i, r] * gn[i, r] + sx[i, r] * gf[i, r]
            h[i] += ax[i, r] * (fn[i, r] + gn[i, r]) + sx[i, r] * (ff[i, r] + gf[i, r])
        # I^c_i S_i: L = m s + a x h_c, H = I_O a + h_c x s
        a0, a1, a2 = ax[i, 0], ax[i, 1], ax[i, 2]
        s0, s1, s2 = sx[i, 0], sx[i, 1], sx[i, 2]
        k0, k1, k2 = ch[i, 0], ch[i, 1], ch[i, 2]
        L0 = cm[i] * s0 + a1 * k2 - a2 * k1
        L1 = cm[i] * s1 + a2 * k0 - a0 * k2
        L2 = cm[i] * s2 + a0 * k1 - a1 * k0
        H0 = cI[i, 0, 0] * a0 + cI[i, 0, 1] * a1 + cI[i, 0, 2] * a2 + k1 * s2 - k2 * s1
        H1 = cI[i, 1, 0] * a0 + cI[i, 1, 1] * a1 + cI[i, 1, 2] * a2 + k2 * s0 - k0 * s2
        H2 = cI[i, 2, 0] * a0 + cI[i, 2, 1] * a1 + cI[i, 2, 2] * a2 + k0 * s1 - k1 * s0
        j = i
        while j >= 0:
            Mji = ax[j, 0] * H0 + ax[j, 1] * H1 + ax[j, 2] * H2 \
                + sx[j, 0] * L0 + sx[j, 1] * L1 + sx[j, 2] * L2
            M[j, i] = Mji
            M[i, j] = Mji
            j = parent[j]
        M[i, i] += armature[i]
        j = parent[i]
        if j >= 0:
            cm[j] += cm[i]
            for r in range(3):
                fn[j, r] += fn[i, r]
                ff[j, r] += ff[i, r]
                gn[j, r] += gn[i, r]
                gf[j, r] += gf[i, r]
                ch[j, r] += ch[i, r]
                for col in range(3):
                    cI[j, r, col] += cI[i, r, col]
    # the tool frame
    jt = tool_joint
    for r in range(3):
        p_t[r] = oR[jt, r, 0] * tool_p[0] + oR[jt, r, 1] * tool_p[1] \
            + oR[jt, r, 2] * tool_p[2] + op[jt, r]
        for col in range(3):
            R_t[r, col] = oR[jt, r, 0] * tool_R[0, col] + oR[jt, r, 1] * tool_R[1, col] \
                + oR[jt, r, 2] * tool_R[2, col]
    for i in range(n):
        for r in range(6):
            J[r, i] = 0.0
    j = jt
    while j >= 0:
        d0, d1, d2 = p_t[0] - op[j, 0], p_t[1] - op[j, 1], p_t[2] - op[j, 2]
        a0, a1, a2 = ax[j, 0], ax[j, 1], ax[j, 2]
        J[0, j] = a1 * d2 - a2 * d1
        J[1, j] = a2 * d0 - a0 * d2
        J[2, j] = a0 * d1 - a1 * d0
        J[3, j] = a0
        J[4, j] = a1
        J[5, j] = a2
        j = parent[j]
    t0, t1, t2 = p_t[0], p_t[1], p_t[2]
    wi0, wi1, wi2 = w[jt, 0], w[jt, 1], w[jt, 2]
    x0, x1, x2 = aw[jt, 0], aw[jt, 1], aw[jt, 2]
    u0 = v[jt, 0] + wi1 * t2 - wi2 * t1  # the tool point's velocity
    u1 = v[jt, 1] + wi2 * t0 - wi0 * t2
    u2 = v[jt, 2] + wi0 * t1 - wi1 * t0
    jdq[0] = av[jt, 0] + x1 * t2 - x2 * t1 + wi1 * u2 - wi2 * u1
    jdq[1] = av[jt, 1] + x2 * t0 - x0 * t2 + wi2 * u0 - wi0 * u2
    jdq[2] = av[jt, 2] + x0 * t1 - x1 * t0 + wi0 * u1 - wi1 * u0
    jdq[3] = x0
    jdq[4] = x1
    jdq[5] = x2


@kernel
def chain_arm_terms(qs, qds, ns, parent, place_R, place_p, axis, mass, lever, inertia,
                    armature, tool_joint, tool_R, tool_p, gravity, Ms, hs, gs, Js, jdqs,
                    tool_ps, tool_Rs):
    """`arm_terms` for each of K arms, padded (``qs``, ``qds`` (K, n); the tables
    `stack_tables`'s; ``Ms`` (K, n, n) ... ``tool_Rs`` (K, 3, 3), as
    `dualarm.model.spatial_kernels.chain_rate` takes them)."""
    for k in range(ns.shape[0]):
        m = ns[k]
        arm_terms(qs[k, :m], qds[k, :m], m, parent[k, :m], place_R[k, :m], place_p[k, :m],
                  axis[k, :m], mass[k, :m], lever[k, :m], inertia[k, :m], armature[k, :m],
                  tool_joint[k], tool_R[k], tool_p[k], gravity[k], Ms[k, :m, :m], hs[k, :m],
                  gs[k, :m], Js[k, :, :m], jdqs[k], tool_ps[k], tool_Rs[k])


def made_up_tables(K: int = 2, n: int = 7) -> tuple[np.ndarray, ...]:
    """`stack_tables`'s arrays for K made-up serial arms of n joints about z (to
    compile the kernels without Pinocchio)."""
    parent = np.tile(np.arange(-1, n - 1, dtype=np.int64), (K, 1))
    R = np.tile(np.eye(3), (K, n, 1, 1))
    p = np.zeros((K, n, 3))
    p[..., 2] = 0.1
    ax = np.zeros((K, n, 3))
    ax[..., 2] = 1.0
    return (parent, R, p, ax, np.ones((K, n)), p.copy(), 0.01 * R, np.zeros((K, n)),
            np.full(K, n - 1, dtype=np.int64), np.tile(np.eye(3), (K, 1, 1)),
            np.zeros((K, 3)), np.tile([0.0, 0.0, -9.81], (K, 1)))


def warm_up() -> None:
    """Compile (or load) `chain_arm_terms` on made-up serial arms (no Pinocchio
    needed: the package's build calls this, `dualarm.study.kernel_cache`)."""
    K, n = 2, 7
    chain_arm_terms(np.zeros((K, n)), np.zeros((K, n)), np.full(K, n, dtype=np.int64),
                    *made_up_tables(K, n), np.zeros((K, n, n)), np.zeros((K, n)),
                    np.zeros((K, n)), np.zeros((K, 6, n)), np.zeros((K, 6)), np.zeros((K, 3)),
                    np.zeros((K, 3, 3)))
