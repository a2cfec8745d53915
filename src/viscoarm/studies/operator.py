"""The operator design under test (paper section 4.3): k sweep, ablation, robust-stability check.

- :func:`k_sweep`: tracking RMSE for k on a grid, on the nominal plant and with inertia mismatch
  (the simulated arm's masses and inertias scaled by ``mismatch`` while the controller keeps the
  nominal model), with the numerical Lipschitz estimate of ``||[A(N + dN) - A N] M^-1||`` and the
  critical k of the discrete Bezout loop.
- :func:`ablation`: the same controller with and without the operator loop.
A run counts as *unstable* when its RMSE exceeds :data:`UNSTABLE_RMSE` or is not finite, or the
command sits at the DA limit for more than 5 % of the ticks (chattering).
"""
from __future__ import annotations

import numpy as np

from ..control.lipschitz import lipschitz_estimate
from .parallel import run_tasks
from ..control.system import DEFAULT_K
from .spec import RunSpec, execute

#: RMSE [rad] beyond which a run is called unstable (about 5x the PD-only RMSE).
UNSTABLE_RMSE = 0.1
K_VALUES = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
MISMATCHES = (1.0, 0.7, 1.3)


def run_verdict(run, da_range: float) -> dict:
    """RMSE [rad], share of ticks at the DA limit, and stable/unstable."""
    r = run.rmse()
    sat = float(np.mean(np.any(np.abs(run.volts) >= 0.999 * da_range, axis=1)))
    stable = bool(np.all(np.isfinite(r)) and np.all(r < UNSTABLE_RMSE) and sat <= 0.05)
    return {"rmse": r.tolist(), "saturated_fraction": sat, "stable": stable}


def k_sweep(params, traj, *, ks=K_VALUES, mismatches=MISMATCHES, feedforward="mechanical",
            seed=0, n_modes=None, lipschitz=True, n_jobs=1, scheduler=None, progress=None,
            R=None, D=None, runner=None) -> dict:
    """Tracking and robust-stability figures for every (k, mismatch).

    Returns ``{"rows": [{"k", "mismatch", "rmse", "saturated_fraction", "stable",
    "lipschitz", "robust"}], "k_crit": float, "runs": {(k, mismatch): Run}}``; k = 0 is the
    loop without operator compensation. ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the
    viscoelastic feedback gains of every run (``None``: :func:`viscoarm.human.default_gains`);
    the Lipschitz estimate does not depend on them (it bounds the operator loop alone). The
    Lipschitz estimates run as tasks of their own after the runs (``progress`` counts both).
    ``runner``: where the runs execute (on a device the mismatch scales the model:
    :class:`~viscoarm.studies.spec.RunSpec`).
    """
    specs = []
    for m in mismatches:
        for k in ks:
            specs.append(RunSpec(params=params, traj=traj, feedforward=feedforward,
                                 k=(None if k == 0 else float(k)), seed=1000 + seed,
                                 mismatch=float(m), runner=runner, n_modes=n_modes, R=R, D=D,
                                 label=f"k={k:g}, x{m:g}",
                                 tags={"stage": "k_sweep", "k": k, "mismatch": m}))
    runs = run_tasks(execute, specs, n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    pairs = [(spec.tags["k"], spec.tags["mismatch"]) for spec in specs
             if lipschitz and spec.tags["k"] > 0]
    shifted = (lambda done: progress(len(specs) + done)) if progress else None
    ests = run_tasks(_lipschitz_task, [(params, k, m, seed) for k, m in pairs], n_jobs=n_jobs,
                     scheduler=scheduler, progress=shifted)
    est = dict(zip(pairs, ests))
    rows, out_runs, k_crit = [], {}, None
    da = params.equipment.da_range
    for spec, run in zip(specs, runs):
        k, m = spec.tags["k"], spec.tags["mismatch"]
        row = {"k": float(k), "mismatch": float(m), **run_verdict(run, da)}
        e = est.get((k, m))
        if e is not None:
            row["lipschitz"] = float(e["estimate"])
            row["robust"] = bool(e["robust"])
            k_crit = float(e["k_crit"])
        rows.append(row)
        out_runs[(k, m)] = run
    return {"rows": rows, "k_crit": k_crit, "runs": out_runs}


def known_from_sweep(sweep: dict, feedforward: str, seed: int) -> dict:
    """The runs of a :func:`k_sweep` result as ``known_rmse`` for :func:`ablation`:
    ``{(feedforward, mismatch, k or None, seed): rmse}`` (k = 0 is the loop without operator).
    ``feedforward`` and ``seed`` must be the ones the sweep ran with."""
    return {(feedforward, float(r["mismatch"]), None if r["k"] == 0 else float(r["k"]), seed):
            np.asarray(r["rmse"], float) for r in sweep["rows"]}


def _lipschitz_task(task):
    """Worker: the Lipschitz estimate of one (k, mismatch) on the rigid arm (picklable)."""
    params, k, m, seed = task
    return lipschitz_estimate(params, float(k), mismatch=float(m), plant="rigid", seed=seed)


def ablation(params, traj, *, k=DEFAULT_K, mismatches=MISMATCHES, feedforwards=("none", "mechanical"),
             seeds=(0,), n_modes=None, n_jobs=1, scheduler=None, progress=None, R=None,
             D=None, known_rmse=None, runner=None) -> dict:
    """With and without the operator loop, nominal plant and with inertia mismatch.

    Returns ``{"rows": [{"feedforward", "mismatch", "rmse_without", "rmse_with",
    "improvement" (1 - with/without per link)}]}``; RMSE averaged over ``seeds``. ``R``, ``D``
    (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run (``None``:
    :func:`viscoarm.human.default_gains`); ``runner``: where the runs execute.

    ``known_rmse`` maps ``(feedforward, mismatch, k or None, seed)`` to the RMSE (2,) [rad]
    of a run already made with the same parameters, trajectory, gains and model of the arm
    (:func:`k_sweep` runs the mechanical feedforward's); those runs are not repeated (a run
    is deterministic given its spec, so the rows are the same).
    """
    known = dict(known_rmse or {})
    specs, rmses = [], []
    for ff in feedforwards:
        for m in mismatches:
            for kk in (None, k):
                for s in seeds:
                    rmses.append(known.get((ff, float(m), None if kk is None else float(kk), s)))
                    if rmses[-1] is not None:
                        continue
                    specs.append(RunSpec(params=params, traj=traj, feedforward=ff, k=kk,
                                         seed=1000 + s, mismatch=float(m), runner=runner,
                                         n_modes=n_modes,
                                         R=R, D=D, label=f"{ff}, k={kk}, x{m:g}",
                                         tags={"ff": ff, "m": m, "k": kk}))
    ran = iter(run_tasks(_rmse_task, specs, n_jobs=n_jobs, scheduler=scheduler,
                         progress=progress))
    rmses = [np.asarray(r, float) if r is not None else next(ran) for r in rmses]
    rows = []
    per = len(seeds)
    i = 0
    for ff in feedforwards:
        for m in mismatches:
            without = np.mean(rmses[i:i + per], axis=0)
            with_ = np.mean(rmses[i + per:i + 2 * per], axis=0)
            i += 2 * per
            rows.append({"feedforward": ff, "mismatch": float(m), "k": float(k),
                         "rmse_without": without.tolist(), "rmse_with": with_.tolist(),
                         "improvement": (1 - with_ / without).tolist()})
    return {"rows": rows}


def _rmse_task(spec):
    return execute(spec).rmse()
