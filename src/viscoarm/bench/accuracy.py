"""Benchmark 9: EXP4's integration error over many closed-loop runs, not one.

Benchmark 1 gives EXP4's error on one run (the full controller's 6 s default reach). The error
of an integrator that controls its error per step is not one number: it depends on where the
joints stop and start, and its largest value over runs is what a user meets. This benchmark runs
the study's kinds of controller (feedforward none, mechanical and SVR at C = 0.1, trained on one
PD run of the default reach; operator k = 0.1 and 0.5) on the generalisation study's five
trajectories (the default reach with two noise seeds), in the fused loop with EXP4. Each run's
own held motor torques are then replayed:

- by RK4 at a quarter of the reference substep (:func:`~viscoarm.bench.reference.refined_replay`,
  the tight reference of benchmark 1);
- by EXP4 at the preset's ``exp_tolerance`` (:func:`~viscoarm.bench.reference.exp4_replay`: the
  same calls as the fused loop, so its angles are the run's own ``q_true``, checked here) and at
  the other tolerances asked for, timed side by side with the others on the same torques (in
  turn, ``repeats`` times, the fastest of each kept; a replay makes one call per tick from
  Python, about 15 % of its time, the same for every tolerance).

Per tolerance: the largest and the median error per link over the runs [rad], how many runs
exceed the aims of issue 17 (1e-7 / 1e-6 rad, links 1 / 2), the step attempts, and the replay
time over the default tolerance's. The reference's own error (refine 4 against refine 8) is
given on the run with the largest default error on link 1 (measured: 1.5e-10 / 3.2e-9 rad,
below EXP4's errors on both links).
"""
from __future__ import annotations

import time

import numpy as np

from .closedloop import EXP4_AIMS, train_svr_feedforward
from .reference import exp4_replay, refined_replay

#: the extra tolerances compared with the preset's, as factors of it
TOLERANCE_FACTORS = (0.5,)
#: C of the SVR feedforward of the runs (trained on one PD run of the first trajectory)
SVR_C = 0.1


def _design(quick: bool) -> tuple[tuple, tuple]:
    """The feedforwards and operator k of the runs."""
    return (("none", "mechanical"), (0.5,)) if quick else (("none", "mechanical", "svr"),
                                                           (0.1, 0.5))


def _runs(params, trajs, quick: bool):
    """(name, controller, trajectory, seed) of the runs."""
    from ..control.system import make_controller
    from ..learning.feedforward import SVRFeedforwardController
    ff_svr = None if quick else train_svr_feedforward(params, trajs[0], C=SVR_C)
    kinds, ks = _design(quick)
    for ti, traj in enumerate(trajs):
        for kind in kinds:
            for k in ks:
                ff = SVRFeedforwardController(ff_svr.model) if kind == "svr" else kind
                cs = make_controller(params, traj, feedforward=ff, k=k)
                for seed in ((0, 1) if ti == 0 and not quick else (0,)):
                    yield f"{traj.name}/{kind}/k={k}/seed {seed}", cs, traj, seed


def bench_exp4_accuracy(quick: bool = False, *, trajs=None, factors=TOLERANCE_FACTORS,
                        repeats: int = 2) -> dict:
    """EXP4's error over many runs against the tight reference (module docstring).

    Parameters
    ----------
    quick : bool
        Two runs (feedforward none and mechanical, k = 0.5) on the first trajectory only.
    trajs : list of Trajectory, optional
        Default: :func:`viscoarm.studies.generalisation.test_trajectories` (tests pass a short
        one).
    factors : tuple of float
        Other tolerances, as factors of the preset's ``exp_tolerance``.
    repeats : int
        Timed replays of each run per tolerance (in turn; the fastest kept).

    Returns
    -------
    dict
        ``runs`` (per run: ``name``, ``max_error_rad`` (2,) [rad] per tolerance label),
        ``design`` (the feedforwards, k, SVR C, seeds of the first trajectory and trajectory
        names), ``tolerances`` (per label: ``tol_rad_per_s`` [rad/s], ``max_error_rad`` and
        ``median_error_rad`` (2,) [rad] (None where a run stopped), ``runs_over_aim``,
        ``attempts``, ``replay_s`` [s], ``time_ratio`` to the default), ``replay_equals_run``
        (the default replay's largest difference to the runs' own ``q_true`` [rad]: 0; None if
        one of them stopped where the other did not), ``reference``, ``reference_self_error_rad``
        (2,) [rad] with ``reference_self_error_run``, ``aims``, ``n_runs``.
    """
    from ..loop.fused import fast_run
    from ..params import load_params
    from ..studies.generalisation import test_trajectories
    params = load_params("paper")
    if trajs is None:
        trajs = test_trajectories(params)
        if quick:
            trajs = trajs[:1]
    tol0 = float(params.equipment.exp_tolerance)
    tols = {"default": tol0, **{f"x{f:g}": tol0 * float(f) for f in factors}}
    aim = EXP4_AIMS["max_error_rad"]
    rows, same = [], 0.0
    work = {lab: 0 for lab in tols}
    wall = {lab: 0.0 for lab in tols}
    trajs = list(trajs)
    exp4_replay(params, trajs[0].q[0], np.zeros((2, 2)), 0.01, n_modes=1)   # load the kernel
    worst = (-1.0, None)
    for i, (name, cs, traj, seed) in enumerate(_runs(params, trajs, quick)):
        run = fast_run(params, cs, traj, seed=seed, n_modes=1, integrator="exp4",
                       describe=False)
        dt = float(traj.t[1] - traj.t[0])
        ref = refined_replay(params, traj.q[0], run.tau, dt, n_modes=1, refine=4)
        errs, best = {}, {lab: np.inf for lab in tols}
        order = list(tols.items())
        for r in range(max(1, int(repeats))):
            for lab, tol in (order if (i + r) % 2 == 0 else order[::-1]):   # in turn
                t0 = time.perf_counter()
                q, attempts = exp4_replay(params, traj.q[0], run.tau, dt, n_modes=1, tol=tol)
                best[lab] = min(best[lab], time.perf_counter() - t0)
                if r:
                    continue
                work[lab] += attempts
                errs[lab] = np.max(np.abs(q - ref), axis=0).tolist()
                if lab == "default":            # NaN where the run stopped: in both, or None
                    qt = np.asarray(run.q_true, float)
                    d = np.abs(q - qt)
                    if same is not None:
                        same = (None if np.any(np.isnan(q) != np.isnan(qt)) else
                                max(same, float(np.max(d, initial=0.0, where=~np.isnan(d)))))
                    if errs[lab][0] > worst[0]:
                        worst = (errs[lab][0], (name, traj, run.tau, dt, ref))
        for lab in tols:
            wall[lab] += best[lab]
        rows.append({"name": name, "max_error_rad": {lab: _finite(errs[lab]) for lab in tols}})
    self_err, self_run = None, None
    if worst[1] is not None:
        self_run, traj, tau, dt, ref = worst[1]
        fine = refined_replay(params, traj.q[0], tau, dt, n_modes=1, refine=8)
        self_err = _finite(np.max(np.abs(ref - fine), axis=0).tolist())
    kinds, ks = _design(quick)
    out = {"n_runs": len(rows), "runs": rows, "replay_equals_run": same,
           "design": {"feedforward": list(kinds), "k": list(ks), "svr_C": SVR_C,
                      "first_trajectory_seeds": [0] if quick else [0, 1],
                      "trajectories": [t.name for t in trajs]},
           "aims": {"max_error_rad": list(aim)},
           "reference": "RK4 at 1/4 of the reference substep",
           "reference_self_error_rad": self_err, "reference_self_error_run": self_run,
           "tolerances": {}}
    for lab, tol in tols.items():
        E = np.array([[np.nan if v is None else v for v in r["max_error_rad"][lab]]
                      for r in rows])
        out["tolerances"][lab] = {"tol_rad_per_s": tol, **summarise(E, aim),
                                  "attempts": int(work[lab]), "replay_s": wall[lab],
                                  "time_ratio": wall[lab] / wall["default"]}
    return out


def _finite(values: list) -> list:
    """``values`` with every non-finite number as None (strict JSON has no NaN)."""
    return [float(v) if np.isfinite(v) else None for v in values]


def summarise(E, aim) -> dict:
    """``max_error_rad``, ``median_error_rad`` (per link [rad]) and ``runs_over_aim`` of the
    runs' errors ``E`` (n, 2) [rad] against ``aim`` (2,): a run whose error is not finite (it
    stopped) counts as over the aim, and makes the largest and the median error None."""
    E = np.asarray(E, float)
    over = ~np.all(np.isfinite(E), axis=1) | (E[:, 0] > aim[0]) | (E[:, 1] > aim[1])
    return {"max_error_rad": _finite(E.max(axis=0)),
            "median_error_rad": _finite(np.median(E, axis=0)), "runs_over_aim": int(over.sum())}


def _sci(x, digits: int = 2) -> str:
    """``x`` in e-notation, 1e-7 for 1e-07; 'stopped' for None."""
    return "stopped" if x is None else f"{x:.{digits}e}".replace("e-0", "e-")


def format_bench(res: dict) -> str:
    """Plain-text block of :func:`bench_exp4_accuracy` for ``viscoarm bench``."""
    aim = res["aims"]["max_error_rad"]
    d = res["design"]
    L = [f"EXP4 over {res['n_runs']} closed-loop runs (feedforward {' / '.join(d['feedforward'])}"
         f" (SVR at C = {d['svr_C']:g}), k = {' / '.join(f'{k:g}' for k in d['k'])}; "
         f"{', '.join(d['trajectories'])}), each on its own held torques against "
         f"{res['reference']}; max error per link [rad] (aim {_sci(aim[0], 0)} / "
         f"{_sci(aim[1], 0)}):",
         f"   {'exp_tolerance [rad/s]':<24}{'max link 1':>12}{'max link 2':>12}"
         f"{'median 1':>11}{'median 2':>11}{'over aim':>10}{'attempts':>10}{'time':>8}"]
    for lab, t in res["tolerances"].items():
        e, m = t["max_error_rad"], t["median_error_rad"]
        L.append(f"   {t['tol_rad_per_s']:<10.2g}{'(' + lab + ')':<14}{_sci(e[0]):>12}"
                 f"{_sci(e[1]):>12}{_sci(m[0]):>11}{_sci(m[1]):>11}{t['runs_over_aim']:>10d}"
                 f"{t['attempts']:>10d}{t['time_ratio']:>7.2f}x")
    same = res["replay_equals_run"]
    se = res.get("reference_self_error_rad")
    L.append("   (the default replay equals the runs' own q_true to "
             + ("-, one of them stopped where the other did not" if same is None else
                f"{same:.1e} rad") + "; time: the replays' over the default's"
             + ("" if se is None else f"; the reference against half its substep on "
                f"{res['reference_self_error_run']}: {_sci(se[0])} / {_sci(se[1])} rad") + ")")
    return "\n".join(L)
