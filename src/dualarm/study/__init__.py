"""What a user asks for: scenario files, studies (cases, metrics, results
folders) and parameter sweeps on a local process pool or a Dask cluster.

The entry points, also importable from `dualarm`: `load_scenario`,
`parse_scenario`, `paper_scenario`, `run_study`; `load_sweep`, `parse_sweep`,
`builtin_sweep`, `run_sweep`, `read_table`.
"""

from .runner import run_study
from .scenario import load_scenario, paper_scenario, parse_scenario
from .sweep import run_sweep
from .sweepfile import builtin_sweep, load_sweep, parse_sweep
from .table import read_table

__all__ = ["load_scenario", "parse_scenario", "paper_scenario", "run_study", "load_sweep",
           "parse_sweep", "builtin_sweep", "run_sweep", "read_table"]
