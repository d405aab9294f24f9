"""The Python examples in README.md run as written."""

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


@pytest.mark.slow
def test_readme_sweep_walkthrough_runs_as_written(tmp_path):
    """The README's sweep commands, in order, in a fresh folder (the Dask line aside)."""
    import shlex
    import subprocess
    import sys

    block = re.search(r"## Sweeps\n\n```bash\n(.*?)```", README, flags=re.S).group(1)
    for line in block.strip().splitlines():
        cmd = line.split("#")[0].strip()
        if "--dask" in cmd:
            continue
        words = shlex.split(cmd.split(">")[0])
        assert words[0] == "dualarm", line
        proc = subprocess.run([sys.executable, "-m", "dualarm", *words[1:]], cwd=tmp_path,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{line}\n{proc.stderr}"
        if ">" in cmd:
            (tmp_path / cmd.split(">")[1].strip()).write_text(proc.stdout)
    assert (tmp_path / "results" / "my-mass-ratio" / "sweep.csv").is_file()
    assert (tmp_path / "results" / "mass-ratio" / "sweep.csv").is_file()
