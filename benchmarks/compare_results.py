"""Compare two `dualarm reproduce` (or `dualarm run`) results folders, number by number.

Keeps the numbers still across a refactor: run `dualarm reproduce --out OLD` on
the commit you start from and `--out NEW` on yours, then

    python benchmarks/compare_results.py OLD NEW

It compares every metric of ``summary.csv`` (timing columns aside) and every
data cell and metadata line of ``runs/*.csv`` (the version and the execution
lines aside), and prints the worst absolute and relative differences: a metric
relative to itself, a run's data cell relative to the largest magnitude in its
column (a signal that crosses zero has cells of any small size), a metadata
line's numbers (``y_end``) relative to the largest of the line. It exits 1 if
any text, status, count or column differs, or with ``--exact`` if any number does.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

SKIP_SUMMARY = {"wall_time"}
SKIP_META = ("# dualarm_version", "# execution")


def _num(v: str) -> float | None:
    try:
        return float(v)
    except ValueError:
        return None


#: A metric, or a run column whose largest magnitude, is below this is zero up to
#: rounding (the tracking error of a controller with the exact model, the estimate of
#: a parameter the motion does not excite): compared in absolute terms only.
ZERO_COLUMN = 1e-9


def compare(old: Path, new: Path, exact: bool = False) -> int:
    worst = {"metrics": [0.0, 0.0, ""], "runs": [0.0, 0.0, ""], "zero values": [0.0, None, ""]}
    bad = []

    def numbers(group: str, where: str, xs: list[str], ys: list[str],
                scale: float | None) -> None:
        """Compare two rows of cells; ``scale`` None: each number relative to itself."""
        w = worst[group]
        for j, (a, b) in enumerate(zip(xs, ys, strict=True)):
            x, y = _num(a), _num(b)
            if x is None or y is None:
                if a != b:
                    bad.append(f"{where} [{j + 1}]: {a!r} != {b!r}")
                continue
            if math.isnan(x) and math.isnan(y) or x == y:
                continue
            d = abs(x - y)
            at = f"{where} [{j + 1}]: {a} vs {b}"
            if w[1] is None:  # absolute only
                if d > w[0]:
                    w[0], w[2] = d, at
            else:
                ref = max(abs(x), abs(y)) if scale is None else scale
                if ref < ZERO_COLUMN:
                    z = worst["zero values"]
                    if d > z[0]:
                        z[0], z[2] = d, at
                    continue
                rel = d / ref
                w[0] = max(w[0], d)
                if rel > w[1]:
                    w[1], w[2] = rel, at
            if exact:
                bad.append(f"{where} [{j + 1}]: {a} != {b}")

    with open(old / "summary.csv") as fa, open(new / "summary.csv") as fb:
        ra, rb = list(csv.DictReader(fa)), list(csv.DictReader(fb))
    if len(ra) != len(rb):
        bad.append(f"summary.csv: {len(ra)} rows != {len(rb)}")
    for a, b in zip(ra, rb, strict=False):
        keys = [k for k in a if k not in SKIP_SUMMARY]
        numbers("metrics", f"summary.csv {a['case']}", [a[k] for k in keys],
                [b.get(k, "<missing>") for k in keys], None)
    n_runs = 0
    for fa in sorted((old / "runs").glob("*.csv")):
        fb = new / "runs" / fa.name
        if not fb.exists():
            bad.append(f"runs/{fa.name}: missing in {new}")
            continue
        n_runs += 1
        la = [ln for ln in fa.read_text().splitlines() if not ln.startswith(SKIP_META)]
        lb = [ln for ln in fb.read_text().splitlines() if not ln.startswith(SKIP_META)]
        if len(la) != len(lb):
            bad.append(f"runs/{fa.name}: {len(la)} lines != {len(lb)}")
            continue
        data_a, data_b = [], []
        for i, (x, y) in enumerate(zip(la, lb, strict=True)):
            where = f"runs/{fa.name} line {i + 1}"
            if x.startswith("#"):
                xs, ys = x.split(), y.split()
                if len(xs) != len(ys):
                    bad.append(f"{where}: {x[:60]!r} != {y[:60]!r}")
                    continue
                vals = [abs(v) for v in map(_num, xs + ys) if v is not None and v == v]
                numbers("runs", where, xs, ys, max(vals, default=0.0))
            elif i == 0 or not x[:1].isdigit() and not x[:1] == "-":
                if x != y:
                    bad.append(f"{where}: {x[:60]!r} != {y[:60]!r}")
            else:
                ca, cb = x.split(","), y.split(",")
                if len(ca) != len(cb):
                    bad.append(f"{where}: {len(ca)} columns != {len(cb)}")
                    continue
                data_a.append((where, ca))
                data_b.append(cb)
        if not data_a:
            continue
        cols = len(data_a[0][1])
        scale = [0.0] * cols
        for (_, ca), cb in zip(data_a, data_b, strict=True):
            for j in range(min(cols, len(ca))):
                for v in (_num(ca[j]), _num(cb[j])):
                    if v is not None and v == v and abs(v) != math.inf:
                        scale[j] = max(scale[j], abs(v))
        for (where, ca), cb in zip(data_a, data_b, strict=True):
            for j, (p, q) in enumerate(zip(ca, cb, strict=True)):
                sc = scale[j] if j < cols else 0.0
                numbers("runs", f"{where} column {j + 1}", [p], [q], sc)
    print(f"compared {len(ra)} summary rows and {n_runs} run files")
    for group, (d, rel, at) in worst.items():
        tail = f", worst relative {rel:.3g}" if rel is not None else " (absolute only)"
        print(f"  {group}: worst absolute difference {d:.3g}{tail}")
        if at:
            print(f"    at {at}")
    for b in bad[:20]:
        print("DIFFERS:", b)
    return 1 if bad else 0


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--exact"]
    if len(args) != 2:
        sys.exit(__doc__)
    sys.exit(compare(Path(args[0]), Path(args[1]), exact="--exact" in sys.argv))
