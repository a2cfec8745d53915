"""Beyond the paper: generalisation of the learned feedforward to trajectories it never saw.

:func:`generalisation` trains the learners of :data:`LEARNERS` -- the paper's learner on the
target itself, the others *without* any test trajectory (on the excitation set of
:mod:`viscoarm.studies.excitation`) -- and tests all of them, with their out-of-distribution gate
(:mod:`viscoarm.learning.gate`), on reaches they never saw: the generalisation test set
(:func:`test_trajectories`: other directions, a faster reach, a curved hand path, on the study's
arm) and the held-out benchmark of 30 cases (:mod:`viscoarm.studies.heldout`, run by
:mod:`viscoarm.studies.benchmark`), where each learner is also run without its gate.

The residual learners are trained on zero-phase derivatives of the logged angles
(:mod:`viscoarm.learning.smoothing`), the voltage learners on the paper's causal processing.
"""
from __future__ import annotations

import numpy as np

from ..control.system import DEFAULT_K
from ..learning.train import DEFAULT_EPSILON, DEFAULT_GATE, train_feedforward
from ..trajectories import Q_START, curved_reach, default_trajectory, reach
from .excitation import (KEEP_EVERY, excitation_integrator,  # noqa: F401 (re-exported)
                         excitation_trajectories)
from .parallel import run_tasks
from .spec import RunSpec, execute
from ..learning.dataset import concat
from .training import collect_training_data, dataset_from_run

#: Hand displacement of every reach of the generalisation test set [m] (as the default reach).
REACH_LENGTH = 0.06 * np.sqrt(2)


def _direction(deg: float) -> tuple[float, float]:
    a = np.radians(deg)
    return (REACH_LENGTH * np.cos(a), REACH_LENGTH * np.sin(a))


def test_trajectories(params, *, quick: bool = False) -> list:
    """The default reach (45 deg) and reaches no learner of the excitation set saw: 135 deg,
    225 deg, the default direction in 0.8 s (fast) and a curved path (2 cm sagitta)."""
    out = [default_trajectory(params),
           reach(params, Q_START, _direction(135), 1.5, t_hold_before=1.0, t_hold_after=3.5,
                 name="reach-135deg"),
           reach(params, Q_START, _direction(45), 0.8, t_hold_before=1.0, t_hold_after=4.2,
                 name="fast-0.8s"),
           curved_reach(params, Q_START, _direction(45), 1.5, bulge=0.02, t_hold_before=1.0,
                        t_hold_after=3.5, name="curved")]
    if not quick:
        out.insert(2, reach(params, Q_START, _direction(225), 1.5, t_hold_before=1.0,
                            t_hold_after=3.5, name="reach-225deg"))
    return out


#: Learners compared by :func:`generalisation`: (name, features, training set, gamma rule,
#: residual over the mechanical model). The last is ``viscoarm train``'s default.
LEARNERS = (
    ("paper/target", "paper", "target", "paper", False),
    ("paper/excitation", "paper", "excitation", "paper", False),
    ("extended/excitation", "extended", "excitation", "paper", False),
    ("extended/excitation/scale", "extended", "excitation", "scale", False),
    ("residual/paper/excitation", "paper", "excitation", "paper", True),
    ("residual/extended/target", "extended", "target", "paper", True),
    ("residual/extended/excitation", "extended", "excitation", "paper", True),
    ("residual/mechanical/excitation", "mechanical", "excitation", "paper", True),
)
#: The learner ``viscoarm train`` uses by default (best on the held-out benchmark).
DEFAULT_LEARNER = "residual/mechanical/excitation"


def train_learners(params, *, seed: int = 0, C=0.1, quick: bool = False, n_modes=None, R=None,
                   D=None, learners=LEARNERS, gate: str = DEFAULT_GATE, n_jobs: int = 1,
                   scheduler=None, runner=None) -> tuple[dict, dict]:
    """Log the PD training runs and fit every learner of ``learners`` once.

    Training data (``seed`` and ``seed + 100`` for the sensor noise): the target (the default
    reach) and the excitation set (its runs with
    :func:`~viscoarm.studies.excitation.excitation_integrator`), both through the fused loop
    on the simulated arm (``engine="auto"``), each processed causally
    (voltage learners) and with zero-phase derivatives (residual learners; the excitation set
    thinned to every :data:`~viscoarm.studies.excitation.KEEP_EVERY`-th row). The PD runs of
    a set and the fits go out as parallel tasks (``n_jobs``, ``scheduler``:
    :func:`~.parallel.run_tasks`; the result does not depend on them); ``runner``: where
    the PD runs execute (None: the simulated arm; a device's runs are serial).

    Returns
    -------
    members : dict
        Learner name -> fitted feedforward member.
    info : dict
        Learner name -> (features, training set, gamma rule, residual).
    """
    target = default_trajectory(params)
    excite = excitation_trajectories(params, quick=quick)
    kw = dict(n_modes=n_modes, R=R, D=D, runner=runner)
    runs, data = {}, {}

    def dataset(training: str, residual: bool):
        if training not in runs:             # one set of PD runs, processed both ways
            trajs, s = (target, seed) if training == "target" else (excite, seed + 100)
            # the fused loop where it applies (a PD run: always, on the simulated arm); the
            # datasets equal the reference engine's within 1e-9 (tested; to the bit on the
            # paper preset's target reach, compared)
            excitation = training == "excitation"     # many short runs: their own integrator
            runs[training] = collect_training_data(
                params, trajs, seed=s, return_runs=True, engine="auto",
                integrator=excitation_integrator(params, n_modes) if excitation else None,
                n_jobs=n_jobs, scheduler=scheduler, **kw)[1]
        key = (training, residual)
        if key not in data:
            keep = KEEP_EVERY if training == "excitation" else 1
            parts = [dataset_from_run(r, derivatives="zero-phase" if residual else "causal",
                                      keep_every=keep,
                                      meta={"params": params.name, "controller": "pd"})
                     for r in runs[training]]
            data[key] = parts[0] if len(parts) == 1 else concat(parts)
        return data[key]

    fits, info = [], {}
    for name, feats, training, gamma, resid in learners:     # fit once, test everywhere
        fits.append((dataset(training, resid),
                     {"C": C, "features": feats, "gamma": gamma, "epsilon": DEFAULT_EPSILON,
                      "gate": gate, "residual_params": params if resid else None}))
        info[name] = (feats, training, gamma, resid)
    learned = run_tasks(_fit_task, fits, n_jobs=n_jobs, scheduler=scheduler)
    return dict(zip([lrn[0] for lrn in learners], learned)), info


def _fit_task(task):
    """Worker: :func:`~viscoarm.learning.train.train_feedforward` on one dataset."""
    ds, hp = task
    return train_feedforward(ds, **hp)


def generalisation(params, *, seed: int = 0, C=0.1, k=DEFAULT_K, quick: bool = False,
                   n_modes=None, n_jobs=1, scheduler=None, progress=None, R=None,
                   D=None, heldout: bool = True, runner=None) -> dict:
    """Train each learner of :data:`LEARNERS`, test all on :func:`test_trajectories` and (with
    ``heldout``) on the held-out benchmark.

    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run and
    (their diagonals) of the PD training runs (``None``: :func:`viscoarm.human.default_gains`);
    ``runner``: where every run executes (None: the simulated arm).

    Returns ``{"rows": [{"learner", "features", "training", "gamma", "trajectory", "seen",
    "rmse"}], "train_trajectories", "test_trajectories", "runs": {(learner, traj): Run},
    "members", "heldout"}`` with the baselines ``none`` and ``mechanical`` as learners too;
    ``heldout`` is :func:`viscoarm.studies.benchmark.heldout_benchmark`'s result (None without).
    """
    target = default_trajectory(params)
    tests = test_trajectories(params, quick=quick)
    learned, info = train_learners(params, seed=seed, C=C, quick=quick, n_modes=n_modes, R=R,
                                   D=D, n_jobs=n_jobs, scheduler=scheduler, runner=runner)
    members = {"none": "none", "mechanical": "mechanical", **learned}
    info = {"none": ("-", "-", "-", False), "mechanical": ("-", "-", "-", False), **info}
    specs, keys = [], []
    for traj in tests:
        for name, ff in members.items():
            feats, training, gamma, _ = info[name]
            seen = (name in ("none", "mechanical") or
                    (training == "target" and traj.name == target.name))
            specs.append(RunSpec(params=params, traj=traj, feedforward=ff, k=k, seed=3000 + seed,
                                 n_modes=n_modes, R=R, D=D, label=name, runner=runner))
            keys.append((name, feats, training, gamma, traj.name, seen))
    runs = run_tasks(execute, specs, n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    rows, out_runs = [], {}
    for (name, feats, training, gamma, tname, seen), run in zip(keys, runs):
        rows.append({"learner": name, "features": feats, "training": training, "gamma": gamma,
                     "trajectory": tname, "seen": bool(seen), "rmse": run.rmse().tolist()})
        out_runs[(name, tname)] = run
    bench = None
    if heldout:
        from .benchmark import heldout_benchmark
        done = len(specs)
        bench = heldout_benchmark(
            params, learned, k=k, quick=quick, n_jobs=n_jobs, scheduler=scheduler, R=R, D=D,
            runner=runner,
            progress=None if progress is None else (lambda d: progress(done + d)))
    return {"rows": rows, "train_trajectories": [t.name for t in
                                                 excitation_trajectories(params, quick=quick)],
            "target_trajectory": target.name, "test_trajectories": [t.name for t in tests],
            "runs": out_runs, "members": learned, "heldout": bench}


def summarise_generalisation(result: dict) -> list[dict]:
    """Per learner: mean RMSE over the *unseen* test trajectories and whether it beats no
    feedforward on both links on every one of them."""
    rows = result["rows"]
    base = {r["trajectory"]: np.asarray(r["rmse"]) for r in rows if r["learner"] == "none"}
    out = []
    for name in dict.fromkeys(r["learner"] for r in rows):
        mine = [r for r in rows if r["learner"] == name
                and r["trajectory"] != result["target_trajectory"]]
        rm = np.array([r["rmse"] for r in mine])
        beats = all(np.all(np.asarray(r["rmse"]) < base[r["trajectory"]]) for r in mine)
        out.append({"learner": name, "rmse_unseen_mean": rm.mean(axis=0).tolist(),
                    "beats_none_on_all_unseen": bool(beats)})
    return out
