"""Spatial scenario files (docs/spatial.md): the TOML's tables checked field by
field (`parse_spatial`, one `DualarmError` naming the key path), ``--set``
overrides, the runs a scenario asks for (`runs_of`) and the tables written back as
TOML (`spatial_toml`). Building and running them: `dualarm.study.spatial`."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DualarmError
from .scenario import _fmt, _set_value

__all__ = ["SPATIAL_CONTROLLERS", "SpatialSpec", "is_spatial", "parse_spatial", "runs_of",
           "load_spatial", "apply_sets", "spatial_toml"]

#: The controllers a spatial scenario may list (`dualarm.control.spatial_adaptive`).
SPATIAL_CONTROLLERS = ("computed_torque", "fixed", "reduced", "reduced_projected",
                       "reduced_consistent", "reduced_arms", "full")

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
    "cases": {"ratios"},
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
    allowed = {"scenario", "arms", "payload", "model", "trajectory", "controllers", "run",
               "cases"}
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
    if "cases" in data:
        cases = _table(source, "cases", data["cases"], "cases")
        ratios = cases.get("ratios")
        if not isinstance(ratios, list) or not ratios:
            raise _fail(source, "cases.ratios", f"must be a list of payload scales, got "
                                                f"{ratios!r}")
        ratios = [_number(source, f"cases.ratios[{i}]", r, lo=0) for i, r in enumerate(ratios)]
        if len({f"{r:g}" for r in ratios}) != len(ratios):
            raise _fail(source, "cases.ratios", f"lists a ratio twice (to 6 significant "
                                                f"digits, which name the runs): {ratios}")
        out["cases"] = {"ratios": ratios}
    return SpatialSpec(out, source)


def runs_of(spec: SpatialSpec) -> list[tuple[str, str, float]]:
    """Every run of a scenario as ``(run id, controller, ratio)``: each controller at
    each of ``cases.ratios`` (the payload's mass and inertia scaled, paper notes
    item 9; the id ``<controller>_r<ratio>``), or at the payload as given (the id
    the controller's name) without a ``[cases]`` table."""
    names = spec.data["controllers"]["run"]
    if "cases" not in spec.data:
        return [(n, n, 1.0) for n in names]
    return [(f"{n}_r{r:g}", n, r) for r in spec.data["cases"]["ratios"] for n in names]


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


def spatial_toml(data: dict, title: str = "") -> str:
    """A spatial scenario's tables (`SpatialSpec.data`) as TOML text, each value
    written by tomlkit as the planar scenarios' are."""
    lines = [f"# {title}"] if title else []
    lines += ["[scenario]"] + [f"{k} = {_fmt(v)}" for k, v in data["scenario"].items()]
    for a in data["arms"]:
        lines += ["", "[[arms]]"] + [f"{k} = {_fmt(v)}" for k, v in a.items()]
    for table in ("payload", "model", "trajectory", "controllers", "run", "cases"):
        if table in data:
            lines += ["", f"[{table}]"] + [f"{k} = {_fmt(v)}" for k, v in data[table].items()]
    return "\n".join(lines) + "\n"
