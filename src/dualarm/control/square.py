"""The full-order law's arm terms in scalars, for square (3-link) arms: what
`kernels.full_order_terms_into` computes, for the compiled right-hand side.

Every quantity is formed by the same operations in the same order as there (the
same bits; `tests/control/test_control.py` compares them bit for bit), but kept in
local scalars: the array form passed a dozen small arrays (M4, M5, their
derivatives, C4, C5, T_k, dJ/dt, ...) through helpers, and its compiled code spent
most of its time storing and reloading them (the paper's full-order law step
1.39 -> 0.59 us, its right-hand side 2.13 -> 1.23 us, `benchmarks/bench_control.py`
in one run). Terms that are zero by structure (Appendix A's M4, M5 and
their derivatives are sparse) are left out: adding an exact zero changes at most
the sign of a zero.
"""

from __future__ import annotations

import math

from ..model.jit import inline_kernel
from ..model.kernels import grasp_jdot_xd_into
from ..model.linalg import mm3
from .kernels import payload_columns_into, zero_columns_into

__all__ = ["square_full_order_terms"]


@inline_kernel
def square_full_order_terms(Sm, T, F, xd, phat, v, a, shared):
    """`kernels.full_order_terms_into` (same arguments, same results in ``T`` and
    ``F.Y``) in scalars; the other `FullWork` arrays of ``F`` are not written but
    ``F.Ye``. Returns ok (False: an arm Jacobian is singular)."""
    K = Sm.n.shape[0]
    na = 5 if shared else 5 * K
    sth = T.trig[0]
    cth = T.trig[1]
    thd = xd[2]
    v0, v1, v2 = v[0], v[1], v[2]
    a0, a1, a2 = a[0], a[1], a[2]
    Y = F.Y
    zero_columns_into(Y, na + 4)
    for k in range(K):
        s0 = Sm.start[k]
        l1 = Sm.L[s0]
        l2 = Sm.L[s0 + 1]
        l3 = Sm.L[s0 + 2]
        w0 = T.qd[s0]
        w1 = T.qd[s0 + 1]
        w2 = T.qd[s0 + 2]
        off = 0 if shared else 5 * k
        p0 = phat[off]
        p1 = phat[off + 1]
        p2 = phat[off + 2]
        p3 = phat[off + 3]
        p4 = phat[off + 4]
        # Appendix A's parts M4, M5 (erratum 1) and their derivatives D[l] = dM/dq_l
        # (`kernels.arm3_mass_parts_into`), only the entries that are not zero
        q1 = T.q[s0 + 1]
        q2 = T.q[s0 + 2]
        s2 = math.sin(q1)
        c2 = math.cos(q1)
        s3 = math.sin(q2)
        c3 = math.cos(q2)
        s23 = math.sin(q1 + q2)
        c23 = math.cos(q1 + q2)
        m4_00 = 2 * l1 * c2
        m4_01 = l1 * c2  # and M4[1, 0]
        m5_00 = 2 * l2 * c3 + 2 * l1 * c23
        m5_01 = 2 * l2 * c3 + l1 * c23  # M5 symmetric; M5[2, 2] = 0
        m5_02 = l2 * c3 + l1 * c23
        m5_11 = 2 * l2 * c3
        m5_12 = l2 * c3
        d4a = -2 * l1 * s2  # D4[1, 0, 0]
        d4b = -l1 * s2  # D4[1, 0, 1], D4[1, 1, 0]
        e100 = -2 * l1 * s23  # D5[l, i, j] = D5[l, j, i]
        e101 = -l1 * s23
        e102 = -l1 * s23
        e200 = -2 * l2 * s3 - 2 * l1 * s23
        e201 = -2 * l2 * s3 - l1 * s23
        e202 = -l2 * s3 - l1 * s23
        e211 = -2 * l2 * s3
        e212 = -l2 * s3
        # their Christoffel matrices C[i, j] = 1/2 sum_l (D[l,i,j] + D[j,i,l] - D[i,j,l])
        # qd_l (`christoffel_matrix_into`); C4[i, 2], C4[2, j], C4[1, 1], C5[2, 2] are zero
        c4_00 = 0.5 * (d4a * w1)
        c4_01 = 0.5 * (d4a * w0 + (d4b + d4b) * w1)
        c4_10 = 0.5 * (-d4a * w0)
        c5_00 = 0.5 * (e100 * w1 + e200 * w2)
        c5_01 = 0.5 * (e100 * w0 + (e101 + e101) * w1 + (e201 + e102) * w2)
        c5_02 = 0.5 * (e200 * w0 + (e102 + e201) * w1 + (e202 + e202) * w2)
        c5_10 = 0.5 * (-e100 * w0 + (e201 - e102) * w2)
        c5_11 = 0.5 * (e211 * w2)
        c5_12 = 0.5 * ((e201 - e102) * w0 + e211 * w1 + (e212 + e212) * w2)
        c5_20 = 0.5 * (-e200 * w0 + (e102 - e201) * w1)
        c5_21 = 0.5 * ((e102 - e201) * w0 - e211 * w1)
        # the model arm with the estimates p: M = p1 E1 + p2 E2 + p3 E3 + p4 M4 + p5 M5
        # (`arm3_mass_from_parts_into`) and h = (p4 C4 + p5 C5) qd
        M = T.M[k]
        M[0, 0] = p3 * m4_00 + p4 * m5_00 + p0
        M[0, 1] = p3 * m4_01 + p4 * m5_01 + p1
        M[1, 0] = M[0, 1]
        M[1, 1] = p4 * m5_11 + p1
        M[0, 2] = p4 * m5_02 + p2
        M[2, 0] = M[0, 2]
        M[1, 2] = p4 * m5_12 + p2
        M[2, 1] = M[1, 2]
        M[2, 2] = p2
        T.h[k, 0] = ((p3 * c4_00 + p4 * c5_00) * w0 + (p3 * c4_01 + p4 * c5_01) * w1
                     + (p4 * c5_02) * w2)
        T.h[k, 1] = (p3 * c4_10 + p4 * c5_10) * w0 + (p4 * c5_11) * w1 + (p4 * c5_12) * w2
        T.h[k, 2] = (p4 * c5_20) * w0 + (p4 * c5_21) * w1
        # Jdot qd (`arm_jdot_qd_into`) and dJ/dt (`arm_jacobian_dot_into`) from the
        # joints' velocities
        cs0, cs1, cs2 = T.cs[s0], T.cs[s0 + 1], T.cs[s0 + 2]
        sn0, sn1, sn2 = T.sn[s0], T.sn[s0 + 1], T.sn[s0 + 2]
        u0 = w0  # the absolute link rates
        u1 = w0 + w1
        u2 = u1 + w2
        T.jdqd[k, 0] = -(l1 * u0 * u0 * cs0) - l2 * u1 * u1 * cs1 - l3 * u2 * u2 * cs2
        T.jdqd[k, 1] = -(l1 * u0 * u0 * sn0) - l2 * u1 * u1 * sn1 - l3 * u2 * u2 * sn2
        T.jdqd[k, 2] = 0.0
        grasp_jdot_xd_into(Sm.grasp[k], sth, cth, thd, T.jed[k])
        if T.jdet[k] == 0.0:
            return False
        vx1 = -(l1 * u0 * sn0)
        vy1 = l1 * u0 * cs0
        vx2 = vx1 - l2 * u1 * sn1
        vy2 = vy1 + l2 * u1 * cs1
        vx3 = vx2 - l3 * u2 * sn2
        vy3 = vy2 + l3 * u2 * cs2
        jd00, jd01, jd02 = -vy3, -(vy3 - vy1), -(vy3 - vy2)
        jd10, jd11, jd12 = vx3, vx3 - vx1, vx3 - vx2
        # T_k = J^-1 J_e, its rate dT/dt v = J^-1 (dJ_e/dt v - dJ/dt T v), and the arm's
        # velocity and acceleration arguments T v, T a + dT/dt v
        Ji = T.Jinv[k]
        ji = (Ji[0, 0], Ji[0, 1], Ji[0, 2], Ji[1, 0], Ji[1, 1], Ji[1, 2],
              Ji[2, 0], Ji[2, 1], Ji[2, 2])
        t00, t01, t02, t10, t11, t12, t20, t21, t22 = mm3(ji, T.Je[k])
        g0 = Sm.grasp[k, 0]
        g1 = Sm.grasp[k, 1]
        jed02 = (-cth * g0 + sth * g1) * thd  # dJ_e/dt: its last column
        jed12 = (-sth * g0 - cth * g1) * thd
        tv0 = t00 * v0 + t01 * v1 + t02 * v2
        tv1 = t10 * v0 + t11 * v1 + t12 * v2
        tv2 = t20 * v0 + t21 * v1 + t22 * v2
        r0 = jed02 * v2 - (jd00 * tv0 + jd01 * tv1 + jd02 * tv2)
        r1 = jed12 * v2 - (jd10 * tv0 + jd11 * tv1 + jd12 * tv2)
        ji00, ji01, _, ji10, ji11, _, ji20, ji21, _ = ji
        aq0 = t00 * a0 + t01 * a1 + t02 * a2 + (ji00 * r0 + ji01 * r1)
        aq1 = t10 * a0 + t11 * a1 + t12 * a2 + (ji10 * r0 + ji11 * r1)
        aq2 = t20 * a0 + t21 * a1 + t22 * a2 + (ji20 * r0 + ji21 * r1)
        # the arm regressor at (T v, T a + dT/dt v) (`arm3_regressor_from_parts_into`):
        # its nonzero entries
        y11 = aq0 + aq1
        y22 = aq0 + aq1 + aq2
        y03 = m4_00 * aq0 + c4_00 * tv0 + (m4_01 * aq1 + c4_01 * tv1)
        y13 = m4_01 * aq0 + c4_10 * tv0
        y04 = (m5_00 * aq0 + c5_00 * tv0 + (m5_01 * aq1 + c5_01 * tv1)
               + (m5_02 * aq2 + c5_02 * tv2))
        y14 = (m5_01 * aq0 + c5_10 * tv0 + (m5_11 * aq1 + c5_11 * tv1)
               + (m5_12 * aq2 + c5_12 * tv2))
        y24 = m5_02 * aq0 + c5_20 * tv0 + (m5_12 * aq1 + c5_21 * tv1)
        # its columns mapped to payload space, T_k^T Y_arm (`matmul_tn_into`), summed
        # over the arms that share the parameters
        for i, (ta, tb, tc) in enumerate(((t00, t10, t20), (t01, t11, t21),
                                          (t02, t12, t22))):
            Y[i, off] += ta * aq0
            Y[i, off + 1] += ta * aq1 + tb * y11
            Y[i, off + 2] += ta * aq2 + tb * aq2 + tc * y22
            Y[i, off + 3] += ta * y03 + tb * y13
            Y[i, off + 4] += ta * y04 + tb * y14 + tc * y24
    payload_columns_into(sth, cth, thd, a, v, F, na)
    return True
