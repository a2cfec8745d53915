"""Benchmark 4: Monte Carlo runs per second on one worker and the speed-up of two.

Runs :func:`viscoarm.studies.montecarlo.run_study` (default configuration: the rigid arm,
the parameter distributions of ``montecarlo_default.toml``) at several N on one worker (in this
process), then at the largest N on ``workers`` local processes (joblib; the pool is started and
warmed first so that process start-up and numba cache loading are not counted). The whole study
is timed (sampling, packing, the compiled batches), medians over interleaved repetitions.

:func:`bench_montecarlo_cold` times the command a user types, ``viscoarm montecarlo --n N
--workers W``, end to end in fresh processes (start-up, imports, fresh workers, the study),
one worker against ``W`` interleaved: the aim is at least 1.6x with two workers at N = 2000.
"""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from ..studies.montecarlo import run_study
from .timing import interleaved


def bench_montecarlo(sizes=(10, 100, 1000), repeats: int = 3, *, workers: int = 2,
                     controller: str = "viscoelastic", parallel_n: int | None = None) -> dict:
    """Time Monte Carlo studies.

    Parameters
    ----------
    sizes : sequence of int
        Study sizes N on one worker.
    repeats : int
        Interleaved repetitions (medians).
    workers : int
        Local worker processes for the parallel measurement (<= 1 skips it).
    controller : str
        Controller of the study (:func:`~viscoarm.studies.montecarlo.parse_controller`).
    parallel_n : int, optional
        N of the parallel measurement (default: the largest size).

    Returns
    -------
    dict
        ``one_worker``: per N ``median_s``, ``runs_per_s``, ``s_per_run``; ``fit``: least
        squares ``time = overhead_s + s_per_run * N`` and its largest relative residual over the
        sizes (with three or more sizes a test of the straight line; at the smallest N, a few
        ms, timing noise dominates the relative residual); ``marginal``: the cost per added run
        between consecutive sizes and its spread (largest / smallest - 1; 0 = exactly linear);
        ``linearity``: the time per run at the
        largest N over that at the next largest (1 = linear; the fixed overhead of a study,
        building the controller and its plan, makes small N look dearer);
        ``parallel``: ``n``, ``workers``, ``median_s``, ``speedup`` (one worker / workers, same
        N, interleaved).
    """
    sizes = [int(s) for s in sizes]
    run_study(min(sizes), controller, seed=0)                       # compile / load caches
    fns = {n: (lambda n=n: run_study(n, controller, seed=0)) for n in sizes}
    out = {"controller": controller, "repeats": int(repeats), "one_worker": {}}
    pn = int(parallel_n or max(sizes))
    par = None
    if workers > 1:
        run_study(4 * workers, controller, seed=0, workers=workers, chunk_size=2)   # warm pool
        par = lambda: run_study(pn, controller, seed=0, workers=workers)  # noqa: E731
        fns["parallel"] = par
        if pn not in fns:
            fns[pn] = lambda: run_study(pn, controller, seed=0)
    tm = interleaved(fns, repeats)
    for n in sizes:
        med = tm[n]["median_s"]
        out["one_worker"][str(n)] = {"median_s": med, "runs_per_s": n / med, "s_per_run": med / n}
    ss = sorted(set(sizes))
    hi, lo = ss[-1], ss[-2] if len(ss) > 1 else ss[-1]
    out["linearity"] = (tm[hi]["median_s"] / hi) / (tm[lo]["median_s"] / lo)
    if len(ss) > 1:
        t = np.array([tm[n]["median_s"] for n in ss])
        slope, icpt = np.polyfit(np.array(ss, float), t, 1)
        resid = np.abs(t - (icpt + slope * np.array(ss, float))) / t
        out["fit"] = {"overhead_s": float(icpt), "s_per_run": float(slope),
                      "max_rel_residual": float(resid.max())}
        # marginal cost between consecutive sizes: constant when time = overhead + c N
        marg = np.diff(t) / np.diff(np.array(ss, float))
        out["marginal"] = {"s_per_run": marg.tolist(),
                           "spread": float(marg.max() / marg.min() - 1.0) if marg.min() > 0
                           else float("inf")}
    if par is not None:
        t1, tw = tm[pn]["median_s"], tm["parallel"]["median_s"]
        out["parallel"] = {"n": pn, "workers": int(workers), "median_s": tw,
                           "one_worker_s": t1, "speedup": t1 / tw, "runs_per_s": pn / tw}
    # the study result itself is deterministic: the same numbers on one or more workers
    a = run_study(min(sizes), controller, seed=0)
    out["check_rmse_mean_rad"] = np.nanmean(a.rmse, axis=0).tolist()
    return out


_CLI = "import sys; from viscoarm.cli.main import main; sys.exit(main())"


def bench_montecarlo_cold(n: int = 2000, workers: int = 2, repeats: int = 3, *,
                          controller: str = "viscoelastic", timeout: float = 600.0) -> dict:
    """``viscoarm montecarlo --n n --workers 1`` and ``--workers workers``, each in a fresh
    process (cold: nothing imported, no worker started), interleaved ``repeats`` times.

    Returns
    -------
    dict
        ``{"n", "workers", "controller", "one_worker_s", "workers_s"`` (medians of the wall
        times end to end [s]), ``"times_s"`` (all), ``"speedup"`` (one / workers),
        ``"runs_per_s"`` (N / median, per worker count)``}``.
    """
    times = {1: [], int(workers): []}
    for _ in range(max(1, int(repeats))):
        for w in times:
            cmd = [sys.executable, "-c", _CLI, "montecarlo", "--n", str(int(n)), "--workers",
                   str(w), "--controller", controller, "--json"]
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=True)
            times[w].append(time.perf_counter() - t0)
    med = {w: float(np.median(v)) for w, v in times.items()}
    return {"n": int(n), "workers": int(workers), "controller": controller,
            "one_worker_s": med[1], "workers_s": med[int(workers)],
            "times_s": {str(w): v for w, v in times.items()},
            "speedup": med[1] / med[int(workers)],
            "runs_per_s": {str(w): n / m for w, m in med.items()}}
