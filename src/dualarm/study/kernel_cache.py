"""The kernels a study needs, compiled at build time into the package (numba's cache).

``pip install .`` builds dualarm's wheel on the user's machine; the build step
(``setup.py``) calls `build` on the freshly built package, so numba writes its
cache files beside the kernels' sources (``__pycache__/*.nbi``, ``*.nbc``) and
they ship in the wheel. numba keys a cached kernel by the sha256 of its source
file, its own version, the Python version and the CPU, so the installed package
loads them instead of compiling (about 30 s, and 40 s more for the spatial
controllers' steps) as long as those match; if one does not (another numba at run
time, another CPU), numba compiles as before.
"""

from __future__ import annotations

import time

__all__ = ["build"]


def build(log=print) -> float:
    """Compile every kernel that `dualarm reproduce` and the mass-ratio sweep use (not the
    sampled-data loop: a sampled run, the robustness study's too, compiles it once),
    with the argument types they use (the paper's scenario: its check, a short
    closed-loop run with full outputs, and a tracking-only run), the public physics
    calls (`_physics_api`), and the spatial controllers' steps; returns seconds."""
    from .build import Case, check_scenario
    from .runner import run_case, warm_up
    from .scenario import paper_scenario

    t0 = time.perf_counter()
    scn = paper_scenario()
    check_scenario(scn)
    warm_up(scn)
    short = dict(scn, cases={**scn["cases"], "t_final": 0.02})
    run_case(short, Case(1.0, scn["cases"]["controllers"][0]), series=False)
    _physics_api()
    from ..control import spatial_full_kernels, spatial_kernels, spatial_trajectory
    from ..model import spatial_kernels as chain_kernels
    from ..model import spatial_pin, spatial_rnea
    from ..sim import spatial_dop853, spatial_loop

    spatial_kernels.warm_up()  # the spatial controllers' compiled steps (about 40 s)
    spatial_full_kernels.warm_up()  # the full-order law's
    spatial_pin.warm_up()  # the Pinocchio plant's conversions
    spatial_trajectory.warm_up()  # SE(3) moves
    chain_kernels.warm_up()  # the compiled plant
    spatial_rnea.warm_up()  # the arms' terms
    spatial_loop.warm_up()  # the fused closed loop (about 60 s)
    spatial_dop853.warm_up()  # DOP853 around it
    took = time.perf_counter() - t0
    log(f"dualarm: numerical kernels compiled into the package in {took:.0f} s")
    return took


def _physics_api() -> None:
    """The public physics calls on the paper's system (`CooperativeSystem`: state,
    forward dynamics, mass matrix, the integrator's derivative), which a study does not
    make: a user's first `forward_dynamics` then loads instead of compiling (7-9 s)."""
    import warnings

    import numpy as np

    from ..errors import NonPhysicalParameterWarning
    from ..model.presets import PAPER_START, paper_system

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)  # Table 1 literally
        system = paper_system(1.0)
    state = system.state(PAPER_START, np.zeros(3))
    tau = np.zeros(sum(system.n_joints))
    system.forward_dynamics(state, tau)
    system.mass_matrix(state)
    system.derivative(system.minimal(state), tau)
