"""Spatial scenarios: K arms from URDF (or built in code) carrying a payload in
SE(3), as a TOML file (docs/spatial.md), and the run of every listed controller
(at every payload ratio of ``[cases]``) into a results folder.

A scenario is spatial when its ``[[arms]]`` name a robot, a URDF or a generic
arm (`is_spatial`). `parse_spatial` (`dualarm.study.spatial_spec`) checks
every field (one message with the key path), `check_spatial` builds the chain and
its consistent start (closed-chain inverse kinematics) and refuses a payload the
arms cannot hold within their torque limits; nothing is written before both have
passed. `run_spatial` then runs the controllers (in parallel processes) and writes
the folder:

* ``spatial.json``: the manifest (scenario hash, each finished run's metrics);
* ``runs/<run id>.csv``: every sample of one run (`runs_of`: the controller's
  name, or ``<controller>_r<ratio>``);
* ``summary.csv``, ``summary.md``, ``scenario.toml`` and
  ``figures/spatial_errors.{png,pdf}`` (one ``spatial_errors_r<ratio>`` per ratio).

Every file is written atomically and the manifest after each run, so a run cut
off at any moment leaves a coherent folder, and a rerun of the same scenario
keeps the runs already finished.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from .folder import MANIFESTS, check_folder, own_files
from .spatial_builtins import SPATIAL_BUILTINS
from .spatial_spec import (
    SPATIAL_CONTROLLERS,
    SpatialSpec,
    apply_sets,
    is_spatial,
    load_spatial,
    parse_spatial,
    runs_of,
    spatial_toml,
)

__all__ = ["SPATIAL_BUILTINS", "SPATIAL_CONTROLLERS", "is_spatial", "parse_spatial",
           "load_spatial", "apply_sets", "runs_of", "check_spatial", "run_spatial",
           "RunFolder", "run_folders", "spatial_toml", "SpatialSpec", "is_spatial_run",
           "animate_spatial_run", "run_scenario", "reference"]


def reference(traj: dict):
    """The SE(3) reference of a parsed ``trajectory`` table
    (`dualarm.control.spatial_trajectory`)."""
    from ..control.spatial_trajectory import SE3Move, SE3Waypoints

    if traj["kind"] == "waypoints":
        return SE3Waypoints(tuple((p["position"], _rotation(p["rotation"]))
                                  for p in traj["poses"]), traj["times"], traj["shape"])
    return SE3Move(traj["start"]["position"], _rotation(traj["start"]["rotation"]),
                   traj["end"]["position"], _rotation(traj["end"]["rotation"]),
                   traj["duration"], traj["kind"])


# ----------------------------------------------------------------------
# building the chain


def _rotation(r) -> np.ndarray:
    from ..model.spatial_chain import rotation

    return rotation(*r)


def _arm(entry: dict, gravity):
    from ..model.spatial_arm import SpatialArm

    kw = {"name": entry["name"], "base_position": entry["base_position"],
          "base_rotation": _rotation(entry["base_rotation"]), "gravity": gravity}
    if "ready" in entry:
        kw["ready"] = entry["ready"]
    if "robot" in entry:
        return SpatialArm.named(entry["robot"], **kw)
    if "urdf" in entry:
        return SpatialArm.from_urdf(entry["urdf"], tool=entry.get("tool"),
                                    lock=tuple(entry.get("lock", ())), **kw)
    kw.pop("ready", None)
    return SpatialArm.generic(entry["generic"], **kw)


def _payload(P: dict, scale: float = 1.0):
    from ..model.spatial_chain import SpatialPayload

    return SpatialPayload(P["mass"] * scale, P["com"], np.asarray(P["inertia"]) * scale,
                          tuple((g["position"], _rotation(g["rotation"])) for g in P["grasps"]))


@dataclass(frozen=True)
class _Built:
    plant: object
    model: object
    reference: object
    start: object


def build_spatial(spec: SpatialSpec, ratio: float = 1.0) -> _Built:
    """The plant, the controllers' model, the reference and the consistent start,
    with the payload's mass and inertia times ``ratio`` (paper notes item 9)."""
    from ..model.spatial_chain import SpatialSystem

    d = spec.data
    g = d["scenario"]["gravity"]
    arms = tuple(_arm(a, g) for a in d["arms"])
    plant = SpatialSystem(arms, _payload(d["payload"], ratio), g)
    model = SpatialSystem(arms, _payload(d["payload"],
                                         ratio * (1 + d["model"]["payload_error"])), g)
    ref = reference(d["trajectory"])
    r0 = ref(0.0)
    start = plant.state(r0.p, r0.R)
    return _Built(plant, model, ref, start)


#: Poses of the reference (equally spaced in time, both ends) that `check_spatial`
#: solves and holds still.
CHECK_POSES = 5


def check_spatial(spec: SpatialSpec) -> _Built:
    """`build_spatial`, and refuse a reference the arms cannot follow standing still:
    at `CHECK_POSES` poses along it (the start and the goal included) and at every
    waypoint, every arm must
    reach its grasp (closed-chain inverse kinematics from the previous pose's
    joints), and the torques that hold the payload still there (the least-squares
    torques of eq. 15 with 6-D wrenches, the redundant arms' self-motion held too:
    `redundant_least_squares`) must be within every joint's limit, at every
    ratio of ``cases.ratios``. Returns the build at the payload as given."""
    from ..control.spatial import redundant_least_squares
    from ..errors import WorkspaceError
    from ..model.spatial_chain import SpatialSystem

    b = build_spatial(spec)
    s = b.start
    T = b.reference.t_final
    times = set(np.linspace(0.0, T, CHECK_POSES)) | set(spec.data["trajectory"].get("times", ()))
    poses = []
    for t in sorted(times):
        if t > 0:
            r = b.reference(t)
            try:
                s = b.plant.state(r.p, r.R, seeds=s.q)
            except WorkspaceError as exc:
                raise DualarmError(f"{spec.source}: trajectory: at t = {t:.3g} s of the "
                                   f"reference, {exc}") from None
        poses.append((t, s, b.plant.arm_terms(s)))  # the arms' terms: the same at any ratio
    for ratio in sorted({r for _, _, r in runs_of(spec)}):
        plant = SpatialSystem(b.plant.arms, _payload(spec.data["payload"], ratio),
                              b.plant.gravity)
        mass = f"{ratio * spec.data['payload']['mass']:g}-kg payload" + (
            f" (ratio {ratio:g})" if "cases" in spec.data else "")
        for t, s, terms in poses:
            E, _, w0 = plant.torque_map(s, terms)
            tau = redundant_least_squares(terms, E, w0, np.zeros(6),
                                          tuple(np.zeros(a.n) for a in plant.arms))
            o = 0
            for arm in plant.arms:
                tk = tau[o:o + arm.n]
                o += arm.n
                over = np.abs(tk) / arm.tau_max
                j = int(np.argmax(over))
                if over[j] > 1:
                    raise DualarmError(
                        f"{spec.source}: payload: holding the {mass} still at t = {t:.3g} s "
                        f"of the reference takes {abs(tk[j]):.3g} N m at arm '{arm.name}' "
                        f"joint '{arm.joint_names[j]}', past its limit of "
                        f"{arm.tau_max[j]:.3g} N m; lighten the payload or move the bases "
                        "or the path")
    return b


def controller(name: str, b: _Built, spec: SpatialSpec):
    """The spatial controller ``name`` (`SPATIAL_CONTROLLERS`) on the model."""
    from ..control.spatial import SpatialComputedTorque
    from ..control.spatial_adaptive import SpatialFullAdaptive, SpatialReducedAdaptive

    c = spec.data["controllers"]
    kw = {"lam": c["lam"], "wq": c["wq"], "q_ref": b.start.q, "squeeze": c.get("squeeze")}
    if name == "computed_torque":
        return SpatialComputedTorque(b.model, **kw)
    if name == "full":
        return SpatialFullAdaptive(b.model, **kw)
    extra = {"fixed": {"adapt": False}, "reduced": {},
             "reduced_projected": {"projection": "floor"},
             "reduced_consistent": {"projection": "consistent"},
             "reduced_arms": {"compensate": "arms"}}[name]
    return SpatialReducedAdaptive(b.model, **kw, **extra)


# ----------------------------------------------------------------------
# running


def _one(spec: SpatialSpec, run_id: str, name: str, ratio: float) -> tuple[str, dict, str]:
    """Run controller ``name`` at payload ``ratio``: its metrics and its samples as
    CSV text."""
    import warnings

    from ..model.spatial_chain import log3
    from ..sim.spatial import simulate_spatial

    b = build_spatial(spec, ratio)
    ctl = controller(name, b, spec)
    r = spec.data["run"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate_spatial(b.plant, ctl, b.reference, r["t_final"], s0=b.start,
                               samples=r["samples"], rtol=r["rtol"], atol=r["rtol"] * 1e-2,
                               saturate=r.get("saturate", False))
    e_pos, e_ang = res.position_error(), res.angle_error()
    limit = np.concatenate([a.tau_max for a in b.plant.arms])
    p_hat = (np.array([ctl.payload_estimate(c) for c in res.c]) if res.c.shape[1]
             else np.zeros((len(res.t), 0)))
    pos, ang = res.rms_errors() if len(res.t) else (math.nan, math.nan)
    metrics = {
        "controller": name, "ratio": ratio, "estimates": int(ctl.initial_state().size),
        "status": res.status,
        "t_end": float(res.t[-1]) if len(res.t) else 0.0,
        "rms_position_mm": pos, "rms_angle_mrad": ang,
        "max_position_mm": 1e3 * float(e_pos.max()) if len(res.t) else math.nan,
        "max_angle_mrad": 1e3 * float(e_ang.max()) if len(res.t) else math.nan,
        "peak_torque_fraction": (float((np.abs(res.tau_cmd) / limit).max()) if len(res.t)
                                 else 0.0),
        "mass_estimate_kg": float(p_hat[-1, 0]) if p_hat.size else math.nan,
        "max_closure": float(res.closure.max()) if len(res.t) else 0.0,
        "max_internal_force_N": _peak(res.internal, slice(0, 3)),
        "max_internal_moment_Nm": _peak(res.internal, slice(3, 6)),
    }
    cols = {"t": res.t}
    for i, c in enumerate("xyz"):
        cols[c] = res.p[:, i]
        cols[f"{c}_d"] = res.p_d[:, i]
    rv = np.array([log3(R) for R in res.R]).reshape(-1, 3)
    rv_d = np.array([log3(R) for R in res.R_d]).reshape(-1, 3)
    for i, c in enumerate("xyz"):
        cols[f"r{c}"] = rv[:, i]
        cols[f"r{c}_d"] = rv_d[:, i]
    cols["e_pos"], cols["e_angle"], cols["closure"] = e_pos, e_ang, res.closure
    for k, arm in enumerate(b.plant.arms):  # the internal wrench at each grasp
        for i, c in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
            cols[f"int_{arm.name}_{c}"] = res.internal[:, k, i]
    from ..control.spatial_adaptive import PARAMETER_NAMES

    for i, n in enumerate(PARAMETER_NAMES if p_hat.size else ()):
        cols[f"p_hat_{n}"] = p_hat[:, i]
    o = 0
    for k, arm in enumerate(b.plant.arms):
        for j in range(arm.n):
            cols[f"tau_{arm.name}_{j + 1}"] = res.tau[:, o + j]
        for j in range(arm.n):
            cols[f"q_{arm.name}_{j + 1}"] = res.q[k][:, j]
        o += arm.n
    header = ",".join(cols)
    rows = np.column_stack(list(cols.values())) if len(res.t) else np.zeros((0, len(cols)))
    text = header + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows) + "\n"
    return run_id, metrics, text


def _peak(internal: np.ndarray, part: slice) -> float:
    """The largest norm of the force (or moment) ``part`` of any grasp's internal
    wrench over a run (N or N m)."""
    return float(np.linalg.norm(internal[:, :, part], axis=2).max()) if internal.size else 0.0


def _columns(path: Path) -> dict:
    """A run CSV's columns by name (each (S,); empty for a run without samples)."""
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)} if data.size else {
        h: np.zeros(0) for h in header}


def _read_run(path: Path) -> dict:
    cols = _columns(path)
    out = {"t": cols["t"], "e_pos": cols["e_pos"], "e_angle": cols["e_angle"]}
    if "p_hat_m" in cols:
        from ..control.spatial_adaptive import PARAMETER_NAMES

        out["p_hat"] = np.column_stack([cols[f"p_hat_{n}"] for n in PARAMETER_NAMES])
    return out


def is_spatial_run(path: str | os.PathLike) -> bool:
    """Whether a CSV file is a spatial run's (``runs/<controller>.csv`` of
    `run_spatial`): its header has the orientation error ``e_angle``."""
    try:
        with open(path, encoding="utf-8") as fh:
            return "e_angle" in fh.readline().strip().split(",")
    except (OSError, UnicodeDecodeError):
        return False


def run_scenario(path: str | os.PathLike) -> Path:
    """The ``scenario.toml`` of the results folder holding the run CSV ``path``
    (``<folder>/runs/<controller>.csv``); a `DualarmError` if there is none."""
    path = Path(path)
    scenario = path.parent.parent / "scenario.toml"
    if not scenario.is_file():
        raise DualarmError(f"{path}: no {scenario} beside its runs/ folder: animate a run "
                           "CSV inside the folder `dualarm run` wrote")
    return scenario


def animate_spatial_run(path: str | os.PathLike, out: str | os.PathLike, *, fps: int = 20,
                        speed: float = 1.0) -> Path:
    """A GIF of one spatial run (`dualarm.plotting.spatial.animate_spatial`) from its
    ``runs/<controller>.csv``; the arms and the payload's box come from the
    ``scenario.toml`` of the same results folder."""
    from ..model.spatial_chain import exp3
    from ..plotting.spatial import animate_spatial, box_sides

    path = Path(path)
    spec = load_spatial(run_scenario(path))
    g = spec.data["scenario"]["gravity"]
    arms = tuple(_arm(a, g) for a in spec.data["arms"])
    col = _columns(path)
    if not col["t"].size:
        raise DualarmError(f"{path}: the run has no samples to animate")
    try:
        q = [np.column_stack([col[f"q_{a.name}_{j + 1}"] for j in range(a.n)]) for a in arms]
    except KeyError as exc:
        raise DualarmError(f"{path}: no joint column {exc} (a run written before dualarm "
                           f"{__version__}?): run the scenario again") from None

    def pose(suffix):
        p = np.column_stack([col[c + suffix] for c in "xyz"])
        R = np.array([exp3(np.array(r)) for r in zip(*(col[f"r{c}{suffix}"] for c in "xyz"),
                                                     strict=True)])
        return p, R

    (p, R), (p_d, R_d) = pose(""), pose("_d")
    manifest = _manifest(path.parent.parent)
    status = manifest.get("runs", {}).get(path.stem, {}).get("status", "completed")
    P = spec.data["payload"]
    run = {"t": col["t"], "p": p, "R": R, "p_d": p_d, "R_d": R_d, "q": q, "status": status}
    # the box of the payload's inertia, stretched to span the grasp points
    reach = 2 * np.abs(np.array([g["position"] for g in P["grasps"]]) - P["com"]).max(axis=0)
    sides = np.maximum(box_sides(P["mass"], P["inertia"]), reach)
    return animate_spatial(arms, run, out, sides=sides, com=P["com"], fps=fps, speed=speed,
                           title=f"{spec.name}: {path.stem}")


def _manifest(out: Path) -> dict:
    try:
        m = json.loads((out / MANIFESTS["spatial"]).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return m if isinstance(m, dict) and "dualarm_version" in m else {}


def _write_manifest(out: Path, spec: SpatialSpec, runs: dict, complete: bool) -> None:
    files = sorted({"scenario.toml", *(f"runs/{n}.csv" for n in runs)}
                   | ({"summary.csv", "summary.md"} if complete else set()))
    atomic_write(out / MANIFESTS["spatial"], json.dumps({
        "dualarm_version": __version__, "kind": "spatial", "scenario": spec.name,
        "scenario_hash": spec.digest(), "complete": complete, "runs": runs,
        "files": files}, indent=1, default=float) + "\n")


SUMMARY_COLUMNS = ("controller", "ratio", "estimates", "status", "t_end", "rms_position_mm",
                   "rms_angle_mrad", "max_position_mm", "max_angle_mrad",
                   "peak_torque_fraction", "mass_estimate_kg", "max_closure",
                   "max_internal_force_N", "max_internal_moment_Nm")


def _failed(name: str, ratio: float, exc: Exception) -> tuple[str, dict, None]:
    """The metrics of a run whose worker failed (not the run: a Dask worker that died)."""
    nan = math.nan
    return name, {"controller": name, "ratio": ratio, "estimates": 0,
                  "status": f"worker failed: {type(exc).__name__}: {exc}", "t_end": 0.0,
                  **dict.fromkeys(SUMMARY_COLUMNS[5:], nan)}, None


def _warm_worker(_scn: dict) -> float:
    """Load the spatial kernels in a Dask worker (from the package's cache)."""
    import time

    from ..control import spatial_kernels
    from ..sim import spatial_dop853, spatial_loop

    t0 = time.perf_counter()
    spatial_kernels.warm_up()
    spatial_loop.warm_up()
    spatial_dop853.warm_up()
    return time.perf_counter() - t0


def run_spatial(spec: SpatialSpec, out: Path, *, jobs: int | None = None, force: bool = False,
                figures: bool = True, quiet: bool = False, text: str | None = None,
                checked: _Built | None = None, dask: str | None = None) -> list[dict]:
    """Run every listed controller of ``spec`` into the folder ``out`` (module
    docstring) and return the summary rows (`SUMMARY_COLUMNS`). ``checked``: this
    scenario's `check_spatial`, if the caller has already run it. ``jobs``: worker
    processes (default: one per core); ``dask``: run on Dask instead (``"local"``: a
    LocalCluster of ``jobs`` workers, or a scheduler's address), through the same
    executor layer as planar studies (`dualarm.study.executors`).

    Ctrl-C lets the running controllers finish and keeps them (a second one stops at
    once), then raises ``KeyboardInterrupt``: the folder holds the finished runs and
    a rerun of the same scenario runs the rest."""
    from .executors import figure_workers, require_dask

    require_dask(dask)
    n_jobs = (os.cpu_count() or 1) if jobs is None else jobs
    # two figure processes start first (before the case workers and any thread): one
    # imports matplotlib while this process checks and runs; they draw the PNG and PDF
    early = figures and dask is None and n_jobs > 1
    with figure_workers(2) if early else contextlib.nullcontext(None) as drawers:
        folder = RunFolder.open(spec, out, force=force, text=text, checked=checked,
                                quiet=quiet)
        run_folders([folder], jobs=jobs, dask=dask, quiet=quiet)
        return folder.finish(figures=figures, drawers=drawers)


@dataclass(eq=False)
class RunFolder:
    """One spatial scenario's results folder while its runs run (`run_spatial`; a
    spatial sweep runs its points' folders together, `run_folders`): `open` checks
    the scenario, keeps the finished runs of the same scenario and writes the
    scenario and an incomplete manifest; `record` writes a finished run; `finish`
    writes the summary (and the figures) and the manifest complete."""

    spec: SpatialSpec
    out: Path
    built: _Built
    runs: list
    done: dict
    failed: dict
    quiet: bool

    @classmethod
    def open(cls, spec: SpatialSpec, out: Path, *, force: bool = False, text: str | None = None,
             checked: _Built | None = None, quiet: bool = False) -> RunFolder:
        check_folder(out, "spatial", force=force)
        # everything checked before the first file is written
        b = check_spatial(spec) if checked is None else checked
        runs = runs_of(spec)
        names = [i for i, _, _ in runs]
        old = _manifest(out)
        done: dict = {}
        if old.get("scenario_hash") == spec.digest():
            done = {n: m for n, m in old.get("runs", {}).items()
                    if n in names and (out / "runs" / f"{n}.csv").is_file()}
        elif old:  # another scenario's results: its run files go (only dualarm's own)
            for name in sorted(own_files(out, old.get("files", []))):
                if name.startswith("runs/"):
                    (out / name).unlink(missing_ok=True)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / "scenario.toml", text if text is not None else spatial_toml(
            spec.data, f"{spec.name}: the scenario as dualarm ran it"))
        _write_manifest(out, spec, done, complete=False)
        if not quiet:
            kept = f" ({len(done)} kept from the last run)" if done else ""
            n_ctl = len(spec.data["controllers"]["run"])
            at = (f" at {len(spec.data['cases']['ratios'])} payload ratio(s)"
                  if "cases" in spec.data else "")
            print(f"{spec.name}: {n_ctl} controller(s){at} on {len(b.plant.arms)} arms "
                  f"({', '.join(a.name for a in b.plant.arms)}){kept} -> {out}", flush=True)
        return cls(spec, out, b, runs, done, {}, quiet)

    @property
    def todo(self) -> list:
        """The runs ``(name, controller, ratio)`` neither finished nor failed."""
        return [r for r in self.runs if r[0] not in self.done and r[0] not in self.failed]

    def record(self, result: tuple) -> None:
        """Keep one run's ``(name, metrics, csv)`` (`_one`; ``csv`` None: its worker
        failed, reported and not kept, so a rerun runs it)."""
        name, metrics, csv = result
        if csv is None:
            self.failed[name] = metrics
        else:
            atomic_write(self.out / "runs" / f"{name}.csv", csv)
            self.done[name] = metrics
            _write_manifest(self.out, self.spec, self.done, complete=False)
        if not self.quiet:
            print(f"  {name:18s} {metrics['rms_position_mm']:9.3g} mm "
                  f"{metrics['rms_angle_mrad']:9.3g} mrad  {metrics['status']}", flush=True)

    def finish(self, *, figures: bool = True, drawers=None) -> list[dict]:
        """The summary rows; writes ``summary.csv``, ``summary.md``, the figures (one
        per payload ratio; drawn by ``drawers``, `executors.FigureWorkers`, if given)
        and the manifest, complete unless a worker failed."""
        spec, out, done, runs = self.spec, self.out, self.done, self.runs
        rows = [done.get(n) or self.failed[n] for n, _, _ in runs]
        _write_summary(out, rows, "cases" in spec.data)
        if figures:
            jobs = []
            for ratio in dict.fromkeys(r for _, _, r in runs):  # one figure per ratio
                these = {ctl: {**_read_run(out / "runs" / f"{i}.csv"),
                               "stopped": done[i]["status"] != "completed"}
                         for i, ctl, r in runs if r == ratio and i in done}
                cases = "cases" in spec.data
                stem = out / "figures" / (f"spatial_errors_r{ratio:g}" if cases
                                          else "spatial_errors")
                args = (stem, these, _payload(spec.data["payload"], ratio).parameters(),
                        f"{spec.name}, payload ratio {ratio:g}" if cases else spec.name)
                if drawers is None:
                    from ..plotting.spatial import write_spatial_figure

                    write_spatial_figure(*args)
                else:  # both formats at once, the job named (no matplotlib here)
                    from .executors import call_named

                    jobs += [drawers.apply_async(call_named, (
                        "dualarm.plotting.spatial", "save_spatial_format", (*args, ext)))
                        for ext in ("png", "pdf")]
            for job in jobs:
                job.get()
        _write_manifest(out, spec, done, complete=not self.failed)
        return rows


def run_folders(folders: list[RunFolder], *, jobs: int | None = None, dask: str | None = None,
                quiet: bool = False, on_done: Callable[[RunFolder], None] | None = None
                ) -> None:
    """Run every folder's `RunFolder.todo` on one executor (a process pool of ``jobs``
    workers, default one per core, or Dask: `run_spatial`), recording each run in its
    folder as it finishes; ``on_done(folder)`` once a folder has none left to run
    (at once for a folder with none to run). Raises `DualarmError` if a worker process
    died and ``KeyboardInterrupt`` after Ctrl-C, the finished runs kept."""
    from .executors import drive, open_backend

    todo = [(f, r) for f in folders for r in f.todo]
    left = {id(f): len(f.todo) for f in folders}

    def record(item: tuple, result: tuple) -> None:
        f = item[0]
        f.record(result)
        left[id(f)] -= 1
        if left[id(f)] == 0 and on_done is not None:
            on_done(f)

    if on_done is not None:
        for f in folders:
            if not left[id(f)]:
                on_done(f)
    if not todo:
        return
    workers = max(1, min(len(todo), jobs or os.cpu_count() or 1))
    log = None if quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    backend = open_backend(workers, dask, log, _warm_worker)
    try:
        if backend.warm_workers is not None:
            backend.warm_workers({})
        stop = drive(backend, todo, lambda it: (_one, (it[0].spec, *it[1])), record,
                     lambda it, exc: _failed(it[1][0], it[1][2], exc), log)
    finally:
        backend.close()
    if stop == "broken":
        kept = sum(len(f.done) for f in folders)
        where = folders[0].out if len(folders) == 1 else folders[0].out.parent
        raise DualarmError(f"a worker process died; the {kept} finished run(s) are kept in "
                           f"{where}; rerun the same command to run the rest")
    if stop is not None:  # Ctrl-C: the finished runs are kept, the folders incomplete
        raise KeyboardInterrupt


def _write_summary(out: Path, rows: list[dict], ratios: bool = False) -> None:
    lines = [",".join(SUMMARY_COLUMNS)]
    for r in rows:
        v = {c: r.get(c, math.nan) for c in SUMMARY_COLUMNS}  # a kept run may lack new ones
        lines.append(",".join(f'"{v[c]}"' if c == "status" else
                              (f"{v[c]:.6g}" if isinstance(v[c], float) else str(v[c]))
                              for c in SUMMARY_COLUMNS))
    atomic_write(out / "summary.csv", "\n".join(lines) + "\n")
    md = ["| controller | " + ("ratio | " if ratios else "") + "estimates | RMS position "
          "(mm) | RMS orientation (mrad) | peak torque / limit | peak internal force (N) | "
          "mass estimate (kg) | status |",
          "|---|" + ("---:|" if ratios else "") + "---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        mass = "" if math.isnan(r["mass_estimate_kg"]) else f"{r['mass_estimate_kg']:.3g}"
        ratio = f" {r.get('ratio', 1.0):g} |" if ratios else ""
        md.append(f"| {r['controller']} |{ratio} {r['estimates']} | {r['rms_position_mm']:.3g} | "
                  f"{r['rms_angle_mrad']:.3g} | {r['peak_torque_fraction']:.2f} | "
                  f"{r.get('max_internal_force_N', math.nan):.3g} | {mass} | {r['status']} |")
    atomic_write(out / "summary.md", "\n".join(md) + "\n")
