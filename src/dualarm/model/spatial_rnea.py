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
           "arm_poses", "arm_motion", "add_regressor", "slotine_li_link_regressor",
           "jacobian_and_rate", "stacked_terms", "made_up_tables", "warm_up"]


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
    mats = np.empty((2, 3, 3))
    A, Ic = mats[0], mats[1]
    arm_poses(q, n, parent, place_R, place_p, axis, oR, op, ax, sx)
    arm_motion(n, parent, ax, sx, qd, vec[13, :, 1], w, v, aw, av)  # at qdd = 0 (zeros)
    for i in range(n):
        wi0, wi1, wi2 = w[i, 0], w[i, 1], w[i, 2]
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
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


@kernel
def arm_poses(q, n, parent, place_R, place_p, axis, oR, op, ax, sx):
    """Forward kinematics into ``oR`` (n, 3, 3), ``op``, ``ax``, ``sx`` (n, 3): each
    joint frame's axes and origin in the world, its axis ``a_i`` and ``p_i x a_i``
    (`arm_terms`' first pass)."""
    A = np.empty((3, 3))
    for i in range(n):
        u0, u1, u2 = axis[i, 0], axis[i, 1], axis[i, 2]
        c, s = np.cos(q[i]), np.sin(q[i])
        t = 1.0 - c
        j = parent[i]
        for r in range(3):
            if j < 0:
                op[i, r] = place_p[i, r]
                for col in range(3):
                    A[r, col] = place_R[i, r, col]
            else:
                op[i, r] = oR[j, r, 0] * place_p[i, 0] + oR[j, r, 1] * place_p[i, 1] \
                    + oR[j, r, 2] * place_p[i, 2] + op[j, r]
                for col in range(3):
                    A[r, col] = oR[j, r, 0] * place_R[i, 0, col] \
                        + oR[j, r, 1] * place_R[i, 1, col] + oR[j, r, 2] * place_R[i, 2, col]
        for r in range(3):
            ax[i, r] = A[r, 0] * u0 + A[r, 1] * u1 + A[r, 2] * u2
            # A exp([u] q), Rodrigues' rows
            x0 = c + t * u0 * u0
            x1 = t * u0 * u1 - s * u2
            x2 = t * u0 * u2 + s * u1
            y0 = t * u1 * u0 + s * u2
            y1 = c + t * u1 * u1
            y2 = t * u1 * u2 - s * u0
            z0 = t * u2 * u0 - s * u1
            z1 = t * u2 * u1 + s * u0
            z2 = c + t * u2 * u2
            oR[i, r, 0] = A[r, 0] * x0 + A[r, 1] * y0 + A[r, 2] * z0
            oR[i, r, 1] = A[r, 0] * x1 + A[r, 1] * y1 + A[r, 2] * z1
            oR[i, r, 2] = A[r, 0] * x2 + A[r, 1] * y2 + A[r, 2] * z2
        sx[i, 0] = op[i, 1] * ax[i, 2] - op[i, 2] * ax[i, 1]
        sx[i, 1] = op[i, 2] * ax[i, 0] - op[i, 0] * ax[i, 2]
        sx[i, 2] = op[i, 0] * ax[i, 1] - op[i, 1] * ax[i, 0]


@kernel
def arm_motion(n, parent, ax, sx, qd, qdd, w, v, aw, av):
    """Each joint frame's spatial velocity ``(w, v)`` and acceleration ``(aw, av)`` (n,
    3 each; world axes, at the world origin) at joint rates ``qd`` and accelerations
    ``qdd`` (no gravity): ``v_i = v_parent + S_i qd_i``,
    ``a_i = a_parent + S_i qdd_i + v_i x S_i qd_i``."""
    for i in range(n):
        j = parent[i]
        a0, a1, a2 = ax[i, 0], ax[i, 1], ax[i, 2]
        s0, s1, s2 = sx[i, 0], sx[i, 1], sx[i, 2]
        x = qd[i]
        for r in range(3):
            w[i, r] = (0.0 if j < 0 else w[j, r]) + ax[i, r] * x
            v[i, r] = (0.0 if j < 0 else v[j, r]) + sx[i, r] * x
        wi0, wi1, wi2 = w[i, 0], w[i, 1], w[i, 2]
        vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
        d = (wi1 * a2 - wi2 * a1, wi2 * a0 - wi0 * a2, wi0 * a1 - wi1 * a0)
        e = (wi1 * s2 - wi2 * s1 + vi1 * a2 - vi2 * a1,
             wi2 * s0 - wi0 * s2 + vi2 * a0 - vi0 * a2,
             wi0 * s1 - wi1 * s0 + vi0 * a1 - vi1 * a0)
        for r in range(3):
            aw[i, r] = (0.0 if j < 0 else aw[j, r]) + ax[i, r] * qdd[i] + d[r] * x
            av[i, r] = (0.0 if j < 0 else av[j, r]) + sx[i, r] * qdd[i] + e[r] * x


@kernel
def add_regressor(n, parent, oR, op, ax, sx, w, v, aw, av, g, scale, Y):
    """``Y += scale * Y_rnea`` (n, 10 n): the joint-torque regressor of RNEA at the
    motion ``(w, v, aw, av)`` (`arm_motion`) with gravity ``g`` (3,; zeros: none),
    Pinocchio's ``computeJointTorqueRegressor`` (its parameters per link:
    ``[m, m c (3), I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the joint frame's origin
    in its axes, `SpatialArm.parameters`).

    Link ``j``'s force in its frame is the body regressor times its parameters
    (Featherstone's ``f = I a + v x* I v`` written linear in them): with the frame's
    velocity ``(v_o, w)`` and spatial acceleration ``(a_o - g, alpha)``, ``alpha_o =
    a_o - g + w x v_o``, the force is ``m alpha_o + alpha x h + w x (w x h)`` and the
    moment ``I alpha + w x I w + h x alpha_o``; joint ``i`` (an ancestor of ``j``)
    takes ``S_i`` of it moved to the world origin."""
    B = np.empty((6, 10))
    F = np.empty((6, 10))
    L = np.empty((3, 6))
    for j in range(n):
        Rj = oR[j]
        pj0, pj1, pj2 = op[j, 0], op[j, 1], op[j, 2]
        # the frame's motion in its own axes, at its origin
        wl = np.empty(3)
        vl = np.empty(3)
        al = np.empty(3)
        bl = np.empty(3)
        vo = (v[j, 0] + w[j, 1] * pj2 - w[j, 2] * pj1, v[j, 1] + w[j, 2] * pj0 - w[j, 0] * pj2,
              v[j, 2] + w[j, 0] * pj1 - w[j, 1] * pj0)
        ao = (av[j, 0] + aw[j, 1] * pj2 - aw[j, 2] * pj1 - g[0],
              av[j, 1] + aw[j, 2] * pj0 - aw[j, 0] * pj2 - g[1],
              av[j, 2] + aw[j, 0] * pj1 - aw[j, 1] * pj0 - g[2])
        for r in range(3):
            wl[r] = Rj[0, r] * w[j, 0] + Rj[1, r] * w[j, 1] + Rj[2, r] * w[j, 2]
            vl[r] = Rj[0, r] * vo[0] + Rj[1, r] * vo[1] + Rj[2, r] * vo[2]
            al[r] = Rj[0, r] * aw[j, 0] + Rj[1, r] * aw[j, 1] + Rj[2, r] * aw[j, 2]
            bl[r] = Rj[0, r] * ao[0] + Rj[1, r] * ao[1] + Rj[2, r] * ao[2]
        w0, w1, w2 = wl[0], wl[1], wl[2]
        x0, x1, x2 = al[0], al[1], al[2]  # alpha
        c0 = bl[0] + w1 * vl[2] - w2 * vl[1]  # alpha_o
        c1 = bl[1] + w2 * vl[0] - w0 * vl[2]
        c2 = bl[2] + w0 * vl[1] - w1 * vl[0]
        for r in range(6):
            for col in range(10):
                B[r, col] = 0.0
        B[0, 0], B[1, 0], B[2, 0] = c0, c1, c2
        # force from h: ([alpha]x + [w]x^2) h, [w]x^2 = w w^T - |w|^2 I
        ww = w0 * w0 + w1 * w1 + w2 * w2
        wv = (w0, w1, w2)
        for r in range(3):
            for col in range(3):
                B[r, 1 + col] = wv[r] * wv[col] - (ww if r == col else 0.0)
        B[0, 2] -= x2
        B[0, 3] += x1
        B[1, 1] += x2
        B[1, 3] -= x0
        B[2, 1] -= x1
        B[2, 2] += x0
        # moment from h: h x alpha_o = -[alpha_o]x h
        B[3, 2] += c2
        B[3, 3] -= c1
        B[4, 1] -= c2
        B[4, 3] += c0
        B[5, 1] += c1
        B[5, 2] -= c0
        # moment from I: L(alpha) + [w]x L(w)
        for r in range(3):
            for col in range(6):
                L[r, col] = 0.0
        L[0, 0], L[0, 1], L[0, 3] = w0, w1, w2
        L[1, 1], L[1, 2], L[1, 4] = w0, w1, w2
        L[2, 3], L[2, 4], L[2, 5] = w0, w1, w2
        for col in range(6):
            B[3, 4 + col] = w1 * L[2, col] - w2 * L[1, col]
            B[4, 4 + col] = w2 * L[0, col] - w0 * L[2, col]
            B[5, 4 + col] = w0 * L[1, col] - w1 * L[0, col]
        B[3, 4] += x0
        B[3, 5] += x1
        B[3, 7] += x2
        B[4, 5] += x0
        B[4, 6] += x1
        B[4, 8] += x2
        B[5, 7] += x0
        B[5, 8] += x1
        B[5, 9] += x2
        # to world axes at the world origin: f_w = R f, n_O = R n + p x f_w
        for col in range(10):
            for r in range(3):
                F[r, col] = Rj[r, 0] * B[0, col] + Rj[r, 1] * B[1, col] + Rj[r, 2] * B[2, col]
            for r in range(3):
                F[3 + r, col] = Rj[r, 0] * B[3, col] + Rj[r, 1] * B[4, col] \
                    + Rj[r, 2] * B[5, col]
            F[3, col] += pj1 * F[2, col] - pj2 * F[1, col]
            F[4, col] += pj2 * F[0, col] - pj0 * F[2, col]
            F[5, col] += pj0 * F[1, col] - pj1 * F[0, col]
        i = j
        while i >= 0:  # tau_i = S_i . f = a_i . n_O + (p_i x a_i) . f_w
            for col in range(10):
                Y[i, 10 * j + col] += scale * (
                    ax[i, 0] * F[3, col] + ax[i, 1] * F[4, col] + ax[i, 2] * F[5, col]
                    + sx[i, 0] * F[0, col] + sx[i, 1] * F[1, col] + sx[i, 2] * F[2, col])
            i = parent[i]


@kernel
def slotine_li_link_regressor(q, qd, qd_r, qdd_r, n, parent, place_R, place_p, axis, mass,
                              lever, inertia, armature, tool_joint, tool_R, tool_p, gravity,
                              Y):
    """Fill ``Y`` (n, 10 n) with ``Y p = M qdd_r + C(q, qd) qd_r + g`` (the arm's tables,
    `ArmTables`; `SpatialArm.slotine_li_regressor`'s: three regressor passes,
    ``Y(q, 0, qdd_r)`` with gravity and ``(Y(q, qd + qd_r, 0) - Y(q, qd - qd_r, 0)) / 4``
    without). The armature is not a link parameter: it is left out, as Pinocchio's
    regressor leaves it."""
    oR = np.empty((n, 3, 3))
    vec = np.empty((6, n, 3))
    op, ax, sx, w, v, aw = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5]
    av = np.empty((n, 3))
    arm_poses(q, n, parent, place_R, place_p, axis, oR, op, ax, sx)
    for i in range(n):
        for j in range(10 * n):
            Y[i, j] = 0.0
    z = np.zeros(n)
    g0 = np.zeros(3)
    arm_motion(n, parent, ax, sx, z, qdd_r, w, v, aw, av)
    add_regressor(n, parent, oR, op, ax, sx, w, v, aw, av, gravity, 1.0, Y)
    x = np.empty(n)
    for sign in (1.0, -1.0):
        for i in range(n):
            x[i] = qd[i] + sign * qd_r[i]
        arm_motion(n, parent, ax, sx, x, z, w, v, aw, av)
        add_regressor(n, parent, oR, op, ax, sx, w, v, aw, av, g0, 0.25 * sign, Y)


@kernel
def jacobian_and_rate(q, qd, n, parent, place_R, place_p, axis, tool_joint, tool_R, tool_p,
                      J, Jd):
    """Fill the tool's ``J`` (6, n) (`arm_terms`') and its time derivative ``Jd`` (6, n)
    along ``qd``: column ``i`` of an ancestor of the tool's joint is
    ``(a_i x (p_t - p_i), a_i)``, so its rate is
    ``(da_i x (p_t - p_i) + a_i x (dp_t - dp_i), da_i)`` with ``da_i = w_i x a_i`` and
    ``dp`` the points' velocities (`SpatialArm.jacobians`)."""
    oR = np.empty((n, 3, 3))
    vec = np.empty((7, n, 3))
    op, ax, sx, w, v, aw, av = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6]
    arm_poses(q, n, parent, place_R, place_p, axis, oR, op, ax, sx)
    arm_motion(n, parent, ax, sx, qd, np.zeros(n), w, v, aw, av)
    jt = tool_joint
    pt = np.empty(3)
    for r in range(3):
        pt[r] = oR[jt, r, 0] * tool_p[0] + oR[jt, r, 1] * tool_p[1] + oR[jt, r, 2] * tool_p[2] \
            + op[jt, r]
    vt = (v[jt, 0] + w[jt, 1] * pt[2] - w[jt, 2] * pt[1],
          v[jt, 1] + w[jt, 2] * pt[0] - w[jt, 0] * pt[2],
          v[jt, 2] + w[jt, 0] * pt[1] - w[jt, 1] * pt[0])
    for i in range(n):
        for r in range(6):
            J[r, i] = 0.0
            Jd[r, i] = 0.0
    i = jt
    while i >= 0:
        a = (ax[i, 0], ax[i, 1], ax[i, 2])
        d = (pt[0] - op[i, 0], pt[1] - op[i, 1], pt[2] - op[i, 2])
        wi = (w[i, 0], w[i, 1], w[i, 2])
        vp = (v[i, 0] + wi[1] * op[i, 2] - wi[2] * op[i, 1],  # the joint origin's velocity
              v[i, 1] + wi[2] * op[i, 0] - wi[0] * op[i, 2],
              v[i, 2] + wi[0] * op[i, 1] - wi[1] * op[i, 0])
        da = (wi[1] * a[2] - wi[2] * a[1], wi[2] * a[0] - wi[0] * a[2],
              wi[0] * a[1] - wi[1] * a[0])
        dd = (vt[0] - vp[0], vt[1] - vp[1], vt[2] - vp[2])
        for r in range(3):
            r1, r2 = (r + 1) % 3, (r + 2) % 3
            J[r, i] = a[r1] * d[r2] - a[r2] * d[r1]
            J[3 + r, i] = a[r]
            Jd[r, i] = da[r1] * d[r2] - da[r2] * d[r1] + a[r1] * dd[r2] - a[r2] * dd[r1]
            Jd[3 + r, i] = da[r]
        i = parent[i]


@kernel
def stacked_terms(qs, qds, ns, parent, place_R, place_p, axis, mass, lever, inertia, armature,
                  tool_joint, tool_R, tool_p, gravity):
    """`chain_arm_terms` into new arrays: ``(Ms, hs, gs, Js, jdqs, tool_ps, tool_Rs)``
    (K, ...) at the stacked joints ``qs``, ``qds`` (K, n)."""
    K, nmax = qs.shape
    Ms = np.zeros((K, nmax, nmax))
    hs = np.zeros((K, nmax))
    gs = np.zeros((K, nmax))
    Js = np.zeros((K, 6, nmax))
    jdqs = np.zeros((K, 6))
    tool_ps = np.zeros((K, 3))
    tool_Rs = np.zeros((K, 3, 3))
    chain_arm_terms(qs, qds, ns, parent, place_R, place_p, axis, mass, lever, inertia,
                    armature, tool_joint, tool_R, tool_p, gravity, Ms, hs, gs, Js, jdqs,
                    tool_ps, tool_Rs)
    return Ms, hs, gs, Js, jdqs, tool_ps, tool_Rs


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
    stacked_terms(np.zeros((K, n)), np.zeros((K, n)), np.full(K, n, dtype=np.int64),
                  *made_up_tables(K, n))
