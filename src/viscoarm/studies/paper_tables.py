"""The SVR studies of the paper (section 5.2-5.3) and beyond it, as plain functions.

- :func:`c_sweep`: Table 3 / Figure 10, RMSE per link for every C, over several noise seeds.
- :func:`feedforward_comparison`: Table 4 / Figures 11-13, none vs mechanical vs SVR.
- :func:`choose_C`: the C per link with the smallest mean RMSE (the paper's rule).

Every closed-loop run is a :class:`~viscoarm.studies.spec.RunSpec` executed by
:func:`~viscoarm.studies.parallel.run_tasks` (serial, joblib or Dask).
"""
from __future__ import annotations

import numpy as np

from ..control.system import DEFAULT_K
from ..learning.train import DEFAULT_EPSILON, train_feedforward
from .parallel import run_tasks
from .spec import RunSpec, execute

#: The paper's C values (section 5.2), in the order of its Table 3.
PAPER_CS = (100.0, 10.0, 7.0, 1.0, 0.1, 0.05, 0.01)


def _svr_task(task):
    """Worker: train on the task's dataset, then run (picklable, module level)."""
    spec, ds, hp = task
    ff = train_feedforward(ds, **hp)
    return execute(spec.replace(feedforward=ff))


def _summary(rmses) -> dict:
    a = np.asarray(rmses, float)
    return {"rmse": a.mean(axis=0).tolist(), "rmse_std": a.std(axis=0).tolist(),
            "rmse_seeds": a.tolist()}


def c_sweep(params, traj, datasets, *, Cs=PAPER_CS, k=DEFAULT_K, seeds=(0,), features="paper",
            epsilon=DEFAULT_EPSILON, gamma="paper", n_modes=None, n_jobs=1, scheduler=None,
            progress=None, R=None, D=None, runner=None) -> dict:
    """Table 3: for each C, train on each dataset and run the proposed controller.

    Parameters
    ----------
    datasets : list of Dataset
        One training set per noise seed (``datasets[i]`` pairs with ``seeds[i]``: the test run
        uses sensor-noise seed ``1000 + seeds[i]``, never the training run's noise).
    Returns
    -------
    dict
        ``{"rows": [{"C", "rmse" (mean, rad), "rmse_std", "rmse_seeds"}...], "runs": {C: Run of
        the first seed}, "chosen_C": [C_link1, C_link2]}``.

    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]) are the viscoelastic feedback gains of every run
    (``None``: :func:`viscoarm.human.default_gains`); ``runner`` where the runs execute (None:
    the simulated arm; :class:`~viscoarm.studies.spec.RunSpec`).
    """
    tasks = []
    for C in Cs:
        for s, ds in zip(seeds, datasets):
            spec = RunSpec(params=params, traj=traj, k=k, seed=1000 + s, n_modes=n_modes,
                           R=R, D=D, label=f"SVR C={C:g}", runner=runner,
                           tags={"stage": "c_sweep", "C": C, "seed": s})
            tasks.append((spec, ds, {"C": C, "features": features, "epsilon": epsilon,
                                     "gamma": gamma}))
    runs = run_tasks(_svr_task, tasks, n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    rows, first = [], {}
    per = len(seeds)
    for i, C in enumerate(Cs):
        rs = runs[i * per:(i + 1) * per]
        first[C] = rs[0]
        rows.append({"C": float(C), **_summary([r.rmse() for r in rs])})
    return {"rows": rows, "runs": first, "chosen_C": choose_C(rows)}


def choose_C(rows) -> list:
    """C per link with the smallest mean RMSE (paper section 5.2)."""
    out = []
    for j in range(2):
        best = min(rows, key=lambda r: r["rmse"][j])
        out.append(best["C"])
    return out


def feedforward_comparison(params, traj, datasets, *, C=(0.1, 0.1), k=DEFAULT_K, seeds=(0,),
                           features="paper", epsilon=DEFAULT_EPSILON, gamma="paper",
                           n_modes=None, n_jobs=1, scheduler=None, progress=None, R=None,
                           D=None, runner=None) -> dict:
    """Table 4: none / mechanical model / SVR (at ``C`` per link), same controller otherwise.

    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run
    (``None``: :func:`viscoarm.human.default_gains`); ``runner``: where the runs execute.

    Returns ``{"rows": [{"feedforward", "rmse", "rmse_std", "rmse_seeds"}], "runs": {name: Run}}``.
    """
    tasks, kinds = [], ("none", "mechanical", "svr")
    for kind in kinds:
        for s, ds in zip(seeds, datasets):
            spec = RunSpec(params=params, traj=traj, k=k, seed=1000 + s, n_modes=n_modes,
                           R=R, D=D, feedforward=kind if kind != "svr" else "none", runner=runner,
                           label={"none": "no FF", "mechanical": "mechanical-model FF",
                                  "svr": "SVR FF"}[kind],
                           tags={"stage": "table4", "feedforward": kind, "seed": s})
            hp = None if kind != "svr" else {"C": tuple(C), "features": features,
                                             "epsilon": epsilon, "gamma": gamma}
            tasks.append((spec, ds, hp))
    runs = run_tasks(_ff_task, tasks, n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    rows, first, per = [], {}, len(seeds)
    for i, kind in enumerate(kinds):
        rs = runs[i * per:(i + 1) * per]
        first[kind] = rs[0]
        rows.append({"feedforward": kind, **_summary([r.rmse() for r in rs])})
    return {"rows": rows, "runs": first}


def _ff_task(task):
    spec, ds, hp = task
    if hp is None:
        return execute(spec)
    return _svr_task((spec, ds, hp))
