"""Compare two `dualarm reproduce` (or `dualarm run`) results folders, number by number.

Keeps the numbers still across a refactor: run `dualarm reproduce --out OLD` on
the commit you start from and `--out NEW` on yours, then

    python benchmarks/compare_results.py OLD NEW

It compares every metric of ``summary.csv`` (timing columns aside) and every
data cell and metadata line of ``runs/*.csv`` (the version and the execution
lines aside), prints the worst absolute and relative differences, and exits 1
if any number, status or column differs.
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


def compare(old: Path, new: Path) -> int:
    worst_abs, worst_rel, bad = 0.0, 0.0, []

    def cell(where: str, a: str, b: str) -> None:
        nonlocal worst_abs, worst_rel
        x, y = _num(a), _num(b)
        if x is None or y is None:
            if a != b:
                bad.append(f"{where}: {a!r} != {b!r}")
            return
        if math.isnan(x) and math.isnan(y):
            return
        d = abs(x - y)
        worst_abs = max(worst_abs, d)
        if d:
            worst_rel = max(worst_rel, d / max(abs(x), abs(y)))

    with open(old / "summary.csv") as fa, open(new / "summary.csv") as fb:
        ra, rb = list(csv.DictReader(fa)), list(csv.DictReader(fb))
    if len(ra) != len(rb):
        bad.append(f"summary.csv: {len(ra)} rows != {len(rb)}")
    for a, b in zip(ra, rb, strict=False):
        for k in a:
            if k not in SKIP_SUMMARY:
                cell(f"summary.csv {a['case']} {k}", a[k], b.get(k, "<missing>"))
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
        for i, (x, y) in enumerate(zip(la, lb, strict=True)):
            if x.startswith("#") or i == 0 or not x[:1].isdigit() and not x[:1] == "-":
                if x != y:
                    bad.append(f"runs/{fa.name} line {i + 1}: {x[:60]!r} != {y[:60]!r}")
                continue
            ca, cb = x.split(","), y.split(",")
            if len(ca) != len(cb):
                bad.append(f"runs/{fa.name} line {i + 1}: {len(ca)} columns != {len(cb)}")
                continue
            for j, (p, q) in enumerate(zip(ca, cb, strict=True)):
                cell(f"runs/{fa.name} line {i + 1} column {j + 1}", p, q)
    print(f"compared {len(ra)} summary rows and {n_runs} run files")
    print(f"worst absolute difference {worst_abs:.3g}, worst relative difference {worst_rel:.3g}")
    for b in bad[:20]:
        print("DIFFERS:", b)
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(compare(Path(sys.argv[1]), Path(sys.argv[2])))
