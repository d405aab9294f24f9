"""MuJoCo as a second plant: dualarm's digital controller drives a MuJoCo model.

The closed chain is exported with `dualarm.to_mjcf` (weld constraints at the
grasps, MuJoCo's own constraint solver; a torque motor and a position and a
velocity sensor on every arm joint, the motors' control range the arms' torque
limits), with every arm replaced by its physically equivalent arm (the same
dynamics, positive inertias: `dualarm.physically_equivalent_arm`). Every period
the controller runtime (`dualarm.ControllerRuntime`) reads MuJoCo's joint
sensors (through the `Sampling`'s noise, quantisation and velocity estimate),
and its torques are held in ``data.ctrl`` while MuJoCo steps (its RK4 at
``timestep``) to the next sample. The result has the signals of a sampled-data
run that MuJoCo gives: the payload pose, velocity and acceleration (its slide
and hinge joints), the joint states, the applied torques (the motors' forces),
the sensor readings, the commanded torques, the controller's sliding variable,
wrench and estimates; the interaction wrenches and rho are not recorded.

MuJoCo is an optional dependency (``pip install 'dualarm[mujoco]'``).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import warnings

import numpy as np

from ..control.base import Controller
from ..control.runtime import ControllerRuntime
from ..control.trajectory import Trajectory
from ..errors import DualarmError, NonPhysicalParameterWarning, SingularityError
from ..model.mjcf import to_mjcf
from ..model.system import CooperativeSystem, CoopState, split_by_arm
from .guard import DEFAULT_GUARD, RunStatus, SingularityGuard, Status, elbow_joints
from .openloop import geometry
from .result import Execution, SimulationResult, applied_torques
from .sampled import Sampling, SensorModel

__all__ = ["simulate_mujoco", "NO_MUJOCO", "require_mujoco"]

NO_MUJOCO = ("the MuJoCo plant needs mujoco: pip install 'dualarm[mujoco]' (in a source "
             "checkout: pip install '.[mujoco]')")


def require_mujoco() -> None:
    """Raise `DualarmError` (`NO_MUJOCO`) when mujoco is not installed."""
    if importlib.util.find_spec("mujoco") is None:
        raise DualarmError(NO_MUJOCO)


def mujoco_model_xml(system: CooperativeSystem, timestep: float) -> str:
    """The MJCF of ``system`` with its physically equivalent arms, actuators and sensors;
    the welds' time constant twice the time step (the stiffest MuJoCo integrates
    stably: the runs converge to dualarm's as the step shrinks, 0.7% in the RMS errors
    of the paper's cases at 2.5e-5 s, 3% at 1e-4 s)."""
    from ..model.equivalence import physically_equivalent_arm  # (scipy.optimize: when used)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        arms = tuple(a if all(lk.inertia_com > 0 for lk in a.links)
                     else dataclasses.replace(physically_equivalent_arm(a),
                                              torque_limit=a.torque_limit)
                     for a in system.arms)
    plant = CooperativeSystem(arms, system.payload, system.elbows)
    return to_mjcf(plant, timestep=timestep, solref=(2 * timestep, 1.0), actuators=True)


def simulate_mujoco(system: CooperativeSystem, controller: Controller, trajectory: Trajectory,
                    sampling: Sampling, *, state0: CoopState | None = None,
                    t_final: float | None = None, output_rate: float = 100.0,
                    timestep: float = 2.5e-5, guard: SingularityGuard = DEFAULT_GUARD
                    ) -> SimulationResult:
    """A sampled-data closed loop on MuJoCo's model of ``system`` (module docstring).

    Parameters
    ----------
    system : CooperativeSystem
        The plant MuJoCo simulates.
    controller : Controller
        Runs through `ControllerRuntime` at ``sampling.period``.
    trajectory : Trajectory
    sampling : Sampling
        Period, delay, sensors, update rule; the span must be whole periods and
        every period a whole number of MuJoCo steps.
    state0 : CoopState, optional
        Default: at rest at the trajectory's start.
    t_final, output_rate
        As in `dualarm.simulate_closed_loop`.
    timestep : float
        MuJoCo's time step (s).
    guard : SingularityGuard
        The run stops at the first sample where an elbow's ``|sin|`` is below
        ``guard.min_sin_elbow`` (status ``singular``), as dualarm's own runs do.

    Returns
    -------
    SimulationResult
        ``execution.path`` is ``"mujoco"``.
    """
    require_mujoco()
    import mujoco

    t0 = trajectory.t_start
    tf = trajectory.t_final if t_final is None else float(t_final)
    n_per = sampling.n_periods(t0, tf)
    sub = sampling.period / timestep
    if abs(sub - round(sub)) > 1e-9 * sub or round(sub) < 1:
        raise ValueError(f"simulate_mujoco: the period {sampling.period:g} s is not a whole "
                         f"number of MuJoCo steps of {timestep:g} s")
    sub = int(round(sub))
    stride = max(1, int(round(1.0 / (output_rate * sampling.period))))
    if state0 is None:
        ref0 = trajectory(t0)
        state0 = system.state(ref0.x, ref0.xd)
    model = mujoco.MjModel.from_xml_string(mujoco_model_xml(system, timestep))
    data = mujoco.MjData(model)
    N = int(system.arrays.L.shape[0])
    data.qpos[:] = np.concatenate([state0.q_all, state0.x])
    data.qvel[:] = np.concatenate([state0.qd_all, state0.xd])
    mujoco.mj_forward(model, data)
    cmodel = getattr(controller, "model", None)
    rt = ControllerRuntime(controller, trajectory, sampling.period, update=sampling.update,
                           model=cmodel if isinstance(cmodel, CooperativeSystem) else system)
    sensors = SensorModel(sampling, N)
    elbows = elbow_joints(system)
    rec: dict[str, list] = {k: [] for k in ("t", "x", "xd", "xdd", "q", "qd", "qm", "qdm", "tau",
                                           "tau_cmd", "s", "f", "c")}
    status = Status(RunStatus.COMPLETED, f"reached t = {tf:.6g} s", tf)
    t_end = tf
    for k in range(n_per + 1):
        t = t0 + k * sampling.period
        q = data.sensordata[:N].copy()
        qd = data.sensordata[N:2 * N].copy()
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            status = Status(RunStatus.FAILED, f"MuJoCo's state is not finite near t = {t:.6g} s;"
                            " samples up to then are kept", t)
            t_end = t
            break
        margins = np.abs(np.sin(data.qpos[elbows]))
        if k > 0 and margins.min() < guard.min_sin_elbow:
            a = int(np.argmin(margins))
            status = Status(RunStatus.SINGULAR, f"stopped at t = {t:.6g} s: arm "
                            f"'{system.arms[a].name}' |sin elbow| = {margins[a]:.3g} fell below "
                            f"{guard.min_sin_elbow:g}; samples up to then are kept", t,
                            system.arms[a].name)
            t_end = t
            break
        qm, qdm = sensors.read(k, q, qd)
        c = rt.estimate
        try:
            cmd = rt.step(t, qm, qdm)
        except SingularityError as exc:
            status = Status(RunStatus.FAILED, f"{exc}; samples up to then are kept", t)
            t_end = t
            break
        data.ctrl[:] = sensors.apply(k, cmd)
        if k % stride == 0 or k == n_per:
            mujoco.mj_forward(model, data)  # the accelerations and forces of these controls
            for key, v in (("t", t), ("x", data.qpos[N:N + 3]), ("xd", data.qvel[N:N + 3]),
                           ("xdd", data.qacc[N:N + 3]), ("q", q), ("qd", qd), ("qm", qm),
                           ("qdm", qdm), ("tau", data.actuator_force), ("tau_cmd", cmd),
                           ("s", rt.sliding_variable), ("f", rt.commanded_wrench), ("c", c)):
                rec[key].append(np.array(v, dtype=float))
        if k == n_per:
            break
        for _ in range(sub):
            mujoco.mj_step(model, data)
    arr = {k: np.array(v) for k, v in rec.items()}
    ts = arr["t"]
    xr, xdr, xddr = trajectory.sample(ts)
    x = arr["x"].reshape(-1, 3)
    tau = arr["tau"].reshape(-1, N)
    return SimulationResult(
        t=ts, x=x, xd=arr["xd"].reshape(-1, 3), xdd=arr["xdd"].reshape(-1, 3),
        x_ref=xr, xd_ref=xdr, xdd_ref=xddr, error=x - xr, s=arr["s"].reshape(-1, 3),
        q=np.unwrap(arr["q"].reshape(-1, N), axis=0) if ts.size > 1 else arr["q"].reshape(-1, N),
        qd=arr["qd"].reshape(-1, N), f_ec=arr["f"].reshape(-1, 3),
        estimates=arr["c"].reshape(ts.size, -1), q_meas=arr["qm"].reshape(-1, N),
        qd_meas=arr["qdm"].reshape(-1, N), tau_cmd=arr["tau_cmd"].reshape(-1, N),
        **{"tau": tau, **applied_torques(system.arrays.tau_max, tau)},
        status=status, t_end=t_end,
        y_end=np.concatenate([system.minimal(CoopState(
            data.qpos[N:N + 3].copy(), data.qvel[N:N + 3].copy(),
            split_by_arm(data.qpos[:N].copy(), system.n_joints),
            split_by_arm(data.qvel[:N].copy(), system.n_joints))), rt.estimate]),
        arm_names=system.arm_names, n_joints=system.n_joints, nfev=0,
        estimate_names=tuple(controller.state_names), geometry=geometry(system),
        execution=Execution("mujoco", f"MuJoCo {mujoco.__version__} steps the plant (RK4, "
                            f"{timestep:g} s); the controller runs from Python"))
