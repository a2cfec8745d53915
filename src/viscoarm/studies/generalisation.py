"""Beyond the paper: generalisation of the learned feedforward to trajectories it never saw.

:func:`generalisation` trains learners *without* the test trajectories (an excitation set of
reaches in other directions) beside the paper's learner trained on the target itself, and tests
all of them on reaches they never saw (other directions, a faster reach, a curved hand path).
"""
from __future__ import annotations

import numpy as np

from ..control.system import DEFAULT_K
from ..learning.train import DEFAULT_EPSILON, train_feedforward
from ..trajectories import Q_START, curved_reach, default_trajectory, reach
from .parallel import run_tasks
from .spec import RunSpec, execute
from .training import collect_groups

#: Hand displacement of every reach of the generalisation study [m] (as the default reach).
REACH_LENGTH = 0.06 * np.sqrt(2)


def _direction(deg: float) -> tuple[float, float]:
    a = np.radians(deg)
    return (REACH_LENGTH * np.cos(a), REACH_LENGTH * np.sin(a))


def excitation_trajectories(params, *, quick: bool = False) -> list:
    """Training reaches that share no movement with the test set: from the default start
    posture, 8.5 cm reaches towards 0, 90, 180 and 270 deg in 1.5 s (quick: 0 and 90 deg)."""
    dirs = (0, 90) if quick else (0, 90, 180, 270)
    return [reach(params, Q_START, _direction(d), 1.5, t_hold_before=1.0, t_hold_after=3.5,
                  name=f"excite-{d}deg") for d in dirs]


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
)
#: The learner ``viscoarm train`` uses by default (best on unseen trajectories).
DEFAULT_LEARNER = "residual/extended/excitation"


def generalisation(params, *, seed: int = 0, C=0.1, k=DEFAULT_K, quick: bool = False,
                   n_modes=None, n_jobs=1, scheduler=None, progress=None, R=None,
                   D=None) -> dict:
    """Train each learner of :data:`LEARNERS`, test all on :func:`test_trajectories`.

    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run and
    (their diagonals) of the PD training runs (``None``: :func:`viscoarm.human.default_gains`).

    Returns ``{"rows": [{"learner", "features", "training", "gamma", "trajectory", "seen",
    "rmse"}], "train_trajectories", "test_trajectories", "runs": {(learner, traj): Run}}`` with
    the baselines ``none`` and ``mechanical`` as learners too.
    """
    target = default_trajectory(params)
    excite = excitation_trajectories(params, quick=quick)
    tests = test_trajectories(params, quick=quick)
    (ds_target, _), (ds_excite, _) = collect_groups(
        params, [(target, seed), (excite, seed + 100)], n_modes=n_modes, R=R, D=D,
        n_jobs=n_jobs, scheduler=scheduler)
    members = {"none": "none", "mechanical": "mechanical"}
    info = {"none": ("-", "-", "-"), "mechanical": ("-", "-", "-")}
    fits = []
    for name, feats, training, gamma, resid in LEARNERS:   # fit once, test everywhere
        ds = ds_target if training == "target" else ds_excite
        fits.append((ds, {"C": C, "features": feats, "gamma": gamma, "epsilon": DEFAULT_EPSILON,
                          "residual_params": params if resid else None}))
        info[name] = (feats, training, gamma)
    learned = run_tasks(_fit_task, fits, n_jobs=n_jobs, scheduler=scheduler)
    members.update(zip([lrn[0] for lrn in LEARNERS], learned))
    specs, keys = [], []
    for traj in tests:
        for name, ff in members.items():
            feats, training, gamma = info[name]
            seen = (name in ("none", "mechanical") or
                    (training == "target" and traj.name == target.name))
            specs.append(RunSpec(params=params, traj=traj, feedforward=ff, k=k, seed=3000 + seed,
                                 n_modes=n_modes, R=R, D=D, label=name))
            keys.append((name, feats, training, gamma, traj.name, seen))
    runs = run_tasks(execute, specs, n_jobs=n_jobs, scheduler=scheduler, progress=progress)
    rows, out_runs = [], {}
    for (name, feats, training, gamma, tname, seen), run in zip(keys, runs):
        rows.append({"learner": name, "features": feats, "training": training, "gamma": gamma,
                     "trajectory": tname, "seen": bool(seen), "rmse": run.rmse().tolist()})
        out_runs[(name, tname)] = run
    return {"rows": rows, "train_trajectories": [t.name for t in excite],
            "target_trajectory": target.name, "test_trajectories": [t.name for t in tests],
            "runs": out_runs}


def _fit_task(task):
    """Worker: :func:`~viscoarm.learning.train.train_feedforward` on one dataset."""
    ds, hp = task
    return train_feedforward(ds, **hp)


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
