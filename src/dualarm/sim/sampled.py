"""Sampled-data closed loops: a digital controller on the continuous plant.

A real controller runs at a fixed period ``T``: at each sample ``t_k = t0 + k T``
it reads the joint sensors, computes torques (`dualarm.ControllerRuntime`: the
payload state from the joints, the law, the estimate's update), and the
actuators hold them until the next sample (zero-order hold). `Sampling`
describes that loop:

* ``period`` T and ``delay`` d: the torques computed at ``t_k`` are applied on
  ``[t_{k+d}, t_{k+d+1})`` (d whole periods of computation delay); before the
  first command arrives the torques are zero;
* the sensors: each joint angle reads ``q + N(0, q_noise^2)``, quantised to
  ``encoder_resolution`` (rounded to the nearest multiple; 0: none); the joint
  rates are either measured (``velocity = "measured"``:
  ``qd + N(0, qd_noise^2)``) or estimated from the encoder angles
  (``"difference"``: the backward difference ``(q_k - q_{k-1}) / T`` through a
  first-order low-pass filter of time constant ``velocity_filter``,
  ``v_k = v_{k-1} + a (d_k - v_{k-1})``, ``a = T / (velocity_filter + T)``,
  its backward-Euler discretisation; 0: no filter). The noise is Gaussian, from
  ``seed`` (NumPy's legacy generator: the compiled and the Python loops draw
  the same numbers, q then qd per sample);
* the update rule of the estimate (`dualarm.control.runtime.UPDATES`).

Between samples the plant is integrated with the held torques, one segment per
period (the controller state is constant there), by the same adaptive DOP853 as
a continuous run or, with ``integrator.method = "RK45"``, by Dormand-Prince 5(4)
on the plant alone (`dualarm.sim.rk45`: about half the evaluations at 1 kHz).
A run records every ``stride``-th sample and the last: the true plant state,
what the sensors read (``q_meas``, ``qd_meas``), the applied and the commanded
torques (``tau``, ``tau_cmd``), and the signals of a continuous run at the
sample (eq. 9 with the applied torques).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.dispatch import model_law_work
from ..control.runtime import UPDATES, step_into
from ..model.chain import joint_state_into, plant_terms_into, reduced_dynamics_into
from ..model.kernels import STATUS_OK, kernel
from .dop853 import DONE, FAILED, GUARD, _segment, loop_work, segment_work
from .rk45 import rk45_segment, rk45_work
from .signals import dynamics_signals_into

__all__ = ["COMPILED_SAMPLED", "Sampling", "SensorModel", "dop853_sampled", "VELOCITY"]

#: How the joint rates reach the controller (see the module docstring).
VELOCITY = ("measured", "difference")
#: The integrators `dop853_sampled` runs between samples (its ``method`` is the index).
COMPILED_SAMPLED = ("DOP853", "RK45")


@dataclass(frozen=True)
class Sampling:
    """A digital controller's timing and sensors (module docstring).

    Parameters
    ----------
    period : float
        Control period T (s), > 0.
    delay : int
        Whole periods between a sample and the application of its torques (>= 0).
    update : {"euler", "bounded"}
        The estimate's update rule (`dualarm.ControllerRuntime`).
    q_noise, qd_noise : float
        Standard deviations of the Gaussian sensor noise (rad, rad/s), >= 0.
    seed : int
        Seed of the noise.
    encoder_resolution : float
        Quantisation step of the joint angles (rad), >= 0 (0: none).
    velocity : {"measured", "difference"}
        Joint rates from a sensor, or from the encoder angles.
    velocity_filter : float
        Time constant (s) of the low-pass filter on differenced rates, >= 0.
    """

    period: float
    delay: int = 0
    update: str = "euler"
    q_noise: float = 0.0
    qd_noise: float = 0.0
    seed: int = 0
    encoder_resolution: float = 0.0
    velocity: str = "measured"
    velocity_filter: float = 0.0

    def __post_init__(self) -> None:
        def nonneg(name):
            v = float(getattr(self, name))
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"sampling: {name} must be a finite number >= 0, got "
                                 f"{getattr(self, name)!r}")
            object.__setattr__(self, name, v)

        p = float(self.period)
        if not (p > 0 and math.isfinite(p)):
            raise ValueError(f"sampling: period must be a positive number of seconds, got "
                             f"{self.period!r}")
        object.__setattr__(self, "period", p)
        if int(self.delay) != self.delay or self.delay < 0:
            raise ValueError(f"sampling: delay must be a whole number of periods >= 0, got "
                             f"{self.delay!r}")
        object.__setattr__(self, "delay", int(self.delay))
        for name in ("q_noise", "qd_noise", "encoder_resolution", "velocity_filter"):
            nonneg(name)
        if self.update not in UPDATES:
            raise ValueError(f"sampling: update must be one of {', '.join(UPDATES)}, got "
                             f"{self.update!r}")
        if self.velocity not in VELOCITY:
            raise ValueError(f"sampling: velocity must be one of {', '.join(VELOCITY)}, got "
                             f"{self.velocity!r}")
        object.__setattr__(self, "seed", int(self.seed))

    def settings(self) -> np.ndarray:
        """The float settings the compiled loop reads: ``[q_noise, qd_noise,
        encoder_resolution, velocity_filter, difference (0/1)]``."""
        return np.array([self.q_noise, self.qd_noise, self.encoder_resolution,
                         self.velocity_filter, float(self.velocity == "difference")])

    def n_periods(self, t0: float, tf: float) -> int:
        """The whole number of periods in ``[t0, tf]``; ValueError if it is not whole."""
        n = (tf - t0) / self.period
        k = round(n)
        if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
            raise ValueError(f"sampling: the run's span {tf - t0:g} s is not a whole number of "
                             f"periods of {self.period:g} s ({n:.6g}); change the period or "
                             "the end time")
        return int(k)


class SensorModel:
    """The sensors and the actuators' delay of a `Sampling`, read from Python (the
    Python and the MuJoCo loops): the same numbers as the compiled loop's (NumPy's
    legacy generator drawing the angles' noise, then the rates', at every sample)."""

    def __init__(self, sampling: Sampling, n_joints: int) -> None:
        self.s = sampling
        self.N = n_joints
        self.rng = np.random.RandomState(sampling.seed)  # noqa: NPY002 - numba's generator
        self.q_prev = np.zeros(n_joints)
        self.v_f = np.zeros(n_joints)
        self.alpha = sampling.period / (sampling.velocity_filter + sampling.period)
        self.queue = np.zeros((sampling.delay + 1, n_joints))

    def read(self, k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the sensors read at sample ``k`` of the true joint angles and rates."""
        s, N = self.s, self.N
        qm = q + (s.q_noise * self.rng.normal(size=N) if s.q_noise > 0 else 0.0)
        if s.encoder_resolution > 0:
            qm = s.encoder_resolution * np.floor(qm / s.encoder_resolution + 0.5)
        if s.velocity == "difference":
            d = np.zeros(N) if k == 0 else (qm - self.q_prev) / s.period
            self.v_f = self.v_f + self.alpha * (d - self.v_f)
            qdm = self.v_f.copy()
        else:
            qdm = qd + (s.qd_noise * self.rng.normal(size=N) if s.qd_noise > 0 else 0.0)
        self.q_prev = qm
        return qm, qdm

    def apply(self, k: int, command: np.ndarray) -> np.ndarray:
        """The torques the actuators apply over period ``k`` once ``command`` was computed
        at its sample: the command of ``delay`` periods before (zeros until then)."""
        d = self.s.delay
        self.queue[k % (d + 1)] = command
        return self.queue[(k + 1) % (d + 1)].copy() if k >= d else np.zeros(self.N)


@kernel
def dop853_sampled(S, P, ref, y0, t0, period, n_periods, stride, delay, update, w, near, sens,
                   seed, opt, method):
    """A sampled-data closed loop: plant ``S``, compiled law ``P`` at the period ``period``
    for ``n_periods`` periods from ``t0`` (module docstring).

    ``y0 = [plant minimal state, controller state]``; ``w`` (K,) the arm weights of the
    payload state and ``near`` the payload angle its first turn is taken near (as
    `dualarm.ControllerRuntime`); ``sens`` `Sampling.settings`; ``opt`` the
    `dop853.DOP853Settings` of the plant's integration between samples, by DOP853
    (``method`` 0) or Dormand-Prince 5(4) (1: `rk45.rk45_segment`). Records the
    samples ``0, stride, 2 stride, ...`` and the last.

    Returns ``(ts, ys, q, qd, qm, qdm, tau, tau_cmd, xdd, f, s, wr, internal, m_diag,
    t_end, y_end, reason, nfev, last_good)``: the recorded samples' times, states
    ``[plant, c]`` (c: the estimate the sample's law used), true and measured joint
    states, applied and commanded torques, payload acceleration, commanded wrench,
    sliding variable, tip wrenches, their internal part, the diagonal of eq. (9)'s
    mass matrix; where and why the run ended (`dop853.DONE`, ``GUARD``, ``FAILED``,
    ``BUDGET``, ``CLOCK``, ``STOPPED``), the evaluations and the last valid time.
    """
    ny = y0.size - P.n_state
    n = y0.size
    m = P.n_state
    N = S.L.shape[0]
    K = S.n.shape[0]
    nzt = (ny - 6) // 2
    Wk = loop_work(S, P)
    Wk.held[0] = 1.0
    W = Wk.plant
    Wc, Lw, Xw = model_law_work(P)
    Km = P.model.n.shape[0]
    q_noise, qd_noise, res_q, tf_v, diff = sens[0], sens[1], sens[2], sens[3], sens[4] != 0.0
    alpha = period / (tf_v + period)
    # numba's generator is NumPy's legacy one (the Python loop draws the same numbers)
    np.random.seed(seed)  # noqa: NPY002
    n_rec = n_periods // stride + 1 + (0 if n_periods % stride == 0 else 1)
    ts = np.empty(n_rec)
    ys = np.empty((n_rec, n))
    q_o = np.empty((n_rec, N))
    qd_o = np.empty((n_rec, N))
    qm_o = np.empty((n_rec, N))
    qdm_o = np.empty((n_rec, N))
    tau_o = np.empty((n_rec, N))
    cmd_o = np.empty((n_rec, N))
    xdd_o = np.empty((n_rec, 3))
    f_o = np.empty((n_rec, 3))
    s_o = np.empty((n_rec, 3))
    wr_o = np.empty((n_rec, K, 3))
    int_o = np.empty((n_rec, K, 3))
    m_o = np.empty((n_rec, 3))
    qm = np.empty(N)
    qdm = np.empty(N)
    q_prev = np.empty(N)
    v_f = np.zeros(N)
    tau_cmd = np.empty(N)
    queue = np.zeros((delay + 1, N))
    c = y0[ny:].copy()
    c_next = np.empty(m)
    info = np.zeros(22)
    res = np.zeros((Km, 6))
    # the integrator's arrays (`dop853.dop853_closed_loop`)
    y = y0.copy()
    y_new, y_old, f, ytmp, scale, Kst, F, ks, ybuf = segment_work(n)
    t_eval = np.empty(0)  # no samples inside a period: the segment ends at its end
    y_eval = np.empty((0, n))
    y_start = np.empty(n)
    yp = y[:ny]  # the plant's state, a view (Dormand-Prince integrates it alone)
    yp_new, fp, yp_tmp, scale_p, ks_p, Kp = rk45_work(ny)
    nfev_a = np.zeros(1, dtype=np.int64)
    last_a = np.full(1, t0)
    scratch = (np.empty((K, 3)), np.empty((K, 3)), np.empty((K, 3)), np.empty(3),
               np.empty((3, 3)), np.empty((3, 3)), np.empty(3))  # `dynamics_signals_into`'s
    i_rec = 0
    reason = DONE
    t_end = t0
    for k in range(n_periods + 1):
        t = t0 + k * period
        x = y[0:3]
        xd = y[3 + nzt:6 + nzt]
        st, _ = joint_state_into(S, W, x, y[3:3 + nzt], xd, y[6 + nzt:ny], True)
        if st != STATUS_OK:
            reason = FAILED
            break
        # the sensors
        for j in range(N):
            v = W.q[j] + (q_noise * np.random.normal() if q_noise > 0.0 else 0.0)  # noqa: NPY002
            qm[j] = res_q * math.floor(v / res_q + 0.5) if res_q > 0.0 else v
        for j in range(N):
            if diff:
                d = 0.0 if k == 0 else (qm[j] - q_prev[j]) / period
                v_f[j] += alpha * (d - v_f[j])
                qdm[j] = v_f[j]
            else:
                e = qd_noise * np.random.normal() if qd_noise > 0.0 else 0.0  # noqa: NPY002
                qdm[j] = W.qd[j] + e
            q_prev[j] = qm[j]
        # the controller (`dualarm.ControllerRuntime.step`)
        cst = step_into(P, Lw, Xw, Wc, ref.breaks, ref.coeffs, t, qm, qdm, w, near, c, period,
                        update, tau_cmd, c_next, info, res)
        if cst != STATUS_OK:
            reason = FAILED
            break
        near = info[2]
        slot = k % (delay + 1)
        for j in range(N):
            queue[slot, j] = tau_cmd[j]
        applied = queue[(k + 1) % (delay + 1)]  # (the slot just written when delay = 0)
        for j in range(N):
            Wk.tau_held[j] = applied[j] if k >= delay else 0.0
        if k % stride == 0 or k == n_periods:
            plant_terms_into(S, W, xd)
            st, _ = reduced_dynamics_into(S, W, xd, Wk.tau_held)
            ts[i_rec] = t
            for i in range(n):
                ys[i_rec, i] = y[i]
            for j in range(N):
                q_o[i_rec, j] = W.q[j]
                qd_o[i_rec, j] = W.qd[j]
                qm_o[i_rec, j] = qm[j]
                qdm_o[i_rec, j] = qdm[j]
                tau_o[i_rec, j] = Wk.tau_held[j]
                cmd_o[i_rec, j] = tau_cmd[j]
            dynamics_signals_into(S, W, x[2], i_rec, True, xdd_o, wr_o, int_o, m_o, scratch)
            for r in range(3):
                s_o[i_rec, r] = info[15 + r]
                f_o[i_rec, r] = info[18 + r]
            i_rec += 1
        t_end = t
        if k == n_periods:
            break
        # the estimate for the next period, held in the state over it
        for j in range(m):
            c[j] = c_next[j]
            y[ny + j] = c_next[j]
        b = t0 + (k + 1) * period
        for i in range(n):
            y_start[i] = y[i]
        dop853 = method == 0
        if not dop853:
            reason, t_seg = rk45_segment(S, Wk, opt, t, b, yp, yp_new, fp, yp_tmp, scale_p,
                                         ks_p, Kp, nfev_a, last_a)
            if reason == GUARD:  # the period again: DOP853 locates the event
                dop853 = True
                for i in range(ny):
                    y[i] = y_start[i]
        if dop853:
            reason, t_seg, _ = _segment(S, P, ref, Wk, opt, ny, t, b, np.inf, t_eval, y_eval,
                                        y, y_new, y_old, f, ytmp, scale, Kst, F, ks, ybuf,
                                        nfev_a, last_a)
        if reason == GUARD:
            t_end = t_seg
            break
        if reason != DONE:  # the last sample is the latest state
            for i in range(n):
                y[i] = y_start[i]
            break
    return (ts[:i_rec], ys[:i_rec], q_o[:i_rec], qd_o[:i_rec], qm_o[:i_rec], qdm_o[:i_rec],
            tau_o[:i_rec], cmd_o[:i_rec], xdd_o[:i_rec], f_o[:i_rec], s_o[:i_rec],
            wr_o[:i_rec], int_o[:i_rec], m_o[:i_rec], t_end, y, reason, nfev_a[0], last_a[0])
