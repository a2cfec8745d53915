"""Beyond the paper: automatic choice of the SVR hyperparameters (C, epsilon, kernel width).

:func:`autotune` chooses them by cross-validated tracking error (closed-loop runs on validation
noise seeds) or by a cheap proxy (blocked k-fold CV of the voltage regression) and compares both
with the C-sweep's choice on fresh test noise seeds.
"""
from __future__ import annotations

import time

import numpy as np

from ..control.system import DEFAULT_K
from ..learning.feedforward import PerLinkFeedforward, SVRFeedforwardController
from ..learning.svr import SVRFeedforward, from_dataset
from ..learning.train import DEFAULT_EPSILON
from .paper_tables import _svr_task
from .parallel import run_tasks
from .spec import RunSpec, execute

N_FOLDS = 5


def _fold_mask(n: int, i: int, n_folds: int = N_FOLDS) -> np.ndarray:
    """Rows of the ``i``-th of ``n_folds`` contiguous blocks (the held-out fold)."""
    edges = np.linspace(0, n, n_folds + 1).astype(int)
    test = np.zeros(n, bool)
    test[edges[i]:edges[i + 1]] = True
    return test


def _blocked_cv_mse(X, y, link: int, *, C, epsilon, gamma, features,
                    n_folds: int = N_FOLDS) -> float:
    """Mean squared voltage error of link ``link`` over contiguous k-fold blocks [V^2].

    The slow, obvious reference of :func:`proxy_scores` (one :class:`SVRFeedforward` per fold
    and grid point); the tests compare the two."""
    errs = []
    for i in range(n_folds):
        test = _fold_mask(len(X), i, n_folds)
        m = SVRFeedforward(features=features, C=C, epsilon=epsilon, gamma=gamma)
        m.fit(X[~test], y[~test])
        errs.append(np.mean((m.predict(X[test])[:, link] - y[test, link]) ** 2))
    return float(np.mean(errs))


def _proxy_fold_task(task) -> np.ndarray:
    """Worker: squared voltage error of one link on one held-out fold, for every (C, epsilon)
    of the grid, on one kernel matrix (:func:`viscoarm.learning.kernel_grid.link_grid_predict`)."""
    from ..learning.kernel_grid import link_grid_predict
    X, y, link, gamma, features, fold, n_folds, c_eps = task
    test = _fold_mask(len(X), fold, n_folds)
    pred = link_grid_predict(SVRFeedforward(features=features, gamma=gamma), X[~test],
                             y[~test], X[test], link, c_eps)
    return np.mean((pred - y[test, link]) ** 2, axis=1)


def proxy_scores(X, y, grid, *, features="paper", n_folds: int = N_FOLDS, n_jobs=1,
                 scheduler=None) -> np.ndarray:
    """Blocked k-fold CV error of the voltage regression for every grid point and link.

    Parameters
    ----------
    X : ndarray, shape (n, 6)
        States (``STATE_COLUMNS``) [rad, rad/s, rad/s^2].
    y : ndarray, shape (n, 2)
        Voltages [V].
    grid : sequence of (C, epsilon, gamma)
        ``gamma`` a kernel-width rule of :class:`SVRFeedforward` (``"paper"``, ``"scale"``).
    n_jobs, scheduler
        Where the (link, gamma, fold) tasks run (:func:`~.parallel.run_tasks`).

    Returns
    -------
    ndarray, shape (len(grid), 2)
        Mean over the folds of the held-out mean squared error of each link [V^2], the same
        as :func:`_blocked_cv_mse` per grid point (each (link, fold, gamma) kernel is computed
        once and reused across C and epsilon).
    """
    gammas = list(dict.fromkeys(g for _, _, g in grid))
    tasks, where = [], []
    for link in range(2):
        for g in gammas:
            idx = [i for i, gp in enumerate(grid) if gp[2] == g]
            c_eps = [(grid[i][0], grid[i][1]) for i in idx]
            for fold in range(n_folds):
                tasks.append((X, y, link, g, features, fold, n_folds, c_eps))
                where.append((link, idx))
    errs = run_tasks(_proxy_fold_task, tasks, n_jobs=n_jobs, scheduler=scheduler)
    per_fold = np.empty((len(grid), 2, n_folds))
    for t, (link, idx), e in zip(tasks, where, errs):
        per_fold[idx, link, t[5]] = e
    return np.array([[float(np.mean(list(per_fold[i, j]))) for j in range(2)]
                     for i in range(len(grid))])


AUTO_CS = (0.01, 0.05, 0.1, 1.0, 10.0, 100.0)
AUTO_EPS = (0.005, 0.01, 0.05)
AUTO_GAMMAS = ("paper", "scale")


def _grid(quick: bool):
    if quick:
        return (0.01, 0.1, 10.0), (0.01,), ("paper",)
    return AUTO_CS, AUTO_EPS, AUTO_GAMMAS


def autotune(params, traj, datasets, *, sweep_C=(0.1, 0.1), seeds=(0,), k=DEFAULT_K,
             quick: bool = False, n_modes=None, n_jobs=1, scheduler=None, progress=None,
             R=None, D=None, runner=None) -> dict:
    """Choose (C, epsilon, gamma) per link three ways and test each choice on fresh noise.

    - ``sweep``: the C-sweep's choice (``sweep_C``), epsilon 0.01 V, gamma "paper".
    - ``cv-proxy``: blocked 5-fold CV of the voltage regression on the first dataset (no
      closed-loop run); minimum mean squared error per link.
    - ``cv-tracking``: closed-loop tracking RMSE per link on validation noise seeds (2000+),
      one run per grid point.
    Each choice is then run on test noise seeds (4000+, never used for choosing).
    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run
    (``None``: :func:`viscoarm.human.default_gains`); ``datasets`` should be logged with them.
    ``runner``: where the runs execute.
    """
    Cs, epss, gammas = _grid(quick)
    grid = [(C, e, g) for C in Cs for e in epss for g in gammas]
    ds0 = datasets[0]
    X, y = from_dataset(ds0)
    rows = []
    choices = {"sweep": ([sweep_C[0], sweep_C[1]], [DEFAULT_EPSILON] * 2, ["paper"] * 2, 0.0)}
    t0 = time.perf_counter()
    best = [None, None]
    scores = proxy_scores(X, y, grid, features="paper", n_jobs=n_jobs, scheduler=scheduler)
    for (C, e, g), mse_links in zip(grid, scores):
        for j in range(2):
            mse = mse_links[j]
            if best[j] is None or mse < best[j][0]:
                best[j] = (mse, C, e, g)
    choices["cv-proxy"] = ([best[0][1], best[1][1]], [best[0][2], best[1][2]],
                           [best[0][3], best[1][3]], time.perf_counter() - t0)
    t0 = time.perf_counter()
    tasks = [(RunSpec(params=params, traj=traj, k=k, seed=2000 + s, n_modes=n_modes, R=R, D=D,
                      label="cv-tracking", runner=runner), ds,
              {"C": C, "epsilon": e, "gamma": g, "features": "paper"})
             for (C, e, g) in grid for s, ds in zip(seeds, datasets)]
    runs = run_tasks(_svr_task, tasks, n_jobs=n_jobs, scheduler=scheduler)
    per = len(seeds)
    scores = [np.mean([r.rmse() for r in runs[i * per:(i + 1) * per]], axis=0)
              for i in range(len(grid))]
    bi = [int(np.argmin([s[j] for s in scores])) for j in range(2)]
    choices["cv-tracking"] = ([grid[bi[0]][0], grid[bi[1]][0]], [grid[bi[0]][1], grid[bi[1]][1]],
                              [grid[bi[0]][2], grid[bi[1]][2]], time.perf_counter() - t0)
    test_tasks, names = [], []
    for name, (C, e, g, _) in choices.items():
        gam = g[0] if g[0] == g[1] else None
        for s, ds in zip(seeds, datasets):
            hp = {"C": tuple(C), "epsilon": tuple(e), "features": "paper",
                  "gamma": gam if gam is not None else "paper"}
            if gam is None:   # per-link gamma rules differ: fit each link's rule separately
                hp["gamma"] = g
            test_tasks.append((RunSpec(params=params, traj=traj, k=k, seed=4000 + s,
                                       n_modes=n_modes, R=R, D=D, label=name, runner=runner),
                               ds, hp))
            names.append(name)
    test_runs = run_tasks(_autotune_test_task, test_tasks, n_jobs=n_jobs, scheduler=scheduler,
                          progress=progress)
    for name, (C, e, g, cost) in choices.items():
        rs = [r for nm, r in zip(names, test_runs) if nm == name]
        rows.append({"method": name, "C": [float(c) for c in C], "epsilon": [float(x) for x in e],
                     "gamma": list(g), "rmse_test": np.mean([r.rmse() for r in rs], axis=0).tolist(),
                     "cost_s": float(cost)})
    return {"rows": rows, "grid": [list(gp) for gp in grid]}


def _autotune_test_task(task):
    spec, ds, hp = task
    g = hp["gamma"]
    if isinstance(g, (list, tuple)):
        # different gamma rules per link: train one model per rule and take each link's output
        X, y = from_dataset(ds)
        models = [SVRFeedforward(features=hp["features"], C=hp["C"], epsilon=hp["epsilon"],
                                 gamma=rule).fit(X, y) for rule in g]
        ff = PerLinkFeedforward([SVRFeedforwardController(m) for m in models])
        return execute(spec.replace(feedforward=ff))
    return _svr_task((spec, ds, hp))
