"""Run independent tasks serially, in parallel on this machine, or on a Dask cluster.

``run_tasks(fn, tasks, n_jobs=1, scheduler=None)`` returns ``[fn(t) for t in tasks]`` in order.
Local parallel tasks go to :func:`helper_pool` (processes forked from this one on Linux, so
that a helper starts with this process's imports instead of paying its own; fresh interpreters
elsewhere); :func:`share_tasks` also computes in this process.
``scheduler`` is a Dask scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``;
with it the tasks go to that cluster (``pip install viscoarm[dask]``). ``fn`` and the tasks must be
picklable (module-level functions, dataclasses, numpy arrays, fitted scikit-learn estimators).
"""
from __future__ import annotations

import importlib
import os
from typing import Callable, Iterable

from ..errors import ViscoarmError

#: What :func:`start_helpers` started already in this process.
_WARMED: set = set()
#: Helper process pools (:func:`helper_pool`), one per size, kept for the process's life.
_POOLS: dict = {}


def _warm_task(target: str, args: tuple) -> None:
    """Helper: import ``"module:function"`` and call it with ``args`` (start-up work)."""
    module, _, name = target.partition(":")
    fn = getattr(importlib.import_module(module), name) if name else None
    if fn is not None:
        fn(*args)


def helper_start_method() -> str:
    """How :func:`helper_pool` starts its processes: ``"fork"`` on Linux (a helper is a copy
    of this process: its imports and its loaded compiled code come with it, no start-up to
    pay), ``"spawn"`` elsewhere (a fresh interpreter: :func:`start_helpers` then starts the
    helpers early, so that their imports overlap with this process's)."""
    import sys
    return "fork" if sys.platform.startswith("linux") else "spawn"


def _limit_native_threads(n_threads: int) -> None:
    """Helper initializer: at most ``n_threads`` BLAS / OpenMP threads in this process (as
    joblib does for its workers), so that helpers do not oversubscribe the cores."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:        # pragma: no cover - a dependency of scikit-learn
        return
    threadpool_limits(n_threads)


def die_with_parent(parent: int, sig=None) -> None:
    """Linux: have this process sent ``sig`` (default SIGKILL) when its parent ends, however it
    ends (``prctl(PR_SET_PDEATHSIG)``); if the parent, process ``parent``, has ended already,
    end now (exit code 1; with ``sig`` given, that signal is sent to this process instead, so
    that its handler runs).

    So a study or Monte Carlo run killed with -9 leaves no helper behind: a helper blocks on
    its task queue for ever, and, forked while the study held its folder's lock, it would hold
    that lock too, so that the study could not be run again in that folder (measured, before).
    The signal is tied to the parent's thread that forked: call it only in processes forked
    from the main thread. Elsewhere (not Linux) nothing happens."""
    import sys
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL if sig is None else sig), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):      # pragma: no cover - no prctl: as before
        return
    if os.getppid() != parent:             # it ended between the fork and the prctl
        if sig is not None:
            os.kill(os.getpid(), sig)
        os._exit(1)


def _helper_start(n_threads: int, parent: int, tied: bool) -> None:
    """Helper initializer: native thread pools limited (:func:`_limit_native_threads`), and,
    for helpers forked from the main thread, ended with their parent (:func:`die_with_parent`)."""
    if tied:
        die_with_parent(parent)
    _limit_native_threads(n_threads)


def helper_pool(n: int):
    """The pool of ``n`` helper processes of :func:`share_tasks` (a ``concurrent.futures``
    process pool started by :func:`helper_start_method`, native thread pools limited to the
    cores per helper), created once per size and kept; shut down at exit. Processes start at
    the first task submitted to the pool."""
    n = int(n)
    if n not in _POOLS:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        if not _POOLS:          # shut down before the interpreter tears its modules down
            import atexit       # (else the pool's weakref callback prints a traceback)
            atexit.register(shutdown_helpers)
        import threading
        method = helper_start_method()
        ctx = multiprocessing.get_context(method)
        # a pool made on the main thread is ended with this process (die_with_parent): its
        # processes are forked at the first task submitted, by the thread that submits it,
        # and every caller here submits on the thread that made the pool
        tied = method == "fork" and threading.current_thread() is threading.main_thread()
        _POOLS[n] = ProcessPoolExecutor(
            max_workers=n, mp_context=ctx, initializer=_helper_start,
            initargs=(max(1, (os.cpu_count() or 1) // n), os.getpid(), tied))
    return _POOLS[n]


def shutdown_helpers() -> None:
    """Shut every helper pool down (waits for running tasks, drops queued ones); registered
    with :mod:`atexit` when the first pool is made."""
    while _POOLS:
        _, pool = _POOLS.popitem()
        pool.shutdown(wait=True, cancel_futures=True)


def _noop() -> None:
    """A task that does nothing (starts a pool's processes)."""


def fork_helpers(n: int) -> None:
    """Create the ``n`` helpers of :func:`helper_pool` now, as copies of this process, if they
    are forked (Linux; elsewhere nothing happens): call it while this process runs one thread
    (before a writer or progress thread starts), so that no helper inherits a lock another
    thread held at the fork."""
    if n >= 1 and helper_start_method() == "fork":
        helper_pool(n).submit(_noop).result()


def start_helpers(n: int, target: str, *args) -> None:
    """Start ``n`` helper processes now, each running ``target`` once (``"module:function"``
    called with ``args``, or ``"module"`` to import it), without waiting: their start-up
    overlaps with what this process does before :func:`share_tasks`. Only where helpers are
    fresh interpreters (:func:`helper_start_method` "spawn"): forked helpers are started by
    :func:`share_tasks` itself, as copies of this process ready to work. ``n`` < 1 does
    nothing; the same call twice in a process starts once."""
    key = repr(("helpers", n, target, args))
    if n < 1 or key in _WARMED or helper_start_method() != "spawn":
        return
    _WARMED.add(key)
    pool = helper_pool(n)
    for _ in range(int(n)):
        pool.submit(_warm_task, target, args)


def share_tasks(fn: Callable, tasks, n_helpers: int, *, on_result=None) -> list:
    """``[fn(t) for t in tasks]`` computed by this process and ``n_helpers`` helper processes
    (:func:`helper_pool`) together, all from the front of one queue (a helper keeps two
    submitted, this process runs one between its checks on them) until none is left; results
    in task order. Put the large tasks first and the small ones last: when the queue runs dry,
    this process waits for the helpers' last two tasks each, which it cannot take back (a
    submitted task is already on its way to the helper).

    With two cores, "two workers" are then this process and one more: one helper instead of
    two, and no third process competing for the cores. With forked helpers (Linux), call it
    once this process has imported and loaded what ``fn`` needs (compiled code included):
    the helpers start as copies of it. ``on_result(result)`` is called as each task finishes
    (in completion order).
    """
    from collections import deque
    from concurrent.futures import FIRST_COMPLETED, wait

    pool = helper_pool(n_helpers)
    queue = deque(enumerate(tasks))
    out = [None] * len(queue)
    running = {}

    def finished(i, r):
        out[i] = r
        if on_result:
            on_result(r)

    def feed():
        while queue and len(running) < 2 * n_helpers:
            i, t = queue.popleft()
            running[pool.submit(fn, t)] = i

    feed()
    while queue or running:
        for f in [f for f in running if f.done()]:
            finished(running.pop(f), f.result())
        feed()
        if queue:
            i, t = queue.popleft()
            finished(i, fn(t))
        elif running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for f in done:
                finished(running.pop(f), f.result())
    return out


def run_tasks(fn: Callable, tasks: Iterable, *, n_jobs: int = 1, scheduler=None,
              progress: Callable[[int], None] | None = None) -> list:
    """Apply ``fn`` to every task; results in task order.

    Parameters
    ----------
    fn : callable
        Module-level function of one argument.
    tasks : iterable
    n_jobs : int
        Local helper processes (:func:`helper_pool`; 1 = serial in this process; -1 = all
        cores).
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client; overrides ``n_jobs``.
    progress : callable, optional
        Called with the number of finished tasks after each one.
    """
    tasks = list(tasks)
    if scheduler is not None:
        try:
            from distributed import Client, as_completed
        except ImportError:  # pragma: no cover - depends on the environment
            raise ViscoarmError("scheduler: expected dask[distributed] installed "
                                "(pip install viscoarm[dask]), got ImportError")
        own = not isinstance(scheduler, Client)
        try:
            client = Client(scheduler) if own else scheduler
        except (OSError, ValueError, TypeError) as exc:
            raise ViscoarmError(f"scheduler: expected a reachable Dask scheduler address, got "
                                f"{scheduler!r} ({exc.__class__.__name__})")
        try:
            futures = client.map(fn, tasks, pure=False)
            done = 0
            for _ in as_completed(futures):
                done += 1
                if progress:
                    progress(done)
            return client.gather(futures)
        finally:
            if own:
                client.close()
    if n_jobs == 1 or len(tasks) <= 1:
        out = []
        for i, t in enumerate(tasks):
            out.append(fn(t))
            if progress:
                progress(i + 1)
        return out
    from concurrent.futures import as_completed
    pool = helper_pool((os.cpu_count() or 1) if n_jobs == -1 else n_jobs)
    futures = [pool.submit(fn, t) for t in tasks]
    for done, _ in enumerate(as_completed(futures), 1):
        if progress:
            progress(done)
    return [f.result() for f in futures]
