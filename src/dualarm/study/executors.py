"""Where cases run: one executor layer for studies and sweeps.

A local process pool (fork after this process loaded the kernels; the workers
leave Ctrl-C to the parent), one thread of this process for one job, or a Dask
cluster (``--dask local`` or an address); the progress line; and the folder
lock of a writer.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as _dt
import importlib.util
import itertools
import json
import logging
import multiprocessing
import multiprocessing.connection as mp_connection
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import DualarmError
from ..files import atomic_write
from ..sim.integrate import StopFlag

__all__ = [
    "Backend",
    "Busy",
    "Progress",
    "open_backend",
    "require_dask",
    "drive",
    "figure_pool",
    "figure_workers",
    "FigureWorkers",
    "call_named",
    "write_manifest",
    "worker_context",
    "NO_DASK",
]


NO_DASK = ("--dask needs dask.distributed: pip install 'dualarm[dask]' (in a source checkout: "
           "pip install '.[dask]')")


def worker_context():
    """The multiprocessing context of worker pools: fork where there is one (the
    workers share the kernels this process compiled or loaded), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


#: Descriptors of the folder locks this process holds (`_lock`): a forked worker
#: closes its copies (`_worker_init`), so that only the holder keeps a lock alive.
_HELD_LOCKS: set[int] = set()


def _worker_init(parent: int | None = None) -> None:
    """Initialiser of a pool worker process.

    * Ctrl-C reaches the whole process group; the parent decides (finish the
      running cases), so the worker ignores it.
    * The worker closes the parent's folder locks it inherited: a lock lives only
      as long as the process that took it.
    * On Linux the worker is killed when its parent dies (any signal, kill -9
      included), so no worker outlives a dead run. ``parent``: the pid of the
      process that made the pool, taken before the fork, so that a parent that died
      before this worker reached its initialiser is noticed too.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for fd in list(_HELD_LOCKS):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()
    _die_with_parent(parent)


def _die_with_parent(parent: int | None = None) -> None:
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid() if parent is None else parent
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        return
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


class Progress:
    """A one-line progress bar (a line every few seconds when not a terminal)."""

    def __init__(self, total: int, resumed: int = 0, stream=None, width: int = 24):
        self.total, self.resumed, self.width = total, resumed, width
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self.done = 0
        self.counts: dict[str, int] = {}
        self._last = self.t0  # not a terminal: a line every 5 s, and the last one

    def update(self, status: str, detail: str | None = None) -> None:
        """Count one finished case; ``detail``, a line about it, is printed above the bar."""
        if detail is not None:
            self.stream.write(("\r\x1b[K" if self.tty else "") + detail + "\n")
        self.done += 1
        self.counts[status] = self.counts.get(status, 0) + 1
        now = time.perf_counter()
        if self.tty or now - self._last > 5.0 or self.done == self.total:
            self._last = now
            self._draw(now, final=self.done == self.total)

    def _draw(self, now: float, final: bool = False) -> None:
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = self.total - self.done
        eta = _hms(left / rate) if rate > 0 else "?"
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * self.width)
        other = ", ".join(f"{n} {s}" for s, n in sorted(self.counts.items()) if s != "completed")
        text = (f"[{bar:<{self.width}}] {self.done}/{self.total} cases  {rate * 60:.0f}/min  "
                f"elapsed {_hms(el)}  ETA {eta}" + (f"  ({other})" if other else "")
                + (f"  +{self.resumed} recorded before" if self.resumed else ""))
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K" + ("\n" if final else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


class Busy:
    """What is being done and for how long, while it is done (a context manager).

    On a terminal, a line with a spinner and the elapsed seconds, redrawn by a
    thread every 0.25 s and replaced at the end by ``text: done in N s``;
    elsewhere one line at the start and one at the end (when it took over a
    second). For the pauses a progress bar cannot count: compiling the kernels,
    drawing figures, writing an animation.
    """

    FRAMES = "|/-\\"

    def __init__(self, text: str, stream=None):
        self.text = text
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Busy:
        self.t0 = time.perf_counter()
        if self.tty:
            self._thread = threading.Thread(target=self._spin, daemon=True)
            self._thread.start()
        else:
            self.stream.write(f"{self.text}...\n")
            self.stream.flush()
        return self

    def _spin(self) -> None:
        i = 0
        while not self._stop.wait(0.25 if i else 0.0):
            el = time.perf_counter() - self.t0
            self.stream.write(f"\r{self.FRAMES[i % 4]} {self.text}... {el:.0f} s\x1b[K")
            self.stream.flush()
            i += 1

    def __exit__(self, kind, exc, tb) -> None:
        el = time.perf_counter() - self.t0
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            end = f"done in {el:.1f} s" if kind is None else "stopped"
            self.stream.write(f"\r{self.text}: {end}\x1b[K\n")
        elif kind is None and el > 1.0:
            self.stream.write(f"{self.text}: done in {el:.1f} s\n")
        self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _lock(out: Path):
    """Hold an exclusive lock on the folder while a run or a sweep writes it.

    The lock (``flock`` on ``.dualarm.lock``) is released when this process closes
    it or dies; pool workers close their inherited copies (`_worker_init`).
    """
    fh = open(out / ".dualarm.lock", "a+")
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return fh
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise DualarmError(f"{out}: another dualarm run or sweep is writing this folder; wait "
                           "for it or choose another --out") from None
    _HELD_LOCKS.add(fh.fileno())
    return _Lock(fh)


class _Lock:
    """A held folder lock; ``close()`` releases it."""

    def __init__(self, fh):
        self.fh = fh

    def close(self) -> None:
        _HELD_LOCKS.discard(self.fh.fileno())
        self.fh.close()


@dataclass
class Backend:
    """Where the cases run: a concurrent.futures executor and its parallel slots.

    Made by `open_backend`; `drive` runs cases on it; ``close()`` ends it.
    """

    executor: cf.Executor
    slots: int
    close: Callable[[], None]
    # loads the kernels in the workers (a process pool forks after this process did)
    warm_workers: Callable[[dict], object] | None = None
    drain_timeout: float | None = None  # how long Ctrl-C waits for running cases
    # after Ctrl-C, cancel the submitted cases that have not started (a process pool
    # knows which have; a Dask executor's futures do not say, so all are awaited)
    cancel_pending: bool = True
    # a second Ctrl-C: end the running cases at once (the workers are killed)
    abort: Callable[[], None] = lambda: None
    # cases running in this process (jobs = 1) take this flag: abort sets it
    stop: StopFlag | None = None
    # cases per task (`batch_size`, at most ``max_batch``): a Dask task costs
    # milliseconds of overhead and a process pool's task about a millisecond of this
    # process's time, as much as a case at the sweep preset, so both run several
    # cases a task (a thread, one)
    batched: bool = False
    max_batch: int = 32
    # when set, a batch holds about this many seconds of cases (from the mean time of
    # the cases run so far; one case until one has finished), so that Ctrl-C, which
    # waits for the running tasks, waits about that long however long a case takes
    batch_seconds: float | None = None


def _local_backend(jobs: int) -> Backend:
    if jobs == 1:
        # one thread of this process: the main thread stays free to handle Ctrl-C while
        # a case runs (compiled integrations release the GIL), and a second Ctrl-C ends
        # the running case through its stop flag
        threads = cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="dualarm-case")
        stop = StopFlag()
        return Backend(threads, 1, lambda: threads.shutdown(wait=True, cancel_futures=True),
                       abort=stop.set, stop=stop)
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=worker_context(),
                                  initializer=_worker_init, initargs=(os.getpid(),))
    aborted = []

    def abort():
        aborted.append(True)
        _kill_children()
        pool.shutdown(wait=False, cancel_futures=True)

    def close():
        pool.shutdown(wait=not aborted, cancel_futures=True)

    # the workers fork (at the first submit) after this process loaded the kernels;
    # small batches: Ctrl-C waits for at most LOCAL_MAX_BATCH cases per worker
    return Backend(pool, jobs, close, abort=abort, batched=True, max_batch=LOCAL_MAX_BATCH,
                   batch_seconds=LOCAL_BATCH_SECONDS)


@contextlib.contextmanager
def figure_pool(jobs: int):
    """A pool of ``jobs`` worker processes for drawing figures (fork: they share this
    process's matplotlib; they die with it and leave Ctrl-C to it, as case workers
    do). The workers start at once, before any thread of a spinner could be
    inside a lock at the fork."""
    pool = worker_context().Pool(jobs, initializer=_worker_init, initargs=(os.getpid(),))
    try:
        yield pool
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


_DIED = "a figure process died before it drew its figure"


class FigureWorkers:
    """``n`` processes that draw figures, started early (`figure_workers`).

    One process imports matplotlib and `dualarm.plotting` as it starts, on the core
    this process leaves idle while it imports and loads the kernels, and then forks
    the others (with fork; else each starts on its own): n imports at once took that
    core from this process's start-up (0.29 s of the mass-ratio sweep's 1.8 s). The
    command line starts them before it imports numba (`dualarm.cli`), and neither
    what they import nor the jobs they get need it (docs/extending.md, "The
    layers"). The figures at the end pay for drawing only. They are plain processes
    with a pipe each (no thread in this process, which forks its case workers after
    them). Jobs go to the workers in turn, or to the one asked for:
    ``apply_async(fn, args)`` returns a handle whose ``get()`` is ``fn(*args)`` from
    the worker, or raises what it raised; `first_done` waits for the first of several.
    """

    def __init__(self, n: int):
        ctx = worker_context()
        self.n_workers = n
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        self._replies: list[dict] = [{} for _ in range(n)]
        self._jobs = itertools.count()
        pipes = [ctx.Pipe() for _ in range(n)]
        groups = [pipes] if ctx.get_start_method() == "fork" else [[p] for p in pipes]
        for group in groups:
            proc = ctx.Process(target=_figure_worker, args=([p[1] for p in group], os.getpid()),
                               daemon=True, name="dualarm-figures")
            proc.start()
            self._procs.append(proc)
        for mine, theirs in pipes:
            theirs.close()
            self._conns.append(mine)

    def apply_async(self, fn: Callable, args: tuple, worker: int | None = None) -> _FigureJob:
        """``fn(*args)`` in worker ``worker`` (default: the workers in turn)."""
        job = next(self._jobs)
        k = job % self.n_workers if worker is None else worker
        try:
            self._conns[k].send((job, fn, args))
        except OSError:  # its end of the pipe closed: it died
            raise DualarmError(_DIED) from None
        return _FigureJob(self, k, job)

    def first_done(self, jobs: list[_FigureJob]) -> _FigureJob:
        """The first of ``jobs`` (of different workers) to finish (its ``get()`` then
        returns at once)."""
        while True:
            for j in jobs:
                if j.job in self._replies[j.k]:
                    return j
            for conn in mp_connection.wait([self._conns[j.k] for j in jobs]):
                self._receive(self._conns.index(conn))

    def _receive(self, k: int) -> None:
        """Worker ``k``'s next answer, kept until its job's ``get()``."""
        try:
            done, ok, value = self._conns[k].recv()
        except (EOFError, OSError):
            raise DualarmError(_DIED) from None
        self._replies[k][done] = (ok, value)

    def _result(self, k: int, job: int):
        replies = self._replies[k]
        while job not in replies:  # a worker answers its jobs in order
            self._receive(k)
        ok, value = replies.pop(job)
        if not ok:
            raise value
        return value

    def close(self, kill: bool = False) -> None:
        """Let the workers finish and end (``kill``: end them now; the forked ones die
        with the process they forked from)."""
        for conn in self._conns:  # every worker told first: the first waits for its forks
            if not kill:
                with contextlib.suppress(OSError):
                    conn.send(None)
            conn.close()
        for proc in self._procs:
            proc.join(timeout=0 if kill else None)
            if proc.is_alive():
                proc.kill()
                proc.join()


@dataclass(frozen=True)
class _FigureJob:
    workers: FigureWorkers
    k: int
    job: int

    def get(self):
        return self.workers._result(self.k, self.job)


def _figure_worker(conns: list, parent: int) -> None:
    """A `FigureWorkers` process: matplotlib and dualarm's figures imported (both
    renderers too); then a fork for each pipe after the first, which dies with this
    process; then the jobs from the first pipe until it closes or sends None."""
    _worker_init(parent)
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.backends.backend_pdf  # noqa: F401

    from .. import plotting  # noqa: F401

    me, children = os.getpid(), []
    for conn in conns[1:]:
        pid = os.fork()
        if pid == 0:  # the copy serves this pipe only
            try:
                _die_with_parent(me)
                for other in conns:
                    if other is not conn:
                        other.close()
                _serve_figures(conn)
            finally:
                os._exit(0)
        children.append(pid)
        conn.close()
    _serve_figures(conns[0])
    for pid in children:
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)


def _serve_figures(conn) -> None:
    """The jobs from ``conn``, each answered on it, until it closes or sends None."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        job, fn, args = msg
        try:
            reply = (job, True, fn(*args))
        except BaseException as exc:  # noqa: BLE001 - the parent raises it
            reply = (job, False, exc)
        try:
            conn.send(reply)
        except Exception as exc:  # noqa: BLE001 - an exception that does not pickle
            conn.send((job, False, DualarmError(f"{type(exc).__name__}: {exc}")))


def call_named(module: str, name: str, args: tuple):
    """``module.name(*args)``: a `FigureWorkers` job that names its function, so that the
    process sending it need not import the module (``dualarm.plotting`` imports
    matplotlib, 0.18 s) to pickle the function."""
    return getattr(importlib.import_module(module), name)(*args)


@contextlib.contextmanager
def figure_workers(n: int):
    """`FigureWorkers` of ``n`` processes for a ``with`` block: they finish their jobs
    and end at its end, and are killed if it raises (Ctrl-C included)."""
    workers = FigureWorkers(n)
    try:
        yield workers
    except BaseException:
        workers.close(kill=True)
        raise
    workers.close()


def _kill_children() -> None:
    """End every worker process this process started (a second Ctrl-C)."""
    for child in multiprocessing.active_children():
        child.kill()
    for child in multiprocessing.active_children():
        child.join(timeout=5)


def _quiet_distributed() -> None:
    """Log only distributed's critical messages in this (worker) process: it is
    shutting down."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)


def _dask_backend(address: str, jobs: int, log, warm_up: Callable[[dict], float]) -> Backend:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise DualarmError(NO_DASK) from None
    cluster = None
    if address == "local":
        # the worker processes inherit an ignored SIGINT: Ctrl-C is for this process to
        # handle (finish the running cases), not for the workers to die of
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise DualarmError(f"--dask {address}: cannot reach the Dask scheduler ({exc}); "
                               "check the address (tcp://HOST:8786) or use --dask local") from None

    def close():
        if cluster is None:
            client.close()
            return
        # a LocalCluster's workers are ours and write to this process's stderr: as it
        # shuts down, a worker's heartbeat can meet a closed scheduler and log a
        # traceback of nothing wrong, so the shutdown is quiet (here and in them)
        with contextlib.suppress(Exception):
            client.run(_quiet_distributed)
        main_log = logging.getLogger("distributed")
        level = main_log.level
        main_log.setLevel(logging.CRITICAL)
        try:
            client.close()
            cluster.close()
        finally:
            main_log.setLevel(level)

    slots = sum(client.nthreads().values())
    if slots == 0:
        close()
        raise DualarmError(f"--dask {address}: the cluster has no workers")
    if log:
        log(f"Dask: {'a LocalCluster of' if cluster else address + ':'} {slots} worker "
            "slot(s)")

    def abort():
        try:
            client.close(timeout=2)
        finally:
            _kill_children()

    return Backend(client.get_executor(pure=False), slots, close,
                   warm_workers=lambda scn: client.run(warm_up, scn), drain_timeout=60.0,
                   cancel_pending=False, abort=abort, batched=True)


def open_backend(jobs: int, dask: str | None, log: Callable[[str], None] | None,
                 warm_up: Callable[[dict], float]) -> Backend:
    """The executor of a study or a sweep: a local process pool of ``jobs`` workers
    (a thread of this process when ``jobs == 1``), or Dask (``"local"``: a LocalCluster of
    ``jobs`` workers; else a scheduler address). Call it after this process has
    loaded the kernels (forked workers share them). Raises `DualarmError` (before
    anything runs) when Dask is asked for but missing or unreachable."""
    if dask is None:
        return _local_backend(jobs)
    require_dask(dask)
    return _dask_backend(dask, jobs, log, warm_up)


def require_dask(dask: str | None) -> None:
    """Raise `DualarmError` when Dask is asked for (``dask`` not None) but not installed:
    called first by studies and sweeps, so that nothing is compiled or written."""
    if dask is not None and importlib.util.find_spec("distributed") is None:
        raise DualarmError(NO_DASK)


class _Broken(Exception):
    pass


#: What a first Ctrl-C prints (through the caller's ``log``).
INTERRUPT_NOTICE = ("dualarm: Ctrl-C: finishing the running cases and keeping every finished "
                    "one; press Ctrl-C again to stop at once")


#: Tasks per worker slot that `batch_size` aims at (enough to balance the load).
TASKS_PER_SLOT = 8
#: The most cases one batched task runs (Dask).
MAX_BATCH = 32
#: The most cases one task of the local process pool runs, and about how many
#: seconds of cases a task holds (so a batch only forms of cases shorter than that).
LOCAL_MAX_BATCH = 8
LOCAL_BATCH_SECONDS = 0.05


def batch_size(n_items: int, slots: int, max_batch: int = MAX_BATCH) -> int:
    """Cases per task on a batched backend: about `TASKS_PER_SLOT` tasks per slot,
    at most ``max_batch`` cases a task."""
    return max(1, min(max_batch, -(-n_items // (slots * TASKS_PER_SLOT))))


@dataclass(frozen=True, slots=True)
class Batch:
    """One task's ``(fn, args)`` calls, held in one object: Dask walks a task's list,
    tuple and dict arguments looking for its own futures, which for the cases' scenario
    dicts took 13 300 calls (about 40 ms under a profiler, of the mass-ratio sweep's
    0.4 s on a running cluster); an object of another type it passes through."""

    calls: list[tuple]

    def __len__(self) -> int:
        return len(self.calls)


def run_batch(batch: Batch) -> tuple[list, float]:
    """Run ``fn(*args)`` for each ``(fn, args)`` of a batch (in a worker): the results
    in order, and the seconds they took."""
    t0 = time.perf_counter()
    results = [fn(*args) for fn, args in batch.calls]
    return results, time.perf_counter() - t0


#: How often `drive` looks at its Ctrl-C count while it waits for the cases (s).
POLL_SECONDS = 0.1


class _CtrlC:
    """Ctrl-C counted, not raised, while `drive` runs (a context manager).

    Python raises ``KeyboardInterrupt`` between any two bytecodes: inside
    ``concurrent.futures.wait`` after it took some futures' locks and before it
    released them (the executor's thread that sets a result then waits on that
    lock forever), inside an executor's ``submit``, inside ``record`` half-way
    through writing a case. So while `drive` runs, the handler only counts the
    presses, and `drive` reads the count between its own steps (every
    `POLL_SECONDS` at most). Off the main thread, where no handler can be set,
    and under a handler of the caller's other than Python's default, the count
    stays 0 and ``KeyboardInterrupt`` (if any reaches the code) is counted by
    `drive` where it catches it.
    """

    def __init__(self):
        self.count = 0
        self._old = None

    def _handler(self, signum, frame) -> None:
        self.count += 1

    def __enter__(self) -> _CtrlC:
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None


def drive(backend: Backend, items: Iterable[Any], call: Callable[[Any], tuple],
          record: Callable[[Any, Any], None],
          worker_failed: Callable[[Any, Exception], Any],
          log: Callable[[str], None] | None = None) -> str | None:
    """Run ``fn(*args)`` for each item on the backend (``call(item) -> (fn, args)``), at
    most two tasks per slot in flight (a task runs one item, or a batch of them on a
    batched backend: `batch_size`), and ``record(item, result)`` each in this process
    as its task finishes (in completion order).

    An exception raised by the worker rather than by the case (a Dask worker that
    died) becomes ``worker_failed(item, exc)``, recorded like a result. Returns
    None when every item ran; ``"interrupted"`` after Ctrl-C: no new item starts,
    the running ones finish and are recorded (a Dask cluster's are awaited for at
    most ``drain_timeout``); ``"aborted"`` after a second Ctrl-C while waiting:
    the workers are killed and the running items are lost; ``"broken"`` when a
    worker process died. ``log`` gets `INTERRUPT_NOTICE` at the first Ctrl-C.

    Ctrl-C is counted while this runs, not raised (`_CtrlC`): it is acted on
    between steps, never inside ``record`` or the executor's own bookkeeping.
    """
    items = list(items)
    size = batch_size(len(items), backend.slots, backend.max_batch) if backend.batched \
        else 1
    queue = iter(items)
    inflight: dict[cf.Future, list] = {}
    timed = [0.0, 0]  # seconds and number of the cases finished

    def next_size() -> int:
        if backend.batch_seconds is None:
            return size
        if timed[1] == 0:
            return 1
        per_case = max(timed[0] / timed[1], 1e-6)
        return max(1, min(size, int(backend.batch_seconds / per_case)))

    def submit_more():
        while len(inflight) < 2 * backend.slots and not presses.count:
            batch = list(itertools.islice(queue, next_size()))
            if not batch:
                return
            inflight[backend.executor.submit(run_batch, Batch([call(b) for b in batch]))] = batch

    def finish(fut, draining=False):
        batch = inflight.pop(fut)
        try:
            results, seconds = fut.result()
            timed[0] += seconds
            timed[1] += len(batch)
        except cf.BrokenExecutor:
            raise _Broken() from None
        except Exception as exc:  # the worker, not the case, failed
            if draining:
                return
            results = [worker_failed(item, exc) for item in batch]
        for item, res in zip(batch, results, strict=True):
            record(item, res)

    def wait(timeout: float | None) -> set:
        poll = POLL_SECONDS if timeout is None else min(timeout, POLL_SECONDS)
        return cf.wait(list(inflight), timeout=poll, return_when=cf.FIRST_COMPLETED)[0]

    def drain() -> bool:
        """Wait for the running cases; False at a second Ctrl-C."""
        if backend.cancel_pending:
            for fut in list(inflight):
                if not fut.running() and fut.cancel():
                    inflight.pop(fut)
        deadline = None if backend.drain_timeout is None else \
            time.monotonic() + backend.drain_timeout
        while inflight:
            if presses.count > 1:
                return False
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            for fut in wait(left):
                if fut.cancelled():
                    inflight.pop(fut)
                else:
                    finish(fut, draining=True)
        for fut in inflight:
            fut.cancel()
        return True

    with _CtrlC() as presses:
        try:
            submit_more()
            while inflight and not presses.count:
                for fut in wait(None):
                    finish(fut)
                submit_more()
            if not presses.count:
                return None
        except KeyboardInterrupt:  # a handler other than ours raised it
            presses.count += 1
        except _Broken:
            try:
                drain()
            except (_Broken, KeyboardInterrupt):
                pass
            return "broken"
        try:
            if log and inflight:
                log(INTERRUPT_NOTICE)
            finished = drain()
        except KeyboardInterrupt:  # a second Ctrl-C, raised by a handler other than ours
            finished = False
        except _Broken:
            finished = True
        if not finished:  # a second Ctrl-C: stop at once
            backend.abort()
            return "aborted"
        return "interrupted"


def write_manifest(path: Path, fields: dict, *, started: str, complete: bool) -> None:
    """Write the manifest of a results folder (a study's ``manifest.json``, a sweep's
    ``sweep.json``) atomically: the dualarm version, ``fields``, when it started and
    finished, and whether it is complete (``finished`` is null until it is)."""
    finished = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds") if complete else None
    manifest = {"dualarm_version": __version__, **fields, "complete": complete,
                "started": started, "finished": finished}
    atomic_write(path, json.dumps(manifest, indent=2) + "\n")
