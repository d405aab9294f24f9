"""Parameter sweeps: many variations of a scenario, on a local process pool or a Dask cluster.

A sweep file (``SWEEP.toml``, fields in ``docs/sweep.md``) names a base
scenario (a scenario file or the built-in ``paper``), optional fixed
overrides, and axes: scenario fields by key path (`dualarm.study.scenario`), each
with explicit values, a linear or logarithmic range, or seeded random
samples; the axes are combined as a grid (every combination) or zipped (the
i-th values together). Every point of the sweep is a full scenario; its
cases (payload/arm mass ratios x controllers, as in a study) are the sweep's
cases, each identified by a content hash of its full scenario.

`run_sweep` checks every case before anything runs, then runs the cases not
yet in the results table and appends one row per case as it finishes:

* ``sweep.csv``: one row per case: its id (hash), point, the swept fields,
  ratio, controller, status, the `summary.csv` metrics, wall time, message;
* ``sweep.json``: the manifest (axes and their scales, counts, whether the
  sweep is complete); ``sweep.toml`` and ``base.toml``: what was run;
* ``runs/<id>.csv`` with ``keep_runs``: each case's time series;
* ``superseded.csv``: rows of an earlier sweep file in this folder that no
  case of the current one matches (kept, never deleted).

Rerunning the same sweep resumes it: rows whose id is a case of the sweep are
kept and only the other cases run. The table is CSV, not Parquet, because it
is written incrementally: one complete line per finished case, appended and
flushed, so a crash loses at most the cases still running and a torn last
line is recognised and dropped; at about 250 bytes a row, 100 000 cases are
25 MB, which CSV readers (Python's csv, pandas, polars, R) load in a fraction
of a second. A finished sweep's table
is rewritten in case order (atomically), so equal sweeps give equal files
apart from the wall-time column.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import csv
import datetime as _dt
import hashlib
import importlib.util
import io
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from .runner import (
    METRICS,
    Case,
    check_scenario,
    expand_cases,
    run_case,
    warm_up,
    worker_context,
)
from .scenario import (
    ScenarioError,
    _fmt,
    assign,
    field_at,
    load_scenario,
    paper_scenario,
    to_toml,
    validate,
)

__all__ = [
    "SweepError",
    "Axis",
    "Sweep",
    "SweepCase",
    "SweepOutcome",
    "BUILTIN_SWEEPS",
    "parse_sweep",
    "load_sweep",
    "builtin_sweep",
    "expand_sweep",
    "case_scenario",
    "case_id",
    "run_sweep",
    "run_sweep_case",
    "read_table",
    "recorded_case_ids",
    "read_manifest",
    "Progress",
    "table_columns",
]

#: Columns of the results table after the swept fields.
RESULT_COLUMNS = ("ratio", "controller", "status", "t_end", *METRICS, "wall_time", "message")
TEXT_COLUMNS = ("case_id", "controller", "status", "message")
TABLE = "sweep.csv"
MANIFEST = "sweep.json"
SUPERSEDED = "superseded.csv"
HASH_TAG = "dualarm-case-1"
NO_DASK = ("--dask needs dask.distributed: pip install 'dualarm[dask]' (in a source checkout: "
           "pip install '.[dask]')")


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
    spec : dict
        The axis as written (for ``sweep.toml``).
    """

    key: str
    values: tuple
    scale: str
    spec: dict = field(compare=False)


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
        if not self.axes:
            return 1
        sizes = [len(a.values) for a in self.axes]
        return math.prod(sizes) if self.combine == "grid" else sizes[0]

    def points(self) -> Iterator[tuple]:
        """The axis values of every point, in order (grid: the last axis fastest)."""
        if self.combine == "grid":
            return itertools.product(*(a.values for a in self.axes))
        return zip(*(a.values for a in self.axes), strict=True)

    def point_scenario(self, values: tuple) -> dict:
        """The validated scenario of one point (its axis values in axis order)."""
        scn = copy.deepcopy(self.base)
        for axis, v in zip(self.axes, values, strict=True):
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
            lines += ["", "[[axis]]"] + [f"{k} = {_fmt(v)}" for k, v in a.spec.items()]
        return "\n".join(lines) + "\n"


SWEEP_KEYS = {"name", "description", "base", "combine", "set"}
AXIS_KEYS = {"key", "values", "range", "random", "scale"}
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
        raise SweepError(where, f"must be {kind}, got {v!r}")
    if not math.isfinite(v):
        raise SweepError(where, f"must be finite, got {v!r}")
    if positive and not v > 0:
        raise SweepError(where, f"must be > 0, got {v!r}")
    return v


def _axis(i: int, raw, base: dict) -> Axis:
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
    if len(set(map(_canon, values))) != len(values):
        raise SweepError(where, "lists a value twice (each value must be a different case)")
    # the field must exist and take each value on its own
    try:
        assign(copy.deepcopy(base), key, None)
    except ScenarioError as exc:
        raise SweepError(where, f"not a scenario field ({exc}); the fields are listed in "
                         "docs/scenario.md") from None
    for v in values:
        scn = copy.deepcopy(base)
        assign(scn, key, _wrap(key, v))
        try:
            validate(scn)
        except ScenarioError as exc:
            raise SweepError(where, f"value {v!r}: {exc}") from None
    return Axis(key, values, scale, dict(raw))


def _canon(v) -> str:
    return json.dumps(v, sort_keys=True)


def parse_sweep(text: str, source: str = "sweep", base_dir: str | os.PathLike | None = None
                ) -> Sweep:
    """Parse and validate a sweep file's text; raises `SweepError` (one line)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError("", f"{source} is not valid TOML: {exc}") from None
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
    if combine not in ("grid", "zip"):
        raise SweepError("sweep.combine", f"must be 'grid' or 'zip', got {combine!r}")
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
    axes = tuple(_axis(i, a, base) for i, a in enumerate(raw_axes))
    keys = [a.key for a in axes]
    for k in keys:
        if keys.count(k) > 1:
            raise SweepError(f"axis '{k}'", "is swept twice")
    for k in keys:
        if k in fixed:
            raise SweepError(f"axis '{k}'", "is also fixed in [sweep.set]")
    if combine == "zip" and len({len(a.values) for a in axes}) > 1:
        sizes = ", ".join(f"'{a.key}' {len(a.values)}" for a in axes)
        raise SweepError("sweep.combine", f"'zip' needs axes of equal length, got {sizes}")
    name = head.get("name", Path(source).stem if source != "sweep" else "sweep")
    return Sweep(name=name, description=head.get("description", ""),
                 base_source=base_source, base=base, axes=axes, combine=combine,
                 fixed=tuple(fixed.items()))


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read a sweep file; a relative ``base`` is taken relative to the file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise SweepError("", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SweepError("", f"{path} is not UTF-8 text") from None
    return parse_sweep(text, str(path), path.parent)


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
}


def builtin_sweep(name: str) -> Sweep:
    """A built-in sweep by name (`BUILTIN_SWEEPS`)."""
    if name not in BUILTIN_SWEEPS:
        raise SweepError("", f"no built-in sweep '{name}' (built-in: "
                         f"{', '.join(BUILTIN_SWEEPS)})")
    return parse_sweep(BUILTIN_SWEEPS[name], name)


# ---------------------------------------------------------------------------
# cases


@dataclass(frozen=True)
class SweepCase:
    """One run of a sweep: a point (its axis values) and one of its study cases."""

    id: str
    point: int
    values: tuple
    ratio: float
    controller: str


def case_scenario(point_scn: dict, ratio: float, controller: str) -> dict:
    """The full scenario of one case: its point's scenario with one ratio and controller."""
    scn = copy.deepcopy(point_scn)
    scn["cases"]["ratios"] = [float(ratio)]
    scn["cases"]["controllers"] = [controller]
    return scn


def case_id(case_scn: dict) -> str:
    """Content hash (16 hex digits) of a case's full scenario, without its
    ``scenario`` section (name and description do not change a run)."""
    body = {k: v for k, v in case_scn.items() if k != "scenario"}
    text = json.dumps([HASH_TAG, body], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _point_label(sweep: Sweep, values: tuple) -> str:
    return ", ".join(f"{a.key} = {v!r}" for a, v in zip(sweep.axes, values, strict=True))


def expand_sweep(sweep: Sweep, *, check: bool = True) -> list[SweepCase]:
    """Every case of the sweep, point-major. With ``check`` (default) every point's
    scenario is checked as a study would be (parameters, reachable and
    non-singular start); the first problem raises `SweepError` naming the point
    and its axis values."""
    cases: list[SweepCase] = []
    seen: dict[str, int] = {}
    for p, values in enumerate(sweep.points()):
        try:
            scn = sweep.point_scenario(values)
            if check:
                check_scenario(scn)
        except ScenarioError as exc:
            where = f"point {p} ({_point_label(sweep, values)})" if sweep.axes else "base"
            raise SweepError(where, f"makes an invalid scenario: {exc}") from None
        for c in expand_cases(scn):
            # a shallow copy is enough to hash: only the cases section differs
            cid = case_id({**scn, "cases": {**scn["cases"], "ratios": [float(c.ratio)],
                                            "controllers": [c.controller]}})
            if cid in seen:
                raise SweepError(f"point {p} ({_point_label(sweep, values)})",
                                 f"case {c.id} is the same run as one of point {seen[cid]}: "
                                 "two points describe one scenario")
            seen[cid] = p
            cases.append(SweepCase(cid, p, tuple(values), c.ratio, c.controller))
    return cases


# ---------------------------------------------------------------------------
# the case function (the same on every executor)


def run_sweep_case(case_scn: dict, keep_run: bool = False) -> dict:
    """Run one case's full scenario; returns its table entries (and, with
    ``keep_run``, the time-series CSV text under ``"csv"``). Never raises for a
    case that fails: its status is ``error`` with the message."""
    c = case_scn["cases"]
    o = run_case(case_scn, Case(float(c["ratios"][0]), c["controllers"][0]), series=keep_run)
    out: dict[str, Any] = {"status": o.status, "t_end": o.t_end, **o.metrics,
                           "wall_time": o.wall_time, "message": o.message}
    if keep_run and o.result is not None:
        out["csv"] = o.result.csv_text()
    return out


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group; the parent decides (finish the running cases)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _InProcess(cf.Executor):
    """``jobs = 1``: run each case when it is submitted, in this process."""

    def submit(self, fn, /, *args, **kwargs):
        fut: cf.Future = cf.Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


# ---------------------------------------------------------------------------
# the results table


def table_columns(sweep: Sweep) -> list[str]:
    """The results table's columns: id, point, the swept fields, then `RESULT_COLUMNS`."""
    return ["case_id", "point", *[a.key for a in sweep.axes], *RESULT_COLUMNS]


def _cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return " ".join(str(v).split()) if isinstance(v, str) else str(v)


def _line(cells: list) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(c) for c in cells])
    return buf.getvalue()


def _row_line(case: SweepCase, result: dict) -> str:
    head = [case.id, case.point, *case.values, case.ratio, case.controller]
    return _line(head + [result[k] for k in RESULT_COLUMNS[2:]])


def _read_rows(path: Path) -> list[dict]:
    """Rows of a results table; a torn last line (a crash mid-write) is dropped."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    need = {"case_id", *RESULT_COLUMNS}
    if reader.fieldnames is None or not need <= set(reader.fieldnames):
        return []
    n = len(reader.fieldnames)
    return [r for r in reader
            if None not in r and None not in r.values() and len(r) == n and r["case_id"]]


def read_manifest(out_dir: str | os.PathLike) -> dict:
    """A results folder's ``sweep.json`` (its axes, counts, whether it is complete)."""
    path = Path(out_dir) / MANIFEST
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise DualarmError(f"{out_dir}: not a sweep's results folder (no readable "
                           f"{MANIFEST})") from None


def recorded_case_ids(out_dir: str | os.PathLike) -> set[str]:
    """The ids of the cases recorded in a results folder's table (empty if none)."""
    return {r["case_id"] for r in _read_rows(Path(out_dir) / TABLE)}


def read_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A results table as columns: numbers as float arrays, the rest as str arrays."""
    rows = _read_rows(Path(path))
    if not rows:
        raise DualarmError(f"{path}: no results table rows")
    out: dict[str, np.ndarray] = {}
    for k in rows[0]:
        col = [r[k] for r in rows]
        try:
            if k in TEXT_COLUMNS:  # a case id of hex digits may look like a number
                raise ValueError
            out[k] = np.array([float(v) for v in col])
        except ValueError:
            out[k] = np.array(col, dtype=str)
    return out


def _supersede(path: Path, stale: list[dict]) -> None:
    """Add rows to ``superseded.csv`` (rewritten atomically with the union of the columns)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            kept = list(csv.DictReader(fh))
    except FileNotFoundError:
        kept = []
    allrows = kept + stale
    keys: list[str] = []
    for r in allrows:
        keys += [k for k in r if k not in keys and k is not None]
    atomic_write(path, _line(keys) + "".join(_line([r.get(k) or "" for k in keys])
                                             for r in allrows))


def _append(path: Path, lines: list[str]) -> None:
    """Append complete lines and make them durable."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write("".join(lines))
        fh.flush()
        os.fsync(fh.fileno())


# ---------------------------------------------------------------------------
# running


@dataclass
class SweepOutcome:
    """What `run_sweep` did."""

    out_dir: Path
    n_cases: int
    n_resumed: int
    n_run: int
    counts: dict
    interrupted: bool
    wall_time: float
    superseded: int = 0

    @property
    def n_errors(self) -> int:
        return self.counts.get("error", 0)

    @property
    def complete(self) -> bool:
        return not self.interrupted


class Progress:
    """A one-line progress bar (a line every few seconds when not a terminal)."""

    def __init__(self, total: int, resumed: int = 0, stream=None, width: int = 24):
        self.total, self.resumed, self.width = total, resumed, width
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self.done = 0
        self.counts: dict[str, int] = {}
        self._last = 0.0

    def update(self, status: str) -> None:
        self.done += 1
        self.counts[status] = self.counts.get(status, 0) + 1
        now = time.perf_counter()
        if self.tty or now - self._last > 5.0 or self.done == self.total:
            self._last = now
            self._draw(now, final=self.done == self.total)

    def _draw(self, now: float, final: bool = False) -> None:
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = self.total - self.done
        eta = _hms(left / rate) if rate > 0 else "?"
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * self.width)
        other = ", ".join(f"{n} {s}" for s, n in sorted(self.counts.items()) if s != "completed")
        text = (f"[{bar:<{self.width}}] {self.done}/{self.total} cases  {rate * 60:.0f}/min  "
                f"elapsed {_hms(el)}  ETA {eta}" + (f"  ({other})" if other else "")
                + (f"  +{self.resumed} recorded before" if self.resumed else ""))
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K" + ("\n" if final else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _lock(out: Path):
    """Hold an exclusive lock on the folder while a sweep writes it."""
    fh = open(out / ".sweep.lock", "a+")
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return fh
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise DualarmError(f"{out}: another dualarm sweep is writing this folder; wait for it "
                           "or choose another --out") from None
    return fh


@dataclass
class _Backend:
    """Where the cases run: a concurrent.futures executor and its parallel slots."""

    executor: cf.Executor
    slots: int
    close: Callable[[], None]
    # loads the kernels in the workers (a process pool forks after this process did)
    warm_workers: Callable[[dict], object] | None = None
    drain_timeout: float | None = None  # how long Ctrl-C waits for running cases
    # after Ctrl-C, cancel the submitted cases that have not started (a process pool
    # knows which have; a Dask executor's futures do not say, so all are awaited)
    cancel_pending: bool = True


def _local_backend(jobs: int) -> _Backend:
    if jobs == 1:
        return _Backend(_InProcess(), 1, lambda: None)
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=worker_context(),
                                  initializer=_ignore_sigint)
    # the workers fork (at the first submit) after this process loaded the kernels
    return _Backend(pool, jobs, lambda: pool.shutdown(wait=True, cancel_futures=True))


def _dask_backend(address: str, jobs: int, log) -> _Backend:
    try:
        import logging

        from distributed import Client, LocalCluster
    except ImportError:
        raise DualarmError(NO_DASK) from None
    cluster = None
    if address == "local":
        # the worker processes inherit an ignored SIGINT: Ctrl-C is for this process to
        # handle (finish the running cases), not for the workers to die of
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise DualarmError(f"--dask {address}: cannot reach the Dask scheduler ({exc}); "
                               "check the address (tcp://HOST:8786) or use --dask local") from None

    def close():
        client.close()
        if cluster is not None:
            cluster.close()

    slots = sum(client.nthreads().values())
    if slots == 0:
        close()
        raise DualarmError(f"--dask {address}: the cluster has no workers")
    if log:
        log(f"Dask: {'a LocalCluster of' if cluster else address + ':'} {slots} worker "
            "slot(s)")
    return _Backend(client.get_executor(pure=False), slots, close,
                    warm_workers=lambda scn: client.run(warm_up, scn), drain_timeout=60.0,
                    cancel_pending=False)


class _Broken(Exception):
    pass


def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    dask: str | None = None,
    keep_runs: bool = False,
    retry_errors: bool = False,
    command: str = "",
    progress: Callable[[int, int], Progress] | None = None,
    log: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Check and run a sweep into ``out_dir``, resuming a previous run of it.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path
        Results folder (see the module docstring).
    jobs : int, optional
        Local worker processes, or Dask workers with ``dask="local"``
        (default: one per core).
    dask : str, optional
        ``"local"`` (start a `distributed.LocalCluster`) or a scheduler
        address; None runs on a local process pool.
    keep_runs : bool
        Also write each case's time series to ``runs/<case_id>.csv``.
    retry_errors : bool
        Rerun cases recorded with status ``error`` (otherwise they count as
        done, like every recorded case).
    progress : callable, optional
        ``progress(total, resumed)`` returns a `Progress` to update.
    log : callable, optional
        Receives one-line messages.

    Raises `SweepError` before anything is written if a case is invalid. A
    KeyboardInterrupt stops submitting cases, lets the running ones finish
    and records them; the outcome then has ``interrupted=True``.
    """
    t_start = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    if dask is not None and importlib.util.find_spec("distributed") is None:
        raise DualarmError(NO_DASK)
    cases = expand_sweep(sweep)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    try:
        return _run_locked(sweep, cases, out, jobs, dask, keep_runs, retry_errors, command,
                           progress, log, started, t_start)
    finally:
        lock.close()


def _run_locked(sweep, cases, out, jobs, dask, keep_runs, retry_errors, command, progress, log,
                started, t_start) -> SweepOutcome:
    columns = table_columns(sweep)
    table = out / TABLE
    if keep_runs:
        (out / "runs").mkdir(exist_ok=True)
    ids = {c.id: c for c in cases}
    # resume: keep the recorded rows of this sweep's cases, set the others aside;
    # ``lines`` holds the table line of every recorded case, ``results`` its entries
    lines: dict[str, str] = {}
    results: dict[str, dict] = {}
    old = _read_rows(table)
    stale = []
    for r in old:
        c = ids.get(r["case_id"])
        if c is None:
            stale.append(r)
        elif not (retry_errors and r["status"] == "error") and c.id not in lines:
            try:
                res = {k: (r[k] if k in ("status", "message") else float(r[k]))
                       for k in RESULT_COLUMNS[2:]}
            except ValueError:  # a damaged row: the case runs again
                continue
            lines[c.id] = _row_line(c, res)
            results[c.id] = res
    n_resumed = len(lines)
    todo = [c for c in cases if c.id not in lines]
    if log:
        log(f"dualarm {__version__}: sweep '{sweep.name}': {sweep.n_points} point(s), "
            f"{len(cases)} case(s); {n_resumed} already recorded, {len(todo)} to run -> {out}/")
    backend = None
    first = sweep.point_scenario(todo[0].values) if todo else None
    if first is not None:
        # compile (or load) the kernels here first: forked workers share them, and
        # the workers of a Dask LocalCluster load them from the cache written here
        t = warm_up(first)
        if log and t > 2.0:
            log(f"numerical kernels compiled in {t:.0f} s (cached for later runs)")
        n_workers = (os.cpu_count() or 1) if jobs is None else jobs
        # before any file is written: a cluster that cannot be reached changes nothing
        backend = _local_backend(n_workers) if dask is None else \
            _dask_backend(dask, n_workers, log)
    stop = None
    bar = None
    try:
        if stale:
            _supersede(out / SUPERSEDED, stale)
            if log:
                log(f"{len(stale)} recorded row(s) match no case of this sweep: moved to "
                    f"{SUPERSEDED}")
        _write_table(table, columns, cases, lines)
        atomic_write(out / "sweep.toml", f"# sweep as run by dualarm {__version__}\n"
                     + sweep.to_toml())
        atomic_write(out / "base.toml", to_toml(sweep.base, header=(
            f"Base scenario of sweep '{sweep.name}' (its [sweep.set] applied)")))
        _write_manifest(out, sweep, cases, results, command, started, None, False)
        if backend is not None:
            if backend.warm_workers is not None:
                backend.warm_workers(first)
            bar = progress(len(todo), n_resumed) if progress else None
            stop = _drive(sweep, todo, backend, table, lines, results, out, keep_runs, bar)
    finally:
        if bar:
            bar.close()
        if backend is not None:
            backend.close()
    interrupted = stop is not None
    if stop == "broken":
        _write_manifest(out, sweep, cases, results, command, started, None, False)
        raise DualarmError(f"a worker process died; the {len(results)} finished case(s) "
                           f"are kept in {table}; rerun the same command to resume")
    complete = not interrupted
    if complete:  # the whole table again, in case order
        _write_table(table, columns, cases, lines)
    finished = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    _write_manifest(out, sweep, cases, results, command, started, finished, complete)
    return SweepOutcome(out, len(cases), n_resumed, len(results) - n_resumed,
                        _counts(results), interrupted, time.perf_counter() - t_start, len(stale))


def _write_table(table: Path, columns: list[str], cases: list[SweepCase],
                 lines: dict[str, str]) -> None:
    """The table, atomically: its header and the recorded cases' lines, in case order."""
    atomic_write(table, _line(columns) + "".join(lines[c.id] for c in cases if c.id in lines))


def _counts(results: dict[str, dict]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for r in results.values():
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return counts


def _drive(sweep, todo, backend, table, lines, results, out, keep_runs, bar) -> str | None:
    """Submit the cases (at most 2 per slot in flight) and record each as it finishes
    (appended to the table file, and into ``lines`` and ``results``).

    Returns None when every case ran; ``"interrupted"`` after Ctrl-C (the
    running cases are still recorded); ``"broken"`` when a worker process died.
    """
    queue = iter(todo)
    inflight: dict[cf.Future, SweepCase] = {}
    point_cache: dict[int, dict] = {}

    def submit_more():
        while len(inflight) < 2 * backend.slots:
            c = next(queue, None)
            if c is None:
                return
            scn = point_cache.get(c.point)
            if scn is None:
                point_cache.clear()
                scn = point_cache[c.point] = sweep.point_scenario(c.values)
            fut = backend.executor.submit(run_sweep_case, case_scenario(scn, c.ratio,
                                                                        c.controller), keep_runs)
            inflight[fut] = c

    def record(fut, draining=False):
        c = inflight.pop(fut)
        try:
            res = fut.result()
        except cf.BrokenExecutor:
            raise _Broken() from None
        except Exception as exc:  # the worker, not the case, failed (e.g. a Dask worker died)
            if draining:
                return
            res = {"status": "error", "t_end": math.nan, **{k: math.nan for k in METRICS},
                   "wall_time": math.nan,
                   "message": f"worker failed: {type(exc).__name__}: {exc}"}
        text = res.pop("csv", None)
        if text is not None:
            atomic_write(out / "runs" / f"{c.id}.csv", text)
        lines[c.id] = _row_line(c, res)
        _append(table, [lines[c.id]])
        results[c.id] = res
        if bar:
            bar.update(res["status"])

    def drain():
        if backend.cancel_pending:
            for fut in list(inflight):
                if not fut.running() and fut.cancel():
                    inflight.pop(fut)
        deadline = None if backend.drain_timeout is None else \
            time.monotonic() + backend.drain_timeout
        while inflight:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            finished, _ = cf.wait(list(inflight), timeout=left, return_when=cf.FIRST_COMPLETED)
            if not finished:
                break
            for fut in finished:
                if fut.cancelled():
                    inflight.pop(fut)
                else:
                    record(fut, draining=True)
        for fut in inflight:
            fut.cancel()

    try:
        submit_more()
        while inflight:
            finished, _ = cf.wait(list(inflight), return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                record(fut)
            submit_more()
        return None
    except KeyboardInterrupt:
        try:
            drain()
        except _Broken:
            pass
        return "interrupted"
    except _Broken:
        try:
            drain()
        except _Broken:
            pass
        return "broken"


def _write_manifest(out, sweep, cases, results, command, started, finished, complete):
    manifest = {
        "dualarm_version": __version__,
        "name": sweep.name,
        "description": sweep.description,
        "command": command,
        "base": sweep.base_source,
        "combine": sweep.combine,
        "axes": [{"key": a.key, "scale": a.scale, "n": len(a.values)} for a in sweep.axes],
        "n_points": sweep.n_points,
        "n_cases": len(cases),
        "n_recorded": len(results),
        "counts": _counts(results),
        "complete": complete,
        "started": started,
        "finished": finished,
        "table": TABLE,
    }
    atomic_write(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")
