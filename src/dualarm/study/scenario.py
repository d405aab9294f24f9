"""Scenario files: a validated, documented TOML description of a study.

A scenario names the arms (link tables, bases, elbow branches), the payload
and its grasps, the reference trajectory, the controller and its gains, the
force distribution, the integrator, the singularity guard, the output rate
and the cases (payload/arm mass ratios x controllers). `SCHEMA` lists every
field with its type, unit and default; it drives validation (unknown keys,
wrong types and bad values are reported with their key path), the commented
TOML that ``dualarm scenario show`` prints, and ``docs/scenario.md``.

The paper's experiment is the built-in scenario `paper_scenario` (section 5
with paper notes items 7-14); each interpretation decision of docs/paper-notes.md is a
field there with the documented default.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from typing import Any

import numpy as np

from ..errors import DualarmError
from ..model import presets
from .schema import (  # noqa: F401 - the schema's names, as this module always gave them
    _ARM_NAME,
    ARM_FIELDS,
    CONTROLLERS,
    GRASP_FIELDS,
    LINK_FIELDS,
    MAX_SAMPLES,
    POSE,
    PRESETS,
    RANGES,
    REQUIRED,
    SCHEMA,
    F,
)

__all__ = [
    "ScenarioError",
    "SCHEMA",
    "paper_scenario",
    "load_scenario",
    "parse_scenario",
    "validate",
    "apply_set",
    "arm_links",
    "with_value",
    "assign",
    "lookup",
    "field_at",
    "toml_string",
    "to_toml",
]


class ScenarioError(DualarmError):
    """A scenario file or override is malformed; the message names the key path."""

    def __init__(self, path: str, message: str):
        super().__init__(f"scenario: {path}: {message}" if path else f"scenario: {message}")
        self.path = path


# ---------------------------------------------------------------------------
# the paper's scenario


def paper_scenario() -> dict:
    """The paper's experiment (section 5, paper notes items 7-14) as a scenario dict,
    generated from the presets (`dualarm.model.presets`: Table 1, the geometry, the
    trajectory's ends, the payload; `PAPER_GAMMA`)."""
    l1, l2, l3 = presets.TABLE_1
    table: list[dict[str, Any]] = [{"length": l, "mass": m, "com": c, "inertia": i}
                                   for l, m, c, i in (l1, l2)]
    # link 3: c.m. and inertia measured from the wrist (paper notes item 7)
    table.append({"length": l3[0], "mass": l3[1], "com": l3[2], "inertia": l3[3],
                  "inertia_about": "proximal", "com_from": "proximal"})
    b, le = presets.PAPER_BASE_Y, presets.PAPER_LE
    return validate({
        "scenario": {"name": "paper", "description": (
            "Adaptive tracking for complex systems using reduced-order models, section 5: two "
            "Table 1 arms carry a payload along a 5-s bang-bang trajectory at payload/arm mass "
            "ratios 1:5, 1:1 and 5:1, with and without adaptation, plus a full-order adaptive "
            "controller")},
        "links": {"inertia_about": "distal", "com_from": "distal", "allow_nonphysical": True,
                  "table": table},
        "arms": [{"name": "A", "base": [0.0, b, 0.0], "elbow": -1},
                 {"name": "B", "base": [0.0, -b, 0.0], "elbow": 1}],
        "payload": {"mass": presets.PAPER_PAYLOAD_MASS, "inertia": presets.PAPER_PAYLOAD_INERTIA,
                    "com": [0.0, 0.0],
                    "grasps": [{"x": 0.0, "y": le, "angle": 0.0},
                               {"x": 0.0, "y": -le, "angle": 0.0}]},
        "trajectory": {"kind": "bangbang", "start": list(presets.PAPER_START),
                       "goal": list(presets.PAPER_GOAL), "duration": presets.PAPER_DURATION},
        "controller": {"lam": presets.PAPER_LAMBDA, "gamma": list(presets.PAPER_GAMMA),
                       "gamma_scaling": "faster", "regressor": "definition"},
        "distribution": {"rule": "least_squares"},
        "integrator": {"method": "DOP853", "rtol": 1e-9, "atol": 1e-11},
        "guard": {"min_sin_elbow": 0.05},
        "output": {"rate": 100.0},
        "cases": {"ratios": list(presets.PAPER_RATIOS), "scale_inertia": True,
                  "controllers": ["adaptive", "fixed", "full"]},
    })


def arm_links(scn: dict, i: int) -> tuple[list[dict], str]:
    """Arm i's link rows and their key path: its own ``arms[i].links``, else the
    default ``links.table`` (the one place this rule lives)."""
    arm = scn["arms"][i]
    if "links" in arm:
        return arm["links"], f"arms[{i}].links"
    return scn["links"]["table"], "links.table"


#: Comments printed above some keys of the paper scenario (docs/paper-notes.md decisions).
PAPER_COMMENTS = {
    "links.inertia_about": "paper notes item 7: Table 1 read literally (links 1-2 about the distal "
                           "joint) is non-physical; 'com' is the physically valid reading",
    "links.com_from": "Table 1 gives the c.m. of links 1-2 from their distal joint (-0.25 m)",
    "links.allow_nonphysical": "needed by the literal reading (a warning says so)",
    "links.table": "Table 1; link 3's c.m. and inertia are measured from the wrist",
    "arms": "paper notes item 10: bases at (0, +-0.5); elbows pointing away from each other",
    "payload": "paper notes item 9: the 1:1 payload; ratios scale mass and inertia",
    "payload.grasps": "grips at payload-frame (0, +0.5) and (0, -0.5): l_e = 0.5 m",
    "trajectory": "paper notes item 11: constant acceleration for 2.5 s, deceleration for 2.5 s",
    "controller.gamma": "section 5 baseline; paper notes item 8: the law uses Gamma^-1",
    "controller.gamma_scaling": "paper notes item 8: 'faster' (default) or 'literal'",
    "controller.regressor": "erratum 6 (paper notes)",
    "cases.ratios": "1:5, 1:1, 5:1 (paper notes item 9)",
}


# ---------------------------------------------------------------------------
# validation


def _type_name(v) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def _number(v, path: str, f: F) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(path, f"must be a number{_unit(f)}, got {_type_name(v)} "
                            f"{_short(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise ScenarioError(path, f"must be a number{_range(f)}, got {_short(v)}") from None
    if math.isnan(x):
        raise ScenarioError(path, "must be a number, got nan")
    if f.positive and not x > 0:
        raise ScenarioError(path, f"must be > 0{_unit(f)}, got {v!r}")
    if not math.isfinite(x) and not f.inf_ok:  # (-inf too where it is allowed: no bound)
        raise ScenarioError(path, f"must be finite, got {v!r}")
    if math.isfinite(x) and ((f.low is not None and x < f.low)
                             or (f.high is not None and x > f.high)):
        raise ScenarioError(path, f"must be{_range(f)}, got {v!r}")
    return x


def _range(f: F) -> str:
    """`` in [low, high] unit`` for messages (the field's plausible range)."""
    if f.low is None and f.high is None:
        return _unit(f)
    lo = "0 (excluded)" if f.positive and (f.low is None or f.low <= 0) else (
        "-inf" if f.low is None else f"{f.low:g}")
    hi = "inf" if f.high is None else f"{f.high:g}"
    return f" in [{lo}, {hi}]" + (f" {f.unit}" if f.unit else "")


def _short(v) -> str:
    """``repr(v)``, shortened for a message (an integer too long to print by its size)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v).bit_length() > 190:
        return f"an integer of about {int(abs(v).bit_length() * 0.30103) + 1} digits"
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _unit(f: F) -> str:
    return f" ({f.unit})" if f.unit else ""


def _value(v, path: str, f: F):
    if f.kind == "float":
        return _number(v, path, f)
    if f.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(path, f"must be an integer, got {_type_name(v)} {_short(v)}")
        if (f.low is not None and v < f.low) or (f.high is not None and v > f.high):
            raise ScenarioError(path, f"must be{_range(f)}, got {_short(v)}")
        return v
    if f.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(path, f"must be true or false, got {_type_name(v)} {v!r}")
        return v
    if f.kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, f"must be a string, got {_type_name(v)} {v!r}")
        return v
    if f.kind == "choice":
        if isinstance(v, bool) or v not in f.choices:
            allowed = ", ".join(repr(c) for c in f.choices)
            raise ScenarioError(path, f"must be one of {allowed}, got {v!r}")
        return v
    if f.kind == "floats":
        if f.scalar_ok and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = [v]
        if not isinstance(v, list):
            raise ScenarioError(path, f"must be an array, got {_type_name(v)} {v!r}")
        if f.size is not None and len(v) != f.size:
            raise ScenarioError(path, f"must have {f.size} entries{_unit(f)}, got {len(v)}")
        if not v:
            raise ScenarioError(path, "must not be empty")
        sub = F("float", positive=f.positive, low=f.low, high=f.high, unit=f.unit,
                inf_ok=f.inf_ok)
        return [_number(x, f"{path}[{i}]", sub) for i, x in enumerate(v)]
    if f.kind == "choices":
        if not isinstance(v, list) or not v:
            raise ScenarioError(path, f"must be a non-empty array, got {v!r}")
        sub = F("choice", choices=f.choices)
        out = [_value(c, f"{path}[{i}]", sub) for i, c in enumerate(v)]
        if len(set(out)) != len(out):
            raise ScenarioError(path, f"lists an entry twice: {out}")
        return out
    if f.kind == "matrix":
        if not isinstance(v, list) or not all(isinstance(r, list) for r in v):
            raise ScenarioError(path, f"must be an array of arrays of numbers, got {v!r}")
        sub = F("float", unit=f.unit, low=f.low, high=f.high)
        return [[_number(x, f"{path}[{i}][{j}]", sub) for j, x in enumerate(r)]
                for i, r in enumerate(v)]
    if f.kind == "table":
        if not isinstance(v, dict):
            raise ScenarioError(path, f"must be a table, got {_type_name(v)} {v!r}")
        return _table(v, path, f.fields or {})
    if f.kind == "tables":
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise ScenarioError(path, f"must be an array of tables, got {_type_name(v)}")
        return [_table(t, f"{path}[{i}]", f.fields or {}) for i, t in enumerate(v)]
    raise AssertionError(f.kind)


def _table(tab: dict, path: str, fields: dict) -> dict:
    out = {}
    for key in tab:
        if key not in fields:
            allowed = ", ".join(fields)
            raise ScenarioError(_join(path, key), f"unknown key (allowed here: {allowed})")
    for key, f in fields.items():
        p = _join(path, key)
        if key in tab:
            out[key] = _value(tab[key], p, f)
        elif f.default is REQUIRED:
            raise ScenarioError(p, f"missing (required{_unit(f)}: {f.doc})")
        elif f.default is not None:
            out[key] = _value(copy.deepcopy(f.default), p, f)
    return out


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _with_preset(raw: dict) -> dict:
    """``raw`` with ``integrator.rtol`` and ``atol`` set from ``integrator.preset``
    (`PRESETS`) where they are not given; a tolerance given too must equal the
    preset's (`with_value` sets both when it sets the preset)."""
    it = raw.get("integrator")
    if not isinstance(it, dict) or not isinstance(it.get("preset"), str) \
            or it["preset"] not in PRESETS:
        return raw  # no preset (or a bad one, which the schema check reports)
    name = it["preset"]
    values = dict(zip(("rtol", "atol"), PRESETS[name], strict=True))
    for key, value in values.items():
        if key in it and it[key] != value:
            raise ScenarioError(f"integrator.{key}", f"{it[key]!r} conflicts with "
                                f"integrator.preset = {name!r} ({key} = {value:g}); drop the "
                                "preset to set the tolerances yourself")
    return {**raw, "integrator": {**it, **values}}


def validate(raw: dict) -> dict:
    """Check a scenario dict against `SCHEMA` and the cross-field rules.

    Returns the normalised scenario (defaults filled in). Raises
    `ScenarioError` naming the key path.
    """
    if not isinstance(raw, dict):
        raise ScenarioError("", "must be a table of sections")
    scn = _table(_with_preset(raw), "", SCHEMA)
    arms = scn["arms"]
    if not arms:
        raise ScenarioError("arms", "needs at least one arm")
    names = [a["name"] for a in arms]
    for i, name in enumerate(names):
        if not _ARM_NAME.match(name):
            raise ScenarioError(f"arms[{i}].name", f"must be 1-32 letters, digits, '_' or '-' "
                                f"(it names the arm's CSV columns), got {_short(name)}")
    if len({n.lower() for n in names}) != len(names):
        raise ScenarioError("arms", f"arm names must be distinct ignoring case (they name CSV "
                            f"columns in lower case), got {names}")
    for i in range(len(arms)):
        links, _ = arm_links(scn, i)
        if not links:
            raise ScenarioError(f"arms[{i}].links", "no links: give arms[i].links or links.table")
    if len(scn["payload"]["grasps"]) != len(arms):
        raise ScenarioError("payload.grasps", f"needs one grasp per arm ({len(arms)}), got "
                            f"{len(scn['payload']['grasps'])}")
    ids = [f"{r:g}" for r in scn["cases"]["ratios"]]
    if len(set(ids)) != len(ids):
        raise ScenarioError("cases.ratios", f"lists a ratio twice (to 6 significant digits, "
                            f"which name the cases): {scn['cases']['ratios']}")
    tr = scn["trajectory"]
    if tr["kind"] in ("bangbang", "quintic"):
        for key in ("start", "goal", "duration"):
            if key not in tr:
                raise ScenarioError(f"trajectory.{key}", f"missing (required by kind = "
                                    f"{tr['kind']!r})")
    else:
        for key in ("poses", "times"):
            if key not in tr:
                raise ScenarioError(f"trajectory.{key}", "missing (required by kind = "
                                    "'waypoints')")
        if any(len(p) != 3 for p in tr["poses"]) or len(tr["poses"]) < 2:
            raise ScenarioError("trajectory.poses", "must be >= 2 poses of 3 numbers")
        if len(tr["times"]) != len(tr["poses"]) or np.any(np.diff(tr["times"]) <= 0):
            raise ScenarioError("trajectory.times", "must be one increasing time per pose")
    it = scn["integrator"]
    if it["method"] == "RK4" and it["dt"] > 1.0 / scn["output"]["rate"] * (1 + 1e-12):
        raise ScenarioError("integrator.dt", f"{it['dt']:g} s is longer than the output "
                            f"interval 1/output.rate = {1.0 / scn['output']['rate']:g} s; RK4 "
                            "steps end at every sample, so the step would be that interval: "
                            "lower dt or output.rate")
    span = scn["cases"].get("t_final") or (
        tr["duration"] if tr["kind"] != "waypoints" else tr["times"][-1] - tr["times"][0])
    samples = span * scn["output"]["rate"]
    if samples > MAX_SAMPLES:
        raise ScenarioError("output.rate", f"a run would record {samples:.3g} samples "
                            f"({span:g} s x {scn['output']['rate']:g} Hz); at most "
                            f"{MAX_SAMPLES:,}: lower the rate or the duration")
    _check_sampling(scn, span)
    dist = scn["distribution"]
    n_joints = sum(len(arm_links(scn, i)[0]) for i in range(len(arms)))
    lim = scn.get("actuators", {}).get("torque_limit")
    if lim is not None and "torque_limit_fraction" in scn.get("actuators", {}):
        raise ScenarioError("actuators.torque_limit_fraction", "is set with "
                            "actuators.torque_limit: give one of them")
    if lim is not None and len(lim) not in (1, n_joints):
        raise ScenarioError("actuators.torque_limit", f"needs one number or {n_joints} (one per "
                            f"joint, arm by arm), got {len(lim)}")
    if dist["rule"] == "weighted":
        if "weights" not in dist:
            raise ScenarioError("distribution.weights", "missing (required by rule = 'weighted')")
        if len(dist["weights"]) != n_joints:
            raise ScenarioError("distribution.weights", f"needs {n_joints} weights (one per "
                                f"joint), got {len(dist['weights'])}")
    if "target" in dist and (len(dist["target"]) != len(arms)
                             or any(len(r) != 3 for r in dist["target"])):
        raise ScenarioError("distribution.target", f"needs one [fx, fy, moment] per arm "
                            f"({len(arms)})")
    return scn


def _check_sampling(scn: dict, span: float) -> None:
    """A delay, an update rule or sensors need a period, which must divide the span."""
    c = scn["controller"]
    period = c.get("period") or 0.0
    pl = scn.get("plant", {})
    if pl.get("engine") == "mujoco":
        if period == 0.0:
            raise ScenarioError("plant.engine", "the MuJoCo plant is driven by a digital "
                                "controller: set controller.period (s) too")
        n = period / pl["timestep"]
        if abs(n - round(n)) > 1e-9 * n or round(n) < 1:
            raise ScenarioError("plant.timestep", f"{pl['timestep']:g} s does not divide "
                                f"controller.period = {period:g} s")
    if period == 0.0:
        bad = [k for k in ("delay", "update") if c.get(k) not in (None, 0, "euler")]
        if bad or "sensors" in scn:
            raise ScenarioError(f"controller.{bad[0]}" if bad else "sensors", "belongs to a "
                                "digital controller: set controller.period (s) too")
        return
    n = span / period
    if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
        raise ScenarioError("controller.period", f"{period:g} s does not divide the run's span "
                            f"{span:g} s ({n:.6g} periods): choose one that does")


def parse_scenario(text: str, source: str = "scenario") -> dict:
    """Parse and validate TOML text."""
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to read
        raise ScenarioError("", f"{source} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError("", f"{source}: arrays or tables nested too deeply") from None
    return validate(raw)


def load_scenario(path) -> dict:
    """Read and validate a scenario file."""
    try:
        with open(path, "rb") as fh:
            text = fh.read().decode("utf-8-sig")  # a byte-order mark is allowed
    except OSError as exc:
        raise ScenarioError("", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError("", f"{path} is not UTF-8 text") from None
    return parse_scenario(text, str(path))


# ---------------------------------------------------------------------------
# --set KEY=VALUE


_SEG = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def apply_set(scn: dict, assignment: str) -> dict:
    """A copy of ``scn`` with one ``key.path=value`` override, re-validated.

    The value is read as a TOML value (``3``, ``1e-6``, ``[0.2, 1]``,
    ``"com"``, ``true``); a bare word is taken as a string (``com``).
    """
    key, value = _set_value(assignment)
    return with_value(scn, key, value)


def _set_value(assignment: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set`` as the key path and the value read as a TOML value
    (a bare word as a string); `ScenarioError` for one that cannot be read."""
    if "=" not in assignment:
        raise ScenarioError("", f"--set needs KEY=VALUE, got {assignment!r}")
    key, _, text = assignment.partition("=")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    except ValueError as exc:  # an integer too long to read
        raise ScenarioError(key.strip(), str(exc)) from None
    except RecursionError:
        raise ScenarioError(key.strip(), "the value is nested too deeply") from None
    return key.strip(), value


def with_value(scn: dict, key: str, value: Any) -> dict:
    """A copy of ``scn`` with the field at key path ``key`` set to ``value``, re-validated."""
    out = copy.deepcopy(scn)
    assign(out, key, value)
    return validate(out)


def assign(scn: dict, key: str, value: Any) -> None:
    """Set the field at key path ``key`` (``controller.lam``, ``arms[0].elbow``,
    ``trajectory.goal[1]``) of a scenario dict in place, without validating.
    Setting ``integrator.preset`` sets its tolerances too (`PRESETS`).

    Raises `ScenarioError` for a path that is not a scenario field.
    """
    _assign(scn, key, value)
    if key == "integrator.preset" and isinstance(value, str) and value in PRESETS:
        for k, v in zip(("rtol", "atol"), PRESETS[value], strict=True):
            _assign(scn, f"integrator.{k}", v)


def _assign(scn: dict, key: str, value: Any) -> None:
    node: Any = scn
    segs = key.split(".")
    path = ""
    for n, seg in enumerate(segs):
        m = _SEG.match(seg)
        if not m:
            raise ScenarioError(key, "not a key path (use e.g. links.inertia_about or "
                                "arms[0].elbow)")
        name, idx = m.group(1), [int(i) for i in re.findall(r"\d+", m.group(2))]
        last = n == len(segs) - 1
        path = _join(path, name)
        if not isinstance(node, dict):
            raise ScenarioError(path, "is not inside a table")
        if not _known(path):
            raise ScenarioError(path, "unknown key")
        if name not in node:
            if last and not idx:
                node[name] = value
                return
            node[name] = {} if not idx else []
        if last and not idx:
            node[name] = value
            return
        node = node[name]
        for i in idx:
            path += f"[{i}]"
            if not isinstance(node, list) or i >= len(node):
                raise ScenarioError(path, "no such entry")
            if last and i == idx[-1]:
                node[i] = value
                return
            node = node[i]


def lookup(scn: dict, key: str) -> Any:
    """The value at key path ``key`` of a scenario dict (as `assign` takes it), or None
    where the scenario does not give one."""
    node: Any = scn
    for seg in key.split("."):
        m = _SEG.match(seg)
        if not m or not isinstance(node, dict) or m.group(1) not in node:
            return None
        node = node[m.group(1)]
        for i in (int(i) for i in re.findall(r"\d+", m.group(2))):
            if not isinstance(node, list) or i >= len(node):
                return None
            node = node[i]
    return copy.deepcopy(node)


def field_at(key: str) -> F | None:
    """The `SCHEMA` field a key path names (``None`` for an element of a list,
    e.g. ``trajectory.goal[0]``, or an unknown path)."""
    if not _SEG.match(key.split(".")[-1]) or key.endswith("]"):
        return None
    fields: dict | None = SCHEMA
    f = None
    for seg in re.sub(r"\[\d+\]", "", key).split("."):
        if fields is None or seg not in fields:
            return None
        f = fields[seg]
        fields = f.fields
    return f


def _known(path: str) -> bool:
    fields: dict | None = SCHEMA
    for seg in re.sub(r"\[\d+\]", "", path).split("."):
        if fields is None or seg not in fields:
            return False
        fields = fields[seg].fields
    return True


# ---------------------------------------------------------------------------
# writing TOML (commented)


def toml_string(text: str) -> str:
    """``text`` as a TOML string (tomlkit's escaping: quotes, backslashes and control
    characters), so that a file written with it always reads back to the same text."""
    return _fmt(text)


def toml_comment(text: str) -> str:
    """One TOML comment line per line of ``text``, control characters replaced by '?'."""
    lines = text.split("\n")
    clean = ["".join("?" if (ord(c) < 0x20 and c != "\t") or ord(c) == 0x7F else c
                     for c in ln) for ln in lines]
    return "\n".join(f"# {ln}" if ln else "#" for ln in clean)


def _fmt(v) -> str:
    """``v`` (bool, int, float, str, list, dict) as one TOML value, rendered by
    tomlkit (a dict as an inline table)."""
    return _item(v).as_string()


def _item(v):
    import tomlkit  # the writer only: reading is the standard library's tomllib

    if isinstance(v, dict):
        table = tomlkit.inline_table()
        for k, x in v.items():
            table.append(k, _item(x))
        return table
    if isinstance(v, list):
        array = tomlkit.array()
        for x in v:
            array.append(_item(x))
        return array
    if isinstance(v, (bool, int, float, str)):
        return tomlkit.item(v)
    raise TypeError(type(v))


def _comment(f: F) -> str:
    text = f.doc
    if f.unit:
        text += f" [{f.unit}]"
    return text


def to_toml(scn: dict, *, comments: bool = True, header: str = "") -> str:
    """TOML text of a (validated) scenario, optionally commented from `SCHEMA`."""
    lines: list[str] = []
    if header:
        lines += [toml_comment(header), ""]

    def note(path: str):
        if comments and path in PAPER_COMMENTS and scn.get("scenario", {}).get("name") == "paper":
            lines.append(f"# {PAPER_COMMENTS[path]}")

    def emit_table(tab: dict, fields: dict, path: str):
        for key, f in fields.items():
            if key not in tab:
                continue
            p = _join(path, key)
            v = tab[key]
            if comments:
                note(p)
                lines.append(f"# {_comment(f)}")
            if f.kind == "tables":
                lines.append(f"{key} = [")
                lines.extend(f"  {_fmt(row)}," for row in v)
                lines.append("]")
            else:
                lines.append(f"{key} = {_fmt(v)}")

    for section, f in SCHEMA.items():
        if section not in scn:
            continue
        if f.kind == "table":
            if comments:
                note(section)
                lines.append(f"# {f.doc}")
            lines.append(f"[{section}]")
            emit_table(scn[section], f.fields or {}, section)
            lines.append("")
        else:  # arrays of tables: the arms
            if comments:
                note(section)
                lines.append(f"# {f.doc}")
            for row in scn[section]:
                lines.append(f"[[{section}]]")
                emit_table(row, f.fields or {}, section)
                lines.append("")
    return "\n".join(lines).rstrip() + "\n"
