"""Shared fixtures: the paper's system under both inertia readings, random
arms and systems (seeded), and finite-difference helpers."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import dualarm as da
from dualarm.control.base import Controller
from dualarm.errors import NonPhysicalParameterWarning


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def robots_installed() -> bool:
    """Whether example-robot-data (the named robots, `pip install .[robots]`) is
    installed."""
    from importlib import metadata

    try:
        metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return False
    return True


def paper(reading: str = "distal", ratio: float = 1.0) -> da.CooperativeSystem:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonPhysicalParameterWarning)
        return da.paper_system(ratio, inertia_about=reading)


@pytest.fixture(params=["distal", "com"])
def paper_sys(request) -> da.CooperativeSystem:
    return paper(request.param)


def random_arm(rng, n: int, name: str = "R", base=None) -> da.Arm:
    """A physically valid random arm with n links."""
    links = []
    for _ in range(n):
        length = rng.uniform(0.2, 0.8)
        mass = rng.uniform(0.2, 2.0)
        com = rng.uniform(-0.2, 1.2) * length
        i_com = mass * length**2 * rng.uniform(0.01, 0.2)
        about = rng.choice(["com", "proximal", "distal"])
        d = {"com": 0.0, "proximal": com, "distal": length - com}[about]
        links.append(da.Link(length, mass, com, i_com + mass * d * d, inertia_about=about))
    if base is None:
        base = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi))
    return da.Arm(tuple(links), base=base, name=name)


def fd_jacobian(f, x, h=1e-6):
    """Central finite-difference Jacobian of f at x."""
    x = np.asarray(x, dtype=float)
    f0 = np.asarray(f(x))
    J = np.empty((f0.size, x.size))
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        J[:, j] = (np.asarray(f(x + e)) - np.asarray(f(x - e))).reshape(-1) / (2 * h)
    return J


def random_reachable_state(system: da.CooperativeSystem, rng, center, spread=0.05, vel=0.3,
                           seeds=None, tries=200):
    """A consistent state near `center` with random velocity, clear of singularities."""
    for _ in range(tries):
        x = np.asarray(center, float) + rng.uniform(-spread, spread, 3)
        xd = rng.normal(0, vel, 3)
        try:
            st = system.state(x, xd, seeds=seeds)
        except da.DualarmError:
            continue
        if np.min(system.elbow_margins(st)) > 0.2:
            return st
    raise RuntimeError("no reachable state found")


def _compose(a, b):
    """Planar pose a o b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def _inverse(a):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-(c * a[0] + s * a[1]), s * a[0] - c * a[1], -a[2]])


def random_system(rng, links_per_arm=(3, 3, 3)):
    """K random arms whose bases are placed so that they grasp the payload at rest
    at x = 0 with a bent elbow."""
    grasps = [da.Grasp(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-1, 1)) for _ in links_per_arm]
    pay = da.Payload(rng.uniform(0.5, 3), 0.3, (0.05, -0.02), tuple(grasps))
    arms, elbows = [], []
    for k, n in enumerate(links_per_arm):
        proto = random_arm(rng, n, name=f"arm{k}", base=(0.0, 0.0, 0.0))
        q = rng.uniform(-np.pi, np.pi, n)
        q[-2] = rng.choice([-1, 1]) * rng.uniform(0.5, 2.5)
        tip = proto.forward_kinematics(q)
        g = pay.grasp_pose(k, np.zeros(3))
        base = _compose(g, _inverse(tip))
        arms.append(da.Arm(proto.links, base=tuple(base), name=f"arm{k}"))
        elbows.append(int(np.sign(math.sin(q[-2]))))
        seed = q
    return da.CooperativeSystem(tuple(arms), pay, tuple(elbows)), seed


def initial_redundant_state(system, rng):
    """A state at payload pose 0 with every redundant arm's elbow well bent on its branch."""
    seeds = {}
    for k, arm in enumerate(system.arms):
        if arm.n > 3:
            # the generating configuration is a valid seed: search around zero pose
            for _ in range(200):
                s = rng.uniform(-np.pi, np.pi, arm.n)
                try:
                    q = arm.inverse_kinematics(system.payload.grasp_pose(k, np.zeros(3)), seed=s)
                except da.WorkspaceError:
                    continue
                if np.sign(math.sin(q[-2])) == system.elbows[k] and abs(math.sin(q[-2])) > 0.3:
                    seeds[arm.name] = q
                    break
    return system.state(np.zeros(3), seeds=seeds)


class InPython(Controller):
    """A built-in controller without its compiled law: the same law through `compute`
    from Python, so that the Python paths run it (their results are compared with the
    compiled paths')."""

    def __init__(self, inner):
        self.inner = inner
        self.model = getattr(inner, "model", None)
        self.state_names = inner.state_names

    def initial_state(self):
        return self.inner.initial_state()

    def compute(self, t, state, c, ref):
        return self.inner.compute(t, state, c, ref)

    def payload_estimate(self, c):
        return self.inner.payload_estimate(c)


def spatial_two_arms(n_a: int = 7, n_b: int = 7, gravity=(0.0, 0.0, -9.81)):
    """Two generic spatial arms 1.2 m apart holding a 2 kg box between them by its
    sides, the tools' z axes into the box (needs Pinocchio)."""
    from dualarm.model.spatial_chain import rotation

    a = da.SpatialArm.generic(n_a, name="A", base_position=(0, 0.6, 0), gravity=gravity)
    b = da.SpatialArm.generic(n_b, name="B", base_position=(0, -0.6, 0), gravity=gravity)
    box = da.SpatialPayload(2.0, (0.01, -0.02, 0.03), np.diag([0.02, 0.012, 0.025]),
                            (((0, 0.2, 0), rotation(np.pi / 2)),
                             ((0, -0.2, 0), rotation(-np.pi / 2))))
    return da.SpatialSystem((a, b), box, gravity)


def interrupt_when(cmd: list, ready, timeout: float = 120.0) -> tuple[int, str]:
    """Start ``cmd`` in its own session, wait (at most ``timeout`` s) until ``ready()``,
    send it SIGINT as Ctrl-C in a terminal would, and return its exit code and
    standard error."""
    import os
    import signal
    import subprocess
    import time

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if ready():
                break
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, err
