"""The examples in README.md and docs/ run as written: the Python blocks and every
dualarm command."""

from __future__ import annotations

import pathlib
import re
import warnings

import pytest

README = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_python_block_runs(i, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for code in BLOCKS[: i + 1]:  # later blocks may use names from earlier ones
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            exec(compile(code, "README.md", "exec"), namespace)


def test_readme_quick_start_is_two_commands():
    block = re.search(r"## Quick start\n\n```bash\n(.*?)```", README, flags=re.S).group(1)
    assert block.strip().splitlines() == ['pip install . && dualarm reproduce',
                                          'pip install ".[test]" && python -m pytest']


ROOT = pathlib.Path(__file__).parents[1]
#: Words that stand for the user's own input in the docs (not runnable as written).
PLACEHOLDER = re.compile(r"\b(SWEEP\.toml|SCENARIO\.toml|DIR|ID|FILE|HOST|NAME|KEY)\b|\.\.\.")
#: Commands the prose names without arguments (they need a file to run).
NAMED_ONLY = {"dualarm run", "dualarm sweep"}


def _commands(path: pathlib.Path) -> list[str]:
    """The dualarm command lines of a document, in order: every line of its bash
    blocks, and every inline `dualarm ...` that names no placeholder."""
    text = path.read_text()
    found = []
    for m in re.finditer(r"```bash\n(.*?)```|`(dualarm [^`\n]+)`", text, flags=re.S):
        lines = m.group(1).splitlines() if m.group(1) else [m.group(2)]
        for line in lines:
            cmd = line.split("  #")[0].strip()
            if cmd.startswith("dualarm ") and not PLACEHOLDER.search(cmd) \
                    and cmd not in NAMED_ONLY and cmd not in found:
                found.append(cmd)
    return found


DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.slow
@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_every_command_in_the_docs_runs_as_written(doc, tmp_path):
    """Each document's commands, in order, in a fresh folder (a `> file` is written
    for the commands after it): every one exits 0. The README's sweep walkthrough
    (show, edit-free rerun under the copy's own name, plot) is among them."""
    import shlex
    import subprocess
    import sys

    for cmd in _commands(doc):
        target = None
        if " > " in cmd:
            cmd, target = (part.strip() for part in cmd.split(" > ", 1))
        words = shlex.split(cmd)
        proc = subprocess.run([sys.executable, "-m", "dualarm", *words[1:]], cwd=tmp_path,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{doc.name}: {cmd}\n{proc.stderr}"
        if target:
            (tmp_path / target).write_text(proc.stdout)


def test_the_docs_commands_are_found():
    readme = _commands(ROOT / "README.md")
    assert "dualarm run my.toml --out results/mine" in readme
    assert "dualarm sweep my-sweep.toml --dask local" in readme
    assert "dualarm sweep show mass-ratio" in _commands(ROOT / "docs" / "sweep.md")
    assert readme.index("dualarm sweep show mass-ratio > my-sweep.toml") < readme.index(
        "dualarm sweep plot results/my-mass-ratio --x cases.ratios --metric rms_theta")


def _num(v: float) -> str:
    return f"{v:.1f}" if v < 10 else f"{v:.0f}"


def _ratio(q: float) -> str:
    return f"{q:.2g}:1" if q >= 1 else f"1:{1 / q:.2g}"


@pytest.mark.slow
def test_the_readmes_sweep_claims_match_a_fresh_run(tmp_path):
    """The fixed/adaptive improvement factors the README quotes (their minima, maxima
    and where) are those of the built-in mass-ratio sweep."""
    import numpy as np

    import dualarm as da

    da.run_sweep(da.builtin_sweep("mass-ratio"), tmp_path / "mr", jobs=2)
    t = da.read_table(tmp_path / "mr" / "sweep.csv")
    ratios = np.unique(t["cases.ratios"])
    text = " ".join(README.split())
    for m, word in (("rms_x", "x"), ("rms_y", "y"), ("rms_theta", "theta")):
        k = np.array([t[m][(t["cases.ratios"] == q) & (t["controller"] == "fixed")][0]
                      / t[m][(t["cases.ratios"] == q) & (t["controller"] == "adaptive")][0]
                      for q in ratios])
        low = f"{_num(k.min())} in {word} (at {_ratio(ratios[k.argmin()])})"
        high = f"{_num(k.max())} in {word} at {_ratio(ratios[k.argmax()])}"
        assert low in text and high in text, (low, high)
