"""One time-series result for open- and closed-loop runs.

`SimulationResult` holds the samples of a run, one row per output time. The
open loop (`dualarm.simulate`) fills the plant's signals; the closed loop
(`dualarm.simulate_closed_loop`) adds the reference, the tracking error, the
controller's signals and estimates; the tracking-only fast path
(`simulate_tracking`) records only ``x``, ``x_ref`` and ``error``. A signal a
run does not record is None. It exports to a tidy CSV (one row per sample, one
column per named signal, SI units; ``docs/signals.md``) and reads back from it,
to a pandas DataFrame, and draws itself.
"""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from .guard import RunStatus, Status
from .record import arm_columns

__all__ = ["Execution", "SimulationResult", "applied_torques"]

CSV_MAGIC = {"closed-loop": "# dualarm closed-loop run", "open-loop": "# dualarm open-loop run"}
_AXES = {"": ("x", "y", "theta"), "v": ("vx", "vy", "omega"), "a": ("ax", "ay", "alpha")}
_JOINT_SIGNALS = ("q", "qd", "qdd", "tau")
#: A sampled-data run's joint signals: CSV column prefix -> attribute.
_SAMPLED_SIGNALS = {"qm": "q_meas", "qdm": "qd_meas", "taucmd": "tau_cmd", "sat": "saturated"}


@dataclass(frozen=True)
class Execution:
    """Which code ran a simulation, and why no faster path was taken.

    Attributes
    ----------
    path : {"compiled", "compiled-rhs", "python", "mujoco"}
        The whole integration compiled; the compiled right-hand side under a
        Python-driven integrator; Python callbacks (the controller's
        `compute`, or an open loop's torque function) at every stage; or MuJoCo
        as the plant (`dualarm.sim.mujoco_plant`).
    reason : str
        Empty for ``"compiled"``; else what kept the run off the faster path.
    """

    path: str
    reason: str = ""


@dataclass(frozen=True)
class SimulationResult:
    """Samples of a run, one row per output time; signals not recorded are None.

    Attributes
    ----------
    t : ndarray, shape (S,)
        Sample times (s).
    x : ndarray, shape (S, 3)
        Payload pose (m, m, rad).
    status : Status
        How the run ended; every sample up to then is kept.
    t_end : float
        Time the run ended (s); samples cover [t0, t_end].
    y_end : ndarray
        State where the run ended: the plant's minimal state, then (closed
        loop) the controller's.
    arm_names : tuple of str
    n_joints : tuple of int
    nfev : int
        Right-hand-side evaluations.
    execution : Execution
        Which code ran the integration.
    xd, xdd : ndarray, shape (S, 3)
        Payload velocity and acceleration.
    q, qd, qdd, tau : ndarray, shape (S, N)
        Joint angles (unwrapped in time), rates, accelerations (open loop) and
        torques (N m) of all arms, concatenated arm by arm (`arm_slice`).
    wrenches : ndarray, shape (S, K, 3)
        Wrench the payload exerts on each arm's tip (eqs. 7-8).
    x_ref, xd_ref, xdd_ref : ndarray, shape (S, 3)
        Closed loop: the desired pose, velocity and acceleration.
    error : ndarray, shape (S, 3)
        Closed loop: the tracking error ``x - x_ref`` (m, m, rad).
    s : ndarray, shape (S, 3)
        Closed loop: the sliding variable ``s = xd - xd_r`` (NaN where the
        controller reports none).
    internal : ndarray, shape (S, K, 3)
        Closed loop: the internal part of the wrenches the arms exert on the payload.
    f_ec : ndarray, shape (S, 3)
        Closed loop: the commanded payload wrench (NaN where none is reported).
    estimates : ndarray, shape (S, m)
        Closed loop: the controller state (e.g. parameter estimates), named by
        `estimate_names`.
    rho : ndarray, shape (S, 3)
        Normalised payload estimates ``[p1/M11, p1/M22, p2/M33]`` with M the
        system mass matrix of eq. (9) (paper notes item 13), for controllers
        with payload estimates.
    q_meas, qd_meas : ndarray, shape (S, N)
        Sampled-data run (`dualarm.sim.sampled`): what the joint sensors read at
        the sample (noise, quantisation, differenced rates).
    tau_cmd : ndarray, shape (S, N)
        Sampled-data run: the torques the controller computed at the sample
        (``tau`` is what the actuators apply: the command of ``delay`` periods
        before).
    saturated : ndarray of bool, shape (S, N)
        With actuator torque limits (`Arm.torque_limit`): whether each joint's
        torque is at its limit (``tau`` is the applied, saturated torque).
    estimate_names : tuple of str
    geometry : dict
        What drawing the run needs: per arm its name, base pose and link
        lengths; the grasp frames ``[x, y, angle]`` in the payload frame.
    """

    t: np.ndarray
    x: np.ndarray
    status: Status
    t_end: float
    y_end: np.ndarray
    arm_names: tuple[str, ...]
    n_joints: tuple[int, ...]
    nfev: int
    execution: Execution = Execution("python", "not recorded")
    xd: np.ndarray | None = None
    xdd: np.ndarray | None = None
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    tau: np.ndarray | None = None
    wrenches: np.ndarray | None = None
    x_ref: np.ndarray | None = None
    xd_ref: np.ndarray | None = None
    xdd_ref: np.ndarray | None = None
    error: np.ndarray | None = None
    s: np.ndarray | None = None
    internal: np.ndarray | None = None
    f_ec: np.ndarray | None = None
    estimates: np.ndarray | None = None
    rho: np.ndarray | None = None
    q_meas: np.ndarray | None = None
    qd_meas: np.ndarray | None = None
    tau_cmd: np.ndarray | None = None
    saturated: np.ndarray | None = None
    estimate_names: tuple[str, ...] = ()
    geometry: dict | None = None

    @property
    def kind(self) -> str:
        """``"closed-loop"`` (a reference was tracked) or ``"open-loop"``."""
        return "closed-loop" if self.x_ref is not None else "open-loop"

    def arm_slice(self, arm: str | int) -> slice:
        """Columns of `q`, `qd`, `qdd`, `tau` that belong to one arm (by name or index)."""
        return arm_columns(self.arm_names, self.n_joints, arm)

    # ------------------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """Every recorded signal as a named column (the CSV's columns, in order)."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        for name, arr in (("", self.x), ("v", self.xd), ("a", self.xdd)):
            if arr is not None:
                for j, axis in enumerate(_AXES[name]):
                    cols[axis] = arr[:, j]
        for key, arr in (("", self.x_ref), ("v", self.xd_ref), ("a", self.xdd_ref)):
            if arr is not None:
                for j, axis in enumerate(_AXES[key]):
                    cols[f"{axis}_ref"] = arr[:, j]
        for prefix, arr in (("e", self.error), ("s", self.s)):
            if arr is not None:
                for j, axis in enumerate(("x", "y", "theta")):
                    cols[f"{prefix}_{axis}"] = arr[:, j]
        tags = [_tag(a) for a in self.arm_names]
        for sig in (*_JOINT_SIGNALS, *_SAMPLED_SIGNALS):
            arr = getattr(self, _SAMPLED_SIGNALS.get(sig, sig))
            if arr is None:
                continue
            for k, tag in enumerate(tags):
                sl = self.arm_slice(k)
                for i in range(self.n_joints[k]):
                    cols[f"{sig}_{tag}{i + 1}"] = arr[:, sl.start + i]
        for sig, arr in (("f", self.wrenches), ("fint", self.internal)):
            if arr is not None:
                for k, tag in enumerate(tags):
                    for j, comp in enumerate(("x", "y", "m")):
                        cols[f"{sig}_{tag}_{comp}"] = arr[:, k, j]
        if self.f_ec is not None:
            for j, comp in enumerate(("x", "y", "m")):
                cols[f"fec_{comp}"] = self.f_ec[:, j]
        if self.estimates is not None:
            order = sorted(range(len(self.estimate_names)),
                           key=lambda i: (not self.estimate_names[i].startswith("p_hat"), i))
            for i in order:
                cols[self.estimate_names[i]] = self.estimates[:, i]
        if self.rho is not None:
            for j in range(3):
                cols[f"rho{j + 1}"] = self.rho[:, j]
        return cols

    def to_pandas(self):
        """The `columns` as a pandas DataFrame indexed by time (pandas is optional)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimulationResult.to_pandas needs pandas: pip install pandas"
                              ) from None
        return pd.DataFrame(self.columns()).set_index("t")

    def plot(self, *, fig=None):
        """Payload pose (and, closed loop, its reference and tracking error) against time.

        Returns the matplotlib ``Figure`` (a new one unless ``fig`` is given);
        nothing is shown.
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(9, 6), layout="constrained") if fig is None else fig
        closed = self.error is not None
        axs = fig.subplots(3, 2 if closed else 1, sharex=True, squeeze=False)
        units = ("m", "m", "rad")
        for j, name in enumerate(("x", "y", "theta")):
            ax = axs[j, 0]
            ax.plot(self.t, self.x[:, j], label="payload")
            if self.x_ref is not None:
                ax.plot(self.t, self.x_ref[:, j], "--", color="0.5", label="reference")
            ax.set_ylabel(f"{name} ({units[j]})")
            if closed:
                axs[j, 1].plot(self.t, self.error[:, j], color="tab:red")
                axs[j, 1].axhline(0.0, color="0.5", lw=0.5)
                axs[j, 1].set_ylabel(f"{name} error ({units[j]})")
        axs[0, 0].legend(fontsize=8)
        for ax in axs[-1]:
            ax.set_xlabel("t (s)")
        fig.suptitle(f"{self.kind} run: {self.status.code}", fontsize=10)
        return fig

    # ------------------------------------------------------------------
    def to_csv(self, path: str | Path) -> Path:
        """Write the tidy CSV atomically; see ``docs/signals.md`` for the columns."""
        return atomic_write(path, self.csv_text())

    def csv_text(self) -> str:
        """The text `to_csv` writes."""
        cols = self.columns()
        header = [
            CSV_MAGIC[self.kind],
            f"# dualarm_version: {__version__}",
            f"# status: {self.status.code}",
            # one header line whatever the message holds
            f"# status_message: {' '.join(self.status.message.split())}",
            f"# status_arm: {self.status.arm or ''}",
            f"# t_end: {self.t_end!r}",
            "# arms: " + ",".join(f"{a}:{n}" for a, n in zip(self.arm_names, self.n_joints,
                                                             strict=True)),
        ]
        if self.kind == "closed-loop":
            header.append("# estimates: " + ",".join(self.estimate_names))
        header += [
            "# y_end: " + " ".join(repr(float(v)) for v in self.y_end),
            f"# nfev: {self.nfev}",
            f"# execution: {self.execution.path}",
            f"# execution_reason: {' '.join(self.execution.reason.split())}",
        ]
        if self.geometry is not None:
            header.append("# geometry: " + json.dumps(self.geometry, separators=(",", ":")))
        buf = io.StringIO()
        buf.write("\n".join(header) + "\n")
        buf.write(",".join(cols) + "\n")
        data = np.column_stack(list(cols.values())) if self.t.size else np.zeros((0, len(cols)))
        for row in data:
            buf.write(",".join(repr(float(v)) for v in row) + "\n")
        return buf.getvalue()

    @classmethod
    def from_csv(cls, path: str | Path) -> SimulationResult:
        """Read a result written by `to_csv` (open or closed loop)."""
        text = Path(path).read_text(encoding="utf-8")
        lines = text.splitlines()
        if not lines or lines[0] not in CSV_MAGIC.values():
            raise ValueError(f"{path}: not a dualarm run CSV (first line must be one of "
                             f"{', '.join(repr(m) for m in CSV_MAGIC.values())})")
        meta = {}
        i = 1
        while i < len(lines) and lines[i].startswith("# "):
            key, _, value = lines[i][2:].partition(": ")
            meta[key] = value
            i += 1
        if i >= len(lines) or "arms" not in meta or "t_end" not in meta:
            raise DualarmError(f"{path}: the header of a dualarm run CSV is incomplete (a "
                               "truncated or edited file?)")
        names = lines[i].split(",")
        rows = [ln for ln in lines[i + 1:] if ln]
        for n, ln in enumerate(rows):
            if ln.count(",") != len(names) - 1:
                raise DualarmError(f"{path}: line {i + 2 + n} has {ln.count(',') + 1} values, "
                                   f"the header {len(names)} (a truncated or edited file?)")
        try:
            data = np.array([[float(v) for v in ln.split(",")] for ln in rows]).reshape(
                -1, len(names))
        except ValueError as exc:
            raise DualarmError(f"{path}: a value is not a number ({exc})") from None
        col = {n: data[:, j] for j, n in enumerate(names)}
        arms = [a.split(":") for a in meta["arms"].split(",")]
        arm_names = tuple(a for a, _ in arms)
        n_joints = tuple(int(n) for _, n in arms)
        est = tuple(e for e in meta.get("estimates", "").split(",") if e)
        tags = [_tag(a) for a in arm_names]

        def stack(keys):
            if not keys:
                return np.zeros((len(data), 0))
            return np.column_stack([col[k] for k in keys]) if keys[0] in col else None

        per_arm = {sig: stack([f"{sig}_{tag}{i + 1}" for tag, n in zip(tags, n_joints,
                                                                        strict=True)
                               for i in range(n)]) for sig in (*_JOINT_SIGNALS,
                                                               *_SAMPLED_SIGNALS)}
        wr = {sig: (np.stack([stack([f"{sig}_{tag}_{c}" for c in ("x", "y", "m")])
                              for tag in tags], axis=1) if f"{sig}_{tags[0]}_x" in col else None)
              for sig in ("f", "fint")}
        closed = lines[0] == CSV_MAGIC["closed-loop"]
        status = Status(RunStatus(meta["status"]), meta["status_message"], float(meta["t_end"]),
                        meta["status_arm"] or None)
        return cls(
            t=col["t"], x=stack(list(_AXES[""])), xd=stack(list(_AXES["v"])),
            xdd=stack(list(_AXES["a"])),
            x_ref=stack([f"{a}_ref" for a in _AXES[""]]),
            xd_ref=stack([f"{a}_ref" for a in _AXES["v"]]),
            xdd_ref=stack([f"{a}_ref" for a in _AXES["a"]]),
            error=stack(["e_x", "e_y", "e_theta"]), s=stack(["s_x", "s_y", "s_theta"]),
            q=per_arm["q"], qd=per_arm["qd"], qdd=per_arm["qdd"], tau=per_arm["tau"],
            wrenches=wr["f"], internal=wr["fint"],
            f_ec=stack(["fec_x", "fec_y", "fec_m"]),
            estimates=stack(list(est)) if closed else None,
            rho=stack(["rho1", "rho2", "rho3"]),
            **{attr: per_arm[sig] for sig, attr in _SAMPLED_SIGNALS.items() if sig != "sat"},
            saturated=None if per_arm["sat"] is None else per_arm["sat"] != 0,
            status=status, t_end=float(meta["t_end"]),
            y_end=np.array([float(v) for v in meta["y_end"].split()]),
            arm_names=arm_names, n_joints=n_joints, estimate_names=est,
            nfev=int(meta["nfev"]),
            geometry=json.loads(meta["geometry"]) if "geometry" in meta else None,
            execution=Execution(meta.get("execution", "python"),
                                meta.get("execution_reason", "not recorded")),
        )


def applied_torques(tau_max: np.ndarray, tau: np.ndarray | None) -> dict:
    """The torques the actuators apply, saturated at ``tau_max`` (N,), and which are at
    their limit: ``{"tau": ..., "saturated": ...}`` for a result (empty without limits)."""
    if tau is None or not np.isfinite(tau_max).any():
        return {}
    return {"tau": np.clip(tau, -tau_max, tau_max),
            "saturated": np.abs(tau) >= tau_max * (1 - 1e-9)}


def _tag(name: str) -> str:
    """Column tag of an arm: its name in lower case, non-alphanumerics as '_'."""
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_") or "arm"
