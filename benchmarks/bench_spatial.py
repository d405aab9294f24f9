"""Spatial closed chain, two 7-joint arms holding a box (issue: spatial cooperative
manipulation): the cost of one reduced-dynamics evaluation (eq. 9 in 6-D; in numpy
over Pinocchio's terms and compiled, `SpatialSystem.compiled`), of one
constrained (KKT) evaluation, of Pinocchio's own ``constraintDynamics`` on the same
chain (the issue's yardstick), of Pinocchio's terms for one arm, of a consistent
state from a payload pose, of one control step of each spatial controller, of one
closed-loop right-hand side (the fused compiled loop, `dualarm.sim.spatial_loop`,
the simulator's default for these laws, called from Python and inside the compiled
DOP853 that integrates it, `dualarm.sim.spatial_dop853`; with Pinocchio's ``constraintDynamics``
as the plant; and with dualarm's KKT formulation in numpy), of 5-s closed-loop
runs, and a 3-D study's throughput. In the fused loop the arm terms are compiled
too (`dualarm.model.spatial_rnea`, from the arms' Pinocchio models) and the
reference with them: one compiled call per evaluation. The controllers' own
`compute` runs compiled steps between Pinocchio's calls
(`dualarm.control.spatial_kernels`); the runs' integration loop is compiled too.

Run:  python benchmarks/bench_spatial.py [--no-runs]   (--no-runs: no closed-loop runs or study)
"""

from __future__ import annotations

import os
import sys
import time
import timeit
import warnings

import numpy as np

from dualarm.control.spatial import SE3BangBang, SpatialComputedTorque
from dualarm.control.spatial_adaptive import SpatialFullAdaptive, SpatialReducedAdaptive
from dualarm.model.spatial_arm import SpatialArm
from dualarm.model.spatial_chain import SpatialPayload, SpatialSystem, rotation
from dualarm.model.spatial_pin import pinocchio_chain
from dualarm.sim.spatial import simulate_spatial


def per_call_us(f, n: int) -> float:
    return min(timeit.repeat(f, number=n, repeat=5)) / n * 1e6


def best_us(f, n: int) -> float:
    """The best of 30 repeats (us a call): for the calls whose ratio is a target."""
    return min(timeit.repeat(f, number=n, repeat=30)) / n * 1e6


def pandas_steps() -> None:
    """One control step of each of two-pandas' controllers at its start (the README's
    table; needs example-robot-data, `pip install .[robots]`)."""
    import tomllib
    from importlib import metadata

    try:
        metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        print("two-pandas control steps: skipped (example-robot-data is not installed)")
        return
    from dualarm.study.spatial import SPATIAL_BUILTINS, build_spatial, controller, parse_spatial

    spec = parse_spatial(tomllib.loads(SPATIAL_BUILTINS["two-pandas"]), "two-pandas")
    b = build_spatial(spec)
    r = b.reference(0.5)
    for name in spec.data["controllers"]["run"]:
        ctl = controller(name, b, spec)
        c0 = ctl.initial_state()
        t_c = per_call_us(lambda ctl=ctl, c0=c0: ctl.compute(0.5, b.start, c0, r), 100)
        print(f"two-pandas control step, {name:19s}: {t_c:7.1f} us")


if __name__ == "__main__":
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores")
    a = SpatialArm.generic(7, name="A", base_position=(0, 0.6, 0))
    b = SpatialArm.generic(7, name="B", base_position=(0, -0.6, 0))
    box = SpatialPayload(2.0, (0.0, 0.0, 0.02), np.diag([0.02, 0.012, 0.025]),
                         (((0, 0.2, 0), rotation(np.pi / 2)), ((0, -0.2, 0), rotation(-np.pi / 2))))
    system = SpatialSystem((a, b), box)
    s = system.state((0.5, 0.0, 0.5), rotation(0, 0, 0.2), np.full(6, 0.05))
    tau = (np.ones(7), -np.ones(7))
    q, qd = s.q[0], s.qd[0]
    t_m = per_call_us(lambda: a.mass_matrix(q), 2000)
    t_r = per_call_us(lambda: a.inverse_dynamics(q, qd, qd), 2000)
    t_j = per_call_us(lambda: a.jacobian(q), 2000)
    print(f"one arm, Pinocchio from Python: mass matrix {t_m:6.1f} us, RNEA {t_r:6.1f} us, "
          f"Jacobian {t_j:6.1f} us")
    print(f"reduced dynamics (eq. 9 in 6-D, numpy over Pinocchio), 7 + 7 joints: "
          f"{per_call_us(lambda: system.reduced_dynamics(s, tau), 300):7.1f} us")
    print(f"constrained (KKT) dynamics, 7 + 7 joints:      "
          f"{per_call_us(lambda: system.constrained_dynamics(s, tau), 300):7.1f} us")
    t_ik = per_call_us(lambda: system.state((0.5, 0.0, 0.5), rotation(0, 0, 0.2)), 20)
    print(f"consistent state from a payload pose (IK):     {t_ik / 1e3:7.2f} ms")
    chain = pinocchio_chain(system)
    import pinocchio as pin

    # the call alone, at 20 states in turn along a move (at one state repeated, its
    # solver starts from that state's solution and takes a quarter of the time)
    path = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                       rotation(0.1, -0.05, 0.0), 2.0)  # the runs' move below
    seq, prev = [], None
    for t in np.linspace(0.1, 1.9, 20):
        prev = system.state(path(t).p, path(t).R, path(t).V,
                            seeds=None if prev is None else prev.q)
        seq.append((*chain.configuration(prev), np.concatenate([*tau, np.zeros(6)])))

    def raw_calls():
        for q_pin, v_pin, u_pin in seq:
            pin.constraintDynamics(chain.model, chain.data, q_pin, v_pin, u_pin,
                                   chain.constraints, chain.constraint_data)

    t_raw = best_us(raw_calls, 50) / len(seq)
    y_s = system.pack(s)
    t_same = per_call_us(lambda: pin.constraintDynamics(
        chain.model, chain.data, *seq[0], chain.constraints, chain.constraint_data), 2000)
    chain_b = pinocchio_chain(system, (20.0, 100.0))
    t_pin = per_call_us(lambda: chain_b.derivative(y_s, tau), 2000)
    print(f"Pinocchio constraintDynamics, same chain, the call alone: {t_raw:7.1f} us "
          f"(at one state repeated: {t_same:.1f} us)")
    print(f"  the simulator's plant around it (PinocchioChain.derivative): {t_pin:7.1f} us")
    fast = system.compiled()  # eq. (9) in 6-D, compiled: reduced_dynamics' numbers
    t_rd = best_us(lambda: fast.dynamics(s, tau), 1000)
    print(f"reduced dynamics compiled (system.compiled().dynamics: the arm terms and eq. (9) "
          f"in 6-D in one call, from a SpatialState): {t_rd:6.1f} us ({t_rd / t_raw:.1f} x "
          f"the constraintDynamics call; target 3 x)")
    compiled = system.compiled((20.0, 100.0))
    t_cc = best_us(lambda: compiled.derivative(y_s, tau), 1000)
    print(f"dualarm's constrained dynamics compiled, eq. (9) in 6-D through the Schur "
          f"complement with the arm terms (CompiledChain.derivative, simulate_spatial's "
          f"'kkt' plant): {t_cc:6.1f} us ({t_cc / t_raw:.1f} x the constraintDynamics call; "
          f"target 3 x)")
    move = SE3BangBang((0.45, 0.0, 0.45), rotation(0, 0, 0.1), (0.5, 0.05, 0.5),
                       rotation(0.1, -0.05, 0.0), 2.0)
    s0 = system.state(move(0).p, move(0).R)
    ctls = {"computed torque": SpatialComputedTorque(system, q_ref=s0.q),
            "reduced adaptive": SpatialReducedAdaptive(system, q_ref=s0.q),
            "reduced, arms compensated": SpatialReducedAdaptive(system, q_ref=s0.q,
                                                                compensate="arms"),
            "full adaptive": SpatialFullAdaptive(system, q_ref=s0.q)}
    for name, ctl in ctls.items():
        c0 = ctl.initial_state()
        t_c = per_call_us(lambda ctl=ctl, c0=c0: ctl.compute(0.5, s0, c0, move(0.5)), 100)
        print(f"control step, {name:26s} ({c0.size:3d} estimates): {t_c:7.1f} us")
    pandas_steps()
    y = system.pack(s0)
    red = ctls["reduced adaptive"]
    c0 = red.initial_state()

    plant = pinocchio_chain(system, (20.0, 100.0))  # simulate_spatial's plant for others

    def rhs(derivative):
        st = system.unpack(y)
        out = red.compute(0.5, st, c0, move(0.5))
        return derivative(y, (out.tau[:7], out.tau[7:]))

    from dualarm.model.spatial_rnea import chain_arm_terms
    from dualarm.sim.spatial_loop import SpatialLoop

    for name in ("computed torque", "reduced adaptive", "full adaptive"):
        ctl = ctls[name]
        loop = SpatialLoop(system, ctl.spatial_law(), move, (20.0, 100.0))
        y_c = np.concatenate([y, ctl.initial_state()])
        # this box's timings wander by up to 2x from one second to the next: the best of 30
        t_f = best_us(lambda loop=loop, y_c=y_c: loop.rate(0.5, y_c), 300)
        if name == "full adaptive":  # its law needs the compiled terms
            print(f"closed-loop right-hand side ({name}, the fused compiled loop): "
                  f"{t_f:6.1f} us ({t_f / t_raw:.1f} x the constraintDynamics call)")
            continue
        on_pin = SpatialLoop(system, ctl.spatial_law(), move, (20.0, 100.0), terms="pinocchio")
        t_p = best_us(lambda loop=on_pin, y_c=y_c: loop.rate(0.5, y_c), 300)
        print(f"closed-loop right-hand side ({name}, the fused compiled loop, "
              f"simulate_spatial's default): {t_f:6.1f} us ({t_f / t_raw:.1f} x the "
              f"constraintDynamics call; target 3 x); with Pinocchio's arm terms "
              f"(terms='pinocchio') {t_p:.1f} us")
    # the right-hand side as the simulator evaluates it: inside the compiled DOP853
    # (a 2-s piece of the reduced law, its time over its evaluations: steps included)
    from dualarm.sim.spatial_dop853 import integrate_piece

    red_loop = SpatialLoop(system, red.spatial_law(), move, (20.0, 100.0))
    y_r = np.concatenate([y, red.initial_state()])
    t_eval = np.linspace(0.0, 2.0, 41)
    piece = integrate_piece(red_loop, 0.0, 2.0, y_r, t_eval, 1e-7, 1e-9)
    t_piece = min(timeit.repeat(lambda: integrate_piece(red_loop, 0.0, 2.0, y_r, t_eval, 1e-7,
                                                        1e-9), number=1, repeat=5))
    t_in = t_piece / piece.nfev * 1e6
    print(f"closed-loop right-hand side (reduced adaptive) inside the compiled DOP853 "
          f"(simulate_spatial's default): {t_in:6.1f} us an evaluation, steps included "
          f"({t_in / t_raw:.1f} x the constraintDynamics call; {piece.nfev} evaluations in "
          f"{t_piece * 1e3:.0f} ms for 2 s)")
    rule = SpatialReducedAdaptive(system, q_ref=s0.q, squeeze=0.0)  # internal wrench held at 0
    loop = SpatialLoop(system, rule.spatial_law(), move, (20.0, 100.0))
    y_c = np.concatenate([y, rule.initial_state()])
    t_f = best_us(lambda: loop.rate(0.5, y_c), 300)
    print(f"closed-loop right-hand side (reduced adaptive with the internal-wrench rule, "
          f"squeeze = 0, the fused compiled loop): {t_f:6.1f} us ({t_f / t_raw:.1f} x the "
          f"constraintDynamics call)")
    qs, qds = np.stack([y[:7], y[7:14]]), np.stack([y[14:21], y[21:28]])
    loop = SpatialLoop(system, ctls["reduced adaptive"].spatial_law(), move, (20.0, 100.0))
    arrays = loop._arrays
    t_arms = best_us(lambda: chain_arm_terms(qs, qds, np.array([7, 7]), *loop._tables,
                                             *arrays), 1000)
    t_arms_pin = best_us(lambda: loop.arm_terms(y_c), 1000)
    print(f"  both arms' terms (M, h, g, J, Jdot qd, tool pose): compiled "
          f"(dualarm.model.spatial_rnea) {t_arms:.1f} us, Pinocchio from Python "
          f"{t_arms_pin:.1f} us")
    t_rhs = per_call_us(lambda: rhs(plant.derivative), 100)
    print(f"closed-loop right-hand side (reduced adaptive, Pinocchio plant): {t_rhs:7.1f} us "
          f"({t_rhs / t_raw:.1f} x the constraintDynamics call)")
    t_kkt = per_call_us(lambda: rhs(lambda y, tau: system.derivative(y, tau, (20.0, 100.0))),
                        100)
    print(f"closed-loop right-hand side (reduced adaptive, KKT plant):       {t_kkt:7.1f} us")
    if "--no-runs" not in sys.argv:
        for name, ctl in ctls.items():
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                run = simulate_spatial(system, ctl, move, 5.0, s0=s0, samples=101)
            dt = time.perf_counter() - t0
            pos, ang = run.rms_errors()
            print(f"5-s closed-loop run, {name:26s}: {dt:6.1f} s (target 1 s), "
                  f"{pos:.3g} mm, {ang:.3g} mrad, {run.status}")
        # a 3-D study's throughput: two-generic at the paper's three payload ratios
        # (1:5, 1:1, 5:1) with computed torque and the full-order law, 1 s each, on
        # every core (dualarm run's process pool)
        import tempfile
        import tomllib
        from pathlib import Path

        from dualarm.study.spatial import SPATIAL_BUILTINS, apply_sets, parse_spatial, run_spatial

        sets = ['controllers.run=["computed_torque", "full"]', "run.t_final=1.0"]
        spec = parse_spatial(apply_sets(tomllib.loads(SPATIAL_BUILTINS["two-generic"]), sets,
                                        "two-generic"), "two-generic")
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rows = run_spatial(spec, Path(tmp) / "study", figures=False, quiet=True)
            dt = time.perf_counter() - t0
        print(f"3-D study, {len(rows)} runs of 1 s (two-generic, 3 ratios x 2 controllers): "
              f"{dt:5.1f} s on {os.cpu_count()} cores, {len(rows) / dt * 60:.1f} runs a minute")
