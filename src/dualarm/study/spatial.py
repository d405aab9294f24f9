"""Spatial scenarios: K arms from URDF (or built in code) carrying a payload in
SE(3), as a TOML file (docs/spatial.md), and the run of
every listed controller into a results folder.

A scenario is spatial when its ``[[arms]]`` name a robot, a URDF or a generic
arm (`is_spatial`). `parse_spatial` checks
every field (one message with the key path), `check_spatial` builds the chain and
its consistent start (closed-chain inverse kinematics) and refuses a payload the
arms cannot hold within their torque limits; nothing is written before both have
passed. `run_spatial` then runs the controllers (in parallel processes) and writes
the folder:

* ``spatial.json``: the manifest (scenario hash, each finished run's metrics);
* ``runs/<controller>.csv``: every sample of one run;
* ``summary.csv``, ``summary.md``, ``scenario.toml`` and
  ``figures/spatial_errors.{png,pdf}``.

Every file is written atomically and the manifest after each run, so a run cut
off at any moment leaves a coherent folder, and a rerun of the same scenario
keeps the runs already finished.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from .folder import MANIFESTS, check_folder, own_files
from .scenario import _fmt, _set_value
from .spatial_builtins import SPATIAL_BUILTINS

__all__ = ["SPATIAL_BUILTINS", "SPATIAL_CONTROLLERS", "is_spatial", "parse_spatial",
           "check_spatial", "run_spatial", "spatial_toml", "SpatialSpec", "is_spatial_run",
           "animate_spatial_run", "run_scenario"]

#: The controllers a spatial scenario may list (`dualarm.control.spatial_adaptive`).
SPATIAL_CONTROLLERS = ("computed_torque", "fixed", "reduced", "reduced_projected",
                       "reduced_arms", "full")

_KEYS = {
    "scenario": {"name", "description", "gravity"},
    "arm": {"name", "robot", "urdf", "tool", "lock", "generic", "base_position",
            "base_rotation", "ready"},
    "payload": {"mass", "com", "inertia", "box", "grasps"},
    "grasp": {"position", "rotation"},
    "model": {"payload_error"},
    "trajectory": {"kind", "start", "end", "duration", "poses", "times", "shape"},
    "pose": {"position", "rotation"},
    "controllers": {"run", "lam", "wq", "squeeze"},
    "run": {"t_final", "samples", "rtol", "saturate"},
}


@dataclass(frozen=True)
class SpatialSpec:
    """A checked spatial scenario: the TOML's tables as plain data (`parse_spatial`)."""

    data: dict
    source: str

    @property
    def name(self) -> str:
        return self.data["scenario"]["name"]

    def digest(self) -> str:
        """A hash of the scenario's content (what a rerun must match to resume)."""
        text = json.dumps(self.data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def is_spatial(data: dict) -> bool:
    """Whether a scenario's tables are a spatial scenario's: an ``[[arms]]`` array
    whose arms name a ``robot``, a ``urdf`` or a ``generic`` arm (a planar scenario's
    arms have ``links`` and ``base`` instead)."""
    arms = data.get("arms")
    return isinstance(arms, list) and any(
        isinstance(a, dict) and bool({"robot", "urdf", "generic"} & set(a)) for a in arms)


def _fail(source: str, key: str, what: str) -> DualarmError:
    return DualarmError(f"{source}: {key}: {what}")


def _vector(source, key, value, size, *, positive=False) -> list[float]:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise _fail(source, key, f"must be {size} numbers, got {value!r}") from None
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise _fail(source, key, f"must be {size} finite numbers, got {value!r}")
    if positive and np.any(v <= 0):
        raise _fail(source, key, f"must be > 0, got {value!r}")
    return [float(x) for x in v]


def _number(source, key, value, *, lo=None, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(source, key, f"must be a finite number, got {value!r}")
    if integer and int(value) != value:
        raise _fail(source, key, f"must be a whole number, got {value!r}")
    if lo is not None and not value > lo:
        raise _fail(source, key, f"must be > {lo}, got {value!r}")
    return int(value) if integer else float(value)


def _table(source, key, value, kind) -> dict:
    if not isinstance(value, dict):
        raise _fail(source, key, f"must be a table, got {value!r}")
    unknown = sorted(set(value) - _KEYS[kind])
    if unknown:
        raise _fail(source, f"{key}.{unknown[0]}" if key else unknown[0],
                    f"unknown key (known: {', '.join(sorted(_KEYS[kind]))})")
    return value


def _pose(source, key, value) -> dict:
    t = _table(source, key, value, "pose")
    return {"position": _vector(source, f"{key}.position", t.get("position"), 3),
            "rotation": _vector(source, f"{key}.rotation", t.get("rotation", [0, 0, 0]), 3)}


def parse_spatial(data: dict, source: str = "scenario") -> SpatialSpec:
    """Check a spatial scenario's tables; one `DualarmError` naming the key path."""
    allowed = {"scenario", "arms", "payload", "model", "trajectory", "controllers", "run"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise _fail(source, unknown[0], f"unknown table (known: {', '.join(sorted(allowed))})")
    out: dict = {}
    scn = _table(source, "scenario", data.get("scenario", {}), "scenario")
    name = scn.get("name", "spatial")
    if not isinstance(name, str) or not name.strip():
        raise _fail(source, "scenario.name", f"must be a non-empty string, got {name!r}")
    out["scenario"] = {"name": name,
                       "gravity": _vector(source, "scenario.gravity",
                                          scn.get("gravity", [0.0, 0.0, -9.81]), 3)}
    arms = data["arms"]
    if len(arms) < 1:
        raise _fail(source, "arms", "needs at least one [[arms]] table")
    out["arms"] = []
    names = set()
    for k, arm in enumerate(arms):
        key = f"arms[{k}]"
        a = _table(source, key, arm, "arm")
        kinds = [x for x in ("robot", "urdf", "generic") if x in a]
        if len(kinds) != 1:
            raise _fail(source, key, "give exactly one of robot = \"panda\", urdf = \"PATH\" "
                                     f"or generic = 7 (got {kinds or 'none'})")
        entry = {"name": str(a.get("name", f"arm{k}")),
                 "base_position": _vector(source, f"{key}.base_position",
                                          a.get("base_position", [0, 0, 0]), 3),
                 "base_rotation": _vector(source, f"{key}.base_rotation",
                                          a.get("base_rotation", [0, 0, 0]), 3)}
        if entry["name"] in names:
            raise _fail(source, f"{key}.name", f"'{entry['name']}' names two arms")
        names.add(entry["name"])
        if "robot" in a:
            from ..model.spatial_arm import ROBOTS

            if a["robot"] not in ROBOTS:
                raise _fail(source, f"{key}.robot", f"no robot '{a['robot']}' (known: "
                            f"{', '.join(ROBOTS)}; or give urdf = \"PATH\")")
            entry["robot"] = a["robot"]
        elif "urdf" in a:
            path = Path(str(a["urdf"]))
            if not path.is_absolute() and source != "scenario":
                path = Path(source).parent / path
            if not path.is_file():
                raise _fail(source, f"{key}.urdf", f"{path}: no such file")
            entry["urdf"] = str(path)
            if "tool" in a:
                entry["tool"] = str(a["tool"])
            entry["lock"] = [str(j) for j in a.get("lock", [])]
        else:
            if a["generic"] not in (6, 7) or isinstance(a["generic"], bool):
                raise _fail(source, f"{key}.generic", f"must be 6 or 7 (joints), got "
                                                      f"{a['generic']!r}")
            entry["generic"] = int(a["generic"])
        if "ready" in a:
            entry["ready"] = [float(x) for x in a["ready"]]
        out["arms"].append(entry)
    pay = _table(source, "payload", data.get("payload"), "payload")
    P = {"mass": _number(source, "payload.mass", pay.get("mass"), lo=0),
         "com": _vector(source, "payload.com", pay.get("com", [0, 0, 0]), 3)}
    if ("box" in pay) == ("inertia" in pay):
        raise _fail(source, "payload", "give one of box = [a, b, c] (m) or inertia = 3 x 3 "
                                       "(kg m^2)")
    if "box" in pay:
        a, b, c = _vector(source, "payload.box", pay["box"], 3, positive=True)
        m = P["mass"]
        P["inertia"] = np.diag([m * (b * b + c * c), m * (a * a + c * c),
                                m * (a * a + b * b)]).tolist()
        P["inertia"] = [[v / 12 for v in row] for row in P["inertia"]]
    else:
        P["inertia"] = [_vector(source, f"payload.inertia[{i}]", row, 3)
                        for i, row in enumerate(_rows(source, pay["inertia"]))]
    grasps = pay.get("grasps")
    if not isinstance(grasps, list) or len(grasps) != len(arms):
        raise _fail(source, "payload.grasps", f"needs one grasp per arm ({len(arms)}), got "
                    f"{len(grasps) if isinstance(grasps, list) else grasps!r}")
    P["grasps"] = []
    for k, g in enumerate(grasps):
        t = _table(source, f"payload.grasps[{k}]", g, "grasp")
        P["grasps"].append({
            "position": _vector(source, f"payload.grasps[{k}].position", t.get("position"), 3),
            "rotation": _vector(source, f"payload.grasps[{k}].rotation",
                                t.get("rotation", [0, 0, 0]), 3)})
    out["payload"] = P
    model = _table(source, "model", data.get("model", {}), "model")
    err = _number(source, "model.payload_error", model.get("payload_error", 0.0))
    if not err > -1:
        raise _fail(source, "model.payload_error", f"must be > -1 (the model's mass stays "
                                                    f"positive), got {err!r}")
    out["model"] = {"payload_error": err}
    out["trajectory"] = _trajectory(source, data.get("trajectory"))
    ctl = _table(source, "controllers", data.get("controllers", {}), "controllers")
    run = ctl.get("run", ["computed_torque", "fixed", "reduced", "full"])
    if not isinstance(run, list) or not run or len(set(run)) != len(run):
        raise _fail(source, "controllers.run", "must be a list of distinct controller names")
    for name in run:
        if name not in SPATIAL_CONTROLLERS:
            raise _fail(source, "controllers.run", f"no controller '{name}' (known: "
                                                   f"{', '.join(SPATIAL_CONTROLLERS)})")
    out["controllers"] = {"run": list(run),
                          "lam": _number(source, "controllers.lam", ctl.get("lam", 5.0), lo=0),
                          "wq": _number(source, "controllers.wq", ctl.get("wq", 2.0), lo=0)}
    if "squeeze" in ctl:
        sq = _number(source, "controllers.squeeze", ctl["squeeze"])
        if sq != 0 and len(arms) != 2:
            raise _fail(source, "controllers.squeeze", f"a squeeze needs two arms, the "
                        f"scenario has {len(arms)}; give 0 (no internal wrench) or leave "
                        "it out (least squares)")
        out["controllers"]["squeeze"] = sq
    r = _table(source, "run", data.get("run", {}), "run")
    out["run"] = {"t_final": _number(source, "run.t_final", r.get("t_final", 3.0), lo=0),
                  "samples": _number(source, "run.samples", r.get("samples", 61), lo=1,
                                     integer=True),
                  "rtol": _number(source, "run.rtol", r.get("rtol", 1e-7), lo=0)}
    if "saturate" in r:
        if not isinstance(r["saturate"], bool):
            raise _fail(source, "run.saturate", f"must be true or false, got {r['saturate']!r}")
        out["run"]["saturate"] = r["saturate"]
    return SpatialSpec(out, source)


def _trajectory(source, value) -> dict:
    traj = _table(source, "trajectory", value, "trajectory")
    kind = {"bang_bang": "bangbang"}.get(traj.get("kind", "bangbang"), traj.get("kind"))
    if kind not in ("bangbang", "quintic", "waypoints"):
        raise _fail(source, "trajectory.kind", "must be \"bangbang\", \"quintic\" or "
                                               f"\"waypoints\", got {traj.get('kind')!r}")
    keys = {"start", "end", "duration"} if kind != "waypoints" else {"poses", "times", "shape"}
    extra = sorted(set(traj) - keys - {"kind"})
    if extra:
        raise _fail(source, f"trajectory.{extra[0]}", f"not a key of a {kind} trajectory "
                                                      f"(its keys: {', '.join(sorted(keys))})")
    if kind != "waypoints":
        return {"kind": kind, "start": _pose(source, "trajectory.start", traj.get("start")),
                "end": _pose(source, "trajectory.end", traj.get("end")),
                "duration": _number(source, "trajectory.duration", traj.get("duration"),
                                    lo=0)}
    poses = traj.get("poses")
    if not isinstance(poses, list) or len(poses) < 2:
        raise _fail(source, "trajectory.poses", "must be a list of at least 2 poses "
                    f"{{ position = [...], rotation = [...] }}, got {poses!r}")
    times = _vector(source, "trajectory.times", traj.get("times"), len(poses))
    if times[0] < 0 or not all(b > a for a, b in zip(times, times[1:], strict=False)):
        raise _fail(source, "trajectory.times", f"must be increasing times >= 0 (s), one "
                                                f"per pose, got {traj.get('times')!r}")
    shape = traj.get("shape", "quintic")
    if shape not in ("quintic", "bangbang"):
        raise _fail(source, "trajectory.shape", f"must be \"quintic\" or \"bangbang\", "
                                                f"got {shape!r}")
    return {"kind": kind, "poses": [_pose(source, f"trajectory.poses[{i}]", p)
                                    for i, p in enumerate(poses)],
            "times": times, "shape": shape}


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


def _rows(source, value):
    if not isinstance(value, list) or len(value) != 3:
        raise _fail(source, "payload.inertia", f"must be 3 rows of 3 numbers, got {value!r}")
    return value


def load_spatial(path: str | os.PathLike, sets=()) -> SpatialSpec:
    """A spatial scenario file, with ``--set KEY=VALUE`` overrides, checked."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DualarmError(f"{path}: cannot read it: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise DualarmError(f"{path}: not valid TOML: {exc}") from None
    return parse_spatial(apply_sets(data, sets, str(path)), str(path))


def apply_sets(data: dict, sets, source: str) -> dict:
    """``KEY=VALUE`` overrides (a TOML value; ``arms[1].robot="ur5"``) on a copy."""
    data = copy.deepcopy(data)
    for item in sets:
        key, value = _set_value(item)
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            name, _, index = part.partition("[")
            node = node.setdefault(name, {})
            if index:
                try:
                    node = node[int(index.rstrip("]"))]
                except (IndexError, ValueError, TypeError, KeyError):
                    raise DualarmError(f"{source}: --set {key}: no {part}") from None
        node[parts[-1]] = value
    return data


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


def build_spatial(spec: SpatialSpec) -> _Built:
    """The plant, the controllers' model, the reference and the consistent start."""
    from ..model.spatial_chain import SpatialSystem

    d = spec.data
    g = d["scenario"]["gravity"]
    arms = tuple(_arm(a, g) for a in d["arms"])
    plant = SpatialSystem(arms, _payload(d["payload"]), g)
    model = SpatialSystem(arms, _payload(d["payload"], 1 + d["model"]["payload_error"]), g)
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
    `redundant_least_squares`) must be within every joint's limit."""
    from ..control.spatial import redundant_least_squares
    from ..errors import WorkspaceError

    b = build_spatial(spec)
    s = b.start
    T = b.reference.t_final
    times = set(np.linspace(0.0, T, CHECK_POSES)) | set(spec.data["trajectory"].get("times", ()))
    for t in sorted(times):
        if t > 0:
            r = b.reference(t)
            try:
                s = b.plant.state(r.p, r.R, seeds=s.q)
            except WorkspaceError as exc:
                raise DualarmError(f"{spec.source}: trajectory: at t = {t:.3g} s of the "
                                   f"reference, {exc}") from None
        terms = b.plant.arm_terms(s)
        E, _, w0 = b.plant.torque_map(s, terms)
        tau = redundant_least_squares(terms, E, w0, np.zeros(6),
                                      tuple(np.zeros(a.n) for a in b.plant.arms))
        o = 0
        for arm in b.plant.arms:
            tk = tau[o:o + arm.n]
            o += arm.n
            over = np.abs(tk) / arm.tau_max
            j = int(np.argmax(over))
            if over[j] > 1:
                raise DualarmError(
                    f"{spec.source}: payload: holding the {spec.data['payload']['mass']:g}-kg "
                    f"payload still at t = {t:.3g} s of the reference takes {abs(tk[j]):.3g} "
                    f"N m at arm '{arm.name}' joint '{arm.joint_names[j]}', past its limit "
                    f"of {arm.tau_max[j]:.3g} N m; lighten the payload or move the bases or "
                    "the path")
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
             "reduced_projected": {"projection": True},
             "reduced_arms": {"compensate": "arms"}}[name]
    return SpatialReducedAdaptive(b.model, **kw, **extra)


# ----------------------------------------------------------------------
# running


def _one(spec: SpatialSpec, name: str) -> tuple[str, dict, str]:
    """Run controller ``name``: its metrics and its samples as CSV text."""
    import warnings

    from ..model.spatial_chain import log3
    from ..sim.spatial import simulate_spatial

    b = build_spatial(spec)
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
        "controller": name, "estimates": int(ctl.initial_state().size), "status": res.status,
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
    return name, metrics, text


def _peak(internal: np.ndarray, part: slice) -> float:
    """The largest norm of the force (or moment) ``part`` of any grasp's internal
    wrench over a run (N or N m)."""
    return float(np.linalg.norm(internal[:, :, part], axis=2).max()) if internal.size else 0.0


def _read_run(path: Path) -> dict:
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cols = {h: data[:, i] for i, h in enumerate(header)} if data.size else {
        h: np.zeros(0) for h in header}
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
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if not data.size:
        raise DualarmError(f"{path}: the run has no samples to animate")
    col = {h: data[:, i] for i, h in enumerate(header)}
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


SUMMARY_COLUMNS = ("controller", "estimates", "status", "t_end", "rms_position_mm",
                   "rms_angle_mrad", "max_position_mm", "max_angle_mrad",
                   "peak_torque_fraction", "mass_estimate_kg", "max_closure",
                   "max_internal_force_N", "max_internal_moment_Nm")


def run_spatial(spec: SpatialSpec, out: Path, *, jobs: int | None = None, force: bool = False,
                figures: bool = True, quiet: bool = False, text: str | None = None) -> list[dict]:
    """Run every listed controller of ``spec`` into the folder ``out`` (module
    docstring) and return the summary rows (`SUMMARY_COLUMNS`)."""
    check_folder(out, "spatial", force=force)
    b = check_spatial(spec)  # everything checked before the first file is written
    names = spec.data["controllers"]["run"]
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
    todo = [n for n in names if n not in done]
    if not quiet:
        kept = f" ({len(done)} kept from the last run)" if done else ""
        print(f"{spec.name}: {len(names)} controller(s) on {len(b.plant.arms)} arms "
              f"({', '.join(a.name for a in b.plant.arms)}){kept} -> {out}", flush=True)
    workers = max(1, min(len(todo), jobs or os.cpu_count() or 1))
    if todo:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_one, spec, n) for n in todo]
            for fut in futures:
                name, metrics, csv = fut.result()
                atomic_write(out / "runs" / f"{name}.csv", csv)
                done[name] = metrics
                _write_manifest(out, spec, done, complete=False)
                if not quiet:
                    print(f"  {name:18s} {metrics['rms_position_mm']:9.3g} mm "
                          f"{metrics['rms_angle_mrad']:9.3g} mrad  {metrics['status']}",
                          flush=True)
    rows = [done[n] for n in names]
    _write_summary(out, rows)
    if figures:
        from ..plotting.spatial import write_spatial_figure

        runs = {n: {**_read_run(out / "runs" / f"{n}.csv"),
                    "stopped": done[n]["status"] != "completed"} for n in names}
        write_spatial_figure(out / "figures" / "spatial_errors", runs,
                             b.plant.payload.parameters(), spec.name)
    _write_manifest(out, spec, done, complete=True)
    return rows


def _write_summary(out: Path, rows: list[dict]) -> None:
    lines = [",".join(SUMMARY_COLUMNS)]
    for r in rows:
        v = {c: r.get(c, math.nan) for c in SUMMARY_COLUMNS}  # a kept run may lack new ones
        lines.append(",".join(f'"{v[c]}"' if c == "status" else
                              (f"{v[c]:.6g}" if isinstance(v[c], float) else str(v[c]))
                              for c in SUMMARY_COLUMNS))
    atomic_write(out / "summary.csv", "\n".join(lines) + "\n")
    md = ["| controller | estimates | RMS position (mm) | RMS orientation (mrad) | "
          "peak torque / limit | peak internal force (N) | mass estimate (kg) | status |",
          "|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        mass = "" if math.isnan(r["mass_estimate_kg"]) else f"{r['mass_estimate_kg']:.3g}"
        md.append(f"| {r['controller']} | {r['estimates']} | {r['rms_position_mm']:.3g} | "
                  f"{r['rms_angle_mrad']:.3g} | {r['peak_torque_fraction']:.2f} | "
                  f"{r.get('max_internal_force_N', math.nan):.3g} | {mass} | {r['status']} |")
    atomic_write(out / "summary.md", "\n".join(md) + "\n")


def spatial_toml(data: dict, title: str = "") -> str:
    """A spatial scenario's tables (`SpatialSpec.data`) as TOML text, each value
    written by tomlkit as the planar scenarios' are."""
    lines = [f"# {title}"] if title else []
    lines += ["[scenario]"] + [f"{k} = {_fmt(v)}" for k, v in data["scenario"].items()]
    for a in data["arms"]:
        lines += ["", "[[arms]]"] + [f"{k} = {_fmt(v)}" for k, v in a.items()]
    for table in ("payload", "model", "trajectory", "controllers", "run"):
        lines += ["", f"[{table}]"] + [f"{k} = {_fmt(v)}" for k, v in data[table].items()]
    return "\n".join(lines) + "\n"
