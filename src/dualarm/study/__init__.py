"""What a user asks for: scenario files, studies (cases, metrics, results
folders) and parameter sweeps on a local process pool or a Dask cluster.

The entry points, also importable from `dualarm`: `load_scenario`,
`parse_scenario`, `paper_scenario`, `run_study`; `load_sweep`, `parse_sweep`,
`builtin_sweep`, `run_sweep`, `read_table`.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .runner import run_study
    from .scenario import load_scenario, paper_scenario, parse_scenario
    from .sweep import run_sweep
    from .sweepfile import builtin_sweep, load_sweep, parse_sweep
    from .table import read_table

#: The entry points and their modules, loaded when first used (PEP 562): importing a
#: submodule that needs neither numba nor the kernels (`executors`, say, in a figure
#: process started before them) does not import them.
_EXPORTS = {"run_study": "runner", "load_scenario": "scenario", "paper_scenario": "scenario",
            "parse_scenario": "scenario", "run_sweep": "sweep", "builtin_sweep": "sweepfile",
            "load_sweep": "sweepfile", "parse_sweep": "sweepfile", "read_table": "table"}


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'dualarm.study' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = ["load_scenario", "parse_scenario", "paper_scenario", "run_study", "load_sweep",
           "parse_sweep", "builtin_sweep", "run_sweep", "read_table"]
