"""Run independent tasks serially, in parallel on this machine (joblib), or on a Dask cluster.

``run_tasks(fn, tasks, n_jobs=1, scheduler=None)`` returns ``[fn(t) for t in tasks]`` in order.
``scheduler`` is a Dask scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``;
with it the tasks go to that cluster (``pip install viscoarm[dask]``). ``fn`` and the tasks must be
picklable (module-level functions, dataclasses, numpy arrays, fitted scikit-learn estimators).
"""
from __future__ import annotations

from typing import Callable, Iterable

from ..errors import ViscoarmError


def run_tasks(fn: Callable, tasks: Iterable, *, n_jobs: int = 1, scheduler=None,
              progress: Callable[[int], None] | None = None) -> list:
    """Apply ``fn`` to every task; results in task order.

    Parameters
    ----------
    fn : callable
        Module-level function of one argument.
    tasks : iterable
    n_jobs : int
        Local worker processes (1 = serial in this process; -1 = all cores).
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client; overrides ``n_jobs``.
    progress : callable, optional
        Called with the number of finished tasks after each one (serial and Dask paths) or once
        at the end (joblib path).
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
    from joblib import Parallel, delayed
    out = Parallel(n_jobs=n_jobs)(delayed(fn)(t) for t in tasks)
    if progress:
        progress(len(tasks))
    return out
