"""The package layout is layered and its private names stay private.

model -> control -> sim -> plotting -> study -> cli: a module imports only
from its own package and from packages to its left (errors, files and
_version are shared by all); no module imports an underscore name from another
package."""

from __future__ import annotations

import ast
import pathlib

import pytest

SRC = pathlib.Path(__file__).parents[1] / "src" / "dualarm"
ORDER = ["model", "control", "sim", "plotting", "study", "cli"]
SHARED = {"errors", "files", "_version"}


def _layer(module: str) -> str:
    """``dualarm.sim.guard`` -> ``sim``; top-level modules are their own layer."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: pathlib.Path):
    """(imported module, names) of every ``from ... import`` in a source file, absolute."""
    rel = path.relative_to(SRC.parent).with_suffix("")
    pkg = list(rel.parts[:-1]) if rel.name != "__init__" else list(rel.parts[:-1])
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("dualarm"):
                yield mod, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("dualarm"):
                    yield a.name, [], node.lineno


FILES = sorted(p for p in SRC.rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(SRC)) for p in FILES])
def test_imports_point_down_the_layers(path):
    me = _layer("dualarm." + ".".join(path.relative_to(SRC).with_suffix("").parts))
    if me in ("", "__init__", "__main__"):
        return  # the package's public face imports from every layer
    assert me in ORDER or me in SHARED, me
    for mod, names, line in _imports(path):
        targets = [mod] + [f"{mod}.{n}" for n in names] if mod == "dualarm" else [mod]
        for target in targets:
            other = _layer(target)
            if other in SHARED or other == me or other == "":
                continue
            if me in SHARED:
                raise AssertionError(f"{path.name}:{line}: shared module imports {target}")
            assert other in ORDER, f"{path.name}:{line}: unknown package {target}"
            assert ORDER.index(other) < ORDER.index(me), (
                f"{path.relative_to(SRC)}:{line} ({me}) imports {target} ({other}): an arrow "
                "back up the layers")


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(SRC)) for p in FILES])
def test_no_private_name_crosses_a_package(path):
    me = _layer("dualarm." + ".".join(path.relative_to(SRC).with_suffix("").parts))
    for mod, names, line in _imports(path):
        other = _layer(mod)
        if other == me:
            continue
        private_mod = [p for p in mod.split(".")[1:] if p.startswith("_") and p != "_version"]
        private_names = [n for n in names if n.startswith("_") and n != "__version__"]
        assert not private_mod and not private_names, (
            f"{path.relative_to(SRC)}:{line} imports {mod} {private_names} across packages")


def test_no_source_file_is_over_800_lines():
    long = {str(p.relative_to(SRC)): n for p in FILES
            if (n := len(p.read_text().splitlines())) > 800}
    assert not long, long


def test_the_package_loads_its_parts_when_first_used():
    """``import dualarm`` (and the command line's module) load no numerical code, so
    a command starts at once and a Ctrl-C while it starts is its own to handle;
    every public name still resolves."""
    import subprocess
    import sys

    def loaded(imports: str, modules: tuple[str, ...]) -> list[str]:
        """Which of ``modules`` a fresh process has loaded after ``import imports``."""
        code = f"import sys, {imports}; print([m for m in {modules!r} if m in sys.modules])"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True).stdout
        return ast.literal_eval(out)

    assert loaded("dualarm, dualarm.cli", ("numpy", "scipy", "numba", "matplotlib")) == []
    # a study or sweep process loads neither scipy.integrate nor matplotlib until it needs
    # them (the compiled path never does; figures do)
    assert loaded("dualarm.study.runner, dualarm.study.sweep",
                  ("scipy.integrate", "scipy.optimize", "matplotlib", "distributed")) == []
    import dualarm

    assert set(dualarm.__all__) <= set(dualarm._EXPORTS) | {
        "DualarmError", "NonPhysicalParameterWarning", "ParameterError", "SingularityError",
        "WorkspaceError", "__version__"}
    for name in dualarm.__all__:
        assert getattr(dualarm, name) is not None, name
