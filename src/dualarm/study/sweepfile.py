"""Sweep files: the grammar of ``SWEEP.toml`` (``docs/sweep.md``) and the built-in sweeps.

A sweep names a base scenario (a scenario file or the built-in ``paper``),
optional fixed overrides, and axes: scenario fields by key path
(`dualarm.study.scenario`), each with explicit values, a linear or logarithmic
range, or seeded random samples, combined as a grid or zipped. `parse_sweep`
checks everything a file says and returns a frozen `Sweep`.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DualarmError
from .scenario import (
    ScenarioError,
    _fmt,
    _short,
    assign,
    field_at,
    load_scenario,
    lookup,
    paper_scenario,
    validate,
)

__all__ = [
    "SweepError",
    "Axis",
    "Sweep",
    "SweepCase",
    "BUILTIN_SWEEPS",
    "parse_sweep",
    "load_sweep",
    "builtin_sweep",
]


class SweepError(DualarmError):
    """A sweep file is malformed or makes an invalid scenario; names the axis or key."""

    def __init__(self, where: str, message: str):
        super().__init__(f"sweep: {where}: {message}" if where else f"sweep: {message}")
        self.where = where


# ---------------------------------------------------------------------------
# sweep files


@dataclass(frozen=True)
class Axis:
    """One swept scenario field.

    Attributes
    ----------
    key : str
        Scenario key path (``controller.lam``, ``trajectory.goal[0]``); a
        scalar value for a list field of numbers or choices
        (``cases.ratios``, ``cases.controllers``) means the one-entry list.
    values : tuple
        The axis values, in order.
    scale : str
        ``"linear"`` or ``"log"``: the spacing of a range, the distribution
        of random samples, or a plotting hint for explicit values.
    spec : dict or None
        The axis as written (for ``sweep.toml``); None for a key of another axis's
        ``with`` table.
    group : int
        Axes of one group (an axis and the keys of its ``with``) take their i-th
        values together.
    base : object
        The base scenario's value of the field (None: not given); the value of
        the other axes' points in ``combine = "each"``.
    """

    key: str
    values: tuple
    scale: str
    spec: dict | None = field(compare=False)
    group: int = 0
    base: Any = None


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep: base scenario, fixed overrides and axes."""

    name: str
    description: str
    base_source: str
    base: dict = field(repr=False)
    axes: tuple[Axis, ...]
    combine: str
    fixed: tuple = ()

    @property
    def n_points(self) -> int:
        return sum(1 for _ in self.points())

    def groups(self) -> list[list[int]]:
        """The indices of the axes of each group, in order."""
        out: dict[int, list[int]] = {}
        for i, a in enumerate(self.axes):
            out.setdefault(a.group, []).append(i)
        return list(out.values())

    def points(self) -> Iterator[tuple]:
        """The axis values of every point, in order: ``grid``, every combination of the
        groups (the last fastest); ``zip``, the i-th values of all; ``each``, the base
        (every axis at its base value) and then one group at a time through its values,
        the others at their base values (a value equal to the base's is the base point)."""
        groups = self.groups()
        n = len(self.axes)
        if not self.axes:
            yield ()
        elif self.combine == "zip":
            yield from zip(*(a.values for a in self.axes), strict=True)
        elif self.combine == "grid":
            for combo in itertools.product(*(range(len(self.axes[g[0]].values))
                                             for g in groups)):
                v: list = [None] * n
                for g, i in zip(groups, combo, strict=True):
                    for j in g:
                        v[j] = self.axes[j].values[i]
                yield tuple(v)
        else:
            base = tuple(a.base for a in self.axes)
            yield base
            for g in groups:
                for i in range(len(self.axes[g[0]].values)):
                    v = list(base)
                    for j in g:
                        v[j] = self.axes[j].values[i]
                    if _canon(v) != _canon(list(base)):
                        yield tuple(v)

    def point_scenario(self, values: tuple) -> dict:
        """The validated scenario of one point (its axis values in axis order; None
        keeps the base scenario's field)."""
        scn = copy.deepcopy(self.base)
        for axis, v in zip(self.axes, values, strict=True):
            if v is not None:
                assign(scn, axis.key, _wrap(axis.key, v))
        return validate(scn)

    def to_toml(self) -> str:
        """The sweep as a TOML file (what ``dualarm sweep`` reads)."""
        lines = ["[sweep]", f"name = {_fmt(self.name)}",
                 f"description = {_fmt(self.description)}",
                 f"base = {_fmt(self.base_source)}", f"combine = {_fmt(self.combine)}"]
        if self.fixed:
            lines += ["", "[sweep.set]"] + [f"{_fmt(k)} = {_fmt(v)}" for k, v in self.fixed]
        for a in self.axes:
            if a.spec is not None:
                lines += ["", "[[axis]]"] + [f"{k} = {_fmt(v)}" for k, v in a.spec.items()]
        return "\n".join(lines) + "\n"


#: The most cases a sweep may have unless the caller raises the limit.
MAX_CASES = 100_000

SWEEP_KEYS = {"name", "description", "base", "combine", "set"}
AXIS_KEYS = {"key", "values", "range", "random", "scale", "with"}
COMBINE = ("grid", "zip", "each")
RANGE_KEYS = {"start", "stop", "num", "scale"}
RANDOM_KEYS = {"distribution", "low", "high", "mean", "std", "num", "seed"}
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"),
                 "normal": ("mean", "std")}


def _wrap(key: str, v):
    """A scalar for a list field of scalars means the one-entry list."""
    f = field_at(key)
    if f is not None and f.kind in ("floats", "choices") and not isinstance(v, list):
        return [v]
    return v


def _unknown(where: str, got: dict, allowed: set) -> None:
    extra = sorted(set(got) - allowed)
    if extra:
        raise SweepError(where, f"unknown key '{extra[0]}' (allowed: {', '.join(sorted(allowed))})")


def _num(where: str, v, *, integer: bool = False, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not
                                                                 isinstance(v, int)):
        kind = "an integer" if integer else "a number"
        raise SweepError(where, f"must be {kind}, got {_short(v)}")
    try:
        finite = math.isfinite(v)
    except OverflowError:
        raise SweepError(where, f"must be a number below 1e308, got {_short(v)}") from None
    if not finite:
        raise SweepError(where, f"must be finite, got {v!r}")
    if positive and not v > 0:
        raise SweepError(where, f"must be > 0, got {v!r}")
    return v


def _axis(i: int, raw, base: dict, max_cases: int) -> list[Axis]:
    where = f"axis[{i}]"
    if not isinstance(raw, dict):
        raise SweepError(where, "must be a table ([[axis]])")
    _unknown(where, raw, AXIS_KEYS)
    key = raw.get("key")
    if not isinstance(key, str) or not key:
        raise SweepError(where, "needs key = \"scenario.key.path\" (e.g. \"controller.lam\")")
    where = f"axis[{i}] '{key}'"
    kinds = [k for k in ("values", "range", "random") if k in raw]
    if len(kinds) != 1:
        raise SweepError(where, "needs exactly one of values = [...], range = {start, stop, "
                         "num, scale} or random = {distribution, ..., num, seed}")
    kind = kinds[0]
    spec = raw[kind]
    scale = raw.get("scale", "linear")
    if kind == "values":
        if not isinstance(spec, list) or not spec:
            raise SweepError(where, "values must be a non-empty array")
        values = tuple(spec)
    elif kind == "range":
        if not isinstance(spec, dict):
            raise SweepError(where, "range must be a table {start, stop, num, scale}")
        _unknown(f"{where} range", spec, RANGE_KEYS)
        for k in ("start", "stop", "num"):
            if k not in spec:
                raise SweepError(f"{where} range", f"missing {k}")
        start = float(_num(f"{where} range.start", spec["start"]))
        stop = float(_num(f"{where} range.stop", spec["stop"]))
        num = int(_num(f"{where} range.num", spec["num"], integer=True, positive=True))
        if num > max_cases:
            raise SweepError(f"{where} range.num", f"{num:,} values; a sweep may have at most "
                             f"{max_cases:,} cases (--max-cases raises the limit)")
        scale = spec.get("scale", "linear")
        if scale == "log":
            if not (start > 0 and stop > 0):
                raise SweepError(f"{where} range", f"a log range needs start, stop > 0, got "
                                 f"{start!r}, {stop!r}")
            arr = np.geomspace(start, stop, num)
        elif scale == "linear":
            arr = np.linspace(start, stop, num)
        else:
            raise SweepError(f"{where} range.scale", f"must be 'linear' or 'log', got {scale!r}")
        values = tuple(float(v) for v in arr)
    else:
        if not isinstance(spec, dict):
            raise SweepError(where, "random must be a table {distribution, ..., num, seed}")
        _unknown(f"{where} random", spec, RANDOM_KEYS)
        dist = spec.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise SweepError(f"{where} random.distribution",
                             f"must be one of {', '.join(DISTRIBUTIONS)}, got {dist!r}")
        for k in (*DISTRIBUTIONS[dist], "num", "seed"):
            if k not in spec:
                raise SweepError(f"{where} random", f"missing {k} (needed by {dist}; the seed "
                                 "makes the samples reproducible)")
        num = int(_num(f"{where} random.num", spec["num"], integer=True, positive=True))
        if num > max_cases:
            raise SweepError(f"{where} random.num", f"{num:,} values; a sweep may have at most "
                             f"{max_cases:,} cases (--max-cases raises the limit)")
        seed = int(_num(f"{where} random.seed", spec["seed"], integer=True))
        if seed < 0:
            raise SweepError(f"{where} random.seed", f"must be >= 0, got {seed}")
        rng = np.random.default_rng(seed)
        a, b = (float(_num(f"{where} random.{k}", spec[k])) for k in DISTRIBUTIONS[dist])
        if dist == "normal":
            if not b > 0:
                raise SweepError(f"{where} random.std", f"must be > 0, got {b!r}")
            arr = rng.normal(a, b, num)
        else:
            if not b > a:
                raise SweepError(f"{where} random", f"needs high > low, got {a!r}, {b!r}")
            if dist == "loguniform":
                if not a > 0:
                    raise SweepError(f"{where} random.low", f"loguniform needs low > 0, got {a!r}")
                arr = np.exp(rng.uniform(math.log(a), math.log(b), num))
            else:
                arr = rng.uniform(a, b, num)
        values = tuple(float(v) for v in arr)
        scale = "log" if dist == "loguniform" else raw.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SweepError(f"{where} scale", f"must be 'linear' or 'log', got {scale!r}")
    linked = _linked(where, raw.get("with", {}), key, len(values))
    if len(set(map(_canon, zip(values, *linked.values(), strict=True)))) != len(values):
        raise SweepError(where, "lists a value twice (each value must be a different case)")
    # the fields must exist and take each value on their own
    for k in (key, *linked):
        try:
            assign(copy.deepcopy(base), k, None)
        except ScenarioError as exc:
            raise SweepError(where if k == key else f"{where} with '{k}'", f"not a scenario "
                             f"field ({exc}); the fields are listed in docs/scenario.md") from None
    for n, v in enumerate(values):
        scn = copy.deepcopy(base)
        assign(scn, key, _wrap(key, v))
        for k, vs in linked.items():
            assign(scn, k, _wrap(k, vs[n]))
        try:
            validate(scn)
        except ScenarioError as exc:
            with_ = "".join(f", {k} = {vs[n]!r}" for k, vs in linked.items())
            raise SweepError(where, f"value {v!r}{with_}: {exc}") from None
    return [Axis(key, values, scale, dict(raw), i, lookup(base, key))] + [
        Axis(k, vs, scale, None, i, lookup(base, k)) for k, vs in linked.items()]


def _linked(where: str, raw, key: str, n: int) -> dict[str, tuple]:
    """An axis's ``with`` table: other fields that take their i-th values with it."""
    if not isinstance(raw, dict):
        raise SweepError(f"{where} with", "must be a table of \"key.path\" = [values], one "
                         "value per value of the axis")
    out = {}
    for k, vs in raw.items():
        if k == key:
            raise SweepError(f"{where} with '{k}'", "is the axis's own key")
        if not isinstance(vs, list) or len(vs) != n:
            raise SweepError(f"{where} with '{k}'", f"needs {n} values (one per value of the "
                             f"axis), got {_short(vs)}")
        out[k] = tuple(vs)
    return out


def _canon(v) -> str:
    return json.dumps(v, sort_keys=True)


def parse_sweep(text: str, source: str = "sweep", base_dir: str | os.PathLike | None = None,
                *, max_cases: int = MAX_CASES) -> Sweep:
    """Parse and validate a sweep file's text; raises `SweepError` (one line).

    A sweep of more than ``max_cases`` cases is refused before anything is
    allocated for its points.
    """
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to read
        raise SweepError("", f"{source} is not valid TOML: {exc}") from None
    except RecursionError:
        raise SweepError("", f"{source}: arrays or tables nested too deeply") from None
    _unknown("", raw, {"sweep", "axis"})
    head = raw.get("sweep")
    if not isinstance(head, dict):
        raise SweepError("sweep", "missing: a [sweep] table with base = \"paper\" or a "
                         "scenario file")
    _unknown("sweep", head, SWEEP_KEYS)
    base_source = head.get("base")
    if not isinstance(base_source, str) or not base_source:
        raise SweepError("sweep.base", "must name a scenario file or the built-in \"paper\"")
    if base_source == "paper":
        base = paper_scenario()
    else:
        path = Path(base_source)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        try:
            base = load_scenario(path)
        except ScenarioError as exc:
            raise SweepError("sweep.base", str(exc)) from None
        base_source = str(path.resolve())  # sweep.toml in the results folder must find it
    combine = head.get("combine", "grid")
    if combine not in COMBINE:
        raise SweepError("sweep.combine", f"must be one of {', '.join(COMBINE)}, got "
                         f"{combine!r}")
    for k in ("name", "description"):
        if k in head and not isinstance(head[k], str):
            raise SweepError(f"sweep.{k}", f"must be a string, got {head[k]!r}")
    fixed = head.get("set", {})
    if not isinstance(fixed, dict):
        raise SweepError("sweep.set", "must be a table of \"key.path\" = value")
    for key, v in fixed.items():
        try:
            assign(base, key, _wrap(key, v))
            base = validate(base)
        except ScenarioError as exc:
            raise SweepError(f"sweep.set '{key}'", str(exc)) from None
    raw_axes = raw.get("axis", [])
    if not isinstance(raw_axes, list):
        raise SweepError("axis", "must be an array of tables ([[axis]])")
    axes = tuple(a for i, r in enumerate(raw_axes) for a in _axis(i, r, base, max_cases))
    keys = [a.key for a in axes]
    for k in keys:
        if keys.count(k) > 1:
            raise SweepError(f"axis '{k}'", "is swept twice")
    for k in keys:
        if k in fixed and combine != "each":  # ("each": the set gives its base value)
            raise SweepError(f"axis '{k}'", "is also fixed in [sweep.set]")
    if combine == "zip" and len({len(a.values) for a in axes}) > 1:
        sizes = ", ".join(f"'{a.key}' {len(a.values)}" for a in axes)
        raise SweepError("sweep.combine", f"'zip' needs axes of equal length, got {sizes}")
    n_cases = _case_bound(axes, combine, base)
    if n_cases > max_cases:
        raise SweepError("axis", f"the sweep has up to {n_cases:,} cases; at most {max_cases:,} "
                         "(split it, or raise the limit with --max-cases)")
    name = head.get("name", Path(source).stem if source != "sweep" else "sweep")
    return Sweep(name=name, description=head.get("description", ""),
                 base_source=base_source, base=base, axes=axes, combine=combine,
                 fixed=tuple(fixed.items()))


def _case_bound(axes, combine: str, base: dict) -> int:
    """An upper bound of the cases of a sweep, from its axis sizes and the ratios and
    controllers of each point (computed before any point is built)."""
    sizes = {a.group: len(a.values) for a in axes}.values()
    points = 1
    if axes:
        points = {"grid": math.prod(sizes), "zip": max(sizes), "each": 1 + sum(sizes)}[combine]
    per_point = 1
    for key in ("cases.ratios", "cases.controllers"):
        axis = next((a for a in axes if a.key == key), None)
        if axis is None:
            per_point *= len(base["cases"][key.split(".")[1]])
        else:
            per_point *= max(len(v) if isinstance(v, list) else 1 for v in axis.values)
    return points * per_point


def load_sweep(path: str | os.PathLike, *, max_cases: int = MAX_CASES) -> Sweep:
    """Read a sweep file; a relative ``base`` is taken relative to the file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a byte-order mark is allowed
    except OSError as exc:
        raise SweepError("", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SweepError("", f"{path} is not UTF-8 text") from None
    return parse_sweep(text, str(path), path.parent, max_cases=max_cases)


#: Built-in sweeps (``dualarm sweep --builtin NAME``), as sweep files.
BUILTIN_SWEEPS = {
    "mass-ratio": """\
# How the adaptive controller's advantage over fixed parameters changes with the
# payload/arm mass ratio: the paper's experiment (section 5) at 41 ratios from
# 1:20 to 20:1 on a logarithmic grid, reduced-order adaptive vs fixed vs
# full-order adaptive. Everything else is the paper's scenario; Gamma follows
# the paper's rule at every ratio (controller.gamma_scaling = "faster":
# Gamma(r) = Gamma(1:1) * r^(-ln 10 / ln 5), Gamma / 10 at 5:1 and x 10 at 1:5).
[sweep]
name = "mass-ratio"
description = "payload/arm mass ratio 0.05-20 (41 log points) x adaptive, fixed, full"
base = "paper"
combine = "grid"

[sweep.set]
"cases.controllers" = ["adaptive", "fixed", "full"]

[[axis]]
key = "cases.ratios"
range = { start = 0.05, stop = 20.0, num = 41, scale = "log" }
""",
    "robustness": """\
# How the paper's controllers and their robust variants hold up on a digital
# controller (1 kHz at the base), one field at a time, the others at the base:
# the control rate from 1 kHz down to 5 Hz, encoder noise (angle and rate
# noise together, rate noise 10x the angle's), torque limits at a fraction of
# each joint's peak along the reference (2 down to 0.5; the base has none), and
# an error in the controller's model of the arms' and payload's inertia
# (-50% to +100%; the initial estimates follow it). Fixed parameters, plain
# adaptive (eq. 13) and its variants with projection, leakage, anti-windup and
# all three, at the paper's three mass ratios. The estimate update is the
# bounded one (docs/runtime.md).
[sweep]
name = "robustness"
description = "control rate, encoder noise, torque limits, model error x 6 controllers x 3 ratios"
base = "paper"
combine = "each"

[sweep.set]
"cases.controllers" = ["fixed", "adaptive", "adaptive-projection", "adaptive-leakage",
                       "adaptive-antiwindup", "adaptive-robust"]
"controller.period" = 0.001
"controller.update" = "bounded"

[[axis]]
key = "controller.period"
values = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2]
scale = "log"

[[axis]]
key = "sensors.q_noise"
values = [1e-5, 1e-4, 1e-3, 1e-2]
with = { "sensors.qd_noise" = [1e-4, 1e-3, 1e-2, 1e-1] }
scale = "log"

[[axis]]
key = "actuators.torque_limit_fraction"
values = [2.0, 1.5, 1.2, 1.0, 0.8, 0.65, 0.5]

[[axis]]
key = "controller.model_error"
values = [-0.5, -0.25, 0.25, 0.5, 1.0]
""",
}


def builtin_sweep(name: str) -> Sweep:
    """A built-in sweep by name (`BUILTIN_SWEEPS`)."""
    if name not in BUILTIN_SWEEPS:
        raise SweepError("", f"no built-in sweep '{name}' (built-in: "
                         f"{', '.join(BUILTIN_SWEEPS)})")
    return parse_sweep(BUILTIN_SWEEPS[name], name)


@dataclass(frozen=True)
class SweepCase:
    """One run of a sweep: a point (its axis values) and one of its study cases."""

    id: str
    point: int
    values: tuple
    ratio: float
    controller: str
