"""Beyond the paper: generalisation, automatic hyperparameter choice, iterative refinement.

- :func:`generalisation`: learners trained *without* the test trajectories (an excitation set of
  reaches in other directions) against the paper's learner trained on the target itself, tested on
  reaches they never saw (other directions, a faster reach, a curved hand path).
- :func:`autotune`: C, epsilon and kernel width chosen automatically, by cross-validated tracking
  error (closed-loop runs on validation noise seeds) or by a cheap proxy (blocked k-fold CV of
  the voltage regression), compared with the C-sweep's choice on fresh test noise seeds.
- :func:`refinement`: retrain on data logged with the learned feedforward on, iterate.
"""
from __future__ import annotations

import time

import numpy as np

from ..learning.svr import SVRFeedforward, from_dataset
from .parallel import run_tasks
from .spec import DEFAULT_K, RunSpec, execute
from .paper_tables import DEFAULT_EPSILON, _svr_task, train_feedforward
from .training import collect_training_data, dataset_from_run
from ..trajectories import Q_START, curved_reach, default_trajectory, reach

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
    ds_target = collect_training_data(params, target, seed=seed, n_modes=n_modes, R=R, D=D)
    ds_excite = collect_training_data(params, excite, seed=seed + 100, n_modes=n_modes, R=R,
                                      D=D)
    members = {"none": "none", "mechanical": "mechanical"}
    info = {"none": ("-", "-", "-"), "mechanical": ("-", "-", "-")}
    for name, feats, training, gamma, resid in LEARNERS:   # fit once, test everywhere
        ds = ds_target if training == "target" else ds_excite
        members[name] = train_feedforward(ds, C=C, features=feats, gamma=gamma,
                                          epsilon=DEFAULT_EPSILON,
                                          residual_params=params if resid else None)
        info[name] = (feats, training, gamma)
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


# --- automatic hyperparameter choice ---------------------------------------------------------

def _blocked_cv_mse(X, y, link: int, *, C, epsilon, gamma, features, n_folds: int = 5) -> float:
    """Mean squared voltage error of link ``link`` over contiguous k-fold blocks [V^2]."""
    n = len(X)
    edges = np.linspace(0, n, n_folds + 1).astype(int)
    errs = []
    for i in range(n_folds):
        test = np.zeros(n, bool)
        test[edges[i]:edges[i + 1]] = True
        m = SVRFeedforward(features=features, C=C, epsilon=epsilon, gamma=gamma)
        m.fit(X[~test], y[~test])
        errs.append(np.mean((m.predict(X[test])[:, link] - y[test, link]) ** 2))
    return float(np.mean(errs))


AUTO_CS = (0.01, 0.05, 0.1, 1.0, 10.0, 100.0)
AUTO_EPS = (0.005, 0.01, 0.05)
AUTO_GAMMAS = ("paper", "scale")


def _grid(quick: bool):
    if quick:
        return (0.01, 0.1, 10.0), (0.01,), ("paper",)
    return AUTO_CS, AUTO_EPS, AUTO_GAMMAS


def autotune(params, traj, datasets, *, sweep_C=(0.1, 0.1), seeds=(0,), k=DEFAULT_K,
             quick: bool = False, n_modes=None, n_jobs=1, scheduler=None, progress=None,
             R=None, D=None) -> dict:
    """Choose (C, epsilon, gamma) per link three ways and test each choice on fresh noise.

    - ``sweep``: the C-sweep's choice (``sweep_C``), epsilon 0.01 V, gamma "paper".
    - ``cv-proxy``: blocked 5-fold CV of the voltage regression on the first dataset (no
      closed-loop run); minimum mean squared error per link.
    - ``cv-tracking``: closed-loop tracking RMSE per link on validation noise seeds (2000+),
      one run per grid point.
    Each choice is then run on test noise seeds (4000+, never used for choosing).
    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run
    (``None``: :func:`viscoarm.human.default_gains`); ``datasets`` should be logged with them.
    """
    Cs, epss, gammas = _grid(quick)
    grid = [(C, e, g) for C in Cs for e in epss for g in gammas]
    ds0 = datasets[0]
    X, y = from_dataset(ds0)
    rows = []
    choices = {"sweep": ([sweep_C[0], sweep_C[1]], [DEFAULT_EPSILON] * 2, ["paper"] * 2, 0.0)}
    t0 = time.perf_counter()
    best = [None, None]
    for C, e, g in grid:
        for j in range(2):
            mse = _blocked_cv_mse(X, y, j, C=C, epsilon=e, gamma=g, features="paper")
            if best[j] is None or mse < best[j][0]:
                best[j] = (mse, C, e, g)
    choices["cv-proxy"] = ([best[0][1], best[1][1]], [best[0][2], best[1][2]],
                           [best[0][3], best[1][3]], time.perf_counter() - t0)
    t0 = time.perf_counter()
    tasks = [(RunSpec(params=params, traj=traj, k=k, seed=2000 + s, n_modes=n_modes, R=R, D=D,
                      label="cv-tracking"), ds,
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
                                       n_modes=n_modes, R=R, D=D, label=name), ds, hp))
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
        from ..learning.feedforward import SVRFeedforwardController
        models = [SVRFeedforward(features=hp["features"], C=hp["C"], epsilon=hp["epsilon"],
                                 gamma=rule).fit(X, y) for rule in g]
        ff = _PerLinkFeedforward([SVRFeedforwardController(m) for m in models])
        return execute(spec.replace(feedforward=ff))
    return _svr_task((spec, ds, hp))


class _PerLinkFeedforward:
    """Link j's voltage from member j (for per-link hyperparameter rules)."""

    name = "svr"

    def __init__(self, members):
        self.members = members

    def plan(self, traj):
        plans = [m.plan(traj) for m in self.members]
        return np.column_stack([plans[0][:, 0], plans[1][:, 1]])

    def voltage(self, q, qd, qdd):
        return np.array([self.members[0].voltage(q, qd, qdd)[0],
                         self.members[1].voltage(q, qd, qdd)[1]])


# --- iterative refinement --------------------------------------------------------------------

def refinement(params, traj, *, iterations: int = 3, seed: int = 0, C=(0.1, 0.1), k=DEFAULT_K,
               features: str = "paper", n_modes=None, progress=None, R=None, D=None) -> dict:
    """Iteration 0 trains on PD data (the paper); iteration i retrains on the data logged in
    the closed-loop run of iteration i - 1 (learned feedforward on, the same controller), then
    runs again on fresh sensor noise. Returns ``{"rows": [{"iteration", "rmse"}], "runs"}``.
    ``R``, ``D`` (2x2, [N m/rad], [N m s/rad]): the viscoelastic feedback gains of every run and
    (their diagonals) of the PD training run (``None``: :func:`viscoarm.human.default_gains`).

    With the operator loop (``k`` not None) the logged voltage contains the loop's correction
    and the retrained feedforward passes through the loop again, scaled by 1 / (1 - k): a
    learning gain above one, consistent with the drift, which grows with k. (Retraining on the
    loop's input r = volts - operator part instead did not help: 6.0 -> 8.2 mrad at iteration 1,
    so the mechanism is not settled.) Measured (rigid arm, ``iterations=4``, seeds 0 and
    1, mean RMSE of the two links at the last iteration over iteration 0): k = 0.1 0.54 / 0.33,
    k = 0.3 1.43 / 1.29 (best at iterations 1-2), k = 0.5 1.80 / 1.82; ``k=None`` improves
    (the report runs both arms, stage 7c)."""
    ds = collect_training_data(params, traj, seed=seed, n_modes=n_modes, R=R, D=D)
    rows, runs = [], {}
    for it in range(iterations + 1):
        ff = train_feedforward(ds, C=tuple(C), features=features)
        spec = RunSpec(params=params, traj=traj, feedforward=ff, k=k, seed=5000 + seed + it,
                       n_modes=n_modes, R=R, D=D, label=f"iteration {it}")
        run = execute(spec)
        rows.append({"iteration": it, "rmse": run.rmse().tolist()})
        runs[it] = run
        ds = dataset_from_run(run, meta={"iteration": it})
        if progress:
            progress(it + 1)
    return {"rows": rows, "runs": runs}
