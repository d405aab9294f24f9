"""The results table of a sweep (``sweep.csv``): one complete CSV line per
finished case (fsynced at least once a second), read back tolerantly (a torn last
line or a damaged row is dropped), and the folder's manifest reader."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from ..errors import DualarmError
from ..files import atomic_write
from .runner import (
    METRICS,
)
from .sweepfile import Sweep, SweepCase

__all__ = [
    "RESULT_COLUMNS",
    "TEXT_COLUMNS",
    "TABLE",
    "MANIFEST",
    "SUPERSEDED",
    "table_columns",
    "read_table",
    "recorded_case_ids",
    "read_manifest",
]


RESULT_COLUMNS = ("ratio", "controller", "status", "t_end", *METRICS, "wall_time", "message")
TEXT_COLUMNS = ("case_id", "controller", "status", "message")
TABLE = "sweep.csv"
MANIFEST = "sweep.json"
SUPERSEDED = "superseded.csv"
HASH_TAG = "dualarm-case-1"




# ---------------------------------------------------------------------------
# the results table


def table_columns(sweep: Sweep) -> list[str]:
    """The results table's columns: id, point, the swept fields, then `RESULT_COLUMNS`."""
    return ["case_id", "point", *[a.key for a in sweep.axes], *RESULT_COLUMNS]


def _cell(v) -> str:
    if v is None:  # (a field the base scenario does not give)
        return ""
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
            nums = [math.nan if v == "" else float(v) for v in col]
            if all(v == "" for v in col):
                raise ValueError  # (nothing says it is a number)
            out[k] = np.array(nums)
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


#: How often (s) `TableAppender` makes the appended lines durable (fsync).
SYNC_EVERY = 1.0


class TableAppender:
    """Appends complete lines to the table file as cases finish.

    Each line goes to the operating system at once (one write of the whole line):
    a process that is killed loses nothing, and a torn last line (a write cut by a
    crash) is dropped when the table is read back. The lines are fsynced at most
    every `SYNC_EVERY` seconds and when the appender closes, not after every line:
    one fsync per row cost a 10 000-case sweep 6 s of its 34. A power cut can lose
    the last second's rows; a rerun runs those cases again.
    """

    def __init__(self, path: Path, sync_every: float = SYNC_EVERY):
        self._fh = open(path, "a", encoding="utf-8")
        self._sync_every = sync_every
        self._synced = time.monotonic()
        self._dirty = False

    def append(self, line: str) -> None:
        """Write one complete line (ending in a newline)."""
        self._fh.write(line)
        self._fh.flush()
        self._dirty = True
        if time.monotonic() - self._synced >= self._sync_every:
            self.sync()

    def sync(self) -> None:
        """Make every appended line durable now."""
        if self._dirty:
            os.fsync(self._fh.fileno())
            self._dirty = False
        self._synced = time.monotonic()

    def close(self) -> None:
        """Sync and close the file."""
        if not self._fh.closed:
            try:
                self.sync()
            finally:
                self._fh.close()
