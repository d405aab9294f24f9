"""Controllers: regressor identities, Lyapunov function, exact tracking, user controllers."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from conftest import paper, random_reachable_state

import dualarm as da
from dualarm.control import dispatch
from dualarm.control import kernels as ck
from dualarm.control.adaptive import PAPER_GAMMA, FullOrderAdaptive, ReducedOrderAdaptive
from dualarm.control.base import Controller, ControlOutput
from dualarm.control.square import square_full_order_terms
from dualarm.control.trajectory import BangBang, Quintic
from dualarm.model import closed_form as cf
from dualarm.model.chain import kinematics_into, plant_work
from dualarm.model.payload import coriolis_matrix_e, mass_matrix_e
from dualarm.sim.closedloop import simulate_closed_loop

TRAJ = BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
TIGHT = da.Adaptive(rtol=1e-10, atol=1e-12)


# ---------------------------------------------------------------------------
# regressors


def test_payload_regressor_definition_and_printed_forms(rng):
    for _ in range(20):
        p = rng.normal(size=4)
        th, thd = rng.uniform(-np.pi, np.pi), rng.normal()
        a, v = rng.normal(size=3), rng.normal(size=3)
        Y = ck.payload_regressor(th, thd, a, v, False)
        expected = mass_matrix_e(p, th) @ a + coriolis_matrix_e(p, th, thd) @ v
        np.testing.assert_allclose(Y @ p, expected, atol=1e-13)
        # the printed appendix: C_e evaluated at the reference rate v3 instead of thd
        Yp = ck.payload_regressor(th, thd, a, v, True)
        printed = mass_matrix_e(p, th) @ a + coriolis_matrix_e(p, th, v[2]) @ v
        np.testing.assert_allclose(Yp @ p, printed, atol=1e-13)
        # Appendix B's transpose, entry (3, 1): -s (a3) - c v3^2
        assert Yp[0, 2] == pytest.approx(-math.sin(th) * a[2] - math.cos(th) * v[2] ** 2)


def test_compiled_arm_regressor_matches_closed_form(rng):
    L = np.array([0.5, 0.4, 0.1])
    for _ in range(10):
        q, qd, v, a = (rng.uniform(-np.pi, np.pi, 3), *rng.normal(size=(3, 3)))
        np.testing.assert_allclose(ck.arm3_regressor(L, q, qd, v, a),
                                   cf.regressor(L, q, qd, v, a), atol=1e-13)
        p = rng.normal(size=5)
        np.testing.assert_allclose(ck.arm3_mass_from_p(p, L, q), cf.mass_matrix(p, L, q),
                                   atol=1e-14)


def test_arm_jacobian_dot_matches_finite_differences(rng):
    arm = paper("com").arms[0]
    q, qd = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
    h = 1e-6
    fd = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) / (2 * h)
    Jd = ck.arm_jacobian_dot(arm.lengths, np.array(arm.base, dtype=float), q, qd)
    np.testing.assert_allclose(Jd, fd, atol=1e-8)
    np.testing.assert_allclose(Jd @ qd, arm.jdot_qd(q, qd), atol=1e-12)


@pytest.fixture(params=["distal", "com"])
def full(request):
    system = paper(request.param)
    return system, FullOrderAdaptive(system, gamma=(1.0,) * 9)


def _true_full_parameters(system):
    return np.concatenate([cf.arm_parameters(system.arms[0]), system.payload.parameters])


def test_full_order_regressor_reproduces_the_closed_chain(full, rng):
    """Y(x, xd, v = xd, a = xdd) p = sum_k J_ek^T J_k^-T tau_k along the plant's own
    dynamics (eq. 9), and Y(v = 0, a) p = M_sys a."""
    system, ctrl = full
    p = _true_full_parameters(system)
    assert ctrl.state_names[-4:] == ("p_hat1", "p_hat2", "p_hat3", "p_hat4") and len(p) == 9
    for _ in range(5):
        st = random_reachable_state(system, rng, da.PAPER_START)
        tau = rng.normal(0, 0.5, 6)
        xdd = system.forward_dynamics(st, tau).xdd
        f = sum(system.payload.grasp_jacobian(k, st.x[2]).T
                @ np.linalg.inv(system.arms[k].jacobian(st.q[k])).T @ tau[3 * k:3 * k + 3]
                for k in range(2))
        np.testing.assert_allclose(ctrl.regressor(st, st.xd, xdd) @ p, f, atol=1e-10)
        a = rng.normal(size=3)
        np.testing.assert_allclose(ctrl.regressor(st, np.zeros(3), a) @ p,
                                   system.mass_matrix(st) @ a, atol=1e-10)


def test_full_order_payload_space_C_skew(full, rng):
    """dM_x/dt - 2 C_x is skew-symmetric, C_x v = Y(v, a=0) p, dM_x/dt by finite differences."""
    system, ctrl = full
    p = _true_full_parameters(system)
    st = random_reachable_state(system, rng, da.PAPER_START)
    C = np.column_stack([ctrl.regressor(st, e, np.zeros(3)) @ p for e in np.eye(3)])
    h = 1e-6
    Mp = system.mass_matrix(system.state(st.x + h * st.xd))
    Mm = system.mass_matrix(system.state(st.x - h * st.xd))
    Sk = (Mp - Mm) / (2 * h) - 2 * C
    np.testing.assert_allclose(Sk, -Sk.T, atol=1e-7)


@numba.njit(error_model="numpy")
def _full_terms_both(Sm, x, q, qd, xd, phat, v, a, shared):
    """The full-order law's arm terms by `kernels.full_order_terms_into` and by
    `square.square_full_order_terms`, each on workspaces of its own."""
    out = []
    for scalars in (False, True):
        T = plant_work(Sm)
        kinematics_into(Sm, T, x, q, qd)
        F = ck.full_work(phat.shape[0])
        if scalars:
            ok = square_full_order_terms(Sm, T, F, xd, phat, v, a, shared)
        else:
            ok = ck.full_order_terms_into(Sm, T, F, xd, phat, v, a, shared)
        out.append((ok, T.M.copy(), T.h.copy(), T.jdqd.copy(), T.jed.copy(), F.Y.copy()))
    return out


@pytest.mark.parametrize("shared, lengths", [(True, (1.0, 1.0, 1.0)), (False, (1.0, 1.0, 1.0)),
                                             (False, (1.1, 0.8, 1.3))])
def test_full_order_terms_in_scalars_are_the_same_bits(full, rng, shared, lengths):
    """The compiled law's full-order arm terms in scalars (`square_full_order_terms`)
    equal the array form's (`full_order_terms_into`, which the regressor identities
    above check) bit for bit: M, h, Jdot qd and Jdot_e xd of the model arms at random
    estimates, and the regressor Y (shared arm parameters, or five per arm; the
    second arm's links scaled by ``lengths``, so that each arm's own are read)."""
    system, _ = full
    Sm = system.arrays
    Sm = Sm._replace(L=Sm.L * np.concatenate([np.ones(3), lengths]))
    m = 9 if shared else 14
    for _ in range(20):
        st = random_reachable_state(system, rng, da.PAPER_START, vel=2.0)
        phat = rng.normal(0.0, 1.0, m)
        v, a = rng.normal(size=(2, 3))
        (ok1, *arrays1), (ok2, *arrays2) = _full_terms_both(
            Sm, st.x, st.q_all, st.qd_all, st.xd, phat, v, a, shared)
        assert ok1 and ok2
        for name, u, w in zip(("M", "h", "jdqd", "jed", "Y"), arrays1, arrays2, strict=True):
            np.testing.assert_array_equal(w, u, err_msg=name)


# ---------------------------------------------------------------------------
# closed loop


def test_full_order_exact_model_tracks_at_integrator_noise():
    system = paper("distal")
    ctrl = FullOrderAdaptive(system, gamma=(0.01,) * 9)
    res = simulate_closed_loop(system, ctrl, TRAJ, integrator=TIGHT)
    assert res.status.ok
    assert np.abs(res.error).max() < 1e-9
    np.testing.assert_allclose(res.estimates, np.tile(ctrl.initial_state(), (res.t.size, 1)),
                               atol=1e-9)


def test_full_order_lyapunov_function_never_increases():
    """V = 1/2 s^T M_x s + 1/2 p~^T Gamma p~ from wrong initial estimates."""
    system = paper("com")
    true = _true_full_parameters(system)
    gamma = np.array([0.05, 0.05, 0.05, 0.05, 0.05, 0.01, 0.05, 0.01, 0.01])
    p0 = true * np.array([1.3, 0.7, 1.5, 0.8, 1.2, 0.5, 1.6, 1.0, 1.0]) + [0, 0, 0, 0, 0, 0, 0,
                                                                            0.05, -0.05]
    ctrl = FullOrderAdaptive(system, gamma=tuple(gamma), p_hat0=tuple(p0))
    res = simulate_closed_loop(system, ctrl, TRAJ, integrator=TIGHT)
    assert res.status.ok
    V = []
    for i in range(res.t.size):
        st = system.from_minimal(np.concatenate([res.x[i], res.xd[i]]))
        s = res.s[i]
        pt = res.estimates[i] - true
        V.append(0.5 * s @ system.mass_matrix(st) @ s + 0.5 * pt @ (gamma * pt))
    V = np.array(V)
    assert V[0] > 1e-3
    assert np.max(np.diff(V)) < 1e-9 * V[0]
    assert V[-1] < V[0]


def test_reduced_order_tracks_exactly_when_the_model_is_the_plant():
    """Massless-arm limit: arms of 1e-9 kg, the payload model equal to the payload. The
    reduced model then is the plant, and the tracking error stays at noise level."""
    links = tuple(da.Link(lk.length, 1e-9, lk.com_proximal, 1e-12)
                  for lk in da.paper_links("com"))
    arms = (da.Arm(links, base=(0, 0.5, 0), name="A"), da.Arm(links, base=(0, -0.5, 0), name="B"))
    system = da.CooperativeSystem(arms, da.paper_payload(1.0), (-1, 1))
    ctrl = ReducedOrderAdaptive(system)
    res = simulate_closed_loop(system, ctrl, TRAJ, integrator=TIGHT)
    assert res.status.ok
    assert np.abs(res.error).max() < 1e-7
    assert np.abs(res.estimates - system.payload.parameters).max() < 1e-6


def test_adaptation_off_holds_the_estimates_and_adaptive_beats_fixed():
    system = paper("distal")
    fixed = simulate_closed_loop(system, ReducedOrderAdaptive(system, adapt=False), TRAJ)
    adaptive = simulate_closed_loop(system, ReducedOrderAdaptive(system), TRAJ)
    assert fixed.status.ok and adaptive.status.ok
    np.testing.assert_array_equal(fixed.estimates, np.tile(system.payload.parameters,
                                                           (fixed.t.size, 1)))
    rms = lambda r: np.sqrt(np.mean(r.error ** 2, axis=0))  # noqa: E731
    assert np.all(rms(adaptive) < rms(fixed))  # the paper's finding, here at 1:1


class PayloadPD(Controller):
    """A user-written controller: PD in payload space, least-squares torques."""

    state_names = ()

    def __init__(self, model, kp=60.0, kd=15.0):
        self.model, self.kp, self.kd = model, kp, kd

    def compute(self, t, state, c, ref):
        f = self.kp * (ref.x - state.x) + self.kd * (ref.xd - state.xd)
        f = f + self.model.mass_matrix(state) @ ref.xdd
        tau = da.distribution.distribute(self.model, state, f)
        return ControlOutput(tau, np.zeros(0), f_ec=f)


def test_user_controller_runs_through_the_same_simulator():
    system = paper("com")
    res = simulate_closed_loop(system, PayloadPD(system), Quintic(da.PAPER_START, da.PAPER_GOAL,
                                                                  3.0))
    assert res.status.ok
    assert res.estimates.shape == (res.t.size, 0) and res.rho is None
    assert np.abs(res.error).max() < 5e-3  # it tracks (no Coriolis feedforward)
    assert np.all(np.isnan(res.s))  # it reports no s
    np.testing.assert_allclose(res.x[-1], da.PAPER_GOAL, atol=1e-3)


class Mutating(Controller):
    state_names = ("c1",)

    def compute(self, t, state, c, ref):
        c[0] = 1.0
        return ControlOutput(np.zeros(6), np.zeros(1))


def test_controller_state_is_read_only_inside_the_right_hand_side():
    with pytest.raises(ValueError, match="read-only"):
        simulate_closed_loop(paper("com"), Mutating(), TRAJ, t_final=0.1)


def test_controller_validation():
    system = paper("com")
    with pytest.raises(ValueError, match="lam"):
        ReducedOrderAdaptive(system, lam=-1)
    with pytest.raises(ValueError, match="gamma must have 4"):
        ReducedOrderAdaptive(system, gamma=(1, 2))
    with pytest.raises(ValueError, match="gamma is required: 9"):
        FullOrderAdaptive(system)
    assert ReducedOrderAdaptive(system).gamma == PAPER_GAMMA


# --------------------------------------------------------------------------
# the compiled-law contract and the computed-torque controller


def test_computed_torque_gives_the_commanded_acceleration(paper_sys, rng):
    """Identity of the law: under its torques the plant's eq. (9) acceleration is
    a = xdd_d - Kd (xd - xd_d) - Kp (x - x_d), at random states and references."""
    ctrl = da.ComputedTorque(paper_sys, kp=(30.0, 20.0, 40.0), kd=(9.0, 11.0, 7.0))
    traj = BangBang(da.PAPER_START, da.PAPER_GOAL, 5.0)
    for _ in range(5):
        state = random_reachable_state(paper_sys, rng, da.PAPER_START, vel=0.2)
        ref = traj(float(rng.uniform(0.1, 4.9)))
        out = ctrl.compute(0.0, state, np.zeros(0), ref)
        a = ref.xdd - np.array(ctrl.kd) * (state.xd - ref.xd) - np.array(ctrl.kp) * (
            state.x - ref.x)
        np.testing.assert_allclose(paper_sys.forward_dynamics(state, out.tau).xdd, a,
                                   rtol=1e-9, atol=1e-9)


def test_computed_torque_tracks_to_integration_precision():
    """With the exact model and a start on the reference the error stays at zero
    (integration noise), at every paper ratio, through the compiled integrator."""
    for ratio in (0.2, 1.0, 5.0):
        system = paper("distal", ratio)
        res = simulate_closed_loop(system, da.ComputedTorque(system), TRAJ)
        assert res.status.ok and res.execution.path == "compiled"
        assert np.max(np.abs(res.error)) < 1e-9
        assert res.rho is None and res.estimates.shape == (res.t.size, 0)


def test_law_record_refuses_an_unknown_law_and_the_kernel_never_falls_through():
    system = paper("distal")
    with pytest.raises(ValueError, match="unknown compiled law 99"):
        da.law_record(99, system.arrays, da.LeastSquares().pack(system))
    law = da.ReducedOrderAdaptive(system).compiled_law()._replace(law=np.int64(99))
    st = system.state(da.PAPER_START)
    ref = TRAJ(0.0)
    *_, status = dispatch.control_law(law, st.x, st.xd, st.q_all, st.qd_all, ref.x, ref.xd, ref.xdd,
                                np.array(system.payload.parameters))
    assert status == ck.STATUS_UNKNOWN_LAW


class _Bad(ReducedOrderAdaptive):
    def compiled_law(self):  # a record whose identifier names no law
        return super().compiled_law()._replace(law=np.int64(42))


def test_a_closed_loop_with_an_unknown_law_is_refused_instead_of_running_another():
    system = paper("distal")
    with pytest.raises(ValueError, match="names no law"):
        simulate_closed_loop(system, _Bad(system), TRAJ, t_final=0.5)


class _NaN(Controller):
    def compute(self, t, state, c, ref):
        return ControlOutput(np.full(6, np.nan), np.zeros(0))


def test_a_non_finite_start_is_an_error_not_a_hang():
    system = paper("distal")
    with pytest.raises(da.SingularityError, match="not finite at the start"):
        simulate_closed_loop(system, _NaN(), TRAJ, t_final=0.5)


class _PD(Controller):
    def compute(self, t, state, c, ref):
        return ControlOutput(np.zeros(6), np.zeros(0))


@pytest.mark.parametrize("ctrl, integ, guard, path, reason", [
    ("reduced", da.Adaptive(), da.SingularityGuard(), "compiled", ""),
    ("reduced", da.Adaptive(method="RK45"), da.SingularityGuard(), "compiled-rhs", "RK45"),
    ("reduced", da.FixedStep(0.01), da.SingularityGuard(), "compiled-rhs", "RK4"),
    ("reduced", da.Adaptive(), da.SingularityGuard(max_condition=1e6), "compiled-rhs",
     "max_condition"),
    ("user", da.Adaptive(), da.SingularityGuard(), "python", "_PD has no compiled law"),
])
def test_the_result_says_which_path_ran_and_why(ctrl, integ, guard, path, reason, tmp_path):
    system = paper("distal")
    c = ReducedOrderAdaptive(system) if ctrl == "reduced" else _PD()
    res = simulate_closed_loop(system, c, TRAJ, t_final=0.1, integrator=integ, guard=guard)
    assert res.execution.path == path and reason in res.execution.reason
    assert (reason == "") == (res.execution.reason == "")
    back = da.ClosedLoopResult.from_csv(res.to_csv(tmp_path / "r.csv"))
    assert back.execution == res.execution
