"""Beyond the paper: iterative refinement of the learned feedforward on closed-loop data.

:func:`refinement` retrains the SVR feedforward on the data logged with the learned feedforward
on, and iterates.
"""
from __future__ import annotations

from ..control.system import DEFAULT_K
from ..learning.train import train_feedforward
from .spec import RunSpec, execute
from .training import collect_training_data, dataset_from_run

def refinement(params, traj, *, iterations: int = 3, seed: int = 0, C=(0.1, 0.1), k=DEFAULT_K,
               features: str = "paper", n_modes=None, progress=None, R=None, D=None,
               dataset=None, runner=None) -> dict:
    """Iteration 0 trains on PD data (the paper); iteration i retrains on the data logged in
    the closed-loop run of iteration i - 1 (learned feedforward on, the same controller), then
    runs again on fresh sensor noise. Returns ``{"rows": [{"iteration", "rmse"}], "runs"}``.
    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run and
    (their diagonals) of the PD training run (``None``: :func:`viscoarm.human.default_gains`);
    ``runner``: where the runs execute.

    With the operator loop (``k`` not None) the logged voltage contains the loop's correction
    and the retrained feedforward passes through the loop again, scaled by 1 / (1 - k): a
    learning gain above one, consistent with the drift, which grows with k. (Retraining on the
    loop's input r = volts - operator part instead did not help: 6.0 -> 8.2 mrad at iteration 1,
    so the mechanism is not settled.) Measured (rigid arm, ``iterations=4``, seeds 0 and
    1, mean RMSE of the two links at the last iteration over iteration 0): k = 0.1 0.54 / 0.33,
    k = 0.3 1.43 / 1.29 (best at iterations 1-2), k = 0.5 1.80 / 1.82; ``k=None`` improves
    (the report runs both arms, stage 7c).

    ``dataset``: the PD data of iteration 0 if already logged (``collect_training_data(params,
    traj, seed=seed, n_modes=n_modes, R=R, D=D)``, e.g. by the study's training stage); None
    logs it here (on ``runner``)."""
    ds = dataset if dataset is not None else collect_training_data(
        params, traj, seed=seed, n_modes=n_modes, R=R, D=D, runner=runner)
    rows, runs = [], {}
    for it in range(iterations + 1):
        ff = train_feedforward(ds, C=tuple(C), features=features)
        spec = RunSpec(params=params, traj=traj, feedforward=ff, k=k, seed=5000 + seed + it,
                       n_modes=n_modes, R=R, D=D, label=f"iteration {it}", runner=runner)
        run = execute(spec)
        rows.append({"iteration": it, "rmse": run.rmse().tolist()})
        runs[it] = run
        ds = dataset_from_run(run, meta={"iteration": it})
        if progress:
            progress(it + 1)
    return {"rows": rows, "runs": runs}


def _refinement_task(task):
    """Worker: one :func:`refinement` (picklable, module level)."""
    args, kw = task
    return refinement(*args, **kw)


def refinement_arms(params, traj, arms, *, n_jobs: int = 1, scheduler=None, **kw) -> list:
    """:func:`refinement` once per keyword set of ``arms`` (e.g. with and without the operator
    loop: ``[{}, {"k": None}]``), the arms as tasks of their own (each is sequential: an
    iteration needs the previous one's data); ``kw`` is shared. Returns the results in order."""
    from .parallel import run_tasks
    return run_tasks(_refinement_task, [((params, traj), {**kw, **arm}) for arm in arms],
                     n_jobs=n_jobs, scheduler=scheduler)
